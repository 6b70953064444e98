"""The deep, steep branch of the full solution: pseudo-arclength continuation in tan θ through its folds.

Where the layer is deep (W/μ_w ≳ 1000) and steep, the collocation of :func:`surfaceflow.full.solve_full`
refines without bound (μ_w = 0.05, W = 57 from tan θ ≈ 0.7828; W = 1000 from 0.79). The steady branch does
not end there. In a deep dense layer the local energy balance makes the argument f of L = max(1, f) a
function of ν alone, and f stays within a few per cent of 1 over tens of d around the level where s/p ≈ k;
as the angle rises, windows where f < 1 (L = 1) open inside the dense layer (where the minimum of f touches
1) and merge with the layer above it. Each such event is a fold of the branch: tan θ turns back and forth,
so that at one angle three (or five) steady solutions exist, differing by a few tenths of a per cent in
holdup and q (measured: docs/theory.md). solve_bvp fails at the first fold (tan θ is its natural
parameter) and at the kinks of the max (its residual control asks for intervals of ~10⁻⁶ of ξ at every
switch of the max: :mod:`surfaceflow.continuation`).

Here the equations of :mod:`surfaceflow.full` — ξ = p/p₀ ∈ [ε, 1], unknowns s, u, ln T, Q — are solved with
both p₀ and tan θ as unknown parameters (:class:`AngleFree`) and closed by the arclength condition (C2) of
:mod:`surfaceflow.continuation`, on a fixed mesh (:func:`branch_mesh`: geometric in the atmosphere,
uniform in ξ with spacing ≤ :data:`DENSE_SPACING` d in the layer, rebuilt as the layer deepens). The
continuation starts from the highest angle collocation reached and follows the branch through every turn
until the angles asked for are passed for good (:func:`_passed`). At each angle every crossing of the branch
is solved with tan θ fixed, and again on the mesh with every interval halved: the relative change of
holdup and q between the two is the solution's mesh difference (it must stay below the collocation
tolerance, else status 9). The angle's solution is the first crossing (the one continuation reaches);
``solutions``, ``holdup_spread`` and ``q_spread`` of the :class:`surfaceflow.full.FullSolution` and its
:class:`BranchRecord` describe the others.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace

import numpy as np

from .analytical import solve_analytical, stopping_angle
from .continuation import BranchPoint, follow_branch, halved, locate_fold, solve_on_mesh, spline
from .full import CONTINUOUS_G_COEFFICIENT, NO_LAYER_PRESSURE, FullSolution, _sweep_in_angle, _System, solution_from
from .parameters import TheoryParameters

#: Nodes of the mesh in the atmosphere, geometric in ξ − ε from ε/50 to ``ATMOSPHERE_TOP`` (:func:`branch_mesh`).
ATMOSPHERE_NODES = 120
#: Where the mesh turns from geometric to uniform in ξ.
ATMOSPHERE_TOP = 0.05
#: The uniform mesh's spacing in the layer, in d: Δξ = ν cos θ DENSE_SPACING/p₀ at ν = ``NU_SPACING``.
#: The windows of L = 1 are ~15 d wide, so they hold about twenty nodes.
DENSE_SPACING = 0.75
NU_SPACING = 0.55
#: The mesh is rebuilt when p₀ has grown so that its spacing exceeds DENSE_SPACING by this factor.
REMESH_FACTOR = 1.3
#: A turning point of tan θ counts only once the branch has moved TURN_DEPTH away from it (the switches of
#: the max at single nodes make the discrete branch jitter by ~10⁻⁴ in tan θ near a fold).
TURN_DEPTH = 2e-3
#: Where the branch has not turned at all, it is followed to TURN_MARGIN past the highest angle asked for;
#: where it has, until a lower turning point lies above that angle (:func:`_passed`); never beyond
#: MAX_OVERSHOOT past it.
TURN_MARGIN = 0.01
MAX_OVERSHOOT = 0.1
#: Continuation steps at most (each a Newton solve on the branch mesh).
MAX_STEPS = 2000
#: Arclength steps of (C2): first, smallest (below it the branch is taken past a corner), largest.
FIRST_STEP, MIN_STEP, MAX_STEP = 0.01, 1e-5, 0.1


class AngleFree:
    """The boundary-value problem of :class:`surfaceflow.full._System` with p = (p₀, tan θ): ``fun`` and
    ``bc`` set the system's angle from p[1] and call its right-hand side and boundary conditions."""

    def __init__(self, system: _System):
        self.system = system

    def _at(self, tan_theta):
        self.system.tan = float(tan_theta)
        self.system.cos = 1.0 / math.sqrt(1.0 + float(tan_theta) ** 2)

    def fun(self, xi, y, p):
        """dy/dξ (:meth:`surfaceflow.full._System.rhs`) at tan θ = p[1]."""
        self._at(p[1])
        return self.system.rhs(xi, y, p[:1])

    def bc(self, top, bed, p):
        """The five boundary conditions (:meth:`surfaceflow.full._System.bc`) at tan θ = p[1]."""
        self._at(p[1])
        return self.system.bc(top, bed, p[:1])

    def system_at(self, tan_theta) -> _System:
        """The system at ``tan_theta`` (for :func:`surfaceflow.full.solution_from`)."""
        self._at(tan_theta)
        return self.system


