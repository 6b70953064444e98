"""The pipeline room: one scene end to end. ``verify`` (collide, run, ingest, coarse-grain, compare, the
studies of one run) and ``report`` (report.md and the figures). Imports every room but the cost study."""
