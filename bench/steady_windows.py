"""Does a long run stay steady? The trend test of every window of a completed run's snapshots.

Run: .venv/bin/python bench/steady_windows.py RUN_DIR --window 100 [--out DIR]

The run is ingested and coarse-grained once from its first snapshot (the DEM numbers as time series,
``analysis.observables``); then each consecutive window of ``--window`` (d/g)^½ is judged by the
steady-state test of the averaging window (``liggghts_inputs.steady.window_state`` on holdup, q,
surface velocity, bed height, the wall friction and the kinetic energy), and its means are printed
beside the drifts, so that one sees where the flow settles and whether it stays.
"""
from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

import numpy as np

from analysis.coarse_grain import CoarseGrainer
from analysis.compare import STEADY_OBSERVABLES
from analysis.store import ParticleStore, ingest_run
from liggghts_inputs.steady import window_state


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dir")
    parser.add_argument("--window", type=float, default=100.0, help="window length, (d/g)^1/2")
    parser.add_argument("--out", default=None, help="where the particle store goes (default: a temporary directory)")
    args = parser.parse_args()
    out = Path(args.out or tempfile.mkdtemp(prefix="steady-windows-"))
    store_path = out / "particles.h5"
    if not store_path.exists():
        ingest_run(args.run_dir, store_path)
    with ParticleStore(store_path) as store:
        results = CoarseGrainer(store, t_start=0.0).run().results
    series = results.series
    t = series["time"]
    rows = []
    start = t[0]
    while start + args.window <= t[-1] + 1e-9:
        sel = (t >= start - 1e-9) & (t <= start + args.window + 1e-9)
        tested = {k: series[k][sel] for k in STEADY_OBSERVABLES if k in series and np.all(np.isfinite(series[k][sel]))}
        state = window_state(t[sel], tested)
        rows.append({"window": [float(t[sel][0]), float(t[sel][-1])], "verdict": state.verdict,
                     "mean": {k: float(np.mean(v)) for k, v in tested.items()},
                     "drift": {k: [d.relative, d.stderr] for k, d in state.drift.items()}})
        start += args.window
    print(f"{'window':>14} {'verdict':>9} " + " ".join(f"{k:>24}" for k in STEADY_OBSERVABLES))
    for r in rows:
        cells = [f"{r['mean'][k]:9.4g} {100 * r['drift'][k][0]:+6.2f}±{100 * r['drift'][k][1]:4.2f}%"
                 if k in r["mean"] else f"{'—':>24}" for k in STEADY_OBSERVABLES]
        print(f"{r['window'][0]:6.0f}-{r['window'][1]:<6.0f} {r['verdict']:>9} " + " ".join(cells))
    (out / "steady_windows.json").write_text(json.dumps(rows, indent=1))
    print(f"wrote {out}/steady_windows.json")


if __name__ == "__main__":
    main()