def branch_mesh(p0: float, tan_theta: float, cutoff: float) -> np.ndarray:
    """The branch's mesh in ξ: ``ATMOSPHERE_NODES`` geometric in ξ − ε (from ε/50, so that the top's scale ε
    is resolved) up to ``ATMOSPHERE_TOP``, then uniform to 1 with Δξ ≤ ν cos θ ``DENSE_SPACING``/p₀."""
    cos = 1.0 / math.sqrt(1.0 + tan_theta ** 2)
    top = cutoff + np.geomspace(cutoff / 50.0, ATMOSPHERE_TOP - cutoff, ATMOSPHERE_NODES) - cutoff / 50.0
    top[0] = cutoff
    n = max(60, math.ceil((1.0 - ATMOSPHERE_TOP) * p0 / (NU_SPACING * cos * DENSE_SPACING)))
    return np.concatenate([top, np.linspace(ATMOSPHERE_TOP, 1.0, n + 1)[1:]])


def _states(sol: FullSolution) -> np.ndarray:
    pr = sol.profiles
    return np.vstack([pr["s"], pr["u"], np.log(pr["T"]), pr["Q"]])


def _interpolate(problem: AngleFree, x, y, p, x_new) -> np.ndarray:
    """y on ``x_new`` by the collocation's own C¹ cubic (:func:`surfaceflow.continuation.spline`)."""
    with np.errstate(all="ignore"):
        return spline(x, y, problem.fun(x, y, p))(x_new)


def _at_angle(problem: AngleFree, x, y, p, tan_theta) -> object:
    """Newton on mesh ``x`` with tan θ fixed at ``tan_theta`` from (y, p)."""
    row = np.zeros(y.size + p.size)
    row[-1] = 1.0
    return solve_on_mesh(problem.fun, problem.bc, x, y, np.array([p[0], tan_theta]), row, tan_theta)


@dataclass(frozen=True)
class BranchRecord:
    """How :func:`reach_by_branch` found an angle's solution: the continuation from ``start_tan_theta``
    (where collocation last converged) over ``steps`` arclength steps (``seconds`` of wall time for the whole
    continuation, every angle of the sweep together); ``holdups`` and ``qs`` of every solution found at the
    angle, in the order the branch crossed it (the first is the one returned), each solved on the branch
    mesh and again on the halved mesh (``nodes`` nodes), and ``mesh_differences``, the relative change of
    holdup or q between the two (the larger); ``turning_points``, the angles where the branch turned
    (tan θ's local maxima and minima along it, :data:`TURN_DEPTH` deep), and ``tan_theta_max``, the largest
    angle it reached."""

    start_tan_theta: float
    steps: int
    seconds: float
    holdups: tuple
    qs: tuple
    mesh_differences: tuple
    nodes: int
    turning_points: tuple
    tan_theta_max: float

    @property
    def mesh_difference(self) -> float:
        """The returned solution's mesh difference."""
        return self.mesh_differences[0] if self.mesh_differences else math.nan


def turning_points(lam, depth: float = TURN_DEPTH) -> list[tuple[int, str]]:
    """The indices of λ's turning points along a branch, ``(index, "max" | "min")``: local extrema from
    which λ moves at least ``depth`` away before turning again (a zigzag filter: the jitter of the discrete
    branch near a fold does not count), in order."""
    out, k, direction = [], 0, 0
    for i in range(1, len(lam)):
        if direction >= 0 and lam[i] > lam[k]:
            k = i
            direction = direction or (1 if lam[i] - lam[0] >= depth else 0)
        elif direction <= 0 and lam[i] < lam[k]:
            k = i
            direction = direction or (-1 if lam[0] - lam[i] >= depth else 0)
        elif direction > 0 and lam[k] - lam[i] >= depth:
            out.append((k, "max"))
            k, direction = i, -1
        elif direction < 0 and lam[i] - lam[k] >= depth:
            out.append((k, "min"))
            k, direction = i, 1
    return out


