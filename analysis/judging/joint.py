"""The headline numbers and the independent profile points tested together.

The theory's inputs move its observables together (a larger α lowers the holdup and q at once), so the
marginal verdicts, each with its own window, cannot see a residual that no shift of the inputs explains.
The joint test forms, over the members m (the numbers ``JOINT_NUMBERS`` and the profiles ``JOINT_PROFILES``
at the independent flowing-layer points a profile verdict counts, none at present), the residual
r = DEM − theory and

    χ² = rᵀ C⁻¹ r,   C = C_DEM + Σ_i δ_i δ_iᵀ,

with δ_i the theory's signed shift per band term (:attr:`analysis.records.Prediction.band_terms`: each
input's 1σ, the discretisation, the bed definition), so C_theory has the rank of the terms, and C_DEM
diagonal: the members' blocked variances, each inflated to Student's variance ν/(ν − 2) for its ν degrees of
freedom. Diagonal because the profile points are one per kernel support (independent by construction) and
the numbers' DEM errors are a few tenths of a per cent against theory terms of several per cent; their
correlation with the points (q = ∫νu) is neglected, which can only make the test sharper than it is.
χ² is minimised over the placement of the theory's bed in the DEM's (:class:`JointSetting`), so it has
``dof`` = the number of members − 1; the verdict is ``agree`` when P(χ²_dof ≥ χ²) ≥ 1 − CONFIDENCE.
"""
from __future__ import annotations

import numpy as np
from scipy.stats import chi2

from ..criteria import CONFIDENCE
from ..profiles.observables import creep_beds, measure
from ..records import JointTest, Prediction

#: the integrated numbers in the joint test, and the profiles (verdict name, theory key) whose counted points
#: join them: none, because at the DEM's precision (0.2 % per point) the linearised theory covariance is not
#: accurate enough (docs/decisions/0003: the case built to agree gives χ² = 1.2e5 on 350 with the u, ν, T points)
JOINT_NUMBERS = ("holdup", "flow_rate", "surface_velocity", "depth_nu=0.5", "depth_nu=0.1")
JOINT_PROFILES = ()


def student_variance(stderr: np.ndarray, dof) -> np.ndarray:
    """The variance of a Student-t error with ν degrees of freedom, σ² ν/(ν − 2).

    Parameters
    ----------
    stderr : array_like
        σ.
    dof : array_like or None
        ν.

    Returns
    -------
    numpy.ndarray
        σ² ν/(ν − 2); σ² for ν ≤ 2 or None, where it has none.
    """
    stderr = np.asarray(stderr, float)
    dof = np.asarray(dof if dof is not None else 0, float)
    factor = np.where(dof > 2, dof / np.maximum(dof - 2, 1e-300), 1.0)
    return stderr ** 2 * factor


def chi_square(residual: np.ndarray, dem_variance: np.ndarray, shifts: np.ndarray) -> float:
    """The statistic rᵀ (diag(dem_variance) + Sᵀ S)⁻¹ r.

    Parameters
    ----------
    residual : numpy.ndarray, shape (members,)
        r.
    dem_variance : numpy.ndarray, shape (members,)
        The diagonal of C_DEM.
    shifts : numpy.ndarray, shape (terms, members)
        S, the theory's shifts.

    Returns
    -------
    float
        χ²; inf where the covariance is singular or a residual is not finite.
    """
    if not np.all(np.isfinite(residual)):
        return float("inf")
    cov = np.diag(dem_variance) + shifts.T @ shifts
    try:
        return float(residual @ np.linalg.solve(cov, residual))
    except np.linalg.LinAlgError:
        return float("inf")


def joint_verdict(statistic: float, dof: int) -> tuple[float, str]:
    """The p-value and verdict of χ² = ``statistic`` with ``dof`` degrees of freedom.

    Parameters
    ----------
    statistic : float
        χ².
    dof : int
        Degrees of freedom.

    Returns
    -------
    p_value : float
    verdict : str
        ``"agree"`` when p ≥ 1 − CONFIDENCE, else ``"disagree"``.
    """
    p = float(chi2.sf(statistic, dof))
    return p, ("agree" if p >= 1.0 - CONFIDENCE else "disagree")


