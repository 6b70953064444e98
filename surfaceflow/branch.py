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
until the angles asked for are passed for good (:func:`_passed`).

The path and the answers. With the exact max the discrete branch has a corner wherever f crosses 1 at a
collocation point; in a deep layer, where f stays near 1 over tens of nodes, the corners come at nearly
every step and the arclength steps collapse (W = 1000: 140 s for the first 0.03 of tan θ past the first
fold). The path is therefore followed with the max joined C¹ over |f − 1| < :data:`SMOOTHING`
(:func:`smoothed_correlation_length`), and every answer is solved again with the exact max: at each angle
every crossing of the path is solved with tan θ fixed, first on the path's L, then with the exact max from
it (their relative difference of holdup and q, the smoothing's effect, is recorded: ~10⁻⁶), then with the
exact max on the mesh with every interval halved: the relative change of holdup and q between the two
meshes is the solution's mesh difference (it must stay below the collocation tolerance, else status 9).
No reported number carries the smoothing. The angle's solution is the first crossing (the one
continuation reaches); ``solutions``, ``holdup_spread`` and ``q_spread`` of the
:class:`surfaceflow.full.FullSolution` and its :class:`surfaceflow.full.BranchRecord` describe the others.

:func:`sweep_full`, the sweep the rest of the suite calls, joins the two: collocation first
(:func:`surfaceflow.full.sweep_collocation`), then this branch for every angle it fails.
"""
from __future__ import annotations

import math
import time
from dataclasses import replace

import numpy as np

from . import constitutive as ct
from .analytical import solve_analytical, stopping_angle
from .continuation import BranchPoint, follow_branch, halved, locate_fold, solve_on_mesh, spline
from .full import (
    CONTINUOUS_G_COEFFICIENT,
    NO_LAYER_PRESSURE,
    BranchRecord,
    FullSolution,
    FullSystem,
    solution_from,
    sweep_collocation,
)
from .parameters import TheoryParameters

#: Nodes of the mesh in the atmosphere, geometric in ξ − ε from ε/50 to ``ATMOSPHERE_TOP`` (:func:`branch_mesh`).
ATMOSPHERE_NODES = 120
#: Where the mesh turns from geometric to uniform in ξ.
ATMOSPHERE_TOP = 0.05
#: The uniform mesh's spacing in the layer, in d: Δξ = ν cos θ DENSE_SPACING/p₀ at ν = ``NU_SPACING``.
#: The windows of L = 1 are ~15 d wide, so they hold about twenty nodes.
DENSE_SPACING = 0.75
NU_SPACING = 0.55
#: At least this many nodes in the uniform part, for shallow layers (the reference set's holdup is 20–60 d:
#: with 60 nodes their mesh difference was 2–10 × 10⁻⁵, with 400 below 10⁻⁶).
MIN_LAYER_NODES = 400
#: The mesh is rebuilt when p₀ has grown so that its spacing exceeds DENSE_SPACING by this factor.
REMESH_FACTOR = 1.3
#: A turning point of tan θ counts only once the branch has moved TURN_DEPTH away from it (the switches of
#: the max at single nodes make the discrete branch jitter by ~10⁻⁴ in tan θ near a fold).
TURN_DEPTH = 2e-3
#: Where the branch has not turned at all, it is followed to TURN_MARGIN past the highest angle asked for;
#: where it has, until a lower turning point lies above that angle (:func:`_passed`); never beyond
#: MAX_OVERSHOOT past it, nor once it has fallen MAX_OVERSHOOT below the largest angle it reached.
TURN_MARGIN = 0.01
MAX_OVERSHOOT = 0.1
#: Steps before the path's highest point from which the exact max's turn is followed (:func:`_exact_turn`).
EXACT_TURN_LEAD = 5
#: A branch that returns to a point it passed at least LOOP_GAP steps before has closed on itself (:func:`_closed`).
LOOP_GAP = 10
#: Continuation steps at most (each a Newton solve on the branch mesh).
MAX_STEPS = 2000
#: Arclength steps of (C2): first, smallest (below it the branch is taken past a corner), largest.
FIRST_STEP, MIN_STEP, MAX_STEP = 0.01, 1e-5, 0.1
#: Half-width in f of the band over which the path's L joins 1 and f (:func:`smoothed_correlation_length`):
#: in the flat stretches f moves by ~10⁻³ per d, so the joint spans about two nodes of the branch mesh.
SMOOTHING = 1e-3


def smoothed_correlation_length(f, delta: float):
    """L = max(1, f) of Table I joined C¹ over |f − 1| < ``delta`` by 1 + (f − 1 + δ)²/(4δ): equal to max(1, f)
    outside the band, above it by at most δ/4 (at f = 1). Only the continuation's path uses it (module
    docstring).

    Parameters
    ----------
    f : array_like
        The correlation ratio f = (c/2) G^{1/3} (du/dy)/T^{1/2}.
    delta : float
        The band's half-width, > 0.

    Returns
    -------
    ndarray
        L."""
    x = np.asarray(f, dtype=float) - 1.0
    return np.where(x <= -delta, 1.0, np.where(x >= delta, x + 1.0, 1.0 + (x + delta) ** 2 / (4.0 * delta)))


class _PathSystem(FullSystem):
    """:class:`surfaceflow.full.FullSystem` whose L = max(1, f) of Table I is joined over |f − 1| <
    ``smoothing`` (:func:`smoothed_correlation_length`; 0, the default: the exact max)."""

    smoothing = 0.0

    def closures(self, p, T, s):
        c = super().closures(p, T, s)
        if self.smoothing <= 0.0 or not self.correlation:
            return c
        T = np.maximum(T, 1e-300)
        L = smoothed_correlation_length(ct.correlation_ratio(c.G, s / c.eta, T, self.c), self.smoothing)
        return c._replace(L=L, gamma=ct.dissipation_rate(c.nu, c.G, self.e, T, L))


#: The free parameters λ = p[1] of :class:`Free`: the inclination tan θ, or the depth scale ln(W/μ_w) (the
#: equations hold W and μ_w only as μ_w/W; μ_w stays, W = μ_w e^λ).
ANGLE, DEPTH = "tan_theta", "depth"


class Free:
    """The boundary-value problem of :class:`_PathSystem` with p = (p₀, λ), λ the ``parameter`` (:data:`ANGLE`
    or :data:`DEPTH`) and L joined over ``smoothing`` (0: the exact max): ``fun`` and ``bc`` set the system's
    λ from p[1] and its smoothing, and call its right-hand side and boundary conditions."""

    def __init__(self, system: _PathSystem, parameter: str, smoothing: float = 0.0):
        self.system, self.parameter, self.smoothing = system, parameter, smoothing
        self.mu_w = system.mu_w

    def _at(self, value):
        if self.parameter == ANGLE:
            self.system.tan = float(value)
            self.system.cos = 1.0 / math.sqrt(1.0 + float(value) ** 2)
        else:
            self.system.W = self.mu_w * math.exp(float(value))
        self.system.smoothing = self.smoothing

    def fun(self, xi, y, p):
        """dy/dξ (:meth:`surfaceflow.full.FullSystem.rhs`) at λ = p[1]."""
        self._at(p[1])
        return self.system.rhs(xi, y, p[:1])

    def bc(self, top, bed, p):
        """The five boundary conditions (:meth:`surfaceflow.full.FullSystem.bc`) at λ = p[1]."""
        self._at(p[1])
        return self.system.bc(top, bed, p[:1])

    def system_at(self, value) -> FullSystem:
        """The system at λ = ``value`` (for :func:`surfaceflow.full.solution_from`)."""
        self._at(value)
        return self.system

    def params_at(self, params: TheoryParameters, value) -> TheoryParameters:
        """``params`` at λ = ``value``."""
        return params if self.parameter == ANGLE else replace(params, W=self.mu_w * math.exp(float(value)))

    def name(self, value) -> str:
        """λ = ``value`` in words."""
        return f"tan θ = {value:.4g}" if self.parameter == ANGLE else f"W/μ_w = {math.exp(value):.4g}"


def _layer_nodes(p0: float, tan_theta: float) -> int:
    """Nodes of the branch mesh's uniform part (:func:`branch_mesh`)."""
    return max(MIN_LAYER_NODES, math.ceil((1.0 - ATMOSPHERE_TOP) * p0 * math.hypot(1.0, tan_theta) / (NU_SPACING * DENSE_SPACING)))