def _passed(lam, top: float) -> bool:
    """Whether the branch has passed ``top`` for good: it lies above it and either turned at a lower
    turning point above it, or never turned and lies ``TURN_MARGIN`` above it, or lies ``MAX_OVERSHOOT``
    above it."""
    if lam[-1] <= top:
        return False
    turns = turning_points(lam)
    if not turns:
        return lam[-1] > top + TURN_MARGIN
    return any(kind == "min" and lam[i] > top for i, kind in turns) or lam[-1] > top + MAX_OVERSHOOT


def _start(params: TheoryParameters, tan_thetas, results, lowest: float, options: dict):
    """(angle, converged flowing solution) to continue from: the highest one among ``results`` below
    ``lowest``, else the highest of a natural continuation in tan θ from just above the stopping angle
    (six angles up to ``lowest``); (None, message) if there is none."""
    found = [(float(t), sol) for t, sol in zip(tan_thetas, results)
             if sol.success and sol.p_0 >= NO_LAYER_PRESSURE and float(t) < lowest]
    if not found:
        t_stop = float(stopping_angle(params))
        ladder = list(np.linspace(t_stop + 0.01 * (lowest - t_stop), lowest, 7)[:-1])
        found = [(t, sol) for t, sol in zip(ladder, _sweep_in_angle(params, ladder, 24, **options))
                 if sol.success and sol.p_0 >= NO_LAYER_PRESSURE]
    if not found:
        return None, "no converged flowing solution below the angle to continue from"
    return max(found, key=lambda item: item[0])


def _crossing(problem: AngleFree, a: BranchPoint, b: BranchPoint, tan_theta: float):
    """The solution where the branch crosses ``tan_theta`` between its points a and b: Newton with tan θ fixed
    from the interpolation between them (on a's mesh), else from the nearer one."""
    la, lb = a.p[1], b.p[1]
    w = (tan_theta - la) / (lb - la) if lb != la else 0.0
    tries = []
    if a.x.size == b.x.size and np.array_equal(a.x, b.x):
        tries.append((a.x, a.y + w * (b.y - a.y), a.p + w * (b.p - a.p)))
    tries += [(pt.x, pt.y, pt.p) for pt in ((a, b) if w < 0.5 else (b, a))]
    for x, y, p in tries:
        res = _at_angle(problem, x, y, p, tan_theta)
        if res.success:
            return res
    return res


def _measured(problem: AngleFree, params: TheoryParameters, coarse, tan_theta: float, message: str):
    """(the solution on the halved mesh, the relative change of holdup or q from the ``coarse`` Newton
    result), or (a failed FullSolution, inf)."""
    system = problem.system_at(tan_theta)
    base = solution_from(system, params, coarse.x, coarse.y, float(coarse.p[0]), message, coarse.residual)
    if not base.success:
        return base, math.inf
    fine_x = halved(coarse.x)
    fine = _at_angle(problem, fine_x, _interpolate(problem, coarse.x, coarse.y, coarse.p, fine_x), coarse.p,
                     tan_theta)
    if not fine.success:
        return replace(base, success=False, status=9, message=f"not mesh-independent: on the halved mesh "
                                                               f"({fine_x.size} nodes) {fine.message}"), math.inf
    system = problem.system_at(tan_theta)
    sol = solution_from(system, params, fine.x, fine.y, float(fine.p[0]), message, fine.residual)
    if not sol.success:
        return sol, math.inf
    return sol, max(abs(sol.holdup / base.holdup - 1.0), abs(sol.q / base.q - 1.0))


def _distinct(solutions):
    """The solutions that differ from every earlier one by more than both mesh differences (what the two
    meshes cannot tell apart is one solution)."""
    kept = []
    for sol, diff in solutions:
        same = any(max(abs(sol.holdup / k.holdup - 1.0), abs(sol.q / k.q - 1.0)) <= max(diff, dk, 1e-9)
                   for k, dk in kept)
        if not same:
            kept.append((sol, diff))
    return kept


