"""Ingestion and coarse-graining throughput, as ratios measured in one run.

Run: .venv/bin/python bench/cg.py [--work DIR]

Data: the `default` scene's pile, flowing for --flow-time (d/g)^½ with snapshots every
--interval, once with text dumps and once with binary ones (real LIGGGHTS; the pile is prepared
once). Then:
  * ingestion MB/s of the text dumps (particles + contacts) against numpy.loadtxt reading the same
    files snapshot by snapshot, and of the binary dump against reading the raw file;
  * coarse-graining particle-snapshots/s (both passes, in memory) for bins and for the Gaussian
    kernel against a numpy floor, one np.bincount over the same arrays per snapshot;
  * contacts/s for the contact stress (line weights and four sums);
  * peak memory (VmHWM of a fresh process) of ingest + coarse-grain for 10, 40, 100 and all snapshots
    (it rises while the HDF5 chunk caches and the allocator's arenas fill, then stays flat).
"""
from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
import time
import tomllib
from pathlib import Path

import numpy as np
import record

from analysis.particles.store import ParticleStore, ingest_run
from analysis.profiles.coarse_grain import BATCH, CoarseGrainer
from analysis.profiles.kernels import Kernel, accumulate
from dem_cases import builtin_scene_text, scene_from_mapping
from liggghts_inputs.run import run_scene


def make_runs(work: Path, flow_time: float, interval: float) -> dict:
    runs = {}
    for fmt in ("text", "binary"):
        data = tomllib.loads(builtin_scene_text("frictional"))
        data["numerics"].update(flow_time=flow_time, steady_state=False)
        data["outputs"].update(snapshot_start=0.0, snapshot_interval=interval, snapshot_format=fmt)
        record = run_scene(scene_from_mapping(data), work / "run", np_ranks=2, progress=False)
        if record["status"] != "completed":
            raise SystemExit(f"bench run failed: {record['reason']}")
        target = work / fmt
        if target.exists():
            shutil.rmtree(target)
        shutil.copytree(work / "run", target, ignore=shutil.ignore_patterns("pile.restart"))
        runs[fmt] = target
    return runs


def loadtxt_rate(paths) -> float:
    """MB/s of numpy.loadtxt reading every snapshot (9 header lines, then the rows) of the files."""
    total, start = 0, time.perf_counter()
    for path in paths:
        total += path.stat().st_size
        with open(path) as fh:
            while True:
                header = [fh.readline() for _ in range(9)]
                if not header[0]:
                    break
                n = int(header[3])
                if n:
                    np.loadtxt(fh, max_rows=n, ndmin=2)
    return total / 1e6 / (time.perf_counter() - start)


def in_memory_batches(store: ParticleStore, cg: CoarseGrainer, count: int):
    """The last ``count`` frames as batches of BATCH frames, in memory, dimensionless."""
    total = store.time.size
    batches = []
    for start in range(total - count, total, BATCH):
        stop = min(start + BATCH, total)
        fr = cg._frames(start, stop, ["position", "radius", "velocity", "wall_force_lo", "wall_force_hi"])
        edges = fr["edges"][0]
        fr["contacts"] = cg._contacts(start, stop, float(edges[0]), float(edges[2]), False)
        batches.append(fr)
    return batches


def cg_rates(kernel_name: str, width: float, batches) -> tuple[float, float]:
    top = max(float(b["position"][..., 1].max()) for b in batches) + 1.0
    kernel = Kernel(kernel_name, width, 0.0, top)
    mean_velocity = np.zeros((kernel.y.size, 3))
    n = sum(b["radius"].size for b in batches)

    def both_passes(b):
        CoarseGrainer.accumulate_first_pass(kernel, b["position"], b["radius"], b["velocity"])
        CoarseGrainer.accumulate_second_pass(kernel, b["position"], b["radius"], b["velocity"], mean_velocity,
                                             walls=(b["wall_force_lo"], b["wall_force_hi"]))

    both_passes(batches[0])  # compiles the numba kernels (cached on disk after the first run)
    start = time.perf_counter()
    for b in batches:
        both_passes(b)
    ours = n / (time.perf_counter() - start)
    start = time.perf_counter()
    for b in batches:  # the floor: one reduction per snapshot over the same arrays
        for y, vx in zip(b["position"][..., 1], b["velocity"][..., 0]):
            np.bincount(np.floor(y).astype(np.int64), weights=vx)
    floor = n / (time.perf_counter() - start)
    return ours, floor


def contact_rate(batches) -> float:
    top = max(float(b["position"][..., 1].max()) for b in batches) + 1.0
    kernel = Kernel("heaviside", 0.5, 0.0, top)
    m = sum(len(b["contacts"]["frame"]) for b in batches)
    start = time.perf_counter()
    for b in batches:
        c = b["contacts"]
        idx, w = kernel.line_weights(c["y_i"], c["y_j"])
        f, r = c["force"], c["branch"]
        values = np.stack([f[:, 0] * r[:, 0], f[:, 1] * r[:, 1], f[:, 2] * r[:, 2], f[:, 0] * r[:, 1]])
        accumulate(idx, w, values, kernel.y.size, c["frame"], b["radius"].shape[0])
    return m / (time.perf_counter() - start)