def branch_mesh(p0: float, tan_theta: float, cutoff: float) -> np.ndarray:
    """The branch's mesh in ξ: ``ATMOSPHERE_NODES`` geometric in ξ − ε (from ε/50, so that the top's scale ε
    is resolved) up to ``ATMOSPHERE_TOP``, then uniform to 1 with Δξ ≤ ν cos θ ``DENSE_SPACING``/p₀ (at least
    ``MIN_LAYER_NODES``).

    Parameters
    ----------
    p0 : float
        The bed pressure.
    tan_theta : float
        The inclination.
    cutoff : float
        ε, the mesh's first node.

    Returns
    -------
    ndarray
        The nodes, increasing from ε to 1."""
    top = cutoff + np.geomspace(cutoff / 50.0, ATMOSPHERE_TOP - cutoff, ATMOSPHERE_NODES) - cutoff / 50.0
    top[0] = cutoff
    return np.concatenate([top, np.linspace(ATMOSPHERE_TOP, 1.0, _layer_nodes(p0, tan_theta) + 1)[1:]])


def _states(sol: FullSolution) -> np.ndarray:
    pr = sol.profiles
    return np.vstack([pr["s"], pr["u"], np.log(pr["T"]), pr["Q"]])


def _interpolate(problem: Free, x, y, p, x_new) -> np.ndarray:
    """y on ``x_new`` by the collocation's own C¹ cubic (:func:`surfaceflow.continuation.spline`)."""
    with np.errstate(all="ignore"):
        return spline(x, y, problem.fun(x, y, p))(x_new)


