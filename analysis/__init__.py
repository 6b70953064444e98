"""analysis: DEM output → HDF5 particle store → coarse-grained profiles → comparison with theory.
Filled in by the coarse-graining and verify issues."""