def follow_in_angle(params: TheoryParameters, start: FullSolution, start_tan_theta: float, targets,
                    tol: float = 1e-4, cutoff: float = 1e-6, dense_coefficient: float = CONTINUOUS_G_COEFFICIENT,
                    max_steps: int = MAX_STEPS) -> list[FullSolution]:
    """The full solutions at the angles ``targets`` (all above ``start_tan_theta``) by pseudo-arclength
    continuation in tan θ from the converged ``start`` (module docstring): each angle's first crossing,
    solved on the branch mesh and the halved one, with ``solutions``, ``holdup_spread``, ``q_spread`` and a
    :class:`BranchRecord`. An angle fails with status 9 if its solution changes by more than ``tol`` between
    the meshes, 8 if the branch turned back below it for good (no steady solution above tan θ_max, a fold
    located to 10⁻¹⁰ in its arclength), 7 if the continuation stopped first (the step collapsed along and
    past a corner, or ``max_steps`` spent)."""
    began = time.perf_counter()
    system = _System(params, start_tan_theta, dense_coefficient, True, True)
    problem = AngleFree(system)
    targets = sorted(float(t) for t in targets)
    top = targets[-1]
    x = branch_mesh(start.p_0, start_tan_theta, cutoff)
    y0 = np.vstack([np.interp(x, start.profiles["xi"], v) for v in _states(start)])
    first = _at_angle(problem, x, y0, np.array([start.p_0, start_tan_theta]), start_tan_theta)
    if not first.success:
        why = f"the start at tan θ = {start_tan_theta:.4g} does not converge on the branch mesh ({first.message})"
        return [FullSolution(False, 7, why) for _ in targets]

    def remesh(point: BranchPoint):
        cos = 1.0 / math.sqrt(1.0 + point.p[1] ** 2)
        spacing = (1.0 - ATMOSPHERE_TOP) / (point.x.size - ATMOSPHERE_NODES) * point.p[0] / (NU_SPACING * cos)
        return branch_mesh(point.p[0], point.p[1], cutoff) if spacing > REMESH_FACTOR * DENSE_SPACING else None

    branch = follow_branch(problem.fun, problem.bc, BranchPoint(first.x, first.y, first.p), 1,
                           lambda br: _passed(br.parameter, top), FIRST_STEP, MIN_STEP, MAX_STEP, max_steps,
                           p_scale=np.array([first.p[0], 1.0]), remesh=remesh, interpolate=lambda x, y, p, xn:
                           _interpolate(problem, x, y, p, xn))
    lam = branch.parameter
    turns = turning_points(lam)
    turning = tuple(float(lam[i]) for i, _ in turns)
    seconds = time.perf_counter() - began
    out = []
    for t in targets:
        crossings = [i for i in range(len(lam) - 1) if (lam[i] - t) * (lam[i + 1] - t) <= 0 and lam[i] != lam[i + 1]]
        if not crossings:
            out.append(_unreached(problem, branch, t, start_tan_theta, turns, seconds))
            continue
        found = []
        for i in crossings:
            res = _crossing(problem, branch.points[i], branch.points[i + 1], t)
            if res.success:
                found.append((i, _measured(problem, params, res, t, "")))
        if not found:
            out.append(FullSolution(False, 7, f"the branch crosses tan θ = {t:.4g} but Newton with the angle fixed "
                                              f"failed there ({res.message})"))
            continue
        step = found[0][0] + 1
        kept = _distinct([m for _, m in found if m[0].success])
        if not kept:
            out.append(found[0][1][0])
            continue
        sol, diff = kept[0]
        holdups = tuple(k.holdup for k, _ in kept)
        qs = tuple(k.q for k, _ in kept)
        record = BranchRecord(start_tan_theta, step, seconds, holdups, qs, tuple(d for _, d in kept),
                              sol.profiles["xi"].size, turning, float(lam.max()))
        spread_h = (max(holdups) - min(holdups)) / sol.holdup
        spread_q = (max(qs) - min(qs)) / sol.q
        several = (f"{len(kept)} solutions at this angle along the branch; holdup spread {100 * spread_h:.2g} %, "
                   f"q spread {100 * spread_q:.2g} %" if len(kept) > 1 else "1 solution at this angle along the branch")
        message = (f"converged by pseudo-arclength continuation in tan θ from {start_tan_theta:.4g} ({step} steps, "
                   f"{len(turning)} turns of tan θ on the way and past it); {several}; mesh-independent: holdup "
                   f"and q within {diff:.1g} on the halved mesh ({sol.profiles['xi'].size} nodes)")
        if diff > tol:
            out.append(replace(sol, success=False, status=9, message=f"not mesh-independent: holdup or q change by "
                                                                      f"{diff:.2g} (> {tol:g}) on the halved mesh"))
            continue
        out.append(replace(sol, message=message, solutions=len(kept), holdup_spread=spread_h, q_spread=spread_q,
                           branch=record))
    return out