def _at_value(problem: Free, x, y, p, value):
    """Newton on mesh ``x`` with λ fixed at ``value`` from (y, p)."""
    row = np.zeros(y.size + p.size)
    row[-1] = 1.0
    return solve_on_mesh(problem.fun, problem.bc, x, y, np.array([p[0], value]), row, value)


def turning_points(lam, depth: float = TURN_DEPTH) -> list[tuple[int, str]]:
    """The indices of λ's turning points along a branch, ``(index, "max" | "min")``: local extrema from
    which λ moves at least ``depth`` away before turning again (a zigzag filter: the jitter of the discrete
    branch near a fold does not count), in order.

    Parameters
    ----------
    lam : sequence of float
        λ along the branch.
    depth : float
        How far λ must move away from an extremum for it to count.

    Returns
    -------
    list of (int, str)
        The turning points' indices and kinds."""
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
    """Whether the continuation is done with ``top``: the branch lies above it and either turned at a lower
    turning point above it, or never turned and lies ``TURN_MARGIN`` above it, or lies ``MAX_OVERSHOOT``
    above it; or it has fallen ``MAX_OVERSHOOT`` below the largest value it reached (it will not reach
    ``top`` this way: after a fold, the fold's evidence, :func:`_unreached`; the zigzags of the branch fall by
    0.037–0.044 in tan θ between their turns, measured at μ_w = 0.05)."""
    if lam[-1] <= top:
        return lam[-1] < max(lam) - MAX_OVERSHOOT
    turns = turning_points(lam)
    if not turns:
        return lam[-1] > top + TURN_MARGIN
    return any(kind == "min" and lam[i] > top for i, kind in turns) or lam[-1] > top + MAX_OVERSHOOT


