"""`surfaceflow cost`: what accuracy costs in time, measured on one scene.

:mod:`.study` runs the study (:class:`CostStudy`), :mod:`.errors` holds its error measures and
acceptance rule, :mod:`.output` writes cost.json, cost.md and cost.png; the time-series statistics
(blocking) are :mod:`surfaceflow.infra.timeseries`'.
"""
from .study import CostSettings, CostStudy

__all__ = ["CostSettings", "CostStudy"]
