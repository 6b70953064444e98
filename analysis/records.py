"""Typed hand-offs of the analysis stage (:class:`surfaceflow.infra.records.Record`): the profiles' metadata, the
comparison report (``report.json``) and its parts; the studies' records are
:mod:`analysis.study_records`.

Each is a frozen dataclass read with its layout and version checked, so a reader fails at load with
one line naming the file and the field.
"""
from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from dem_cases.scene import Scene, scene_from_mapping
from liggghts_inputs.records import RunRecord, SteadyState
from surfaceflow.infra.records import Record


@dataclass(frozen=True)
class ProfilesMeta(Record):
    """How a profile set was averaged, and what it came from (the attributes of ``/profiles``).

    kernel, width (d), grid_spacing (d); t_start, t_end: the first and last snapshot averaged, (d/g)^½;
    snapshots (from t_start), snapshots_in_blocks, block_snapshots (b), blocks; correlation_time, snapshot_interval
    ((d/g)^½); area = length × width_z of the x–z cross-section (d²); source: the particle store; scene_hash,
    scene_toml and run_json: the resolved scene and the run record it was simulated with; series_snapshots:
    snapshots per point of the observables' time series."""

    LAYOUT = "surfaceflow.profiles"
    LAYOUT_VERSION = 4  # 3: the energy flux; 4: the local order; verify coarse-grains again a store profiled by an older layout

    kernel: str
    width: float
    grid_spacing: float
    t_start: float
    t_end: float
    snapshots: int
    snapshots_in_blocks: int
    block_snapshots: int
    blocks: int
    correlation_time: float
    snapshot_interval: float
    area: float
    length: float
    width_z: float
    source: str
    scene_hash: str
    scene_toml: str
    run_json: str
    series_snapshots: int = 1
    units: str = "dimensionless: lengths in d, stresses in rho_p g d, velocities in (g d)^1/2"

    @cached_property
    def run(self) -> RunRecord:
        return RunRecord.from_json(self.run_json, f"{self.source}: run_json")

    @cached_property
    def scene(self) -> Scene:
        return scene_from_mapping(tomllib.loads(self.scene_toml))

    @classmethod
    def from_attributes(cls, attrs, source: str) -> "ProfilesMeta":
        """From HDF5 attributes (numpy scalars and bytes become Python values).

        Parameters
        ----------
        attrs : mapping
            The HDF5 attributes.
        source : str
            Where they are from, for messages.

        Returns
        -------
        ProfilesMeta
        """
        plain = {k: (v.decode() if isinstance(v, bytes) else v.item() if isinstance(v, np.generic) else v)
                 for k, v in attrs.items()}
        return cls.from_dict(plain, source)


