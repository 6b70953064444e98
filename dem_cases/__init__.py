"""dem_cases: what to simulate — scenes (material, sidewalls, inclination, bed, effects, outputs)
and campaigns (sweeps of scenes), read from TOML. Filled in by the scene/LIGGGHTS issue."""
