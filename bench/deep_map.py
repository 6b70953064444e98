"""The deep-layer map: the full solution's status over a grid of (tan θ, W/μ_w).

Run: .venv/bin/python bench/deep_map.py [--ratios 8] [--angles 8] [--out docs/figures]

Each row (one W/μ_w, μ_w = 0.25, the other inputs the reference set's) is one `sweep_full` over the row's
angles, as `surfaceflow predict --method full` solves them: collocation and continuation, then the branch's
pseudo-arclength continuation through its folds for what collocation cannot reach
(surfaceflow.branch). Writes deep_map.png (a cell per case: collocation, the branch with its number of
solutions, no flow below the stopping angle, or failed with its status) and deep_map.md (the per-cell table
with holdup, q, solutions, spread, mesh difference and each row's wall time).
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import record

from surfaceflow.analytical import stopping_angle
from surfaceflow.branch import sweep_full
from surfaceflow.full import NO_LAYER_PRESSURE
from surfaceflow.infra.files import write_text_atomic
from surfaceflow.infra.plotting import new_figure, save_figure
from surfaceflow.parameters import TheoryParameters

MU_W = 0.25


def cell(sol, t: float, t_stop: float) -> dict:
    """One cell of the map: its kind ("collocation", "branch", "no flow", "failed") and numbers."""
    if sol.success and (sol.p_0 < NO_LAYER_PRESSURE or t < t_stop):
        return {"kind": "no flow", "text": "no flow (below the stopping angle)" if t < t_stop else "no layer"}
    if not sol.success:
        return {"kind": "failed", "status": sol.status, "text": f"status {sol.status}: {sol.message}"}
    row = {"kind": "branch" if sol.branch is not None else "collocation", "holdup": sol.holdup, "q": sol.q,
           "solutions": sol.solutions, "spread": max(sol.holdup_spread, sol.q_spread)}
    if sol.branch is not None:
        row["mesh"] = sol.branch.mesh_difference
    return row


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ratios", type=int, default=8, help="rows: W/mu_w from 10 to 4000, log-spaced")
    parser.add_argument("--angles", type=int, default=8, help="columns: tan theta from 0.45 to 1")
    parser.add_argument("--out", default="docs/figures")
    record.add_arguments(parser)
    args = parser.parse_args()
    ratios = np.geomspace(10.0, 4000.0, args.ratios)
    angles = [float(a) for a in np.linspace(0.45, 1.0, args.angles)]
    grid, seconds = [], []
    for ratio in ratios:
        params = TheoryParameters(mu_w=MU_W, W=float(ratio) * MU_W)
        t_stop = float(stopping_angle(params))
        start = time.perf_counter()
        sols = sweep_full(params, angles)
        seconds.append(time.perf_counter() - start)
        grid.append([cell(s, t, t_stop) for s, t in zip(sols, angles)])
        print(f"W/mu_w = {ratio:7.1f}: {seconds[-1]:6.0f} s  " + " ".join(c["kind"][:4] for c in grid[-1]), flush=True)

    out = Path(args.out)
    colours = {"collocation": "#4c72b0", "branch": "#55a868", "no flow": "#cccccc", "failed": "#c44e52"}
    fig, ax = new_figure(figsize=(7.5, 5.5))
    for i, row in enumerate(grid):
        for j, c in enumerate(row):
            ax.add_patch(_rectangle(j, i, colours[c["kind"]]))
            label = (str(c["solutions"]) if c["kind"] == "branch" else str(c["status"]) if c["kind"] == "failed"
                     else "")
            ax.text(j + 0.5, i + 0.5, label, ha="center", va="center", fontsize=9, color="white")
    ax.set_xlim(0, len(angles))
    ax.set_ylim(0, len(ratios))
    ax.set_xticks(np.arange(len(angles)) + 0.5, [f"{a:.3g}" for a in angles])
    ax.set_yticks(np.arange(len(ratios)) + 0.5, [f"{r:.3g}" for r in ratios])
    ax.set_xlabel("tan θ")
    ax.set_ylabel("W/μ_w")
    ax.set_title("full solution: blue collocation, green branch (number: solutions), grey no flow, red failed")
    save_figure(fig, out / "deep_map.png")

    lines = ["# The deep-layer map", "",
             f"`bench/deep_map.py` (μ_w = {MU_W}, e = 0.6, α = 0.4, c = 0.5; each row one `sweep_full`). "
             "Cells: the method that converged (collocation or the branch's continuation), holdup, q, the number "
             "of steady solutions found at the angle, their spread (the larger of holdup's and q's, relative), "
             "the mesh difference (holdup and q on the halved mesh, relative); or why there is no solution.", "",
             "Each row's wall time: [benchmarks](../benchmarks.md) (`deep_map`).", "",
             "| W/μ_w | " + " | ".join(f"tan θ = {a:.3g}" for a in angles) + " |",
             "|---|" + "---|" * len(angles)]
    for ratio, row in zip(ratios, grid):
        lines.append(f"| {ratio:.4g} | " + " | ".join(_text(c) for c in row) + " |")
    write_text_atomic(out / "deep_map.md", "\n".join(lines) + "\n")
    print(f"wrote {out / 'deep_map.png'} and {out / 'deep_map.md'}; total {sum(seconds):.0f} s")
    if not args.no_record:
        kinds = [c["kind"] for row in grid for c in row]
        metrics = {f"row W/mu_w = {ratio:.4g}": (sec, "s") for ratio, sec in zip(ratios, seconds)}
        metrics |= {"whole map": (sum(seconds), "s"), **{f"cells: {k}": (kinds.count(k), "") for k in
                                                        ("collocation", "branch", "no flow", "failed")}}
        record.write("deep_map", metrics)
    return 0


def _rectangle(j, i, colour):
    from matplotlib.patches import Rectangle
    return Rectangle((j, i), 1, 1, facecolor=colour, edgecolor="white")


def _text(c: dict) -> str:
    if c["kind"] in ("no flow", "failed"):
        return c["text"].replace("|", "/")
    text = f"{c['kind']}: holdup {c['holdup']:.4g}, q {c['q']:.4g}"
    if c["kind"] == "branch":
        text += f", {c['solutions']} solution{'s' if c['solutions'] > 1 else ''}"
        if c["solutions"] > 1:
            text += f" (spread {100 * c['spread']:.2g} %)"
        text += f", mesh {c['mesh']:.1g}"
    return text


if __name__ == "__main__":
    raise SystemExit(main())
