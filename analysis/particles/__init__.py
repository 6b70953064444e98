"""The particles room: DEM output → the HDF5 particle store. ``readers`` (text and binary dumps), ``store``
(``ingest_run``, ``ParticleStore``), ``user_run`` (a run the suite did not write:
``user_records``, ``user_description``, ``user_dumps``), ``export`` (OVITO/ASE).
Imports no other room."""