def _closed(branch) -> bool:
    """Whether the branch has closed on itself: its last point is one it passed at least ``LOOP_GAP`` steps
    before (every parameter, p₀ and λ, within 10⁻⁷, relative), so that it would go round again (measured: from
    the W = 1000 solution at tan θ = 0.725 the branch turns at 0.7651, comes back to that fold over 310 steps
    and then down the way it came)."""
    last = branch.points[-1].p
    return any(np.all(np.abs(pt.p - last) <= 1e-7 * np.maximum(1.0, np.abs(last))) for pt in branch.points[:-LOOP_GAP])


def _start(params: TheoryParameters, tan_thetas, results, lowest: float, options: dict):
    """(angle, converged flowing solution) to continue from: the highest one among ``results`` below
    ``lowest``, else the highest of a collocation sweep (:func:`surfaceflow.full.sweep_collocation`: natural
    continuation, then from the reference depth scale in W) over six angles from just above the stopping
    angle up to ``lowest``; (None, message) if there is none."""
    found = [(float(t), sol) for t, sol in zip(tan_thetas, results)
             if sol.success and sol.p_0 >= NO_LAYER_PRESSURE and float(t) < lowest]
    if not found:
        t_stop = float(stopping_angle(params))
        ladder = [float(t) for t in np.linspace(t_stop + 0.01 * (lowest - t_stop), lowest, 7)[:-1]]
        found = [(t, sol) for t, sol in zip(ladder, sweep_collocation(params, ladder, **options))
                 if sol.success and sol.p_0 >= NO_LAYER_PRESSURE]
    if not found:
        return None, "no converged flowing solution below the angle to continue from"
    return max(found, key=lambda item: item[0])


def _crossing(path: Free, a: BranchPoint, b: BranchPoint, value: float):
    """The path's solution where it crosses λ = ``value`` between its points a and b: Newton with λ fixed
    from the interpolation between them (if on one mesh), else from the nearer one."""
    la, lb = a.p[1], b.p[1]
    w = (value - la) / (lb - la) if lb != la else 0.0
    tries = [(pt.x, pt.y, pt.p) for pt in ((a, b) if w < 0.5 else (b, a))]
    if np.array_equal(a.x, b.x):
        tries.insert(0, (a.x, a.y + w * (b.y - a.y), a.p + w * (b.p - a.p)))
    for x, y, p in tries:
        res = _at_value(path, x, y, p, value)
        if res.success:
            break
    return res


def _relative_change(a: FullSolution, b: FullSolution) -> float:
    return max(abs(b.holdup / a.holdup - 1.0), abs(b.q / a.q - 1.0))


def _exact(path: Free, exact: Free, params: TheoryParameters, on_path, value: float):
    """(the exact-max solution at λ = ``value`` on the halved mesh, its mesh difference, the smoothing's
    change) from the path's solution ``on_path`` (a Newton result), or (a failed FullSolution, inf, inf)."""
    at = exact.params_at(params, value)

    def full(problem, res):
        return solution_from(problem.system_at(value), at, res.x, res.y, float(res.p[0]), "", res.residual)

    smooth = full(path, on_path)
    coarse = _at_value(exact, on_path.x, on_path.y, on_path.p, value)
    if not coarse.success:
        return FullSolution(False, 7, f"the exact max does not converge from the path's solution ({coarse.message})"
                            ), math.inf, math.inf
    base = full(exact, coarse)
    if not (smooth.success and base.success):
        return (base if not base.success else smooth), math.inf, math.inf
    fine_x = halved(coarse.x)
    fine = _at_value(exact, fine_x, _interpolate(exact, coarse.x, coarse.y, coarse.p, fine_x), coarse.p, value)
    if not fine.success:
        return FullSolution(False, 9, f"not mesh-independent: on the halved mesh ({fine_x.size} nodes) "
                                      f"{fine.message}"), math.inf, math.inf
    sol = full(exact, fine)
    if not sol.success:
        return sol, math.inf, math.inf
    return sol, _relative_change(base, sol), _relative_change(base, smooth)


