"""Shared infrastructure of surfaceflow, below every stage: one-line input errors and the validators
that raise them (:mod:`infra.errors`), atomic writes and directory locks (:mod:`infra.files`), figures
without global matplotlib state (:mod:`infra.plotting`), versioned typed records (:mod:`infra.records`)
and the package version (:data:`VERSION`).

It imports nothing of the four packages above it (``dem_cases``, ``liggghts_inputs``, ``analysis``,
``surfaceflow``) nor of the command line (``app``).
"""
from importlib.metadata import PackageNotFoundError
from importlib.metadata import version as _version

try:
    VERSION = _version("surfaceflow")
except PackageNotFoundError:  # running from a source tree that was never installed
    VERSION = "0+unknown"
