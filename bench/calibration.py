"""The time of a campaign calibration against the one-minute goal, and on 1 worker against 2.

Run: .venv/bin/python bench/calibration.py [--workers 2]
Builds the calibration's control campaign (:func:`analysis.studies.calibration_cases.theory_cases`): the nine cases
of the built-in `scaling` campaign's grid (W and tan θ read from it), their DEM numbers the full
solution's own at e = 0.89, c = 0.55 (the fit to its first done cases) with inputs shaped like the campaign's measured α and μ_w (1 %
errors), and fits e and c to it from e = 0.9, c = 0.5 (the mapped and the paper's values) — once on one
worker, once on ``--workers``. Prints, measured in this one run: each fit's wall time, its full solutions and seconds per
solution, the ratio of the two wall times, the ratio of the parallel fit's time to the goal (60 s), and
whether both fits give back e and c.
"""
from __future__ import annotations

import argparse

import record

from analysis.records import Parameter
from analysis.studies.calibration import calibrate
from analysis.studies.calibration_cases import theory_cases
from dem_cases.campaign import load_campaign

GRID = [(float(c.scene["sidewalls.gap"]), float(c.scene.tan_theta)) for c in load_campaign("scaling").cases]
TRUTH = {"e": 0.89, "c": 0.55}
GOAL_S = 60.0


def measured(W, tan_theta):
    """Inputs shaped like the campaign's measured ones (docs/campaigns/scaling-confounded: α ≈ 0.18, μ_w 0.19–0.23
    rising with W and tan θ)."""
    return {"e": Parameter(0.9, "mapped", 0.005), "alpha": Parameter(0.18, "measured", 0.01),
            "c": Parameter(0.5, "the paper's", 0.0),
            "mu_w": Parameter(0.16 + 0.005 * W + 0.25 * (tan_theta - 0.45), "measured", 0.003)}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--workers", type=int, default=2)
    record.add_arguments(ap)
    args = ap.parse_args()
    cases = theory_cases(GRID, measured, TRUTH)
    runs = {}
    for workers in (1, args.workers):
        fit = calibrate(cases, workers=workers, campaign="control")
        runs[workers] = fit
        found = ", ".join(f"{k} = {p.value:.4f} ± {p.stderr:.2g}" for k, p in fit.parameters.items())
        print(f"{workers} worker(s): {fit.wall_time_s:.1f} s, {fit.solves} full solutions "
              f"({fit.wall_time_s / fit.solves * workers:.3f} s per solution per worker), "
              f"{fit.iterations} iterations; {found}; chi2/dof = {fit.chi2_per_dof:.2g}")
    serial, parallel = runs[1], runs[args.workers]
    print(f"1 worker / {args.workers} workers: {serial.wall_time_s / parallel.wall_time_s:.2f}x; "
          f"{args.workers} workers / goal ({GOAL_S:g} s): {parallel.wall_time_s / GOAL_S:.2f}")
    # converged to within sqrt(CHI2_RESOLUTION) = 0.1 sigma, twice for the nonlinearity (as the tests)
    ok = all(abs(r.parameters[k].value - v) < 0.2 * r.parameters[k].stderr for r in runs.values() for k, v in TRUTH.items())
    print("both fits give back e and c" if ok else "a fit missed e or c")
    if not args.no_record:
        metrics = {}
        for workers, r in ((1, serial), (args.workers, parallel)):
            at = f"{workers} worker{'s' if workers > 1 else ''}"
            metrics |= {f"{at}: wall time": (r.wall_time_s, "s"), f"{at}: full solutions": (r.solves, ""),
                         f"{at}: per solution per worker": (r.wall_time_s / r.solves * workers, "s"),
                         f"{at}: iterations": (r.iterations, "")}
        metrics |= {f"1 worker / {args.workers} workers": (serial.wall_time_s / parallel.wall_time_s, "×"),
                     f"{args.workers} workers / goal ({GOAL_S:g} s)": (parallel.wall_time_s / GOAL_S, ""),
                     **{f"{args.workers} workers: {k}": (f"{p.value:.4f} ± {p.stderr:.2g}", "")
                        for k, p in parallel.parameters.items()},
                     f"{args.workers} workers: chi2/dof": (parallel.chi2_per_dof, ""),
                     "both fits give back e and c": (ok, "")}
        record.write("calibration", metrics)


if __name__ == "__main__":
    main()