MEMORY_CHILD = """
import json, sys
from analysis.particles.store import ingest_run, ParticleStore
from analysis.profiles.coarse_grain import CoarseGrainer
from surfaceflow.infra.errors import InputError
run, out = sys.argv[1], sys.argv[2]
ingest_run(run, out)
with ParticleStore(out) as s:
    try:
        CoarseGrainer(s, "heaviside", 0.5, t_start=0.0).run()
    except InputError:
        pass  # too few blocks for an error bar: both passes have run, which is what is measured
# VmHWM belongs to this process image (ru_maxrss would include the forking parent's peak)
hwm = [line for line in open("/proc/self/status") if line.startswith("VmHWM")][0]
print(json.dumps(int(hwm.split()[1])))
"""


def cut_run(source: Path, target: Path, snapshots: int) -> Path:
    """A copy of a text run directory keeping its first ``snapshots`` snapshots."""
    if target.exists():
        shutil.rmtree(target)
    shutil.copytree(source, target)
    for name in ("particles.dump", "contacts.dump"):
        parts = (source / name).read_bytes().split(b"ITEM: TIMESTEP\n")
        (target / name).write_bytes(b"ITEM: TIMESTEP\n".join(parts[: snapshots + 1]))
    return target


def peak_memory(run: Path, work: Path) -> float:
    out = subprocess.run([sys.executable, "-c", MEMORY_CHILD, str(run), str(work / f"{run.name}.h5")],
                         capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1]) / 1024.0  # MiB (VmHWM is in KiB)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--work", default=None)
    ap.add_argument("--flow-time", type=float, default=30.0)
    ap.add_argument("--interval", type=float, default=0.25)
    record.add_arguments(ap)
    args = ap.parse_args()
    work = Path(args.work or tempfile.mkdtemp(prefix="bench_cg_"))
    runs = make_runs(work, args.flow_time, args.interval)
    text, binary = runs["text"], runs["binary"]

    text_files = [text / "particles.dump", text / "contacts.dump"]
    start = time.perf_counter()
    report = ingest_run(text, work / "text.h5")
    ours_text = sum(p.stat().st_size for p in text_files) / 1e6 / (time.perf_counter() - start)
    base_text = loadtxt_rate(text_files)
    bin_path = binary / "particles.bin"
    start = time.perf_counter()
    with open(bin_path, "rb") as fh:
        while fh.read(1 << 24):
            pass
    raw = bin_path.stat().st_size / 1e6 / (time.perf_counter() - start)
    bin_only = json.loads((binary / "run.json").read_text())
    bin_only["plan"]["files"].pop("contacts")
    (binary / "run.json").write_text(json.dumps(bin_only))
    start = time.perf_counter()
    ingest_run(binary, work / "binary.h5")
    ours_bin = bin_path.stat().st_size / 1e6 / (time.perf_counter() - start)

    with ParticleStore(work / "text.h5") as store:
        batches = in_memory_batches(store, CoarseGrainer(store), min(96, report.frames))
        binned, floor = cg_rates("heaviside", 0.5, batches)
        gauss, _ = cg_rates("gauss", 0.5, batches)
        contacts = contact_rate(batches)
    memory = {n: peak_memory(cut_run(text, work / f"cut{n}", n), work) for n in (10, 40, 100, report.frames)}

    print(f"data: {report.frames} snapshots of {report.particles} particles, {report.contacts} contacts; {work}")
    print(f"text ingestion: {ours_text:.1f} MB/s; numpy.loadtxt on the same files: {base_text:.1f} MB/s; "
          f"ratio {ours_text / base_text:.2f}x")
    print(f"binary ingestion: {ours_bin:.1f} MB/s; raw file read: {raw:.1f} MB/s; ratio {ours_bin / raw:.3f}")
    print(f"coarse-graining (both passes, one core): bins {binned / 1e6:.2f} M particle-snapshots/s, "
          f"gauss {gauss / 1e6:.2f} M/s; numpy floor (one bincount) {floor / 1e6:.1f} M/s; "
          f"floor/bins {floor / binned:.1f}x")
    print(f"contact stress: {contacts / 1e6:.2f} M contacts/s")
    print("peak memory (ingest + coarse-grain): "
          + ", ".join(f"{n} snapshots {mib:.0f} MiB" for n, mib in memory.items()))
    if not args.no_record:
        record.write("cg", {
            "snapshots": (report.frames, ""), "particles": (report.particles, ""), "contacts": (report.contacts, ""),
            "text ingestion": (ours_text, "MB/s"),
            "numpy.loadtxt, same files": (base_text, "MB/s"),
            "text ingestion / numpy.loadtxt": (ours_text / base_text, "×"),
            "binary ingestion": (ours_bin, "MB/s"),
            "raw file read": (raw, "MB/s"),
            "binary ingestion / raw file read": (ours_bin / raw, ""),
            "coarse-graining, bins (both passes, one core)": (binned, "particle-snapshots/s"),
            "coarse-graining, gauss (both passes, one core)": (gauss, "particle-snapshots/s"),
            "numpy floor (one bincount a snapshot)": (floor, "particle-snapshots/s"),
            "numpy floor / bins": (floor / binned, "×"),
            "contact stress": (contacts, "contacts/s"),
            **{f"peak memory, {n} snapshots": (mib, "MiB") for n, mib in memory.items()},
        })


if __name__ == "__main__":
    main()