def _unreached(problem: AngleFree, branch, tan_theta: float, start_tan_theta: float, turns, seconds) -> FullSolution:
    """The failure at an angle the branch never reached: status 8 with tan θ_max (its fold located) where
    the branch turned back below it at its highest turning point, else 7 with where it stopped."""
    lam = branch.parameter
    highest = int(np.argmax(lam))
    came_back = any(kind == "max" and i == highest for i, kind in turns)
    if came_back:
        folds = [j for j in branch.folds if abs(j - highest) <= 1]
        fold = locate_fold(problem.fun, problem.bc, branch, folds[0]) if folds else None
        t_max = fold.value if fold is not None and fold.success else float(lam[highest])
        how = (f"a fold: the tangent's tan θ component changes sign there ({fold.message})" if fold is not None
               and fold.success else "the branch's highest point (a corner of the max: tan θ turns without a "
                                     "smooth fold)")
        return FullSolution(False, 8, f"no steady solution above tan θ_max = {t_max:.6g} along the branch continued "
                                      f"from tan θ = {start_tan_theta:.4g}: it turns back there, {how}, and was "
                                      f"followed down to {lam[-1]:.4g} over {len(lam) - 1 - highest} steps "
                                      f"({branch.message}; {seconds:.0f} s)")
    return FullSolution(False, 7, f"the branch continued from tan θ = {start_tan_theta:.4g} did not reach "
                                  f"{tan_theta:.4g}: {branch.message} (largest angle {lam.max():.6g}; {seconds:.0f} s)")


#: The options of :func:`surfaceflow.full.solve_full` the branch's continuation takes: ``tol`` (the largest mesh
#: difference accepted), ``cutoff`` and ``dense_coefficient``; ``max_nodes`` and ``slope_blend`` do not apply to
#: it, and with any of these away from its default (walls off, L = 1, a wall law or stress, the Garzó–Dufty
#: flux) a failed angle stays failed.
SUPPORTED = ("tol", "cutoff", "dense_coefficient")
DEFAULTS_ONLY = {"wall_friction": True, "correlation_length": True, "density_gradient_flux": False,
                 "wall_friction_law": None, "wall_friction_on_p": None}
#: Largest branch mesh (the halved one has twice as many nodes, as many as solve_full's max_nodes).
MAX_NODES = 10000


def reach_by_branch(params: TheoryParameters, tan_thetas, results: list, **options) -> list[FullSolution]:
    """``results`` (one per angle of ``tan_thetas``, from :func:`surfaceflow.full.sweep_full`) with every
    failed angle solved by :func:`follow_in_angle` from the highest converged flowing angle below the lowest
    failed one (or a natural continuation from the stopping angle up to it, :func:`_start`). Not tried
    with an option of ``DEFAULTS_ONLY`` away from its default, nor where the branch mesh at the highest
    failed angle would exceed ``MAX_NODES`` (by the analytical p₀). A case that still fails keeps its
    collocation message, with the branch's appended."""
    failed = [i for i, sol in enumerate(results) if not sol.success]
    if not failed:
        return results
    results = list(results)
    other = sorted(k for k, v in options.items() if k in DEFAULTS_ONLY and v != DEFAULTS_ONLY[k])
    top = max(float(tan_thetas[i]) for i in failed)
    nodes = branch_mesh(float(solve_analytical(params, [top]).p_0[0]), top, options.get("cutoff", 1e-6)).size
    why = (f"the branch's continuation is not available with {', '.join(other)}" if other else
           f"the branch's mesh would need {nodes} nodes (> {MAX_NODES})" if nodes > MAX_NODES else None)
    if why is None:
        kwargs = {k: options[k] for k in SUPPORTED if k in options}
        lowest = min(float(tan_thetas[i]) for i in failed)
        start_tan_theta, start = _start(params, tan_thetas, results, lowest, kwargs)
        if start_tan_theta is None:
            why = f"branch continuation: {start}"
    if why is not None:
        for i in failed:
            results[i] = replace(results[i], message=f"{results[i].message}; {why}")
        return results
    solved = follow_in_angle(params, start, start_tan_theta, [tan_thetas[i] for i in failed], **kwargs)
    by_angle = dict(zip(sorted(float(tan_thetas[i]) for i in failed), solved))
    for i in failed:
        sol = by_angle[float(tan_thetas[i])]
        results[i] = sol if sol.success else replace(sol, message=f"{results[i].message}; {sol.message}")
    return results