@dataclass(frozen=True)
class Parameter(Record):
    """A theory input: its value, where it came from (given, the scene, measured, a mapping) and its
    standard uncertainty (1σ; 0 where it is exact or given)."""

    value: float | None
    source: str
    uncertainty: float = 0.0
    #: the named parts of ``uncertainty`` (statistical, a definition's spread, ...), combined in quadrature
    components: dict[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class Resolution(Record):
    """What a verdict could have detected (:mod:`analysis.judging.resolution`): ``window`` the acceptance window's
    half-width relative to the theory (bound / |theory|), against the scene's ``target``; ``detectable_drift``
    the relative drift the window's steady-state test could have missed (None: not tested); ``budget`` each
    term's share of the window's variance (DEM noise, each input's named parts, the theory's discretisation),
    ``dominant`` the largest; ``conclusive`` False when the window is wider than the target or the drift it
    could miss exceeds half of it, ``reason`` says which."""

    window: float | None
    target: float
    detectable_drift: float | None
    budget: dict[str, float]
    dominant: str | None
    conclusive: bool
    reason: str


@dataclass(frozen=True)
class Measurement(Record):
    """A DEM number with its standard error (None where undefined), read by blocking its time series
    on the plateau (``dof`` = blocks − 1, ``block_snapshots`` their length in series points; ``note``
    says when no plateau was reached and how few blocks there were)."""

    value: float | None
    stderr: float | None
    dof: int | None = None
    block_snapshots: int | None = None
    note: str = ""


@dataclass(frozen=True)
class Comparison(Record):
    """One integrated number, DEM against theory: ``theory`` (with the measured inputs, by
    ``theory_solution``) ± ``theory_band`` (1σ from its inputs), ``bound`` the allowed |DEM − theory|
    and ``verdict`` agree | disagree | not comparable | not steady; ``theory_scene`` and
    ``verdict_scene`` the same with the scene's wall friction; ``theory_analytical`` the analytical
    solution's number beside."""

    name: str
    dem: float | None
    dem_stderr: float | None
    theory: float | None
    bound: float | None
    verdict: str
    theory_band: float | None = None
    theory_solution: str | None = None
    theory_analytical: float | None = None
    theory_scene: float | None = None
    theory_scene_band: float | None = None
    verdict_scene: str | None = None
    note: str | None = None
    resolution: Resolution | None = None


@dataclass(frozen=True)
class ProfileComparison(Record):
    """A profile, DEM against theory, on the DEM's grid: ``points`` compared (the independent points of
    the flowing layer, one per kernel support, marked in ``counted``), the fraction of them within
    bounds, the verdict, and the arrays (n,) that figures draw."""

    name: str
    points: int
    fraction_within: float | None
    verdict: str
    y: list[float | None]
    y_above_bed: list[float | None]
    dem: list[float | None]
    dem_stderr: list[float | None]
    theory: list[float | None]
    in_flowing_layer: list[bool]
    counted: list[bool]
    theory_band: list[float | None] = field(default_factory=list)
    resolution: Resolution | None = None


@dataclass(frozen=True)
class Prediction(Record):
    """The theory for one set of inputs: ``solution`` full | analytical | none, its numbers (holdup,
    flow_rate, surface_velocity, depths), their ``band`` (1σ from the inputs), the analytical numbers
    beside, the regime and k, and ``error`` (why there is no prediction) or ``message`` (why the
    analytical one stands in). ``profiles``: y (above the bed), u, nu, T, stress_ratio of the solution used."""

    inputs: dict[str, Parameter]
    solution: str
    numbers: dict
    band: dict
    analytical: dict
    regime: str | None = None
    k: float | None = None
    error: str | None = None
    message: str = ""
    band_incomplete: list[str] = field(default_factory=list)
    profiles: dict = field(default_factory=dict)
    #: the band's terms: for each (an input, "discretisation", "bed definition") the signed shift of each number;
    #: ``profiles`` holds the same on the solution's y as ``<field>_shift_<term>``
    band_terms: dict[str, dict[str, float]] = field(default_factory=dict)


@dataclass(frozen=True)
class SlipRatio(Record):
    dem: float | None
    dem_stderr: float | None
    meaning: str


@dataclass(frozen=True)
class MomentumBalance(Record):
    residual: float | None
    stderr: float | None
    tolerance: float
    verdict: str
    meaning: str


@dataclass(frozen=True)
class WallCheck(Record):
    """Is the sidewall friction one fully mobilised Coulomb coefficient on p? ``numbers``: the friction
    the theory's wall term needs, ∫τ_w/∫σ_yy (``wall_friction_on_p``), the Janssen ratio ∫σ_w/∫σ_yy, the
    share of the weight the walls carry, the contact points' slip over the mean velocity
    (``contact_slip_ratio``); ``z_balance``: ∫σ_zz (with the wall contacts) against ∫σ_w above the bed."""

    friction_profile: ProfileComparison
    normal_stress_vs_pressure: ProfileComparison
    stress_zz_vs_stress_yy: ProfileComparison
    effective_friction: Comparison
    slip_ratio: SlipRatio
    numbers: dict[str, Measurement] = field(default_factory=dict)
    z_balance: MomentumBalance | None = None


@dataclass(frozen=True)
class JointTest(Record):
    """The headline numbers and the independent profile points tested together (:mod:`analysis.judging.joint`):
    χ² = rᵀ (C_DEM + C_theory)⁻¹ r over the ``members`` (r = DEM − theory), C_theory propagated from the inputs'
    covariance (and the discretisation), C_DEM from the blocked errors, minimised over where the theory's bed
    is placed in the DEM's (``bed_offset``); ``dof`` = number of members − 1,
    ``p_value`` P(χ²_dof ≥ statistic); ``verdict`` agree when p ≥ 1 − CONFIDENCE; ``marginal`` the counts of
    the report's own verdicts of the same members (agree / disagree / inconclusive)."""

    members: list[str]
    statistic: float | None
    dof: int
    p_value: float | None
    verdict: str
    marginal: dict[str, int]
    note: str = ""
    #: the theory's bed placed this far above the DEM's, d (the nuisance parameter χ² is minimised over)
    bed_offset: float | None = None


@dataclass(frozen=True)
class Rung(Record):
    """One wrong theory of the ladder (:mod:`analysis.judging.ladder`): its ``change`` to the right theory, the relative
    ``shift`` it makes in q and u_s, the same verdicts (``verdicts`` of the headline numbers, the joint test's
    ``joint_statistic`` and ``joint_p``) with the right theory's windows, and whether it is ``caught``: by a
    marginal verdict that the right theory passes, or by the joint test (χ² above the right theory's by more
    than the 1-dof critical value). ``expected``: it moves q or u_s by more than that number's window."""

    name: str
    change: str
    shift: dict[str, float | None]
    verdicts: dict[str, str]
    joint_statistic: float | None
    joint_p: float | None
    caught_marginal: bool
    caught_joint: bool
    expected: bool
    note: str = ""


@dataclass(frozen=True)
class Ladder(Record):
    """The verdict tried on wrong theories: the ``rungs``, and ``tells`` per input the smallest change of it
    that was caught ("e: 0.02", or "not within the ladder")."""

    rungs: list[Rung]
    tells: dict[str, str]
    summary: str


@dataclass(frozen=True)
class OrderSummary(Record):
    """Local order in the flowing layer (:func:`analysis.profiles.order.order_summary`): the largest
    q₆, Λ_y and Λ_z over its independent points with their standard errors, the heights (d) where it is
    ordered (q₆ ≥ ``q6_threshold`` or Λ_y ≥ ``layering_threshold``) as [start, end] intervals of the
    profile grid, and a sentence."""

    ordered: bool
    layers: list[list[float]]
    q6_max: float | None
    q6_max_stderr: float | None
    layering_y_max: float | None
    layering_y_max_stderr: float | None
    layering_z_max: float | None
    layering_z_max_stderr: float | None
    q6_threshold: float
    layering_threshold: float
    message: str


@dataclass(frozen=True)
class ComparisonReport(Record):
    """``report.json``: DEM profiles against the theory (written by :func:`analysis.judging.compare.compare`,
    drawn by :mod:`analysis.pipeline.report`). ``steady_state`` is the trend test of the averaging window; when it
    is drifting every verdict is ``not steady``. ``stages``, ``run`` and ``versions`` are added by ``verify``."""

    LAYOUT = "surfaceflow.report"
    LAYOUT_VERSION = 2  # 2: resolutions, the joint test, the ladder of wrong theories

    scene: str
    scene_hash: str
    tan_theta: float
    W: float
    criteria: dict
    steady_state: SteadyState
    parameters: dict[str, Parameter]
    measured: dict[str, Measurement]
    theory: Prediction
    theory_scene: Prediction
    comparisons: list[Comparison]
    profiles: list[ProfileComparison]
    walls: WallCheck | None
    momentum_balance: MomentumBalance
    joint: JointTest | None = None
    ladder: Ladder | None = None
    order: OrderSummary | None = None
    stages: dict | None = None
    run: dict | None = None
    versions: dict | None = None

    def comparison(self, name: str) -> Comparison:
        """The integrated comparison named ``name``.

        Parameters
        ----------
        name : str

        Returns
        -------
        Comparison
        """
        return next(c for c in self.comparisons if c.name == name)

    def profile(self, name: str) -> ProfileComparison:
        """The profile comparison named ``name``.

        Parameters
        ----------
        name : str

        Returns
        -------
        ProfileComparison
        """
        return next(p for p in self.profiles if p.name == name)
