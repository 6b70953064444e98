"""Shared infrastructure of surfaceflow, below every stage and below the theory: one-line input errors
and the validators that raise them (:mod:`surfaceflow.infra.errors`), atomic writes and directory locks
(:mod:`surfaceflow.infra.files`), figures without global matplotlib state (:mod:`surfaceflow.infra.plotting`),
versioned typed records (:mod:`surfaceflow.infra.records`), blocked time-series statistics
(:mod:`surfaceflow.infra.timeseries`) and the package version (:data:`VERSION`).

It imports only the standard library, numpy, scipy, h5py and matplotlib: nothing of the theory modules of
``surfaceflow`` around it, of the stages (``dem_cases``, ``liggghts_inputs``, ``analysis``) nor of the command
line (:mod:`surfaceflow.cli`).
"""
from importlib.metadata import PackageNotFoundError
from importlib.metadata import version as _version

try:
    VERSION = _version("surfaceflow")
except PackageNotFoundError:  # running from a source tree that was never installed
    VERSION = "0+unknown"
