"""The profiles room: the particle store → coarse-grained, dimensionless profiles and the DEM's numbers.
``kernels``, ``binning`` (the compiled heaviside sums), ``coarse_grain`` (``CoarseGrainer``, profiles.h5),
``observables`` (bed, surface, depths, holdup, q). Imports the particles room."""