def _distinct(found):
    """The (solution, mesh difference, smoothing change, step, leg) of ``found`` that differ from every earlier one
    by more than both mesh differences (what the two meshes cannot tell apart is one solution)."""
    kept = []
    for item in found:
        if not any(_relative_change(k[0], item[0]) <= max(item[1], k[1], 1e-9) for k in kept):
            kept.append(item)
    return kept


def _follow(params: TheoryParameters, path: Free, exact: Free, start: FullSolution, start_value: float,
            targets, route: str, tol: float, cutoff: float, max_steps: int) -> list[FullSolution]:
    """The solutions at λ = each of ``targets`` (above ``start_value``) by pseudo-arclength continuation of
    ``path`` from ``start`` (at λ = ``start_value``), each crossing solved with ``exact`` (module docstring):
    λ increasing from the start, and where that misses a target, λ decreasing from it too (the start may lie
    on a sheet that reaches higher values only after a fold below: μ_w = 0.05 collocation lands at 0.78 on
    the sheet with a window of L = 1, which rises only to the fold at 0.7828 and falls, on the way up, to
    0.7385 before it rises past it). Statuses: 9 a mesh difference above ``tol``, 8 the branch turned back
    below the value for good, 7 the continuation stopped first or no crossing converged with the exact max."""
    began = time.perf_counter()
    top = max(targets)
    tan_theta = path.system_at(start_value).tan
    x = branch_mesh(start.p_0, tan_theta, cutoff)
    y0 = np.vstack([np.interp(x, start.profiles["xi"], v) for v in _states(start)])
    first = _at_value(path, x, y0, np.array([start.p_0, start_value]), start_value)
    if not first.success:
        why = f"the start at {path.name(start_value)} does not converge on the branch mesh ({first.message})"
        return [FullSolution(False, 7, why) for _ in targets]

    def remesh(point: BranchPoint):
        cos = 1.0 / math.sqrt(1.0 + tan_theta ** 2) if path.parameter == DEPTH else 1.0 / math.hypot(1.0, point.p[1])
        spacing = (1.0 - ATMOSPHERE_TOP) / (point.x.size - ATMOSPHERE_NODES) * point.p[0] / (NU_SPACING * cos)
        return (branch_mesh(point.p[0], path.system_at(point.p[1]).tan, cutoff)
                if spacing > REMESH_FACTOR * DENSE_SPACING else None)

    def leg(direction: float):
        return follow_branch(path.fun, path.bc, BranchPoint(first.x, first.y, first.p), 1,
                             lambda br: _passed(br.parameter, top) or _closed(br), FIRST_STEP, MIN_STEP, MAX_STEP,
                             max_steps, p_scale=np.array([first.p[0], 1.0]), direction=direction, remesh=remesh,
                             interpolate=lambda xx, yy, pp, xn: _interpolate(path, xx, yy, pp, xn))

    def crossings(branch, value):
        lam = branch.parameter
        return [i for i in range(len(lam) - 1) if (lam[i] - value) * (lam[i + 1] - value) <= 0 and lam[i] != lam[i + 1]]

    legs = [leg(1.0)]
    if any(not crossings(legs[0], value) for value in targets):
        legs.append(leg(-1.0))  # started on a sheet whose way up lies through lower values first
    seconds = time.perf_counter() - began
    out = []
    for value in targets:
        hits = [(k, i) for k, branch in enumerate(legs) for i in crossings(branch, value)]
        if not hits:
            highest = max(legs, key=lambda br: br.parameter.max())
            sol = _unreached(path, exact, highest, start_value, turning_points(highest.parameter), seconds, value)
            out.append(replace(sol, message=f"{sol.message} (followed from its start both ways)"))
            continue
        found, failure = [], None
        for k, i in hits:
            on_path = _crossing(path, legs[k].points[i], legs[k].points[i + 1], value)
            if not on_path.success:
                failure = FullSolution(False, 7, f"Newton with {path.name(value)} fixed failed where the branch "
                                                 f"crosses it ({on_path.message})")
                continue
            sol, diff, change = _exact(path, exact, params, on_path, value)
            if sol.success:
                found.append((sol, diff, change, i + 1, k))
            else:
                failure = sol
        if not found:
            out.append(failure)
            continue
        kept = _distinct(found)
        sol, diff, _, step, k = kept[0]
        lam = legs[k].parameter
        turning = tuple(float(lam[i]) for i, _ in turning_points(lam))
        way = route if k == 0 else f"{route}, first towards lower values"
        holdups, qs = tuple(item[0].holdup for item in kept), tuple(item[0].q for item in kept)
        record = BranchRecord(way, step, seconds, holdups, qs, tuple(item[1] for item in kept),
                              tuple(item[2] for item in kept),
                              sol.profiles["xi"].size, turning, float(lam.max()))
        spread_h, spread_q = (max(holdups) - min(holdups)) / sol.holdup, (max(qs) - min(qs)) / sol.q
        several = (f"{len(kept)} solutions at this angle along the branch; holdup spread {100 * spread_h:.2g} %, "
                   f"q spread {100 * spread_q:.2g} %" if len(kept) > 1 else "1 solution at this angle along the branch")
        if diff > tol:
            out.append(replace(sol, success=False, status=9, message=f"not mesh-independent: holdup or q change by "
                                                                      f"{diff:.2g} (> {tol:g}) on the halved mesh"))
            continue
        message = (f"converged by pseudo-arclength continuation {way} ({step} steps; the branch turns "
                   f"{len(turning)} times, up to {path.name(lam.max())}); {several}; mesh-independent: holdup and q "
                   f"within {diff:.1g} on the halved mesh ({sol.profiles['xi'].size} nodes)")
        out.append(replace(sol, message=message, solutions=len(kept), holdup_spread=spread_h, q_spread=spread_q,
                           branch=record))
    return out


