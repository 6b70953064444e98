"""The full boundary-value problem of the kinetic theory (THEORY.md §4), without the trapezoidal rule.

Unknowns s, u, T, Q; ν from inverting p/T = ν[1 + 2(1+e)G(ν)], L explicit. The dilute free surface is
singular in y (ν ≈ p/T, so y grows like −T ln p: an exponential, hot atmosphere), so the independent
variable is the pressure, ξ = p/p₀ ∈ [ε, 1], which maps the atmosphere to a finite interval:

    dy/dp = −1/(ν cos θ)
    ds/dp = tan θ − 2 μ_w p / (W ν cos θ)               (Eq. 1)
    du/dp = −s / (η ν cos θ)                           (s = η du/dy)
    dT/dp =  Q / (κ ν cos θ)                           (Q = −κ dT/dy)
    dQ/dp = −(s²/η − Γ) / (ν cos θ)                    (Eq. 3)

with p₀ an unknown parameter. Conditions: at the top ξ = ε, s = Q = 0 (the cutoff ε stands for the
free surface; results do not depend on it, see the tests); at the bed ξ = 1, u = 0, s = α p₀ and the
energy flux of Eq. (21), Q₀ = −2 p₀ (T₀^½/L₀) [3(1−e)M₀/π]^½. y is reconstructed afterwards by
quadrature from the bed. The holdup p₀/cos θ and q = (1/cos θ) ∫ u dp need no depth convention.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import NamedTuple

import numpy as np
from scipy.integrate import cumulative_trapezoid, solve_bvp

from surfaceflow.infra.errors import InvalidParameter

from . import constitutive as ct
from .analytical import DEPTH_LEVELS, NU_DENSE, as_tan_theta, depth_key, solve_analytical, stopping_angle
from .constitutive import G_DENSE_COEFFICIENT, NU_SINGULAR, NU_SWITCH
from .parameters import TheoryParameters, internal_parameters
from .wall_law import WallFrictionLaw

#: Bed pressure below which a converged solution is the trivial one (no flowing layer: a thousandth of a
#: particle's weight). Just above the stopping angle p₀ is ~1.8 (reference set), so the two never mix.
NO_LAYER_PRESSURE = 1e-3
#: Relative depth of negative u or s (of their largest magnitudes) that makes a converged solution one that
#: flows up the slope (:func:`solve_full`); 22 flowing solutions (W = 5–57, walls, Garzó–Dufty) reach at
#: most 2e-24 below zero, roundoff.
UPSLOPE_TOLERANCE = 1e-6
#: Largest relative change of holdup or q between the cutoffs ε and 1e-3 ε accepted with the
#: Garzó–Dufty flux (:func:`solve_full`).
CUTOFF_CHECK_TOLERANCE = 1e-3
#: The coefficient of the dense branch of G that makes G continuous at ν = 0.49 (THEORY.md §1):
#: G_CS(0.49) (0.60 − 0.49)/0.49 = 0.626079…, computed, not rounded (a rounded value leaves a jump in G
#: that the collocation cannot resolve). The full solver uses it by default: with the paper's 0.63 the
#: right-hand side jumps where ν crosses 0.49 and the collocation cannot meet tolerances below 1e-3
#: (measured: holdup and q change by < 1e-4 between the two at tan θ = 0.5, reference set).
CONTINUOUS_G_COEFFICIENT = float(ct.radial_distribution(NU_SWITCH)) * (NU_SINGULAR - NU_SWITCH) / NU_SWITCH
#: Half-width of the band around ν = 0.49 over which the Garzó–Dufty flux joins the two branches'
#: slopes ν ∂ln χ/∂ν (:func:`surfaceflow.constitutive.contact_value_log_slope`). The flux contains
#: G′, which jumps at 0.49 even with the continuous G; with the jump the collocation cannot meet its
#: tolerance once the flux exceeds ~9 % of its strength (measured, e = 0.9). The band's effect on
#: the results is measured in tests/test_full.py (test_the_slope_band_does_not_change_the_results).
GD_SLOPE_BLEND = 0.02


def volume_fraction(ratio, e, dense_coefficient=G_DENSE_COEFFICIENT):
    """ν with p(ν, T = 1) = ratio (= p/T, :func:`surfaceflow.constitutive.pressure`), by bisection on
    whole arrays; monotone in ν. Where the jump of G at ν = 0.49 leaves a gap in ratio, ν = 0.49."""
    ratio = np.asarray(ratio, dtype=float)
    lo = np.zeros_like(ratio)
    hi = np.full_like(ratio, NU_SINGULAR * (1 - 1e-12))
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        f = ct.pressure(mid, ct.radial_distribution(mid, dense_coefficient), e, 1.0)
        below = f < ratio
        lo = np.where(below, mid, lo)
        hi = np.where(below, hi, mid)
    return 0.5 * (lo + hi)


def atmosphere_exponent(e):
    """b of T ∝ p^(−b) in the dilute top with the Garzó–Dufty flux: there Q → 0, ν ≈ p/T and
    λ/κ = (T/ν) a with a = μ*/κ* → 20(1 − e)/(19 − 3e) (:func:`surfaceflow.constitutive.garzo_dufty_ratio`
    at ν = G = 0), so d ln T = −a d ln ν and b = a/(1 − a) (0.87 at e = 0.6, 0.14 at e = 0.9)."""
    a = float(ct.garzo_dufty_ratio(e, 0.0, 0.0))
    return a / (1.0 - a)


@dataclass(frozen=True)
class BranchRecord:
    """How the branch's continuation found a solution (:func:`surfaceflow.branch.follow_in_angle`,
    :func:`surfaceflow.branch.follow_in_depth`):
    ``route``, where it started and in what (from where collocation last converged); ``steps``, the arclength
    steps of its last leg up to the first crossing (``seconds``: the wall time of that leg, every angle it
    served together); ``holdups`` and ``qs`` of every distinct solution found there, in the order the branch
    crossed it (the first is the one returned), each solved with the exact max on the branch mesh and again
    on the halved mesh (``nodes`` nodes, the returned solution's), with ``mesh_differences``, the relative
    change of holdup or q between the two meshes (the larger), and ``smoothing_changes``, between the path's
    joined L and the exact max on the branch mesh; ``turning_points``, the values of the leg's parameter
    where the branch turned (its local maxima and minima, :data:`surfaceflow.branch.TURN_DEPTH` deep), and ``largest``, the
    largest value it reached."""

    route: str
    steps: int
    seconds: float
    holdups: tuple
    qs: tuple
    mesh_differences: tuple
    smoothing_changes: tuple
    nodes: int
    turning_points: tuple
    largest: float

    @property
    def mesh_difference(self) -> float:
        """The returned solution's mesh difference."""
        return self.mesh_differences[0]


@dataclass
class FullSolution:
    """Result of :func:`solve_full`, in the style of scipy's solve_bvp: success, status, message;
    the profiles against the independent variable xi = p/p₀ and against y; holdup, q, depths (the keys
    of :meth:`surfaceflow.analytical.AnalyticalSolution.depths`, "nu=0.5", "nu=0.1", "nu=0.01" and
    "paper", and "dense_layer", the top of the layer where L > 1).

    status: 0 converged; 1 (mesh nodes exceeded) and 2 (singular Jacobian) are solve_bvp's; 3 the
    solver raised; 4 a non-physical or trivial solution; 5 continuation in W stalled; 6 the
    Garzó–Dufty case fails its cutoff check (:func:`solve_full`); 7–9 the branch's continuation through
    its folds (:mod:`surfaceflow.branch`): 7 it did not reach the angle, 8 no steady solution above its
    largest angle tan θ_max (a fold), 9 not mesh-independent. Below the
    stopping angle the converged solution is the trivial one, p₀ < ``NO_LAYER_PRESSURE`` (no layer).

    ``solutions``: how many steady solutions were found at this angle (more than one only where the
    branch's continuation crossed the angle several times, :mod:`surfaceflow.branch`); ``holdup_spread``
    and ``q_spread``: (largest − smallest)/this solution's value over them; ``branch``: the continuation's
    record (:class:`BranchRecord`), None for collocation."""

    success: bool
    status: int
    message: str
    p_0: float = float("nan")
    p_H: float = float("nan")
    u_H: float = float("nan")
    q_H: float = float("nan")
    holdup: float = float("nan")
    q: float = float("nan")
    depths: dict = field(default_factory=dict)
    profiles: dict = field(default_factory=dict)
    residual: float = float("nan")
    solutions: int = 1
    holdup_spread: float = 0.0
    q_spread: float = 0.0
    branch: BranchRecord | None = None


class _Closures(NamedTuple):
    """The closures of Table I at the points of a profile (:mod:`surfaceflow.constitutive`)."""

    nu: np.ndarray
    G: np.ndarray
    eta: np.ndarray
    kappa: np.ndarray
    L: np.ndarray
    gamma: np.ndarray


class FullSystem:
    """The problem at one angle: the closures along a profile, dy/dξ (:meth:`rhs`, the module's equations) and
    the five boundary conditions (:meth:`bc`) in solve_bvp's form, with p₀ the one unknown parameter; the branch's
    continuation (:mod:`surfaceflow.branch`) adds tan θ as a second one."""

    def __init__(self, params: TheoryParameters, tan_theta: float, dense_coefficient: float,
                 wall_friction: bool, correlation_length: bool, density_gradient_flux: bool = False,
                 slope_blend: float = GD_SLOPE_BLEND, wall_friction_law: WallFrictionLaw | None = None,
                 wall_friction_on_p=None):
        self.e, self.alpha, self.c = params.e, params.alpha, params.c
        self.wall_friction = wall_friction
        self.mu_w, self.W = (params.mu_w, params.W) if wall_friction else (0.0, math.inf)
        self.law = wall_friction_law if wall_friction else None
        self.on_p = wall_friction_on_p if wall_friction else None
        self.correlation = correlation_length
        self.density_gradient = density_gradient_flux
        self.blend = slope_blend
        self.tan, self.cos = tan_theta, 1.0 / math.sqrt(1.0 + tan_theta ** 2)
        self.a = dense_coefficient
        self.m0 = float(ct.conductivity_function_dense(self.e))

    def closures(self, p, T, s) -> _Closures:
        """ν from p/T, then G, η, κ, L (with du/dy = s/η) and Γ of Table I."""
        T = np.maximum(T, 1e-300)
        nu = np.maximum(volume_fraction(p / T, self.e, self.a), 1e-300)
        G = ct.radial_distribution(nu, self.a)
        eta = ct.shear_viscosity(nu, G, self.e, T)
        kappa = ct.conductivity(nu, G, self.e, T)
        L = ct.correlation_length(G, s / eta, T, self.c) if self.correlation else np.ones_like(G)
        return _Closures(nu, G, eta, kappa, L, ct.dissipation_rate(nu, G, self.e, T, L))

    def temperature_slope(self, p, T, Q, c: _Closures):
        """dT/dp from Q = −κ dT/dy − λ dν/dy with d/dy = −ν cos θ d/dp and ν = ν(p, T): along the
        profile dν/dp = (1 − (p/T) T_p)/p_ν with p_ν = ∂p/∂ν at fixed T (p ∝ T at fixed ν), so
        T_p = [Q/(ν cos θ) − λ/p_ν] / (κ − λ p/(T p_ν)); without the Garzó–Dufty term (λ = 0)
        T_p = Q/(κ ν cos θ)."""
        if not self.density_gradient:
            return Q / (c.kappa * c.nu * self.cos)
        lam = ct.density_gradient_conductivity(c.nu, c.G, self.e, T, self.blend)
        p_nu = ct.pressure_derivative(c.nu, c.G, self.e, T, self.blend)
        return (Q / (c.nu * self.cos) - lam / p_nu) / (c.kappa - lam * p / (T * p_nu))

    def rhs(self, xi, y, params):
        p0 = params[0]
        p = xi * p0
        s, u, log_T, Q = y
        T = np.exp(log_T)
        c = self.closures(p, T, s)
        dydp = -1.0 / (c.nu * self.cos)
        if self.on_p is not None:
            mu_w = self.on_p(p)
        else:
            mu_w = self.mu_w if self.law is None else self.law(np.maximum(u, 0.0) / np.sqrt(T))
        return p0 * np.vstack([self.tan - 2.0 * mu_w * p / (self.W * c.nu * self.cos),
                               (s / c.eta) * dydp, self.temperature_slope(p, T, Q, c) / T,
                               (s * s / c.eta - c.gamma) * dydp])

    def bc(self, top, bed, params):
        p0 = params[0]
        T0 = math.exp(bed[2])
        L0 = float(self.closures(np.array([p0]), np.array([T0]), np.array([bed[0]])).L[0])
        q0 = -2.0 * p0 * math.sqrt(T0) / L0 * math.sqrt(3.0 * (1.0 - self.e) * self.m0 / math.pi)
        return np.array([top[0], top[3], bed[1], bed[0] - self.alpha * p0, bed[3] - q0])


def _initial_guess(params: TheoryParameters, tan_theta: float, xi):
    sol = solve_analytical(params, [tan_theta])
    prof = sol.profiles(n_dense=200, n_diffuse=50)
    p0 = max(float(sol.p_0[0]), 1e-3)
    # the profiles run from the bed up, p falling monotonically: reversed, p increases as np.interp needs
    p, ratio, u, T = (a[0][::-1] for a in (prof.p, prof.stress_ratio, prof.u, prof.T))
    pp = xi * p0
    T_guess = np.maximum(np.interp(pp, p, T), 1e-3)
    s_guess = np.interp(pp, p, ratio) * pp
    u_guess = np.interp(pp, p, u)
    Q_guess = np.zeros_like(xi)
    return np.vstack([s_guess, u_guess, np.log(T_guess), Q_guess]), p0


def solve_full(params: TheoryParameters, tan_theta: float, cutoff: float = 1e-6, tol: float = 1e-4,
               max_nodes: int = 20000, dense_coefficient: float = CONTINUOUS_G_COEFFICIENT, guess=None,
               wall_friction: bool = True, correlation_length: bool = True,
               density_gradient_flux: bool = False, slope_blend: float = GD_SLOPE_BLEND,
               wall_friction_law: WallFrictionLaw | None = None, wall_friction_on_p=None) -> FullSolution:
    """The full solution at one inclination (module docstring). ``guess`` is an earlier
    FullSolution (continuation); otherwise the analytical solution is the first guess.

    ``wall_friction_law`` (off: the constant ``params.mu_w``): the sidewall friction of Eq. (1) as the
    function μ(u/T^½) of :class:`surfaceflow.wall_law.WallFrictionLaw` (a guess from the constant-μ_w
    solution helps: :func:`solve_with_wall_law`). ``wall_friction_on_p`` (off): the wall term's friction as a
    function μ(p) of the pressure, so that the wall shear stress μ(p) p is prescribed, e.g. a measured
    τ_w/σ_yy against σ_yy (from the constant-μ_w solution: :func:`solve_with_wall_stress`).

    Effects, each explicit: ``wall_friction`` (off: W → ∞), ``correlation_length`` (off: L = 1),
    ``dense_coefficient`` of G (the paper's 0.63 or the continuous default), ``density_gradient_flux``
    (off, as in the paper: the Garzó–Dufty −λ dν/dy in Q, λ of
    :func:`surfaceflow.constitutive.density_gradient_conductivity`, its slope of ln χ joined over
    0.49 ± ``slope_blend``).

    With the Garzó–Dufty flux the zero-flux surface is hot without bound, T ∝ p^(−b) as p → 0 with
    b = a/(1 − a), a = μ*/κ* of the dilute limit (:func:`atmosphere_exponent`), so cutoff
    independence is not a property of the formulation but checked on every case: the case is solved
    again at ``cutoff`` × 1e-3 and fails (status 6) unless holdup and q agree within
    ``CUTOFF_CHECK_TOLERANCE`` (at least 10 ``tol``)."""
    tan_theta = float(as_tan_theta(tan_theta)[0])
    system = FullSystem(params, tan_theta, dense_coefficient, wall_friction, correlation_length, density_gradient_flux,
                     slope_blend, wall_friction_law, wall_friction_on_p)
    sol = _solve_once(system, params, cutoff, tol, max_nodes, guess)
    if not (density_gradient_flux and sol.success):
        return sol
    finer = _solve_once(system, params, cutoff * 1e-3, tol, max_nodes, sol)
    limit = max(CUTOFF_CHECK_TOLERANCE, 10.0 * tol)
    b = atmosphere_exponent(params.e)
    if not finer.success:
        return FullSolution(False, 6, f"with the Garzó–Dufty flux the case does not converge again at cutoff "
                                      f"{cutoff * 1e-3:g} ({finer.message}), so its independence of the cutoff is "
                                      f"not shown (the top is hot: T ∝ p^(−b), b = {b:.3g})")
    change = max(abs(finer.holdup / sol.holdup - 1.0), abs(finer.q / sol.q - 1.0))
    if change > limit:
        return FullSolution(False, 6, f"with the Garzó–Dufty flux holdup or q change by {change:.2g} (> {limit:g}) "
                                      f"between cutoffs {cutoff:g} and {cutoff * 1e-3:g}: the hot atmosphere, "
                                      f"T ∝ p^(−b) with b = {b:.3g}, makes the result depend on the cutoff")
    return replace(sol, message=f"{sol.message} Cutoff check: holdup and q within {change:.1g} at {cutoff * 1e-3:g}.")


def _solve_once(system: FullSystem, params: TheoryParameters, cutoff: float, tol: float, max_nodes: int,
                guess) -> FullSolution:
    tan_theta = system.tan
    xi = np.concatenate([np.geomspace(cutoff, 0.05, 40), np.linspace(0.05, 1.0, 60)[1:]])
    if guess is not None and guess.success:
        g = guess.profiles
        y0 = np.vstack([np.interp(xi, g["xi"], v) for v in (g["s"], g["u"], np.log(g["T"]), g["Q"])])
        p0 = guess.p_0
    else:
        y0, p0 = _initial_guess(params, tan_theta, xi)
    try:
        with np.errstate(all="ignore"):
            res = solve_bvp(system.rhs, system.bc, xi, y0, p=[p0], tol=tol, max_nodes=max_nodes)
    except (ValueError, FloatingPointError, OverflowError, np.linalg.LinAlgError) as exc:
        return FullSolution(False, 3, f"solver error: {exc}")
    if not res.success:
        return FullSolution(False, res.status, res.message)
    return solution_from(system, params, res.x, res.y, float(res.p[0]), res.message, float(np.max(res.rms_residuals)))


def solution_from(system: FullSystem, params: TheoryParameters, xi, states, p0: float, message: str,
                  residual: float) -> FullSolution:
    """The FullSolution of the profiles ``states`` = (s, u, ln T, Q) at the nodes ``xi`` with bed pressure ``p0``,
    solved by collocation (:func:`_solve_once`) or by the branch's continuation (:mod:`surfaceflow.branch`):
    refused (status 4) if non-physical, trivial above the stopping angle or flowing up the slope; else y
    by quadrature, holdup, q and the depths."""
    tan_theta, wall_friction = system.tan, system.wall_friction
    s, u, log_T, Q = states
    T = np.exp(log_T)
    if not (np.all(np.isfinite(states)) and np.all(np.isfinite(T)) and p0 > 0):
        return FullSolution(False, 4, "converged to a non-physical solution (non-positive p_0)")
    # a layer is sheared down the slope, u(bed) = 0 and du/dy = s/η, so u ≥ 0 and s ≥ 0 throughout (to
    # roundoff); a branch that meets the residual tolerance with either negative is not a flow (the trivial
    # solution, p₀ → 0, is noise about zero and judged below)
    if p0 >= NO_LAYER_PRESSURE and (np.min(u) < -UPSLOPE_TOLERANCE * np.max(np.abs(u))
                                    or np.min(s) < -UPSLOPE_TOLERANCE * np.max(np.abs(s))):
        return FullSolution(False, 4, f"converged to a non-physical solution that flows up the slope (u down to "
                                      f"{np.min(u):.3g}, s/p_0 down to {np.min(s) / p0:.3g})")
    # Eq. (24); α as W → ∞, and with a wall law, whose friction vanishes with the flow
    constant = system.law is None and system.on_p is None
    t_stop = float(stopping_angle(params)) if wall_friction and constant else params.alpha
    if p0 < NO_LAYER_PRESSURE and tan_theta > t_stop:
        # p₀ → 0 satisfies the equations at every angle (every term scales with p₀); above the
        # stopping angle the flowing layer is the answer, so the trivial one is a failure
        return FullSolution(False, 4, f"converged to the trivial solution (p_0 = {p0:.3g}, no layer) above the "
                                      f"stopping angle tan θ = {t_stop:.4g}")
    p = xi * p0
    closures = system.closures(p, T, s)
    nu, L = closures.nu, closures.L
    # y from the bed upwards: y(p) = ∫_p^{p0} dp / (ν cos θ)
    inv = 1.0 / (nu * system.cos)
    y = -cumulative_trapezoid(inv[::-1], p[::-1], initial=0.0)[::-1]
    y = y - y[-1]
    q = float(np.trapezoid(u, p)) / system.cos
    depths = {depth_key(lvl): float(np.interp(lvl, nu, y)) if nu.max() > lvl else 0.0 for lvl in DEPTH_LEVELS}
    # the paper's h applied to the full profiles: the top H of the dense algebraic layer (the highest
    # point with L > 1) plus the diffuse layer its pressure holds at ν = 0.6 → 0 (Eq. 9)
    ratio = (ct.correlation_ratio(closures.G, s / closures.eta, T, system.c) if system.correlation
             else np.zeros_like(p))
    k, p_top, y_top, u_top = dense_top(p, y, u, ratio)
    depths["paper"] = y_top + p_top / (0.5 * NU_DENSE * system.cos)
    depths["dense_layer"] = y_top
    q_dense = (float(np.trapezoid(u[k:], p[k:])) + 0.5 * (u_top + u[k]) * (p[k] - p_top)) / system.cos
    profiles = {"xi": xi, "p": p, "y": y, "s": s, "u": u, "T": T, "Q": Q, "nu": nu, "L": L,
                "stress_ratio": s / p}
    return FullSolution(True, 0, message, p0, p_top, u_top, q_dense, p0 / system.cos, q, depths, profiles, residual)


def dense_top(p, y, u, ratio) -> tuple[int, float, float, float]:
    """(k, p, y, u) at the top of the dense layer: k the highest node (nodes run from the surface, index 0,
    to the bed) where the correlation ratio f of L = max(1, f) exceeds 1, and p, y, u interpolated linearly
    in f to f = 1 between node k − 1 and k, so that the top moves continuously with the inputs instead of
    a node spacing at a time. f > 1 at the surface: node 0; nowhere: the bed (the last node)."""
    dense = np.flatnonzero(ratio > 1.0)
    k = int(dense[0]) if dense.size else p.size - 1
    if k == 0 or not dense.size:
        return k, float(p[k]), float(y[k]), float(u[k])
    w = (ratio[k] - 1.0) / (ratio[k] - ratio[k - 1])  # 0 at node k, 1 at node k − 1

    def at_top(x):
        return float(x[k] + w * (x[k - 1] - x[k]))
    return k, at_top(p), at_top(y), at_top(u)


#: A depth scale W/μ_w (W = 57 at μ_w = 0.3) from which every angle converges by
#: continuation in tan θ; deeper cases are reached from it by continuation in W (:func:`continue_in_width`).
REFERENCE_DEPTH_SCALE = 190.0
#: the name of the sweep's step to the reference depth scale, in the message where it would leave W's range
SHALLOW_START = f"shallow start of the sweep, W = {REFERENCE_DEPTH_SCALE:g} mu_w"


def _scaled_guess(sol: FullSolution, factor: float) -> FullSolution:
    """A guess for the gap ``factor`` × W from a solution at W, by the sidewall scaling at fixed
    inclination (depth ∝ W): p₀, s and T ∝ W, u ∝ W^{3/2}, Q ∝ W^{1/2}, profiles against ξ = p/p₀ kept."""
    g = sol.profiles
    profiles = {**g, "s": g["s"] * factor, "T": g["T"] * factor, "u": g["u"] * factor ** 1.5,
                "Q": g["Q"] * factor ** 0.5}
    return replace(sol, profiles=profiles, p_0=sol.p_0 * factor)


def _march(solve_at, start: float, end: float, solution: FullSolution, first_step: float, max_solves: int,
           guess_for=lambda sol, now, nxt: sol):
    """Natural continuation in one parameter from a converged ``solution`` at ``start`` to ``end``:
    each step solves from ``guess_for(previous solution, its value, the next value)``; a failed step
    is halved, a good one grows by half. Returns (the solution at ``end`` or None, the value reached,
    the solves spent)."""
    now, step, direction = start, abs(first_step), math.copysign(1.0, end - start)
    for spent in range(1, max_solves + 1):
        nxt = end if abs(end - now) <= step else now + direction * step
        trial = solve_at(nxt, guess_for(solution, now, nxt))
        if trial.success:
            solution, now, step = trial, nxt, step * 1.5
            if now == end:
                return solution, now, spent
        else:
            step *= 0.5
    return None, now, max_solves


def continue_in_width(params: TheoryParameters, tan_theta: float, start: FullSolution, start_width: float,
                      max_solves: int = 24, **options) -> FullSolution:
    """From a converged solution at gap ``start_width`` to ``params.W`` (all else equal) in geometric
    steps of W (:func:`_march` in ln W), each from the previous solution scaled by :func:`_scaled_guess`.
    Fails (status 5) when ``max_solves`` are spent before reaching W."""
    now, target = math.log(start_width), math.log(params.W)

    def gap(x):  # exp(log W) rounds: the steps stay between the two gaps, both in W's range
        return min(max(math.exp(x), min(start_width, params.W)), max(start_width, params.W))

    sol, reached, _ = _march(lambda x, guess: solve_full(replace(params, W=gap(x)), tan_theta, guess=guess,
                                                         **options),
                             now, target, start, (target - now) / 4.0, max_solves,
                             lambda sol, x0, x1: _scaled_guess(sol, math.exp(x1 - x0)))
    if sol is not None:
        return sol
    return FullSolution(False, 5, f"continuation in W from {start_width:g} stalled at W = {math.exp(reached):.4g} "
                                  f"of {params.W:g} after {max_solves} solves")


def _sweep_in_angle(params: TheoryParameters, tan_thetas, max_solves: int, **options) -> list[FullSolution]:
    """Each angle in increasing order by :func:`_march` in tan θ from the last converged one (the first
    from the analytical guess); a failed angle keeps the message of its direct solve."""
    results: list = [None] * len(tan_thetas)
    previous, t_prev = None, None
    for i in np.argsort(tan_thetas):
        t = float(tan_thetas[i])
        sol = solve_full(params, t, guess=previous, **options)
        if not sol.success and previous is not None:
            marched, reached, spent = _march(lambda x, guess: solve_full(params, x, guess=guess, **options),
                                             t_prev, t, previous, 0.5 * (t - t_prev), max_solves)
            sol = marched if marched is not None else replace(
                sol, message=f"{sol.message}; continuation in tan θ from {t_prev:.4g} stalled at {reached:.4g} "
                             f"after {spent} solves")
        results[i] = sol
        if sol.success and sol.p_0 >= NO_LAYER_PRESSURE:  # never continue from the trivial solution
            previous, t_prev = sol, t
    return results


def sweep_collocation(params: TheoryParameters, tan_thetas, max_solves: int = 24, **options) -> list[FullSolution]:
    """Full solutions along increasing inclinations by continuation: each solves from the previous
    one; a failed step is retried by adaptive continuation in tan θ (:func:`_march`, at most
    ``max_solves`` solves per angle). Where that fails and the layer is deeper than the reference set's
    (W/μ_w > ``REFERENCE_DEPTH_SCALE``, walls on), the same angles are swept at the reference depth
    scale and each failed case is continued from there in W (:func:`continue_in_width`, at most ``max_solves``
    solves too); where that scale's W would leave W's range (μ_w below 1/``REFERENCE_DEPTH_SCALE``), the step
    is not taken and each failed case's message names it (``SHALLOW_START``, refused as an internal step,
    never as the user's W). A case that still fails is returned with its status and message."""
    results = _sweep_in_angle(params, tan_thetas, max_solves, **options)
    failed = [i for i, sol in enumerate(results) if not sol.success]
    shallow_width = REFERENCE_DEPTH_SCALE * params.mu_w
    if failed and options.get("wall_friction", True) and params.W > shallow_width * 1.01:
        try:
            shallow_params = internal_parameters(params, SHALLOW_START, W=shallow_width)
        except InvalidParameter as exc:  # the reference depth's W leaves W's range: the step is not taken, and said so
            for i in failed:
                results[i] = replace(results[i], message=f"{results[i].message}; not continued in W: {exc}")
            return results
        # every angle up to the last failed one, so that the shallow sweep continues in tan θ too
        last = max(float(tan_thetas[i]) for i in failed)
        upto = [i for i in range(len(tan_thetas)) if float(tan_thetas[i]) <= last]
        shallow = dict(zip(upto, _sweep_in_angle(shallow_params, [tan_thetas[i] for i in upto], max_solves, **options)))
        for i in failed:
            start = shallow[i]
            if not start.success:
                results[i] = replace(results[i], message=f"{results[i].message}; at W = {shallow_width:g} too: "
                                                         f"{start.message}")
                continue
            deep = continue_in_width(params, float(tan_thetas[i]), start, shallow_width, max_solves, **options)
            results[i] = deep if deep.success else replace(
                results[i], message=f"{results[i].message}; {deep.message}")
    return results


@dataclass(frozen=True)
class _FrictionHomotopy:
    """μ_λ(x) = (1 − λ) μ_w + λ μ(x): the constant friction at λ = 0, ``law`` (a friction of one variable, the
    wall law's ξ = u/T^½ or the pressure p) at λ = 1."""

    law: object
    mu_w: float
    weight: float

    def __call__(self, x):
        return (1.0 - self.weight) * self.mu_w + self.weight * self.law(x)


def _from_constant_friction(params: TheoryParameters, tan_theta: float, keyword: str, friction, start: FullSolution,
                            max_solves: int, what: str, options: dict) -> FullSolution:
    """The full solution with ``solve_full``'s ``keyword`` option set to ``friction``, from ``start``: directly,
    else by continuation (:func:`_march`) in λ of :class:`_FrictionHomotopy` from λ = 0, guessed by ``start``,
    to λ = 1. Fails with the direct solve's status when ``start`` did not converge, and with status 5 when
    ``max_solves`` are spent first."""
    sol = solve_full(params, tan_theta, guess=start, **{keyword: friction}, **options)
    if sol.success:
        return sol
    if not start.success:
        return replace(sol, message=f"no converged solution to continue from ({start.message}); {sol.message}")

    def at(weight, guess):
        return solve_full(params, tan_theta, guess=guess, **{keyword: _FrictionHomotopy(friction, params.mu_w, weight)},
                          **options)

    marched, reached, _ = _march(at, 0.0, 1.0, start, 0.25, max_solves)
    if marched is not None:
        return marched
    return FullSolution(False, 5, f"{sol.message}; continuation from the constant mu_w = {params.mu_w:.4g} to the {what} "
                                  f"stalled at weight {reached:.3g} of 1 after {max_solves} solves")


def solve_with_wall_law(params: TheoryParameters, tan_theta: float, law: WallFrictionLaw, start: FullSolution,
                        max_solves: int = 16, **options) -> FullSolution:
    """The full solution with the wall law ``law`` from ``start``, a converged solution to guess from (best
    the constant-μ_w one of ``params``): directly, else by continuation (:func:`_march`) in λ of
    μ_λ = (1 − λ) μ_w + λ μ(ξ) from λ = 0, guessed by ``start``, to λ = 1. (A saturated law K μ_max is no start:
    at W = 6, tan θ = 0.5 its full solution fails, singular Jacobian.) With λ < 1 the friction at rest is (1 − λ) μ_w, not 0,
    so the check against the trivial solution (α as the stopping angle) is looser there than it could be,
    which only refuses fewer steps. Fails with the direct solve's status when ``start`` did not converge,
    and with status 5 when ``max_solves`` are spent first."""
    return _from_constant_friction(params, tan_theta, "wall_friction_law", law, start, max_solves, "wall law", options)


def solve_with_wall_stress(params: TheoryParameters, tan_theta: float, friction_on_p, start: FullSolution,
                           max_solves: int = 16, **options) -> FullSolution:
    """The full solution with the wall shear stress prescribed as μ(p) p (``friction_on_p``: p → μ, e.g. the
    measured τ_w/σ_yy against σ_yy) instead of μ_w p, from ``start`` (best the constant-μ_w solution of
    ``params``): directly, else by continuation in λ of (1 − λ) μ_w + λ μ(p) from λ = 0 to 1 (:func:`_march`).
    Fails with the direct solve's status when ``start`` did not converge, and with status 5 when
    ``max_solves`` are spent first."""
    return _from_constant_friction(params, tan_theta, "wall_friction_on_p", friction_on_p, start, max_solves,
                                   "prescribed wall stress", options)