def joint_test(members: list[str], residual, dem_variance, shifts, marginal: dict[str, int], note: str = "",
               statistic: float | None = None, fitted: int = 0, bed_offset: float | None = None) -> JointTest:
    """The :class:`JointTest` of ``members``.

    Parameters
    ----------
    members : list of str
        The members' names.
    residual : array_like, shape (members,)
        r.
    dem_variance : array_like, shape (members,)
        C_DEM's diagonal.
    shifts : array_like, shape (terms, members)
        The theory's shifts.
    marginal : dict of str to int
        The counts of the members' own verdicts.
    note : str, optional
    statistic : float, optional
        The statistic already minimised over ``fitted`` nuisance parameters; computed from r, C_DEM and the shifts
        if None.
    fitted : int, optional
        Nuisance parameters fitted (taken off the degrees of freedom).
    bed_offset : float, optional
        The bed placement fitted.

    Returns
    -------
    JointTest
        ``not comparable`` for an empty or non-finite set.
    """
    residual, dem_variance, shifts = (np.asarray(a, float) for a in (residual, dem_variance, shifts))
    finite = np.isfinite(residual).all() and np.isfinite(dem_variance).all() and np.isfinite(shifts).all()
    dof = len(members) - fitted
    if not members or dof < 1 or not finite or np.any(dem_variance <= 0):
        return JointTest(members=list(members), statistic=None, dof=dof, p_value=None,
                         verdict="not comparable", marginal=marginal, note=note or "no finite member set")
    statistic = chi_square(residual, dem_variance, shifts) if statistic is None else statistic
    p, verdict = joint_verdict(statistic, dof)
    return JointTest(members=list(members), statistic=statistic, dof=dof, p_value=p, verdict=verdict,
                     marginal=marginal, note=note, bed_offset=bed_offset)


class MemberSet:
    """The members of a joint test on one set of profiles: their ``names``, the DEM's values ``dem`` and
    variances ``dem_variance`` (m,), and how to place a theory on them (:meth:`theory`): its numbers by
    name and its profiles on the DEM's heights above the bed, at the counted points ``index`` of each."""

    def __init__(self, numbers: list[str], dem_numbers: dict, dem_errors: dict, above: np.ndarray,
                 points: dict[str, np.ndarray], dem_profiles: dict[str, np.ndarray],
                 dem_profile_stderr: dict[str, np.ndarray], profile_dof: int):
        self.numbers, self.above, self.points = list(numbers), above, points
        numbers = [k for k in numbers if dem_errors[k].stderr and dem_errors[k].stderr > 0]  # a member needs an error
        self.numbers = numbers
        names = list(numbers)
        dem = [dem_numbers[k] for k in numbers]
        variance = [float(student_variance(dem_errors[k].stderr, dem_errors[k].dof)) for k in numbers]
        for key, index in points.items():
            names += [f"{key}@{a:.3g}" for a in above[index]]
            dem += list(dem_profiles[key][index])
            variance += list(student_variance(dem_profile_stderr[key][index], profile_dof))
        self.names, self.dem, self.dem_variance = names, np.array(dem, float), np.array(variance, float)

    def theory(self, numbers: dict, profile_y: np.ndarray | None, profiles: dict[str, np.ndarray],
               offset: float = 0.0) -> np.ndarray:
        """A theory's values on the members.

        Parameters
        ----------
        numbers : dict
            The theory's numbers, by name.
        profile_y : numpy.ndarray or None
            The theory's heights above its bed.
        profiles : dict of str to numpy.ndarray
            Theory key → values on ``profile_y``; taken at the members' points, held at their end values beyond the
            theory's layer.
        offset : float, optional
            The theory's bed is placed ``offset`` above the DEM's.

        Returns
        -------
        numpy.ndarray, shape (members,)
            NaN where a value is missing.
        """
        out = [np.nan if numbers.get(k) is None else numbers[k] for k in self.numbers]
        for key, index in self.points.items():
            if profile_y is None or key not in profiles:
                out += [np.nan] * int(index.sum())
                continue
            out += list(np.interp(self.above[index] - offset, profile_y, np.nan_to_num(profiles[key])))
        return np.array(out, float)


