"""`surfaceflow verify`: render → run → ingest → coarse-grain → compare, each stage reused when its
inputs are unchanged.

Layout of the output directory: ``run/`` (the LIGGGHTS run directory), ``particles.h5``,
``profiles.h5``, ``report.json``, ``report.md``, the figures, and ``stages.json``, which records for each
stage the fingerprint of its inputs; a stage whose fingerprint matches and whose output exists is not
redone. Fingerprints: run — the scene hash (and run.json says completed); ingest — the content hash of
run.json; coarse-grain — the store's size and modification time plus kernel, width and t_start.
"""
from __future__ import annotations

import json
import platform
import sys
import time
from pathlib import Path

import h5py
import numpy as np

from dem_cases.scene import Scene
from liggghts_inputs.collisions import COLLIDE_DIR, COLLISIONS_FILE, CollisionRecord, run_collisions
from liggghts_inputs.records import RunRecord
from liggghts_inputs.run import RUN_FILE, check_ranks, run_scene, sha256_text
from surfaceflow.infra import VERSION
from surfaceflow.infra.errors import InputError
from surfaceflow.infra.files import directory_lock, refuse_links, write_text_atomic

from ..judging.compare import compare
from ..judging.measured import DEFAULT_MAPPING, check_inputs
from ..markdown import fmt
from ..particles.store import ParticleStore, ingest_run
from ..profiles.coarse_grain import CoarseGrainer, CoarseGrainResults, check_settings
from ..profiles.kernels import DEFAULT_KERNEL
from ..profiles.profile_file import read_profiles, write_profiles
from ..records import ComparisonReport, ProfilesMeta
from ..studies.closures import RELATIONS, closure_tests, write_closures
from ..studies.compensation import COMPENSATION_FILE, compensation_study
from ..studies.wall_law import wall_law_study, write_wall_law
from .report import flow_figures, write_report

STAGES = ("collide", "run", "ingest", "coarse-grain", "compare")


#: verify's directory, inside its output, of the collision runs of the scene's particles
def _file_key(path: Path) -> str:
    st = path.stat()
    return f"{st.st_size}:{st.st_mtime_ns}"


def verify(scene: Scene, out_dir, np_ranks: int = 1, kernel: str = DEFAULT_KERNEL, width=None, t_start=None,
           theory: dict | None = None, progress=None) -> ComparisonReport:
    """Run the whole pipeline into ``out_dir``; return the report (also written to files).

    Parameters
    ----------
    scene : Scene
    out_dir : str or path-like
    np_ranks : int, optional
    kernel : str, optional
    width : float, optional
    t_start : float, optional
        Coarse-graining settings.
    theory : dict, optional
        Given theory parameters (e, alpha, c, mu_w, e_mapping).
    progress : callable, optional
        Prints progress (default: to stderr).

    Returns
    -------
    ComparisonReport

    Raises
    ------
    InputError
        For bad theory parameters, ranks or coarse-graining settings (most as :class:`InvalidParameter`), before any
        work is done; where ``out_dir`` is in use by another process or holds a symbolic link where an output goes.
    """
    theory = theory or {}
    progress = progress or _stderr_print
    check_inputs(**theory)
    check_ranks(np_ranks)
    check_settings(kernel, width, t_start)
    out = Path(out_dir)
    with directory_lock(out):
        refuse_links(out, ["particles.h5", "profiles.h5", "report.json", "report.md", "stages.json",
                           "profiles.png", "stress_ratio.png", "wall_friction.png", "flow_snapshot.png", "yz_maps.png",
                           "closures.json", *(f"closure_{name}.png" for name in RELATIONS), "wall_law.json",
                           "compensation.json",
                           "wall_law.png"])
        return _verify_locked(scene, out, np_ranks, kernel, width, t_start, theory, progress)


