"""The run record (``run.json``): what a LIGGGHTS run was asked to do and what happened, typed.

:class:`RunRecord` is written by :mod:`liggghts_inputs.run` and read by every later stage (the particle
store keeps a copy, the profiles keep the store's). Reading it checks its layout, version and types
(:class:`surfaceflow.infra.records.Record`), so a damaged or foreign run.json is one error line at load.
"""
from __future__ import annotations

from dataclasses import dataclass, field

from surfaceflow.infra.records import Record


@dataclass(frozen=True)
class StageRecord(Record):
    """One LIGGGHTS stage (``prepare`` or ``flow``): its command line, exit status, wall time, the
    atoms and steps of its thermo output and their rate, and ``status`` (completed | failed).
    ``input_sha256`` fingerprints the stage's (or flow chunk's) input, whose pile may be reused by a later run
    of the same input; ``reused`` says it was."""

    command: str
    returncode: int | None
    wall_time_s: float
    atoms: int | None
    steps: int
    atom_steps_per_s: float | None
    status: str
    input_sha256: str | None = None
    reused: bool = False


@dataclass(frozen=True)
class DriftRecord(Record):
    """The relative drift of one observable across a window, its standard error and degrees of freedom
    (:class:`surfaceflow.infra.timeseries.Drift`), and ``detectable``, the smallest |drift| the trend test would have
    called drifting in this window (the tolerance, or t·σ where the noise is larger, at most the gross
    limit: :mod:`liggghts_inputs.steady`)."""

    relative: float
    stderr: float | None
    dof: int
    detectable: float | None = None


@dataclass(frozen=True)
class SteadyState(Record):
    """Whether a window of the flow is steady (:mod:`liggghts_inputs.steady`): ``verdict`` steady |
    drifting, ``since`` the window's start in (d/g)^½ of the flow stage (None: no steady window), the
    ``drift`` of each observable tested, the criterion that decided it and a sentence for the terminal."""

    steady: bool
    since: float | None
    verdict: str
    drift: dict[str, DriftRecord]
    criterion: dict
    message: str


@dataclass(frozen=True)
class RunRecord(Record):
    """``run.json``. ``status`` is running | completed | failed (``reason`` says why); ``scene`` and
    ``plan`` are the resolved scene and every number the inputs were rendered from; ``np`` the ranks of
    the flow stage; ``wall_time_s`` the sum over stages, ``atom_steps_per_s`` the flow stage's rate.
    With ``numerics.max_flow_time`` the flow runs in chunks: ``chunks`` has one stage record per chunk
    (``stages["flow"]`` their sum) and ``stop_reason`` says why the run stopped where it did."""

    LAYOUT = "surfaceflow.run"
    LAYOUT_VERSION = 3  # 2: steady is a trend test (verdict, drift per observable); 3: flow chunks

    status: str
    reason: str | None
    scene_name: str
    scene_hash: str
    scene: dict
    plan: dict
    np: int
    liggghts_version: str | None
    started: str
    stages: dict[str, StageRecord] = field(default_factory=dict)
    steady: SteadyState | None = None
    wall_time_s: float | None = None
    atom_steps_per_s: float | None = None
    chunks: list[StageRecord] = field(default_factory=list)
    stop_reason: str | None = None

    @property
    def flow_chunks(self) -> int:
        """The number of flow chunks run (1 without numerics.max_flow_time)."""
        return max(1, len(self.chunks))

    @property
    def completed(self) -> bool:
        return self.status == "completed"

    def flow_progress(self) -> str | None:
        """How far a chunked run's flow got (numerics.max_flow_time), as ``run.json`` says after each stage and
        chunk: what a campaign's status shows beside a running or interrupted case; None without chunks.

        Returns
        -------
        str or None
        """
        cap = self.plan.get("max_flow_steps")
        if cap is None:
            return None
        if not self.chunks:
            prepared = "prepare" in self.stages and self.stages["prepare"].status == "completed"
            return "pile prepared, no flow chunk finished" if prepared else "preparing the pile"
        per_step = self.scene["numerics"]["flow_time"] / self.plan["flow_steps"]
        finished = [c for c in self.chunks if c.status == "completed"]
        done = sum(c.steps for c in finished)
        return (f"{len(finished)} flow chunk(s) finished: t = {done * per_step:.4g} of at most "
                f"{cap * per_step:.4g} (d/g)^1/2")

    @property
    def particles(self) -> int:
        return int(self.plan["pile"]["particles"])

    @property
    def sidewalls(self) -> str:
        """The sidewall kind of the scene: frictional | frictionless | none."""
        return self.scene["sidewalls"]["kind"]

    @property
    def steady_since(self) -> float | None:
        return self.steady.since if self.steady is not None else None