def _exact_turn(exact: Free, branch, highest: int) -> float | None:
    """The largest λ of the exact max's branch near the path's highest point: from the exact solution at the
    path's point ``EXACT_TURN_LEAD`` steps before it, the exact max's branch followed (:func:`follow_branch`,
    at most 80 steps) until λ has fallen :data:`TURN_DEPTH` below its largest value; None if that fails. The
    path's joined L moves a fold where the minimum of f grazes 1 (measured: 1.2 × 10⁻⁴ in tan θ at W = 1000)."""
    lead = branch.points[max(0, highest - EXACT_TURN_LEAD)]
    res = _at_value(exact, lead.x, lead.y, lead.p, float(lead.p[1]))
    if not res.success:
        return None
    turned = follow_branch(exact.fun, exact.bc, BranchPoint(res.x, res.y, res.p), 1,
                           lambda br: br.parameter.max() - br.parameter[-1] > TURN_DEPTH, FIRST_STEP, MIN_STEP,
                           MAX_STEP, 80, p_scale=np.array([res.p[0], 1.0]))
    return float(turned.parameter.max()) if turned.success else None


def _unreached(path: Free, exact: Free | None, branch, start_value: float, turns, seconds: float, value: float
               ) -> FullSolution:
    """The failure at λ = ``value``, which the branch never reached: status 8 with its largest λ (the path's
    fold located, :func:`surfaceflow.continuation.locate_fold`, and the exact max's turn,
    :func:`_exact_turn`, unless ``exact`` is None: the path is exact) where it turned back below ``value``
    and then fell ``MAX_OVERSHOOT`` below it or closed on itself (back at its highest turning point), else 7
    with where it stopped."""
    lam = branch.parameter
    name = "tan θ" if path.parameter == ANGLE else "ln(W/μ_w)"
    tops = [i for i, kind in turns if kind == "max"]
    if tops and (_closed(branch) or lam[-1] < lam.max() - MAX_OVERSHOOT):
        highest = max(tops, key=lambda i: lam[i])
        folds = [j for j in branch.folds if abs(j - highest) <= 1]
        fold = locate_fold(path.fun, path.bc, branch, folds[0]) if folds else None
        largest = fold.value if fold is not None and fold.success else float(lam.max())
        where = f"the path's, L joined over |f − 1| < {path.smoothing:g}: " if path.smoothing else ""
        how = (f"a fold: the tangent's {name} component changes sign there ({where}{fold.message})"
               if fold is not None and fold.success else "its highest point, a corner (it turns without a smooth fold)")
        exact_largest = _exact_turn(exact, branch, highest) if exact is not None else None
        if exact_largest is not None:
            how += f"; with the exact max the branch turns at {exact_largest:.6g}"
            largest = exact_largest
        after = (f"closes on itself {len(lam) - 1 - highest} steps later, at {lam[-1]:.6g}" if _closed(branch) else
                 f"was followed down to {lam[-1]:.4g} over {len(lam) - 1 - highest} steps ({branch.message})")
        above = f"tan θ_max = {largest:.6g}" if path.parameter == ANGLE else f"W/μ_w = {math.exp(largest):.6g}"
        return FullSolution(False, 8, f"no steady solution above {above} along the branch "
                                      f"continued from {path.name(start_value)}: it turns back at {how}, and "
                                      f"{after}; {seconds:.0f} s")
    return FullSolution(False, 7, f"the branch continued from {path.name(start_value)} did not reach "
                                  f"{path.name(value)}: {branch.message} (largest {name} {lam.max():.6g}; "
                                  f"{seconds:.0f} s)")


