"""The main job: where its time goes, and its LIGGGHTS rate against the ceiling — ratios measured in one run.

Run: .venv/bin/python bench/main_job.py [--out DIR] [--np 2]

1. ``surfaceflow verify`` on the `default` scene into DIR/verify (must not exist: nothing is reused), timed
   as a whole; the wall time of each stage (its report.json) as a share of the whole.
2. The ceiling: the flow input that verify ran (DIR/verify/run/flow.in, with its pile.restart) run again by
   bare LIGGGHTS (``mpirun -np N liggghts -in flow.in``, no surfaceflow around it) in DIR/bare; the
   atom-steps per second per rank of verify's flow stage against the bare run's.
"""
from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import record

from liggghts_inputs.records import RunRecord
from liggghts_inputs.run import RUN_FILE, liggghts_command


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default=None, help="working directory (default: a temporary one)")
    ap.add_argument("--np", type=int, default=2, help="MPI ranks of the flow stage (default 2)")
    record.add_arguments(ap)
    args = ap.parse_args()
    out = Path(args.out or tempfile.mkdtemp(prefix="bench_main_job_"))
    verify_dir, bare = out / "verify", out / "bare"
    if verify_dir.exists() or bare.exists():
        raise SystemExit(f"{verify_dir} or {bare} exists: the benchmark needs fresh directories")

    start = time.monotonic()
    subprocess.run([sys.executable, "-m", "surfaceflow", "verify", "-o", str(verify_dir), "--np", str(args.np)],
                   check=True)
    whole = time.monotonic() - start
    report = json.loads((verify_dir / "report.json").read_text())
    run_record = RunRecord.read(verify_dir / "run" / RUN_FILE)
    flow = run_record.stages["flow"]

    bare.mkdir(parents=True)
    for name in ("flow.in", "pile.restart"):
        shutil.copy(verify_dir / "run" / name, bare / name)
    start = time.monotonic()
    subprocess.run(liggghts_command(args.np, "flow.in", "log.flow"), cwd=bare, check=True,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    bare_wall = time.monotonic() - start
    bare_rate = flow.atoms * flow.steps / bare_wall

    print(f"default: {flow.atoms} particles, {flow.steps} steps of flow on {args.np} ranks; working in {out}")
    print(f"verify, whole command: {whole:.1f} s")
    for name, stage in report["stages"].items():
        print(f"  {name:13s} {stage['wall_time_s']:7.1f} s  {100 * stage['wall_time_s'] / whole:5.1f} %")
    elsewhere = whole - sum(s["wall_time_s"] for s in report["stages"].values())
    print(f"  {'(elsewhere)':13s} {elsewhere:7.1f} s")
    print(f"flow stage in verify: {flow.wall_time_s:.1f} s, {flow.atom_steps_per_s / args.np:.3e} atom-steps/s per rank")
    print(f"bare LIGGGHTS, same input: {bare_wall:.1f} s, {bare_rate / args.np:.3e} atom-steps/s per rank")
    print(f"verify's flow stage / the ceiling: {flow.atom_steps_per_s / bare_rate:.3f}")
    if not args.no_record:
        stages = report["stages"].items()
        record.write(f"main_job, {args.np} ranks", {
            "particles": (flow.atoms, ""),
            "verify, whole command": (whole, "s"),
            **{f"stage {name}": (stage["wall_time_s"], "s") for name, stage in stages},
            **{f"stage {name}, share": (100 * stage["wall_time_s"] / whole, "%") for name, stage in stages},
            "(elsewhere)": (elsewhere, "s"),
            "flow stage in verify": (flow.wall_time_s, "s"),
            "flow stage in verify, per rank": (flow.atom_steps_per_s / args.np, "atom-steps/s"),
            "bare LIGGGHTS, same input": (bare_wall, "s"),
            "bare LIGGGHTS, same input, per rank": (bare_rate / args.np, "atom-steps/s"),
            "verify's flow stage / the ceiling": (flow.atom_steps_per_s / bare_rate, ""),
        })


if __name__ == "__main__":
    main()