def _verify_locked(scene, out, np_ranks, kernel, width, t_start, theory, progress) -> ComparisonReport:
    try:
        done = json.loads((out / "stages.json").read_text())
    except (OSError, ValueError):
        done = {}
    stages = {}

    def stage(name, key, output: Path, work, valid=None):
        number = STAGES.index(name) + 1
        if done.get(name, {}).get("key") == key and output.exists() and (valid is None or valid()):
            progress(f"[{number}/{len(STAGES)}] {name}: reused ({output.name})")
            stages[name] = {"status": "reused", "wall_time_s": 0.0, "key": key}
            return
        progress(f"[{number}/{len(STAGES)}] {name} ...")
        start = time.monotonic()
        message = work()
        stages[name] = {"status": "done", "wall_time_s": time.monotonic() - start, "key": key}
        done[name] = {"key": key}
        write_text_atomic(out / "stages.json", json.dumps(done, indent=1) + "\n")
        progress(f"[{number}/{len(STAGES)}] {name}: {message} ({stages[name]['wall_time_s']:.1f} s)")

    collide_dir = out / COLLIDE_DIR
    collisions_file = collide_dir / COLLISIONS_FILE

    def do_collide():
        record = run_collisions(scene, collide_dir)
        return f"beta0 = {record.beta0('pair'):.3f}, e_n = {record.summary['pair']['normal_restitution']:.3f}"

    stage("collide", scene.scene_hash(), collisions_file, do_collide)
    collisions = CollisionRecord.read(collisions_file)

    run_dir = out / "run"

    def do_run():
        record = run_scene(scene, run_dir, np_ranks=np_ranks)
        if not record.completed:
            raise InputError(f"the LIGGGHTS run failed: {record.reason} (see {run_dir}/{RUN_FILE})")
        return f"{record.stages['flow'].atoms} particles, {record.stop_reason or record.steady.message}"

    run_json = run_dir / RUN_FILE

    def run_completed():
        try:
            earlier = RunRecord.read(run_json)
        except InputError:
            return False
        return earlier.completed and earlier.scene_hash == scene.scene_hash()

    stage("run", scene.scene_hash(), run_json, do_run, valid=run_completed)
    record = RunRecord.read(run_json)

    store_path = out / "particles.h5"

    def do_ingest():
        report = ingest_run(run_dir, store_path)
        return f"{report.frames} snapshots" + (f", {len(report.problems)} problem(s)" if report.problems else "")

    stage("ingest", sha256_text(run_json.read_text())[:16], store_path, do_ingest)

    profile_path = out / "profiles.h5"

    def do_cg():
        with ParticleStore(store_path) as store:
            results = CoarseGrainer(store, kernel, width, t_start).run().results
            write_profiles(results, store, profile_path)
        return f"{results.y.size} points, {results.meta.snapshots} snapshots in {results.meta.blocks} blocks"

    stage("coarse-grain", f"{_file_key(store_path)}:{kernel}:{width}:{t_start}:profiles-v{ProfilesMeta.LAYOUT_VERSION}",
          profile_path, do_cg)

    start = time.monotonic()
    progress(f"[{len(STAGES)}/{len(STAGES)}] compare ...")
    results = read_profiles(profile_path)
    report = compare(results, **theory, collisions=collisions)
    stages["compare"] = {"status": "done", "wall_time_s": time.monotonic() - start}
    report = report.replace(
        stages={k: {"status": v["status"], "wall_time_s": v["wall_time_s"]} for k, v in stages.items()},
        run={"wall_time_s": record.wall_time_s, "atom_steps_per_s": record.atom_steps_per_s, "np": record.np,
             "steady": record.steady.to_dict() if record.steady else None, "particles": record.particles},
        versions={"surfaceflow": VERSION, "liggghts": record.liggghts_version, "python": platform.python_version(),
                  "numpy": np.__version__, "h5py": h5py.__version__, "platform": platform.platform()})
    written = studies_and_report(results, report, out, collisions, progress, theory.get("e"),
                                 theory.get("e_mapping", DEFAULT_MAPPING))
    with ParticleStore(store_path) as store:
        written += flow_figures(results, store, out)
    progress(f"[{len(STAGES)}/{len(STAGES)}] compare: wrote " + ", ".join(written))
    return report