def _problems(params: TheoryParameters, tan_theta: float, parameter: str, dense_coefficient: float):
    system = _PathSystem(params, tan_theta, dense_coefficient, True, True)
    return Free(system, parameter, SMOOTHING), Free(system, parameter)


def follow_in_angle(params: TheoryParameters, start: FullSolution, start_tan_theta: float, targets,
                    tol: float = 1e-4, cutoff: float = 1e-6, dense_coefficient: float = CONTINUOUS_G_COEFFICIENT,
                    max_steps: int = MAX_STEPS) -> list[FullSolution]:
    """The full solutions at the angles ``targets`` (above ``start_tan_theta``) by pseudo-arclength
    continuation in tan θ from the converged ``start`` (module docstring): each angle's first crossing of
    the path, solved with the exact max on the branch mesh and the halved one, with ``solutions``,
    ``holdup_spread``, ``q_spread`` and a :class:`BranchRecord`. An angle fails with status 9 if its solution
    changes by more than ``tol`` between the meshes, 8 if the branch turned back below it for good (no
    steady solution above tan θ_max along it, the fold located), 7 if the continuation stopped first (the
    step collapsed along and past a corner, or ``max_steps`` spent) or the exact max did not converge at
    any crossing.

    Parameters
    ----------
    params : TheoryParameters
        The inputs (walls on, L = max(1, f), constant μ_w).
    start : FullSolution
        A converged, flowing solution at ``start_tan_theta``.
    start_tan_theta : float
        Its inclination.
    targets : sequence of float
        The inclinations asked for.
    tol : float
        The largest mesh difference accepted (solve_full's collocation tolerance).
    cutoff : float
        ε of ξ = p/p₀ ∈ [ε, 1].
    dense_coefficient : float
        The dense branch's coefficient of G (:data:`surfaceflow.full.CONTINUOUS_G_COEFFICIENT`).
    max_steps : int
        Continuation steps at most, each way.

    Returns
    -------
    list of FullSolution
        One per target, in their order."""
    path, exact = _problems(params, start_tan_theta, ANGLE, dense_coefficient)
    return _follow(params, path, exact, start, start_tan_theta, [float(t) for t in targets],
                   f"in tan θ from {start_tan_theta:.4g}", tol, cutoff, max_steps)