#: the grid of bed placements scanned before the bounded refinement of :func:`profiled_chi_square`
PLACEMENTS = 41


def profiled_chi_square(chi2_at, bounds: tuple[float, float]) -> tuple[float, float]:
    """The minimum over the bed placement δ of χ²(δ), and the δ that gives it.

    Where the theory's bed (u = 0) lies in the DEM's creeping bed is not observable, so it is a nuisance parameter
    profiled out (one degree of freedom less). A grid of ``PLACEMENTS`` values, then scipy's bounded scalar
    minimiser about the best (χ²(δ) may have several minima).

    Parameters
    ----------
    chi2_at : callable
        δ → χ²(δ).
    bounds : tuple of float
        The range of δ.

    Returns
    -------
    statistic : float
        The minimum; inf if no δ on the grid gives a finite χ².
    offset : float
        The δ that gives it (NaN when none does).
    """
    from scipy.optimize import minimize_scalar

    grid = np.linspace(*bounds, PLACEMENTS)
    values = np.array([chi2_at(d) for d in grid])
    if not np.isfinite(values).any():
        return float("inf"), float("nan")
    k = int(np.nanargmin(np.where(np.isfinite(values), values, np.nan)))
    lo, hi = grid[max(k - 1, 0)], grid[min(k + 1, grid.size - 1)]
    if hi <= lo:
        return float(values[k]), float(grid[k])
    best = minimize_scalar(chi2_at, bounds=(lo, hi), method="bounded", options={"xatol": 1e-3})
    return (float(best.fun), float(best.x)) if best.fun <= values[k] else (float(values[k]), float(grid[k]))


def joint_members(results, dem: dict, errors: dict, by_name: dict, field_of: dict) -> MemberSet | None:
    """The members of the joint test.

    The ``JOINT_NUMBERS`` that have a DEM value and error, and the ``JOINT_PROFILES`` at the points their verdicts
    counted.

    Parameters
    ----------
    results : CoarseGrainResults
    dem : dict
        The DEM's numbers.
    errors : dict
        Their blocked errors.
    by_name : dict
        The profile comparisons, by name.
    field_of : dict
        Their DEM fields, by name.

    Returns
    -------
    MemberSet or None
        None without a DEM bed.
    """
    if dem.get("bed") is None:
        return None
    numbers = [k for k in JOINT_NUMBERS if dem.get(k) is not None and k in errors]
    points, values, stderr = {}, {}, {}
    for name, key in JOINT_PROFILES:
        if name in by_name:
            points[key] = np.asarray(by_name[name].counted, bool)
            values[key], stderr[key] = results.fields[field_of[name]], results.stderr[field_of[name]]
    return MemberSet(numbers, dem, errors, results.y - dem["bed"], points, values, stderr, results.meta.blocks - 1)


def theory_shifts(members: MemberSet, theory: Prediction, offset: float = 0.0) -> np.ndarray:
    """Each band term's signed shift of the theory on the members.

    Parameters
    ----------
    members : MemberSet
    theory : Prediction
    offset : float, optional
        The theory's bed is placed ``offset`` above the DEM's.

    Returns
    -------
    numpy.ndarray, shape (terms, members)
    """
    rows = [members.theory(shifts, theory.profiles.get("y"),
                           {key: theory.profiles[f"{key}_shift_{term}"] for _, key in JOINT_PROFILES
                            if f"{key}_shift_{term}" in theory.profiles}, offset)
            for term, shifts in theory.band_terms.items()]
    return np.nan_to_num(np.array(rows, float).reshape(len(rows), len(members.names)))


