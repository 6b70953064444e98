"""The deep, steep cases collocation cannot reach, through the branch's folds (surfaceflow.branch).

Run: .venv/bin/python bench/deep_branch.py [--parts 1234]

Checks part 1 against the independent probe of issue 34 (holdup, q at 0.79, 0.80, 0.86, 0.90; u_max and T_max at
0.79): exit status 1 where a number misses it. Records the wall times in docs/benchmarks.md (``deep_branch``).

Prints, with the wall time of each:
1. μ_w = 0.05 (W = 57, W/μ_w = 1140) at tan θ = 0.79, 0.80, 0.86, 0.90 by `sweep_full` (collocation up to
   0.78, then the branch): holdup, q, u_max, T_max, the solutions at each angle and their spread, the mesh
   difference and the smoothing's change.
2. Agreement with collocation where both converge: the branch from collocation's solution at tan θ = 0.6
   against collocation at 0.7, 0.75, 0.78 (μ_w = 0.05; from 0.5 the branch folds at 0.5514 — the sheet of the
   low angles, on which natural continuation stalls at 0.55 — so the start is the W-continued 0.6) and from
   0.5 at 0.6, 0.7, 0.8, 0.9, 1.0 (the reference set): the relative difference to the nearest of the
   branch's solutions at each angle.
3. W = 1000 (μ_w = 0.25, W/μ_w = 4000) at 0.8 and 0.9 by `sweep_full`: the limit along the branch and its
   evidence.
4. The other way to W = 1000 at 0.9: from the μ_w = 0.05 solution at 0.9 (W/μ_w = 1140) continued in the
   depth scale W/μ_w (`follow_in_depth`).
"""
from __future__ import annotations

import argparse
import time

import numpy as np
import record

from surfaceflow.branch import follow_in_angle, follow_in_depth, sweep_full
from surfaceflow.full import solve_full
from surfaceflow.parameters import TheoryParameters

#: the independent probe (issue 34): tan θ, holdup's range, q (None: not given) at μ_w = 0.05
PROBE = ((0.79, (232.0, 234.0), 2.0e5), (0.80, (237.5, 238.5), None), (0.86, (266.5, 267.5), 3.17e5),
         (0.90, (285.5, 287.0), 3.98e5))


def show(label: str, sol, seconds: float | None = None) -> None:
    when = f" [{seconds:.0f} s]" if seconds is not None else ""
    if not sol.success:
        print(f"{label}: status {sol.status}{when}: {sol.message}")
        return
    pr = sol.profiles
    line = (f"{label}: holdup {sol.holdup:.5g}, q {sol.q:.5g}, u_max {np.max(pr['u']):.5g}, T_max {np.max(pr['T']):.4g}, "
            f"{sol.solutions} solution{'s' if sol.solutions > 1 else ''}")
    if sol.solutions > 1:
        line += f" (holdup spread {100 * sol.holdup_spread:.2g} %, q spread {100 * sol.q_spread:.2g} %)"
    if sol.branch is not None:
        b = sol.branch
        line += (f", mesh difference {b.mesh_difference:.1g} ({b.nodes} nodes), smoothing change "
                 f"{max(b.smoothing_changes):.1g}; holdups {', '.join(f'{h:.5g}' for h in b.holdups)}; "
                 f"q {', '.join(f'{q:.5g}' for q in b.qs)}")
    print(line + when, flush=True)


def timed(fn):
    start = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - start


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--parts", default="1234", help="which of the four parts to run")
    record.add_arguments(parser)
    args = parser.parse_args()
    metrics, missed = {}, []

    deep = TheoryParameters(mu_w=0.05)
    angles = [0.5, 0.6, 0.7, 0.75, 0.78, 0.79, 0.8, 0.86, 0.9]
    if "1" in args.parts or "4" in args.parts:
        deep_sols, sec = timed(lambda: sweep_full(deep, angles))
        print(f"1. mu_w = 0.05, W = 57: sweep_full over {angles}: {sec:.0f} s")
        for t, sol in zip(angles, deep_sols):
            show(f"   tan θ = {t:g} ({'branch' if sol.branch is not None else 'collocation'})", sol)
        metrics["mu_w = 0.05: sweep_full over 9 angles"] = (sec, "s")
        for t, (low, high), q in PROBE:
            sol = deep_sols[angles.index(t)]
            ok = sol.success and low <= sol.holdup <= high and (q is None or abs(sol.q / q - 1) < 0.01)
            metrics[f"mu_w = 0.05, tan theta = {t:g}: holdup"] = (sol.holdup if sol.success else sol.status, "")
            if not ok:
                missed.append(f"tan θ = {t:g}")
        at = deep_sols[angles.index(0.79)]
        if not (at.success and abs(np.max(at.profiles["u"]) / 3700 - 1) < 0.01
                and abs(np.max(at.profiles["T"]) / 88.9 - 1) < 0.01):
            missed.append("u_max, T_max at 0.79")
        print("   the probe's numbers: " + ("all met" if not missed else "missed at " + ", ".join(missed)))

    if "2" in args.parts:
        print("2. the branch against collocation where both converge")
        for params, name, first, later in ((deep, "mu_w = 0.05", 0.6, [0.7, 0.75, 0.78]),
                                           (TheoryParameters(), "reference set", 0.5, [0.6, 0.7, 0.8, 0.9, 1.0])):
            colloc = sweep_full(params, [0.5, first] + later if first != 0.5 else [0.5] + later)[-len(later) - 1:]
            branch, sec = timed(lambda: follow_in_angle(params, colloc[0], first, later))
            for t, old, new in zip(later, colloc[1:], branch):
                if not new.success:
                    print(f"   {name}, tan θ = {t:g}: the branch failed: {new.message}")
                    continue
                near = min(zip(new.branch.holdups, new.branch.qs), key=lambda hq: abs(hq[0] / old.holdup - 1))
                print(f"   {name}, tan θ = {t:g}: collocation's holdup {old.holdup:.6g}, q {old.q:.6g}; nearest of the "
                      f"branch's {new.solutions}: holdup {near[0] / old.holdup - 1:+.1e}, q {near[1] / old.q - 1:+.1e} "
                      f"(relative), mesh difference {new.branch.mesh_difference:.1g}")
            print(f"   {name}: the branch in {sec:.0f} s")

    if "3" in args.parts:
        w1000 = TheoryParameters(W=1000.0)
        sols, sec = timed(lambda: sweep_full(w1000, [0.8, 0.9]))
        print(f"3. W = 1000: sweep_full over [0.8, 0.9]: {sec:.0f} s")
        for t, sol in zip((0.8, 0.9), sols):
            show(f"   tan θ = {t:g}", sol)
        metrics["W = 1000: sweep_full over 2 angles"] = (sec, "s")

    if "4" in args.parts:
        at_09 = deep_sols[angles.index(0.9)]
        sol, sec = timed(lambda: follow_in_depth(TheoryParameters(W=1000.0), at_09, 57 / 0.05, 0.9,
                                                 route="in tan θ at W/μ_w = 1140, then "))
        show("4. W = 1000 at tan θ = 0.9 by continuation in W/μ_w from 1140", sol, sec)
        direct = solve_full(TheoryParameters(W=1000.0), 0.9)
        print(f"   (collocation directly: status {direct.status})")
        metrics["W = 1000 at 0.9 in W/mu_w"] = (sec, "s")
    if metrics and not args.no_record:
        record.write("deep_branch", metrics)
    return 1 if missed else 0


if __name__ == "__main__":
    raise SystemExit(main())
