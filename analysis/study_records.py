"""Typed records of the studies beyond the verdicts (:class:`surfaceflow.infra.records.Record`): Table I
height by height, the wall law, the calibration, the replicas, the compensation study, the W-scaling and
what one campaign axis does.

Each is a frozen dataclass read with its layout and version checked, so a reader fails at load with
one line naming the file and the field.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from surfaceflow.infra.records import Record

from .records import OrderSummary, Parameter


@dataclass(frozen=True)
class ClosureTest(Record):
    """One relation of Table I tested point by point (:mod:`analysis.studies.closures`): ``points`` independent
    flowing-layer heights compared (``outside_range`` more where Table I is undefined, ν ≥ 0.60);
    ``coefficient`` the weighted mean of DEM / Table I with its standard error; ``rms_misfit`` the rms of
    DEM / Table I − 1 and ``ratio_range`` its smallest and largest value (a trend with ν shows there, not in
    the mean); ``fraction_within`` of the points where DEM and Table I agree; ``fit`` the relation's
    own fitted constants (the singularity of G, c of L); ``ordered`` of the points lie in ordered layers
    (:func:`analysis.profiles.order.ordered_heights`: there the relation is tested on a crystal, not a
    fluid; None for profiles without the order fields); the arrays (one per counted point) that figures draw."""

    name: str
    formula: str
    measured_as: str
    points: int
    outside_range: int
    coefficient: float | None
    coefficient_stderr: float | None
    rms_misfit: float | None
    ratio_range: list[float | None]
    fraction_within: float | None
    verdict: str
    nu_range: list[float | None]
    T_range: list[float | None]
    fit: dict[str, float | None]
    note: str
    y: list[float | None]
    nu: list[float | None]
    dem: list[float | None]
    dem_stderr: list[float | None]
    theory: list[float | None]
    theory_band: list[float | None]
    ordered: int | None = None


@dataclass(frozen=True)
class ClosuresRecord(Record):
    """``closures.json``: Table I against one set of coarse-grained DEM profiles. ``e`` and ``c`` the
    theory's inputs used, ``bed`` and ``surface`` the flowing layer (d), ``steady`` the window's
    steady-state verdict (a drifting window's relations are ``not steady``), ``untested`` the relations
    these profiles cannot test, with the reason."""

    LAYOUT = "surfaceflow.closures"
    LAYOUT_VERSION = 1

    scene: str
    scene_hash: str
    e: Parameter
    c: Parameter
    bed: float
    surface: float
    blocks: int
    steady: str
    relations: dict[str, ClosureTest]
    untested: dict[str, str]


@dataclass(frozen=True)
class WallLawFit(Record):
    """The sidewall friction law τ_w/σ_w = μ_max [1 − exp(−(ξ/ξ₀)^n)], ξ = u/T^½, fitted to one set of
    profiles (:mod:`analysis.studies.wall_law`): the parameters with standard errors and their correlation,
    χ²/dof (and ``slip_chi2_per_dof`` of the same law against the contact points' slip over T^½), the heights used, the Janssen ratio K = ∫σ_w/∫σ_yy, and the points (ξ, mobilised fraction, σ)."""

    success: bool
    message: str
    mu_max: float | None
    xi_0: float | None = None
    xi_0_stderr: float | None = None
    n: float | None = None
    n_stderr: float | None = None
    correlation: float | None = None
    chi2_per_dof: float | None = None
    slip_chi2_per_dof: float | None = None
    points: int = 0
    janssen: float | None = None
    janssen_stderr: float | None = None
    xi: list[float | None] = field(default_factory=list)
    mobilised: list[float | None] = field(default_factory=list)
    mobilised_stderr: list[float | None] = field(default_factory=list)

    @classmethod
    def failed(cls, message: str, mu_max) -> "WallLawFit":
        """A failed fit.

        Parameters
        ----------
        message : str
            The reason.
        mu_max : float or None

        Returns
        -------
        WallLawFit
        """
        return cls(success=False, message=message, mu_max=float(mu_max) if mu_max else None)


@dataclass(frozen=True)
class WallLawComparison(Record):
    """One DEM number against one theory (constant μ_w or the wall law), with the verdict rule of
    :mod:`analysis.judging.compare`."""

    name: str
    dem: float | None
    dem_stderr: float | None
    theory: float | None
    theory_band: float | None
    bound: float | None
    verdict: str


@dataclass(frozen=True)
class WallLawRecord(Record):
    """``wall_law.json``: the law fitted on a case and the full solution with the constant μ_w and with
    the law, each against the DEM (``*_message``: why a theory or its band is missing or partial;
    ``law_source``: the law the theory used, the case's own fit or one fitted to a whole campaign)."""

    LAYOUT = "surfaceflow.wall_law"
    LAYOUT_VERSION = 2

    scene: str
    scene_hash: str
    steady: str
    fit: WallLawFit
    inputs: dict[str, Parameter]
    constant: list[WallLawComparison]
    law: list[WallLawComparison]
    constant_message: str
    law_message: str
    law_source: str = "fitted on this case"


@dataclass(frozen=True)
class CampaignWallLawRecord(Record):
    """``campaign_wall_law.json``: one wall law for every steady case of a campaign (:mod:`analysis.studies.wall_law`):
    ``pooled`` fitted on every case's points at once (its ``janssen`` None: each case keeps its own K),
    ``chi2_per_dof`` of each case's points under it (against the case's own fit's), and each case's theory
    with the constant μ_w and with the pooled law against its DEM."""

    LAYOUT = "surfaceflow.campaign_wall_law"
    LAYOUT_VERSION = 1

    campaign: str
    pooled: WallLawFit
    cases: dict[str, WallLawRecord]
    chi2_per_dof: dict[str, float | None]
    excluded: dict[str, str]


@dataclass(frozen=True)
class FittedParameter(Record):
    """One input fitted to a campaign (:mod:`analysis.studies.calibration`): its value, its standard error from the
    covariance (the stated errors, and the fitted model error where there is one), without a model error also
    scaled by √(χ²/dof) when above 1 (``stderr_scaled``; None with a fitted model error, which takes the
    misfit's place), where the fit started, and whether it ended on its bound."""

    value: float
    stderr: float | None
    stderr_scaled: float | None
    start: float
    at_bound: bool


@dataclass(frozen=True)
class ModelError(Record):
    """The theory's fractional model error of one observable over a campaign
    (:mod:`analysis.studies.model_error`): ε (``value``: the theory is good to that fraction of the number),
    its 68.3 % profile-likelihood interval [``lower``, ``upper``], and the p-value of ε = 0 (``p_zero``)."""

    value: float
    lower: float
    upper: float
    p_zero: float


@dataclass(frozen=True)
class CalibratedNumber(Record):
    """One DEM number of one case against the calibrated theory (band from the parameters' covariance, the
    case's measured inputs and the model error where fitted; pull = (DEM − theory)/σ_r with σ_r² = σ_DEM² + σ_in² − the fit's leverage
    on this number, :func:`analysis.studies.calibration_fit.residual_pulls`) and against its leave-one-case-out
    prediction (``loo_*``: the theory refitted without this case, pull over √(σ_DEM² + band²))."""

    dem: float
    dem_stderr: float
    theory: float | None
    theory_band: float | None
    pull: float | None
    loo_theory: float | None
    loo_band: float | None
    loo_pull: float | None


@dataclass(frozen=True)
class CalibratedCase(Record):
    """A case of a calibration: its inputs at the fit (fitted ones marked in their source), the solution
    that gave its numbers ('full', or 'analytical' where the full solution failed), its numbers, and the
    solution of its leave-one-out prediction ('full'; 'unconstrained', 'analytical' or 'none': no
    prediction), the correlation of its DEM numbers (observables' order) that the fit used, and the particles'
    friction."""

    label: str
    directory: str
    tan_theta: float
    W: float
    inputs: dict[str, Parameter]
    solution: str
    numbers: dict[str, CalibratedNumber]
    loo_solution: str
    dem_correlation: list[list[float]]
    friction: float | None


@dataclass(frozen=True)
class Trend(Record):
    """The ratio DEM / calibrated theory of ``observable`` against ``variable`` over the cases: the weighted
    slope and its standard error, ``change`` the slope times the variable's range, ``significant`` when the
    slope's interval at CONFIDENCE excludes zero."""

    observable: str
    variable: str
    slope: float | None
    stderr: float | None
    change: float | None
    significant: bool


@dataclass(frozen=True)
class CalibrationRecord(Record):
    """``calibration.json``: one set of the theory's inputs for every steady case of a campaign
    (:mod:`analysis.studies.calibration`). status: 0 converged; 1 not converged; 2 the full solution failed at the
    fit for some case; 3 a parameter on its bound; 4 the numbers do not constrain every parameter (its
    errors null). ``model_error``: per observable, the fitted fractional model error (empty where none was
    fitted), ``model_error_note`` why none was where one was asked for; χ², ``dof`` and the p-value with it,
    ``chi2_stated`` with the stated errors alone at the same fit;
    ``passes``: the times the covariance (and the model error) was evaluated and the inputs fitted again."""

    LAYOUT = "surfaceflow.calibration"
    LAYOUT_VERSION = 4  # 2: each case's loo_solution and dem_correlation; 3: model_error, chi2_stated, passes;
    # 4: model_error_note, each case's friction

    campaign: str
    success: bool
    status: int
    message: str
    fitted: list[str]
    measured: list[str]
    observables: list[str]
    parameters: dict[str, FittedParameter]
    covariance: list[list[float | None]]
    correlation: list[list[float | None]]
    model_error: dict[str, ModelError]
    model_error_note: str
    chi2: float
    chi2_stated: float
    dof: int
    chi2_per_dof: float | None
    p_value: float | None
    meaning: str
    cases: list[CalibratedCase]
    excluded: dict[str, str]
    trends: list[Trend]
    iterations: int
    passes: int
    solves: int
    workers: int
    wall_time_s: float


@dataclass(frozen=True)
class ReplicaNumber(Record):
    """One number over the replicas (:mod:`analysis.studies.replicas`): its ``values`` and stated ``stderrs`` per replica,
    their mean, the replica standard deviation, the mean stated error and their ``ratio``, and the consistency
    χ² = Σ (x − x̄)²/σ² on ``dof`` = N − 1 with its p-value."""

    name: str
    values: list[float | None]
    stderrs: list[float | None]
    mean: float | None
    replica_sd: float | None
    mean_stderr: float | None
    ratio: float | None
    chi2: float | None
    dof: int
    p_value: float | None
    note: str = ""


@dataclass(frozen=True)
class ReplicaSummary(Record):
    """``replicas.json``: the replicas of one scene together: per verdict the counts of what the replicas said,
    the DEM numbers' and the measured inputs' replica statistics."""

    LAYOUT = "surfaceflow.replicas"
    LAYOUT_VERSION = 1

    scene: str
    scene_hash: str
    replicas: int
    done: int
    directories: list[str]
    verdicts: dict[str, dict[str, int]]
    numbers: list[ReplicaNumber]
    inputs: list[ReplicaNumber]
    summary: str


@dataclass(frozen=True)
class CompensationVariant(Record):
    """One theory with an assumption replaced by the DEM (:mod:`analysis.studies.compensation`): its holdup, q and u_s,
    and whether each is ``within`` or ``outside`` the right theory's window."""

    name: str
    change: str
    numbers: dict[str, float | None]
    verdicts: dict[str, str]
    message: str = ""


@dataclass(frozen=True)
class CompensationRecord(Record):
    """``compensation.json``: is the constant-μ_w theory's agreement a compensation of errors?"""

    LAYOUT = "surfaceflow.compensation"
    LAYOUT_VERSION = 1

    scene: str
    scene_hash: str
    right: dict[str, str]
    right_numbers: dict[str, float | None]
    variants: list[CompensationVariant]
    q_shift: dict[str, float]
    answer: str


@dataclass(frozen=True)
class LocalExponent(Record):
    """The exponent between two neighbouring gaps ``W`` (:func:`analysis.studies.scaling.local_exponents`):
    ln(n₂/n₁)/ln(W₂/W₁) and its standard error."""

    W: list[float]
    value: float
    stderr: float


@dataclass(frozen=True)
class Exponent(Record):
    """The exponent b of n ∝ W^b over a campaign's gaps (:mod:`analysis.studies.scaling`): ``value`` ±
    ``stderr``; for the DEM ``chi2_per_dof`` of the points about the line (the error Birge-inflated above 1),
    for the theory None and ``terms`` the signed shift of b by each source of the theory's band; ``local`` the
    exponents between neighbouring gaps; ``gaps`` those with a positive number and error (the fit's, where
    there is one); ``message`` why there is no value, or what the fit was and which gaps were left out."""

    gaps: list[float]
    value: float | None
    stderr: float | None
    chi2_per_dof: float | None
    terms: dict[str, float]
    local: list[LocalExponent]
    message: str


@dataclass(frozen=True)
class ScalingCase(Record):
    """One case of the W-scaling study: its gap, angle and measured μ_w, and ``numbers``: for each variant
    (``dem``; the theory with the case's own measured inputs, ``own``; with the pooled μ_w, ``pooled``) each
    observable's [value, 1σ] (None where there is none, ``messages`` saying why)."""

    label: str
    directory: str
    W: float
    tan_theta: float
    mu_w: float
    mu_w_uncertainty: float
    numbers: dict[str, dict[str, list[float | None]]]
    messages: dict[str, str]


@dataclass(frozen=True)
class ScalingRecord(Record):
    """``scaling.json``: how a campaign's numbers scale with W (:mod:`analysis.studies.scaling`): the cases,
    the pooled μ_w, and the exponent of each observable for the DEM and both theory variants, each over the
    gaps where it has numbers; ``common``: variant → observable → the exponent over the gaps every variant
    has, for the observables where those differ from a variant's own."""

    LAYOUT = "surfaceflow.scaling"
    LAYOUT_VERSION = 2

    campaign: str
    observables: list[str]
    cases: list[ScalingCase]
    pooled_mu_w: Parameter
    exponents: dict[str, dict[str, Exponent]]
    common: dict[str, dict[str, Exponent]]
    excluded: dict[str, str]


@dataclass(frozen=True)
class FactorCase(Record):
    """One case of :mod:`analysis.studies.factors`: ``fields`` the fields that vary over the study's cases, at
    their values here; ``numbers`` observable → {``dem``, ``theory``, ``agreement`` = DEM/theory} as [value, 1σ]
    (None where there is none); ``solution`` the theory's (full | analytical | none); ``particles`` of its pile;
    ``order`` its flowing layer's order (None for profiles without it)."""

    label: str
    directory: str
    fields: dict[str, Any]
    numbers: dict[str, dict[str, list[float | None]]]
    solution: str
    particles: int | None
    order: OrderSummary | None


@dataclass(frozen=True)
class FactorEffect(Record):
    """One observable across a pair of cases: the second's over the first's for the DEM, for the theory with each
    case's measured inputs, and for their agreement DEM/theory, each [ratio, 1σ] (None where a number is missing)."""

    observable: str
    dem: list[float | None]
    theory: list[float | None]
    agreement: list[float | None]


@dataclass(frozen=True)
class FactorPair(Record):
    """Two cases that differ in ``field`` alone, from ``low`` (``cases[0]``) to ``high`` (``cases[1]``); ``note``
    why a ratio is not formed (empty where all are)."""

    field: str
    low: Any
    high: Any
    cases: list[str]
    effects: list[FactorEffect]
    note: str


@dataclass(frozen=True)
class FactorsRecord(Record):
    """``factors.json``: what each axis of a campaign does to the DEM, to the theory and to their agreement
    (:mod:`analysis.studies.factors`), over its done, steady cases."""

    LAYOUT = "surfaceflow.factors"
    LAYOUT_VERSION = 1

    campaign: str
    observables: list[str]
    cases: list[FactorCase]
    pairs: list[FactorPair]
    excluded: dict[str, str]

