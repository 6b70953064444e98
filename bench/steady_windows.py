"""Does a long run stay steady? The trend test of every window of a completed run's snapshots.

Run: .venv/bin/python bench/steady_windows.py RUN_DIR --window 100 [--start T] [--out DIR] [--thermo]

With ``--thermo`` (a run without snapshots) the windows are judged on the run's thermo series instead
(the kinetic energy and the mean downslope velocity of the flowing particles, every chunk's log).
Otherwise the run is ingested and coarse-grained once from its first snapshot (the DEM numbers as time series,
``analysis.profiles.observables``); then each consecutive window of ``--window`` (d/g)^½ is judged by the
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
import record

from analysis.judging.compare import STEADY_OBSERVABLES
from analysis.particles.store import ParticleStore, ingest_run
from analysis.profiles.coarse_grain import CoarseGrainer
from dem_cases.units import DemUnits
from liggghts_inputs.records import RunRecord
from liggghts_inputs.render import chunk_file
from liggghts_inputs.run import RUN_FILE, THERMO_OBSERVABLES
from liggghts_inputs.steady import window_state
from liggghts_inputs.thermo import join_on_step, thermo_table


def thermo_series(run_dir: Path) -> dict:
    """The thermo series of a run's flow (every chunk, each step once) against time in (d/g)^½, in the
    theory's units (kinetic energy in ρ_p g d⁴, velocity in (g d)^½)."""
    record = RunRecord.read(run_dir / RUN_FILE)
    units = DemUnits(record.plan["diameter"], record.plan["density"], record.plan["gravity"])
    per_unit = record.plan["flow_steps"] / record.scene["numerics"]["flow_time"]
    logs = [run_dir / chunk_file(record.plan["files"]["flow_log"], k) for k in range(1, record.flow_chunks + 1)]
    table = join_on_step(thermo_table(path.read_text()) for path in logs)
    return {"time": table["Step"] / per_unit, "kinetic_energy": units.from_si("energy", table["KinEng"]),
            "mean_velocity": units.from_si("velocity", table["vx"])}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dir")
    parser.add_argument("--window", type=float, default=100.0, help="window length, (d/g)^1/2")
    parser.add_argument("--start", type=float, default=0.0,
                        help="start of the first window, (d/g)^1/2 (e.g. where the run's steady window began)")
    parser.add_argument("--out", default=None, help="where the particle store goes (default: a temporary directory)")
    parser.add_argument("--thermo", action="store_true", help="judge the thermo series (a run without snapshots)")
    record.add_arguments(parser)
    args = parser.parse_args()
    out = Path(args.out or tempfile.mkdtemp(prefix="steady-windows-"))
    out.mkdir(parents=True, exist_ok=True)
    if args.thermo:
        series, observables = thermo_series(Path(args.run_dir)), tuple(THERMO_OBSERVABLES)
    else:
        store_path = out / "particles.h5"
        if not store_path.exists():
            ingest_run(args.run_dir, store_path)
        with ParticleStore(store_path) as store:
            series = CoarseGrainer(store, t_start=args.start).run().results.series
        observables = STEADY_OBSERVABLES
    t = series["time"]
    rows = []
    start = max(float(t[0]), args.start)
    while start + args.window <= t[-1] + 1e-9:
        sel = (t >= start - 1e-9) & (t <= start + args.window + 1e-9)
        tested = {k: series[k][sel] for k in observables if k in series and np.all(np.isfinite(series[k][sel]))}
        state = window_state(t[sel], tested)
        rows.append({"window": [float(t[sel][0]), float(t[sel][-1])], "verdict": state.verdict,
                     "mean": {k: float(np.mean(v)) for k, v in tested.items()},
                     "drift": {k: [d.relative, d.stderr] for k, d in state.drift.items()}})
        start += args.window
    print(f"{'window':>14} {'verdict':>9} " + " ".join(f"{k:>24}" for k in observables))
    for r in rows:
        cells = [f"{r['mean'][k]:9.4g} {100 * r['drift'][k][0]:+6.2f}±{100 * r['drift'][k][1]:4.2f}%"
                 if k in r["mean"] else f"{'—':>24}" for k in observables]
        print(f"{r['window'][0]:6.0f}-{r['window'][1]:<6.0f} {r['verdict']:>9} " + " ".join(cells))
    (out / "steady_windows.json").write_text(json.dumps(rows, indent=1))
    print(f"wrote {out}/steady_windows.json")
    if not args.no_record:  # each window's verdict and its largest drift (of the observables printed)
        measured = {}
        for r in rows:
            window = f"window {r['window'][0]:.0f}-{r['window'][1]:.0f}"
            measured[f"{window}: verdict"] = (r["verdict"], "")
            if r["drift"]:
                name, (relative, stderr) = max(r["drift"].items(), key=lambda kv: abs(kv[1][0]))
                measured[f"{window}: largest drift ({name})"] = (f"{100 * relative:+.2f} ± {100 * stderr:.2f}", "%")
        source = "thermo" if args.thermo else "snapshots"
        record.write(f"steady_windows, {args.run_dir} ({source}, {args.window:g} (d/g)^½ windows)", measured)


if __name__ == "__main__":
    main()
