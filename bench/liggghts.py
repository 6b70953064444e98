"""LIGGGHTS throughput of the rendered `default` scene: what the outputs cost, what 2 ranks give,
and which neighbour skin is fastest — as ratios measured in one run.

Run: .venv/bin/python bench/liggghts.py [--flow-time 20] [--out DIR]

Every variant runs the same flow stage (shortened to --flow-time, snapshots from its start) from the
`default` scene's stored flowing pile, and the atom-steps per second of the flow stage are compared:
  * outputs: the scene as rendered (snapshots, contacts, wall forces) against thermo only;
  * ranks: 2 MPI ranks against 1, thermo only;
  * skin: the neighbour skin of the flow stage, 0.25 d, 0.5 d and 1 d, 2 ranks, thermo only.
"""
from __future__ import annotations

import argparse
import dataclasses
import re
import tempfile
import tomllib
from pathlib import Path

import record

from dem_cases import builtin_scene_text, scene_from_mapping
from liggghts_inputs.render import render
from liggghts_inputs.run import run_rendered


def scene_with(flow_time: float, **outputs):
    data = tomllib.loads(builtin_scene_text("frictional"))
    data["numerics"].update(flow_time=flow_time, steady_state=False)
    data["outputs"].update(snapshot_start=0.0, **outputs)
    return scene_from_mapping(data)


def flow_rate(scene, out: Path, np_ranks: int, flow_text: str | None = None) -> float:
    rendered = render(scene)
    if flow_text is not None:
        rendered = dataclasses.replace(rendered, flow=flow_text)
    record = run_rendered(rendered, scene, out, np_ranks, progress=False)
    if record["status"] != "completed":
        raise SystemExit(f"bench run failed: {record['reason']}")
    return record["stages"]["flow"]["atom_steps_per_s"]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--flow-time", type=float, default=20.0)
    ap.add_argument("--out", default=None, help="working directory (default: a temporary one)")
    record.add_arguments(ap)
    args = ap.parse_args()
    out = Path(args.out or tempfile.mkdtemp(prefix="bench_liggghts_"))
    full = scene_with(args.flow_time)
    thermo_only = scene_with(args.flow_time, snapshots=False, contacts=False, wall_forces=False)
    particles = render(full).plan.pile.particles
    print(f"default scene: {particles} particles, flow stage of {args.flow_time:g} (d/g)^1/2;"
          f" working in {out}")

    rates = {"full, 2 ranks": flow_rate(full, out, 2)}
    rates["thermo only, 2 ranks"] = flow_rate(thermo_only, out, 2)
    rates["full, 1 rank"] = flow_rate(full, out, 1)
    rates["thermo only, 1 rank"] = flow_rate(thermo_only, out, 1)
    rendered = render(thermo_only)
    d = rendered.plan.units.diameter
    for skin in (0.25, 0.5, 1.0):
        text = re.sub(r"^neighbor \S+ bin$", f"neighbor {skin * d!r} bin", rendered.flow, flags=re.M)
        rates[f"thermo only, 2 ranks, skin {skin:g} d"] = flow_rate(thermo_only, out, 2, text)

    for name, rate in rates.items():
        print(f"{name:36s} {rate:.3e} atom-steps/s")
    cost2 = 1 - rates["full, 2 ranks"] / rates["thermo only, 2 ranks"]
    cost1 = 1 - rates["full, 1 rank"] / rates["thermo only, 1 rank"]
    print(f"output cost (1 - full/thermo-only): {100 * cost2:.1f}% on 2 ranks, {100 * cost1:.1f}% on 1 rank")
    print(f"2 ranks / 1 rank (thermo only): {rates['thermo only, 2 ranks'] / rates['thermo only, 1 rank']:.2f}x;"
          f" (full outputs): {rates['full, 2 ranks'] / rates['full, 1 rank']:.2f}x")
    if not args.no_record:
        record.write("liggghts", {
            "particles": (particles, ""),
            **{name: (rate, "atom-steps/s") for name, rate in rates.items()},
            "output cost, 2 ranks": (100 * cost2, "%"),
            "output cost, 1 rank": (100 * cost1, "%"),
            "2 ranks / 1 rank, thermo only": (rates["thermo only, 2 ranks"] / rates["thermo only, 1 rank"], "×"),
            "2 ranks / 1 rank, full outputs": (rates["full, 2 ranks"] / rates["full, 1 rank"], "×"),
        })


if __name__ == "__main__":
    main()
