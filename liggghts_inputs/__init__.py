"""liggghts_inputs: renders a scene to LIGGGHTS 3.8 input scripts and runs them. Filled in by the
scene/LIGGGHTS issue."""