def studies_and_report(results: CoarseGrainResults, report: ComparisonReport, out: Path,
                       collisions: CollisionRecord | None, progress, e=None,
                       e_mapping: str = DEFAULT_MAPPING) -> list[str]:
    """The compare stage after the comparison: Table I height by height, the wall law and the compensation study
    of one run's coarse-grained ``results``, and the report with their sections, written into ``out``.

    Parameters
    ----------
    results : CoarseGrainResults
        The profiles ``report`` compared.
    report : ComparisonReport
        :func:`analysis.judging.compare.compare` of ``results``.
    out : Path
        The verify directory.
    collisions : CollisionRecord or None
        The scene's binary collisions (β₀ for the mapping of e).
    progress : callable
        Takes one line of progress.
    e, e_mapping
        The user's e (None: mapped) and mapping, as ``report`` was compared with; the wall law's theory takes
        them as the comparison did.

    Returns
    -------
    list of str
        The files written (report.json and report.md first). A theory that does not apply to the measured
        inputs (:mod:`analysis.judging.origins`) stops no study: each says why it has no theory.
    """
    n = len(STAGES)
    try:
        table_one = closure_tests(results, report.parameters["e"], report.parameters["c"].value)
        written = write_closures(table_one, out)
    except InputError as exc:  # no e or no flowing layer: the report says why the closures are missing
        table_one, written = None, []
        progress(f"[{n}/{n}] compare: no closures ({exc})")
    law = wall_law_study(results, e=e, e_mapping=e_mapping, collisions=collisions)
    written += write_wall_law(law, out)
    compensation = compensation_study(results, report, table_one)
    if compensation is not None:
        compensation.write(out / COMPENSATION_FILE)
        written.append(COMPENSATION_FILE)
        progress(f"[{n}/{n}] compare: compensation? {compensation.answer}")
    if table_one is not None and table_one.steady != "steady":
        progress(f"[{n}/{n}] compare: Table I height by height: not steady, no verdict")
    elif table_one is not None:
        agree = [name for name, test in table_one.relations.items() if test.verdict == "agree"]
        progress(f"[{n}/{n}] compare: Table I height by height: {len(agree)} of "
                 f"{len(table_one.relations)} relations agree" + (f" ({', '.join(agree)})" if agree else ""))
    q = {c.name: c for c in law.law}.get("flow_rate")
    progress(f"[{n}/{n}] compare: wall law: "
             + (f"xi_0 = {law.fit.xi_0:.3g}, n = {law.fit.n:.3g}; flow rate with it {q.theory:.4g} "
                f"({q.verdict})" if law.fit.success and q is not None and q.theory is not None else law.law_message
                or law.fit.message))
    return write_report(report, out, table_one, law, compensation) + written


def summary_lines(report: ComparisonReport) -> list[str]:
    """A few lines for the terminal: whether the window is steady, then the verdicts.

    Parameters
    ----------
    report : ComparisonReport

    Returns
    -------
    list of str
    """
    steady = report.steady_state
    lines = [f"{'steady state':>18}: {steady.verdict} ({steady.message})"]
    if report.theory.error:  # why there is no theory to compare with, in one line (e.g. no wall forces: no mu_w)
        missing = [f"no {k} ({p.source})" for k, p in report.theory.inputs.items() if p.value is None]
        lines.append(f"{'theory':>18}: not solved: {' '.join(('; '.join(missing) or report.theory.error).split())}")
    def window(item):
        res = item.resolution
        return "" if res is None or res.window is None else f" (window ±{100 * res.window:.3g} %)"

    lines += [f"{c.name:>18}: DEM {c.dem if c.dem is None else round(c.dem, 4)} "
             f"theory {c.theory if c.theory is None else round(c.theory, 4)} -> {c.verdict}{window(c)}"
             for c in report.comparisons]
    lines += [f"{q.name:>18}: {q.verdict}{window(q)}" for q in report.profiles]
    if report.walls:
        ef = report.walls.effective_friction
        lines.append(f"{'wall friction':>18}: effective {fmt(ef.dem, 3, 'none')} vs mu_w {fmt(ef.theory, 3)} -> "
                     f"{ef.verdict}")
    lines.append(f"{'momentum balance':>18}: {report.momentum_balance.verdict}")
    if report.joint is not None and report.joint.statistic is not None:
        j = report.joint
        lines.append(f"{'joint test':>18}: chi2 {j.statistic:.4g} on {j.dof}, p = {j.p_value:.2g} -> {j.verdict}")
    if report.ladder is not None:
        lines.append(f"{'wrong theories':>18}: {report.ladder.summary}")
    return lines


def _stderr_print(text: str) -> None:
    print(text, file=sys.stderr, flush=True)
