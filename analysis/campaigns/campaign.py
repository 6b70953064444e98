"""Running a campaign: the verify pipeline per case, J cases at a time, resumable.

Layout: ``DIR/campaign.toml`` (a copy of the campaign file), ``DIR/<case directory>/scene.toml`` and the
verify output of the case (``report.json`` when done). A case is done when its ``report.json`` exists
and names the case's scene hash; anything else (failed, interrupted, never started) is run again.
A case whose directory lock is held belongs to a process still running and is left alone. The
campaign directory itself is locked for the runner, so two runners never share one.
"""
from __future__ import annotations

import json
import math
import os
import re
import subprocess
import sys
import time
from pathlib import Path

from dem_cases.campaign import Campaign, load_campaign
from liggghts_inputs.records import RunRecord
from liggghts_inputs.render import render
from liggghts_inputs.run import RUN_FILE, check_ranks
from liggghts_inputs.steady import steady_window
from surfaceflow.infra.errors import InputError, InvalidParameter, check_positive_int
from surfaceflow.infra.files import directory_lock, lock_held, write_text_atomic

#: a campaign directory's copy of its campaign file
CAMPAIGN_FILE = "campaign.toml"


def load_campaign_directory(directory) -> Campaign:
    """The campaign of a campaign directory, read from its copy of the campaign file.

    Parameters
    ----------
    directory : str or path-like

    Returns
    -------
    Campaign

    Raises
    ------
    InputError
        Where the directory has no campaign file, or it is not a valid campaign.
    """
    path = Path(directory) / CAMPAIGN_FILE
    if not path.is_file():
        raise InputError(f"{directory}: not a campaign directory (no {CAMPAIGN_FILE})")
    return load_campaign(path)


def plan_rows(campaign: Campaign) -> list[dict]:
    """One row per case: label, directory, particles and the cost estimate in steps and atom-steps.

    A case run in chunks (numerics.max_flow_time) is planned from its shortest possible run, the chunks of
    flow_time that first hold its steady window (a lower bound: a flow steady from its start that meets its
    target at once), to its longest, the cap; a single flow stage has one cost.

    Parameters
    ----------
    campaign : Campaign

    Returns
    -------
    list of dict
        ``label``, ``directory``, ``particles``, ``steps`` and ``atom_steps`` (the shortest run), ``max_steps`` and
        ``max_atom_steps`` (the longest).
    """
    rows = []
    for case in campaign.cases:
        plan = render(case.scene).plan
        shortest = longest = plan.flow_steps
        if plan.max_flow_steps is not None:
            chunks = math.ceil(steady_window(case.scene) / case.scene["numerics.flow_time"])
            shortest, longest = min(chunks * plan.flow_steps, plan.max_flow_steps), plan.max_flow_steps
        n = plan.pile.particles
        rows.append({"label": case.label, "directory": case.directory, "particles": n,
                     "steps": plan.settle_steps + shortest, "atom_steps": n * (plan.settle_steps + shortest),
                     "max_steps": plan.settle_steps + longest, "max_atom_steps": n * (plan.settle_steps + longest)})
    return rows


def case_state(case, root: Path) -> dict:
    """The state of one case directory.

    Parameters
    ----------
    case : Case
    root : pathlib.Path
        The campaign directory.

    Returns
    -------
    dict
        {'state': done | running | failed | pending, 'reason': ...}; for a running or interrupted chunked run the
        reason says how far its flow got (:meth:`liggghts_inputs.records.RunRecord.flow_progress`).
    """
    directory = root / case.directory
    try:
        report = json.loads((directory / "report.json").read_text())
        if report.get("scene_hash") == case.scene.scene_hash():
            return {"state": "done", "reason": None}
    except (OSError, ValueError):
        pass
    running = lock_held(directory)
    if not (directory / "run" / RUN_FILE).exists():
        return {"state": "running" if running else "pending", "reason": None}
    try:
        run = RunRecord.read(directory / "run" / RUN_FILE)
    except InputError as exc:
        return {"state": "running", "reason": None} if running else {"state": "failed", "reason": str(exc)}
    if running:
        return {"state": "running", "reason": f"at {_stage_of(directory)}" if run.completed else run.flow_progress()}
    if run.status == "failed":
        return {"state": "failed", "reason": run.reason}
    try:
        failure = (directory / "verify.log").read_text().strip().splitlines()[-1]
    except (OSError, IndexError):
        failure = None
    if failure and failure.startswith("surfaceflow: error"):
        return {"state": "failed", "reason": failure}
    if run.status != "running":
        return {"state": "pending", "reason": None}
    progress = run.flow_progress()
    return {"state": "pending", "reason": "interrupted" + (f"; resumes after: {progress}" if progress else "")}