def follow_in_depth(params: TheoryParameters, start: FullSolution, start_ratio: float, tan_theta: float,
                    tol: float = 1e-4, cutoff: float = 1e-6, dense_coefficient: float = CONTINUOUS_G_COEFFICIENT,
                    max_steps: int = MAX_STEPS, route: str = "") -> FullSolution:
    """The full solution of ``params`` at ``tan_theta`` by pseudo-arclength continuation in ln(W/μ_w), the
    depth scale, from the converged ``start`` at W/μ_w = ``start_ratio`` (below params.W/params.mu_w; the
    same angle and μ_w): as :func:`follow_in_angle`, with W in place of tan θ (the equations hold W and μ_w
    only as μ_w/W, Eq. 1).

    Parameters
    ----------
    params : TheoryParameters
        The inputs, with the W (and μ_w) asked for.
    start : FullSolution
        A converged, flowing solution at W = μ_w ``start_ratio`` and ``tan_theta``.
    start_ratio : float
        Its W/μ_w.
    tan_theta : float
        The inclination.
    tol, cutoff, dense_coefficient, max_steps
        As for :func:`follow_in_angle`.
    route : str
        How ``start`` was reached (for the record and message).

    Returns
    -------
    FullSolution
        At params.W."""
    path, exact = _problems(replace(params, W=params.mu_w * start_ratio), tan_theta, DEPTH, dense_coefficient)
    target = math.log(params.W / params.mu_w)
    return _follow(params, path, exact, start, math.log(start_ratio), [target],
                   f"{route}in W/μ_w from {start_ratio:.4g} at tan θ = {tan_theta:.4g}", tol, cutoff, max_steps)[0]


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
    """``results`` (one per angle of ``tan_thetas``, from :func:`sweep_full`) with every
    failed angle solved by :func:`follow_in_angle` from the highest converged flowing angle below the lowest
    failed one (or of a collocation sweep from the stopping angle up to it, :func:`_start`). Not tried
    with an option of ``DEFAULTS_ONLY`` away from its default, nor where the branch mesh at the highest
    failed angle would exceed ``MAX_NODES`` (by the analytical p₀). A case that still fails keeps its
    collocation message, with the branch's appended.

    Parameters
    ----------
    params : TheoryParameters
        The inputs.
    tan_thetas : sequence of float
        The inclinations of ``results``.
    results : list of FullSolution
        Collocation's solutions (:func:`surfaceflow.full.sweep_collocation`).
    **options
        solve_full's options (those of ``SUPPORTED`` are passed on).

    Returns
    -------
    list of FullSolution
        ``results`` with the failed angles solved, or failed with the branch's reason."""
    failed = [i for i, sol in enumerate(results) if not sol.success]
    if not failed:
        return results
    results = list(results)
    other = sorted(k for k, v in options.items() if k in DEFAULTS_ONLY and v != DEFAULTS_ONLY[k])
    top = max(float(tan_thetas[i]) for i in failed)
    nodes = ATMOSPHERE_NODES + _layer_nodes(float(solve_analytical(params, [top]).p_0[0]), top)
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
    for i, sol in zip(failed, solved):
        results[i] = sol if sol.success else replace(sol, message=f"{results[i].message}; {sol.message}")
    return results


def sweep_full(params: TheoryParameters, tan_thetas, max_solves: int = 24, **options) -> list[FullSolution]:
    """Full solutions along increasing inclinations: by collocation and continuation
    (:func:`surfaceflow.full.sweep_collocation`), and what fails there by pseudo-arclength continuation in tan θ
    through the branch's folds (:func:`reach_by_branch`).

    Parameters
    ----------
    params : TheoryParameters
    tan_thetas : sequence of float
        The inclinations, in any order.
    max_solves : int, optional
        Collocation solves per angle in its continuation.
    **options
        :func:`surfaceflow.full.solve_full`'s options.

    Returns
    -------
    list of FullSolution
        One per angle of ``tan_thetas``; a case that still fails with its status and message.
    """
    return reach_by_branch(params, tan_thetas, sweep_collocation(params, tan_thetas, max_solves, **options),
                           **options)