class JointSetting:
    """The joint test of one set of profiles against the right theory (its covariance) for any theory's
    numbers and profiles: χ² minimised over the placement of the theory's bed (:func:`profiled_chi_square`),
    from 2 d below the deepest creep bed to 2 d above the shallowest, the DEM's bed-referred numbers (the
    holdup) measured again from the placed bed."""

    def __init__(self, results, dem: dict, members: MemberSet, theory: Prediction,
                 tan_theta: float, W: float):
        self.results, self.dem, self.members, self.theory = results, dem, members, theory
        self.tan_theta, self.W = tan_theta, W
        beds = [b for b in creep_beds(results.y, results.fields).values() if b is not None] + [dem["bed"]]
        self.bounds = (min(beds) - dem["bed"] - 2.0, max(beds) - dem["bed"] + 2.0)
        self.n = len(members.numbers)

    def dem_at(self, offset: float) -> np.ndarray:
        """The DEM's values on the members with the bed moved by ``offset``.

        Parameters
        ----------
        offset : float
            Added to the DEM's bed.

        Returns
        -------
        numpy.ndarray, shape (members,)
            The numbers re-measured with that bed (NaN where undefined), the profile points as they are.
        """
        at = measure(self.results.y, self.results.fields, self.tan_theta, self.W, bed=self.dem["bed"] + offset)
        values = self.members.dem.copy()
        values[:self.n] = [np.nan if at.get(k) is None else at[k] for k in self.members.numbers]
        return values

    def chi2(self, numbers: dict, profile_y=None, profiles=None) -> tuple[float, float, int]:
        """χ², the bed offset and the members used, of a theory.

        Parameters
        ----------
        numbers : dict
            The theory's numbers.
        profile_y : numpy.ndarray, optional
            The theory's heights from its bed up; with it, the test is over every member, without over the
            numbers alone.
        profiles : dict, optional
            The theory's profiles at ``profile_y``.

        Returns
        -------
        statistic : float
            χ² minimised over the bed placement (:func:`profiled_chi_square`).
        offset : float
            The bed offset.
        used : int
            Members used.
        """
        keep = np.ones(len(self.members.names), bool)
        if profile_y is None:
            keep[self.n:] = False

        def at(offset):
            r = (self.dem_at(offset) - self.members.theory(numbers, profile_y, profiles or {}, offset))[keep]
            shifts = theory_shifts(self.members, self.theory, offset)[:, keep]
            if not np.all(np.isfinite(r)):
                return np.inf
            return chi_square(r, self.members.dem_variance[keep], shifts)

        value, offset = profiled_chi_square(at, self.bounds)
        return value, offset, int(keep.sum())


def joint_report(setting: JointSetting | None, verdicts: dict[str, str]) -> JointTest | None:
    """The :class:`JointTest` of the right theory of ``setting``.

    Parameters
    ----------
    setting : JointSetting or None
    verdicts : dict of str to str
        The report's own verdicts, by name; the counts of its members' verdicts are put beside the test.

    Returns
    -------
    JointTest or None
        None without a setting.
    """
    if setting is None:
        return None
    theory, members = setting.theory, setting.members
    marginal = {}
    for name in members.names:
        marginal[verdicts.get(name, "not judged")] = marginal.get(verdicts.get(name, "not judged"), 0) + 1
    statistic, offset, _ = setting.chi2(theory.numbers, theory.profiles.get("y"), theory.profiles)
    if not np.isfinite(statistic):
        return JointTest(members=members.names, statistic=None, dof=len(members.names) - 1, p_value=None,
                         verdict="not comparable", marginal=marginal,
                         note="no bed placement gives a finite statistic (a member without a theory value?)")
    residual = setting.dem_at(offset) - members.theory(theory.numbers, theory.profiles.get("y"), theory.profiles,
                                                       offset)
    return joint_test(members.names, residual, members.dem_variance, theory_shifts(members, theory, offset), marginal,
                      note="members: " + ", ".join(members.numbers)
                           + "".join(f", the counted points of {name}" for name, _ in JOINT_PROFILES)
                           + f"; the theory's bed placed {offset:+.3g} d from the DEM's, fitted",
                      statistic=statistic, fitted=1, bed_offset=offset)