def status(campaign: Campaign, root: Path) -> dict:
    """The state of every case of ``campaign`` under ``root``, and their counts.

    Parameters
    ----------
    campaign : Campaign
    root : pathlib.Path

    Returns
    -------
    dict
        ``cases`` (directory → :func:`case_state`) and ``counts`` (state → number of cases).
    """
    states = {case.directory: case_state(case, root) for case in campaign.cases}
    counts = {}
    for s in states.values():
        counts[s["state"]] = counts.get(s["state"], 0) + 1
    return {"cases": states, "counts": counts}


def _stage_of(directory: Path) -> str:
    try:
        stages = json.loads((directory / "stages.json").read_text())
    except (OSError, ValueError):
        return "run"
    for name in ("coarse-grain", "ingest", "run"):
        if name in stages:
            return {"run": "ingest", "ingest": "coarse-grain", "coarse-grain": "compare"}[name]
    return "run"


def machine_cores() -> int:
    """The cores this process may run on.

    Returns
    -------
    int
    """
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def layout(cases: int, cores: int, jobs: int | None = None, np_ranks: int | None = None) -> tuple[int, int]:
    """The jobs and ranks per case for ``cases`` pending cases on ``cores``.

    What is given is kept, the rest fills the cores. With neither given, one rank per case and as many cases at a
    time as there are cores (independent cases scale perfectly, MPI ranks of one case do not: 1.8–2.0× on 2 ranks,
    docs/benchmarks.md), and the spare cores as ranks when there are fewer cases than cores.

    Parameters
    ----------
    cases : int
    cores : int
    jobs : int, optional
    np_ranks : int, optional

    Returns
    -------
    jobs : int
    ranks : int
        Ranks per case.

    Raises
    ------
    InvalidParameter
        For ``jobs`` or ``np_ranks`` not an integer ≥ 1, or more than ``cores`` in all (jobs × ranks):
        oversubscribed ranks only slow each other down.
    """
    if jobs is not None:
        check_positive_int("jobs", jobs)
    if np_ranks is not None:
        check_ranks(np_ranks)
    cases = max(1, cases)
    if jobs is None and np_ranks is None:
        jobs = min(cases, cores)
        np_ranks = max(1, cores // jobs)
    elif jobs is None:
        jobs = max(1, min(cases, cores // np_ranks))
    elif np_ranks is None:
        np_ranks = max(1, cores // jobs)
    if jobs * np_ranks > cores:
        raise InvalidParameter("jobs", f"{jobs} x np {np_ranks} = {jobs * np_ranks} ranks",
                               f"at most the machine's {cores} cores in all")
    return jobs, np_ranks


def case_wall_time(directory: Path) -> float | None:
    """The wall time a done case's verify spent in its stages, s.

    Parameters
    ----------
    directory : pathlib.Path

    Returns
    -------
    float or None
        None before report.json exists.
    """
    try:
        stages = json.loads((directory / "report.json").read_text())["stages"]
        return float(sum(v["wall_time_s"] for v in stages.values()))
    except (OSError, ValueError, KeyError, TypeError):
        return None


def run_campaign(campaign: Campaign, campaign_text: str, root, jobs: int | None = None, np_ranks: int | None = None,
                 progress=None) -> dict:
    """Run every case not done yet, ``jobs`` at a time on ``np_ranks`` each.

    :func:`layout` fills the machine's cores with what is not given.

    Parameters
    ----------
    campaign : Campaign
    campaign_text : str
        The campaign file's text, copied into ``root``.
    root : str or path-like
    jobs : int, optional
    np_ranks : int, optional
    progress : callable, optional
        Prints progress (default: to stderr).

    Returns
    -------
    dict
        The final status, with ``layout``, the campaign's ``wall_time_s`` and ``case_time_s``, the sum of the cases'
        own times (run here).

    Raises
    ------
    InvalidParameter
        For a bad layout, before anything is written.
    InputError
        Where ``root`` is in use by another process.
    """
    progress = progress or (lambda text: print(text, file=sys.stderr, flush=True))
    root = Path(root)
    start = time.monotonic()
    layout(len(campaign.cases), machine_cores(), jobs, np_ranks)  # bad input refused before anything is written
    with directory_lock(root):
        todo = prepare_cases(campaign, campaign_text, root)
        jobs, np_ranks = layout(len(todo), machine_cores(), jobs, np_ranks)
        total, done = len(campaign.cases), len(campaign.cases) - len(todo)
        ran = [case.directory for case in todo]
        progress(f"campaign: {len(todo)} case(s) to run, {jobs} at a time on {np_ranks} rank(s) each "
                 f"({machine_cores()} cores)")
        running: dict = {}
        last = 0.0
        while todo or running:
            while todo and len(running) < jobs:
                case = todo.pop(0)
                directory = root / case.directory
                log = open(directory / "verify.log", "w")
                running[case.directory] = (case, log, subprocess.Popen(
                    [sys.executable, "-m", "surfaceflow", "verify", str(directory / "scene.toml"), "-o",
                     str(directory), "--np", str(np_ranks)], stdout=log, stderr=subprocess.STDOUT))
            for key, (case, log, proc) in list(running.items()):
                if proc.poll() is not None:
                    log.close()
                    del running[key]
                    done += 1
                    state = case_state(case, root)
                    progress(f"[{done}/{total}] {case.label}: {state['state']}"
                             + (f" ({state['reason']})" if state["reason"] else ""))
            if running and time.monotonic() - last > 10:
                last = time.monotonic()
                bar = "#" * int(20 * done / total) + "." * (20 - int(20 * done / total))
                stages = ", ".join(f"{c.label}: {_stage_of(root / k)}" for k, (c, _, _) in running.items())
                progress(f"campaign [{bar}] {done}/{total} finished; running {stages}")
            time.sleep(0.5)
        result = status(campaign, root)
        times = [case_wall_time(root / d) for d in ran]
        result.update(layout={"jobs": jobs, "np": np_ranks, "cores": machine_cores()},
                      wall_time_s=time.monotonic() - start, case_time_s=float(sum(t for t in times if t)))
        return result


def prepare_cases(campaign: Campaign, campaign_text: str, root: Path) -> list:
    """Write campaign.toml and each pending or failed case's scene.toml.

    Parameters
    ----------
    campaign : Campaign
    campaign_text : str
    root : pathlib.Path

    Returns
    -------
    list of Case
        Those cases.
    """
    root.mkdir(parents=True, exist_ok=True)
    write_text_atomic(root / CAMPAIGN_FILE, campaign_text)
    todo = [c for c in campaign.cases if case_state(c, root)["state"] in ("pending", "failed")]
    for case in todo:
        (root / case.directory).mkdir(parents=True, exist_ok=True)
        write_text_atomic(root / case.directory / "scene.toml", case.scene.to_toml())
    return todo


def write_slurm(campaign: Campaign, campaign_text: str, root, np_ranks: int = 1, partition: str | None = None,
                time_limit: str | None = None) -> Path | None:
    """A SLURM job-array script: one array task per case not done yet.

    Each runs the verify pipeline on ``np_ranks`` ranks (``mpirun`` inside an allocation of that many tasks).
    Results land in the campaign layout, so ``campaign status`` works unchanged.

    Parameters
    ----------
    campaign : Campaign
    campaign_text : str
    root : str or path-like
    np_ranks : int, optional
    partition : str, optional
    time_limit : str, optional

    Returns
    -------
    pathlib.Path or None
        The script, or None if every case is done.

    Raises
    ------
    InvalidParameter
        For ``np_ranks`` not an integer ≥ 1.
    InputError
        For a malformed ``partition`` or ``time_limit``, or ``root`` in use by another process.
    """
    check_ranks(np_ranks)
    for name, value, pattern in (("partition", partition, r"[A-Za-z0-9_.-]{1,64}"),
                                 ("time_limit", time_limit, r"[0-9:-]{1,16}")):
        if value is not None and not re.fullmatch(pattern, value):
            raise InputError(f"{name}={value!r}: expected {pattern}", field=name)
    root = Path(root).resolve()
    with directory_lock(root):
        todo = prepare_cases(campaign, campaign_text, root)
        if not todo:
            return None
        slurm = root / "slurm"
        slurm.mkdir(exist_ok=True)
        write_text_atomic(slurm / "cases.txt", "".join(f"{c.directory}\n" for c in todo))
        lines = ["#!/bin/bash", f"#SBATCH --job-name=surfaceflow-{campaign.name}"[:80],
                 f"#SBATCH --array=0-{len(todo) - 1}", f"#SBATCH --ntasks={np_ranks}", "#SBATCH --cpus-per-task=1",
                 f"#SBATCH --output={slurm}/task-%a.out"]
        if partition:
            lines.append(f"#SBATCH --partition={partition}")
        if time_limit:
            lines.append(f"#SBATCH --time={time_limit}")
        lines += ["set -euo pipefail",
                  f'case=$(sed -n "$((SLURM_ARRAY_TASK_ID + 1))p" {slurm}/cases.txt)',
                  f'exec {sys.executable} -m surfaceflow verify "{root}/$case/scene.toml" -o "{root}/$case" '
                  f"--np {np_ranks}"]
        write_text_atomic(slurm / "job.sh", "\n".join(lines) + "\n")
        (slurm / "job.sh").chmod(0o755)
    return slurm / "job.sh"


def submit(script: Path) -> str:
    """sbatch the script; return the job id.

    Parameters
    ----------
    script : pathlib.Path

    Returns
    -------
    str

    Raises
    ------
    InputError
        Where sbatch is not installed or refuses the job.
    """
    import shutil
    if shutil.which("sbatch") is None:
        raise InputError("sbatch is not installed (no SLURM here): run the script on the cluster, or "
                         "apt-get install -y slurm-wlm for a local one")
    out = subprocess.run(["sbatch", "--parsable", str(script)], capture_output=True, text=True)
    if out.returncode != 0:
        raise InputError(f"sbatch refused the job: {' '.join(out.stderr.split())[:200]}")
    return out.stdout.strip().split(";")[0]
