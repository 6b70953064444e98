"""Run a rendered scene in LIGGGHTS for real and record what happened in ``run.json``.

Layout of a run directory: ``scene.toml`` (the resolved scene), ``prepare.in`` and ``flow.in``,
``log.prepare``/``log.flow`` and ``screen.prepare``/``screen.flow`` (LIGGGHTS' own output),
``pile.restart``, the outputs the scene asked for (``particles.dump`` or ``.bin``, ``contacts.dump``,
``wall_forces.txt``) and ``run.json``.

``run.json`` says ``running`` while LIGGGHTS runs and ``completed`` or ``failed`` (with ``reason``)
at the end; it is written atomically, so nothing downstream ever sees a half file or takes an
unfinished run for a finished one. The preparation always runs on one rank, so that the pile (whose
insertion depends on the rank count) is the same whatever ``--np`` the flow stage uses.
"""
from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from dem_cases.scene import NAME_PATTERN, Scene
from dem_cases.states import StateRecord, load_state, restart_bytes, save_state
from surfaceflow.infra.errors import InputError, check_positive_int
from surfaceflow.infra.files import atomic_path, directory_lock, refuse_links, write_text_atomic

from .records import RunRecord, StageRecord, SteadyState
from .render import RenderedRun, chunk_file, render, render_flow
from .steady import chunk_decision, steady_state, steady_window
from .thermo import failure_reason, join_on_step, liggghts_version, thermo_table

INSTALL_HINT = "install it with: apt-get update && apt-get install -y liggghts"
RUN_FILE = "run.json"


def liggghts_command(np_ranks: int, input_file: str, log_file: str) -> list[str]:
    """The command line of one LIGGGHTS stage: serial, or ``mpirun`` for more than one rank.

    Parameters
    ----------
    np_ranks : int
    input_file : str
    log_file : str

    Returns
    -------
    list of str

    Raises
    ------
    InputError
        Where LIGGGHTS, or for more than one rank mpirun, is not installed.
    """
    if shutil.which("liggghts") is None:
        raise InputError(f"LIGGGHTS is not installed (no 'liggghts' on PATH): {INSTALL_HINT}")
    command = ["liggghts", "-in", input_file, "-log", log_file]
    if np_ranks == 1:
        return command
    if shutil.which("mpirun") is None:
        raise InputError(f"np_ranks={np_ranks} needs mpirun, which is not installed: {INSTALL_HINT}", field="np_ranks")
    root = ["--allow-run-as-root"] if os.geteuid() == 0 else []
    return ["mpirun", *root, "-np", str(np_ranks), *command]


def write_inputs(rendered: RenderedRun, scene: Scene, out_dir: Path) -> None:
    """Write ``scene.toml`` and the rendered inputs into ``out_dir`` (created if missing), atomically.

    Parameters
    ----------
    rendered : RenderedRun
    scene : Scene
    out_dir : pathlib.Path
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out_dir / "scene.toml", scene.to_toml())
    if rendered.prepare is not None:
        write_text_atomic(out_dir / rendered.plan.files["prepare_input"], rendered.prepare)
    write_text_atomic(out_dir / rendered.plan.files["flow_input"], rendered.flow)


class _Progress:
    """A progress line on stderr: simulated time of a stage and the ETA from the thermo output (a chunk
    that continues a run at ``first_step`` counts its own steps' rate)."""

    def __init__(self, stage: str, total_steps: int, steps_per_unit: float, enabled: bool, first_step: int = 0):
        self.stage, self.total, self.per_unit, self.enabled = stage, total_steps, steps_per_unit, enabled
        self.first = first_step
        self.start = time.monotonic()
        self.tty = sys.stderr.isatty()
        self.last_print = -1.0

    def update(self, step: int | None, final: bool = False) -> None:
        if not self.enabled or step is None:
            return
        span = max(self.total - self.first, 1)  # a chunk counts from its own first step
        done = min(1.0, max(step - self.first, 0) / span)
        elapsed = time.monotonic() - self.start
        if final and self.last_print >= 1.0:
            return  # already shown complete
        if not (final or self.tty or done - self.last_print >= 0.1):
            return  # without a terminal, one line per tenth of the stage
        self.last_print = done
        # no ETA before the first step is done (shown as "-", not nan)
        ran = max(step, 0) - self.first
        eta = f"{elapsed * max(self.total - step, 0) / ran:6.1f} s" if ran > 0 else "     - s"
        bar = "#" * int(24 * done) + "." * (24 - int(24 * done))
        text = (f"{self.stage:>8} [{bar}] {100 * done:5.1f}%  t = {max(step - self.first, 0) / self.per_unit:8.1f} / "
                f"{span / self.per_unit:.1f} (d/g)^1/2  elapsed {elapsed:6.1f} s  ETA {eta}")
        sys.stderr.write(("\r" + text + ("\n" if final else "")) if self.tty else text + "\n")
        sys.stderr.flush()


def _run_stage(command: list[str], cwd: Path, log_name: str, screen_name: str, progress: _Progress) -> dict:
    """Run one LIGGGHTS stage to its end, watching the log for progress."""
    log_path = cwd / log_name
    log_path.unlink(missing_ok=True)
    started = time.monotonic()
    with open(cwd / screen_name, "w") as screen:
        proc = subprocess.Popen(command, cwd=cwd, stdout=screen, stderr=subprocess.STDOUT)
        try:
            while proc.poll() is None:
                time.sleep(0.25)
                if log_path.exists():
                    progress.update(_last_thermo_step(log_path))
        except BaseException:
            proc.terminate()
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
            raise
    log = log_path.read_text(errors="replace") if log_path.exists() else ""
    screen_text = (cwd / screen_name).read_text(errors="replace")
    table = thermo_table(log)
    progress.update(int(table["Step"][-1]) if table else None, final=True)
    reason = failure_reason(log) or failure_reason(screen_text)
    if proc.returncode < 0:
        reason = f"killed by signal {-proc.returncode}" + (f" ({reason})" if reason else "")
    elif proc.returncode != 0 and reason is None:
        reason = f"LIGGGHTS exited with status {proc.returncode}"
    return {"command": command, "returncode": proc.returncode, "wall_time_s": time.monotonic() - started,
            "reason": reason, "thermo": table, "version": liggghts_version(log) or liggghts_version(screen_text)}


def _last_thermo_step(log_path: Path) -> int | None:
    # Read only the tail: the log of a long run is large.
    with open(log_path, "rb") as fh:
        fh.seek(0, os.SEEK_END)
        fh.seek(max(0, fh.tell() - 4096))
        lines = fh.read().decode(errors="replace").splitlines()
    for line in reversed(lines):
        words = line.split()
        if words and words[0].isdigit():
            return int(words[0])
    return None


def sha256_text(text: str) -> str:
    """The SHA-256 of a text, hex: the fingerprint of an input file.

    Parameters
    ----------
    text : str

    Returns
    -------
    str
    """
    return hashlib.sha256(text.encode()).hexdigest()


def _earlier_record(out_dir: Path) -> RunRecord | None:
    """The ``run.json`` an earlier (perhaps interrupted) run left in ``out_dir``, None where there is none."""
    try:
        return RunRecord.read(out_dir / RUN_FILE)
    except InputError:
        return None


def _reusable_preparation(earlier: RunRecord | None, out_dir: Path, rendered: RenderedRun) -> StageRecord | None:
    """The prepare-stage record of an earlier run in ``out_dir`` if its pile can be reused: it
    completed, from an identical ``prepare.in``, and ``pile.restart`` is still there."""
    if rendered.prepare is None or earlier is None or "prepare" not in earlier.stages:
        return None
    stage = earlier.stages["prepare"]
    if (stage.status == "completed" and stage.input_sha256 == sha256_text(rendered.prepare)
            and (out_dir / rendered.plan.files["restart"]).is_file()):
        return stage.replace(reused=True)
    return None


def _chunk_steps(plan, done: int) -> int:
    """The steps of the flow chunk that starts after ``done`` steps: a flow_time, or what is left of the cap."""
    return min(plan.flow_steps, plan.max_flow_steps - done)


def _reusable_chunks(earlier: RunRecord | None, out_dir: Path, rendered: RenderedRun,
                     scene: Scene) -> tuple[list[StageRecord], dict]:
    """The flow chunks an earlier, interrupted run of the same inputs completed, which this run continues
    (numerics.max_flow_time): chunk k is reused while it completed from the input this run would render for it,
    its log holds every step, and the last one's restart file is there. Returns the chunks' records (marked
    reused) and their joined thermo table; none where nothing can be reused."""
    plan = rendered.plan
    if plan.max_flow_steps is None or earlier is None:
        return [], {}
    reused, tables, done = [], [], 0
    for k, chunk in enumerate(earlier.chunks, start=1):
        expected = _chunk_steps(plan, done)
        text = rendered.flow if k == 1 else render_flow(scene, plan, k, expected)
        log = out_dir / chunk_file(plan.files["flow_log"], k)
        if (chunk.status != "completed" or chunk.input_sha256 != sha256_text(text) or chunk.steps != expected
                or not log.is_file()):
            break
        table = thermo_table(log.read_text(errors="replace"))
        if _check_thermo(table, plan, done + expected) is not None:
            break
        done += expected
        reused.append(chunk.replace(reused=True))
        tables.append(table)
    while reused and not (out_dir / chunk_file(plan.files["chunk_restart"], len(reused))).is_file():
        reused.pop()
        tables.pop()
    return reused, (join_on_step(tables) if tables else {})


def run_scene(scene: Scene, out_dir, np_ranks: int = 1, progress: bool = True) -> RunRecord:
    """Render ``scene`` into ``out_dir``, run both stages in LIGGGHTS, write and return ``run.json``.

    Parameters
    ----------
    scene : Scene
    out_dir : str or path-like
    np_ranks : int, optional
    progress : bool, optional

    Returns
    -------
    RunRecord

    Raises
    ------
    InvalidParameter
        For ``np_ranks`` not an integer ≥ 1.
    InputError
        As :func:`run_rendered`.
    """
    return run_rendered(render(scene), scene, out_dir, np_ranks, progress)


def check_ranks(np_ranks) -> int:
    """Validate the number of MPI ranks.

    Parameters
    ----------
    np_ranks : object

    Returns
    -------
    int

    Raises
    ------
    InvalidParameter
        Unless it is an integer ≥ 1.
    """
    return check_positive_int("np_ranks", np_ranks)


def run_rendered(rendered: RenderedRun, scene: Scene, out_dir, np_ranks: int = 1, progress: bool = True) -> RunRecord:
    """Run already rendered inputs of ``scene`` (see :func:`run_scene`); one runner per directory.

    Parameters
    ----------
    rendered : RenderedRun
    scene : Scene
    out_dir : str or path-like
    np_ranks : int, optional
    progress : bool, optional

    Returns
    -------
    RunRecord

    Raises
    ------
    InvalidParameter
        For ``np_ranks`` not an integer ≥ 1.
    InputError
        Before anything is created, where LIGGGHTS or mpirun is missing; where the directory is in use.
    """
    check_ranks(np_ranks)
    plan = rendered.plan
    # before anything is created: a missing LIGGGHTS or mpirun is a one-line error
    commands = {"flow": liggghts_command(np_ranks, plan.files["flow_input"], plan.files["flow_log"])}
    if rendered.prepare is not None:
        commands["prepare"] = liggghts_command(1, plan.files["prepare_input"], plan.files["prepare_log"])
    with directory_lock(out_dir):
        return _run_locked(rendered, scene, Path(out_dir), np_ranks, commands, progress)


#: Every file a run writes besides those the plan names.
RUN_FILES = ("scene.toml", RUN_FILE, "screen.prepare", "screen.flow")


def _run_locked(rendered: RenderedRun, scene: Scene, out_dir: Path, np_ranks: int, commands: dict,
                progress: bool) -> RunRecord:
    refuse_links(out_dir, [*RUN_FILES, *rendered.plan.files.values()])
    plan = rendered.plan
    earlier = _earlier_record(out_dir)  # before run.json is rewritten below
    previous = _reusable_preparation(earlier, out_dir, rendered)
    if plan.initial_state is not None:
        previous = _stored_state(out_dir, plan)
    resumed, resumed_thermo = _reusable_chunks(earlier, out_dir, rendered, scene) if previous else ([], {})
    write_inputs(rendered, scene, out_dir)
    record = RunRecord(status="running", reason=None, scene_name=scene.name, scene_hash=plan.scene_hash,
                       scene=scene.as_dict(), plan=plan.as_dict(), np=np_ranks,
                       liggghts_version=earlier.liggghts_version if resumed else None,
                       started=time.strftime("%Y-%m-%dT%H:%M:%S%z"))
    record.write(out_dir / RUN_FILE)
    per_unit = plan.time_unit_steps
    stages: dict[str, StageRecord] = {}
    try:
        for stage, total, log_name in (("prepare", plan.settle_steps + 1, plan.files.get("prepare_log")),
                                       ("flow", plan.flow_steps, plan.files["flow_log"])):
            if stage == "prepare" and previous is not None:
                stages["prepare"] = previous
                record.replace(stages=stages).write(out_dir / RUN_FILE)  # killed in chunk 1, the pile is still known
                continue
            if stage == "flow" and resumed:  # an interrupted run of the same inputs: continue its chunks
                record = _continue_in_chunks(rendered, scene, out_dir, np_ranks, record, stages, resumed,
                                             resumed_thermo, progress)
                break
            result = _run_stage(commands[stage], out_dir, log_name, f"screen.{stage}",
                                _Progress(stage, total, per_unit, progress))
            record = record.replace(liggghts_version=record.liggghts_version or result["version"])
            reason = result["reason"] or _check_stage(result, plan, stage)
            stages[stage] = _stage_record(result, "failed" if reason else "completed",
                                          sha256_text(rendered.prepare if stage == "prepare" else rendered.flow))
            if reason:
                record = record.replace(status="failed", reason=f"{stage} stage: {reason}")
                break
            if stage == "prepare":  # a run interrupted from here on keeps its pile
                record.replace(stages=stages).write(out_dir / RUN_FILE)
        else:
            record = record.replace(status="completed")
            if plan.max_flow_steps is None:
                record = record.replace(steady=_steady_state(result["thermo"], per_unit,
                                                             scene["numerics.steady_tolerance"]))
            else:  # the chunks' decision carries the steady state
                record = _continue_in_chunks(rendered, scene, out_dir, np_ranks, record, stages, [stages["flow"]],
                                             result["thermo"], progress)
    except BaseException as exc:  # interrupted (Ctrl-C, SIGTERM): never leave "running" behind
        record = record.replace(status="failed", reason=f"interrupted ({exc.__class__.__name__})")
        raise
    finally:
        flow = stages.get("flow")
        record = record.replace(stages=stages, wall_time_s=sum(s.wall_time_s for s in stages.values()),
                                atom_steps_per_s=flow.atom_steps_per_s if flow else None)
        record.write(out_dir / RUN_FILE)
    return record


def _continue_in_chunks(rendered: RenderedRun, scene: Scene, out_dir: Path, np_ranks: int, record: RunRecord,
                        stages: dict, chunks: list[StageRecord], thermo: dict, progress: bool) -> RunRecord:
    """numerics.max_flow_time: continue the flow after ``chunks`` (their joined ``thermo``) in chunks of flow_time
    (restart files) as :func:`liggghts_inputs.steady.chunk_decision` decides; ``stages["flow"]`` becomes the sum of
    the chunks, and ``run.json`` is written after each, so that an interrupted run resumes from its last chunk."""
    plan = rendered.plan
    per_unit = plan.time_unit_steps
    chunks, done = list(chunks), sum(c.steps for c in chunks)
    record = record.replace(status="completed")
    while True:
        decision = chunk_decision(*_thermo_series(thermo, per_unit), scene["numerics.steady_tolerance"],
                                  plan.target_stderr, done / per_unit,
                                  plan.max_flow_steps / per_unit, plan.thermo_every / per_unit, len(chunks),
                                  steady_window(scene))
        stages["flow"] = _sum_chunks(chunks)
        record = record.replace(steady=decision.steady, chunks=list(chunks), stop_reason=decision.reason)
        if decision.action == "fail":
            return record.replace(status="failed", reason=decision.reason)
        if decision.action == "stop":
            return record
        record.replace(status="running", stages=stages).write(out_dir / RUN_FILE)
        chunk, steps = len(chunks) + 1, _chunk_steps(plan, done)
        name, log = chunk_file(plan.files["flow_input"], chunk), chunk_file(plan.files["flow_log"], chunk)
        text = render_flow(scene, plan, chunk, steps)
        write_text_atomic(out_dir / name, text)
        result = _run_stage(liggghts_command(np_ranks, name, log), out_dir, log, f"screen.flow.{chunk}",
                            _Progress(f"flow {chunk}", done + steps, per_unit, progress, done))
        table = result["thermo"]
        reason = result["reason"] or _check_thermo(table, plan, done + steps)
        chunks.append(_stage_record(result, "failed" if reason else "completed", sha256_text(text)))
        if reason:
            stages["flow"] = _sum_chunks(chunks)
            return record.replace(status="failed", reason=f"flow chunk {chunk}: {reason}", chunks=list(chunks))
        done += steps
        thermo = join_on_step([thermo, table])


def _sum_chunks(chunks: list[StageRecord]) -> StageRecord:
    """The flow stage as a whole: the first chunk's command, the sums of wall time and steps."""
    wall, steps = sum(c.wall_time_s for c in chunks), sum(c.steps for c in chunks)
    atoms = chunks[-1].atoms
    status = "failed" if any(c.status == "failed" for c in chunks) else "completed"
    return chunks[0].replace(wall_time_s=wall, steps=steps, status=status,
                             atom_steps_per_s=(atoms or 0) * steps / wall if wall > 0 else None)


def _stored_state(out_dir: Path, plan) -> StageRecord:
    """The preparation of a run that starts from a stored state: its restart copied to the pile file."""
    state = load_state(plan.initial_state)
    if state.particles != plan.pile.particles:
        raise InputError(f"numerics.initial_state={state.name!r}: the stored state has {state.particles} particles, "
                         f"the scene {plan.pile.particles}", field="initial_state")
    with atomic_path(out_dir / plan.files["restart"]) as tmp:
        tmp.write_bytes(restart_bytes(state))
    return StageRecord(command=f"stored state {state.name} ({state.restart})", returncode=0, wall_time_s=0.0,
                       atoms=state.particles, steps=0, atom_steps_per_s=None, status="completed",
                       input_sha256=state.sha256, reused=True)


def _stage_record(result: dict, status: str, input_sha256: str | None) -> StageRecord:
    table = result["thermo"]
    atoms = int(table["Atoms"][-1]) if table else None
    steps = int(table["Step"][-1] - table["Step"][0]) if table else 0
    wall = result["wall_time_s"]
    return StageRecord(command=" ".join(result["command"]), returncode=result["returncode"], wall_time_s=wall,
                       atoms=atoms, steps=steps, atom_steps_per_s=(atoms or 0) * steps / wall if wall > 0 else None,
                       status=status, input_sha256=input_sha256)


def _check_stage(result: dict, plan, stage: str) -> str | None:
    """Failures LIGGGHTS does not report itself: missing particles, an unfinished stage."""
    return _check_thermo(result["thermo"], plan, plan.settle_steps + 1 if stage == "prepare" else plan.flow_steps)


def _check_thermo(table: dict, plan, last_step: int) -> str | None:
    """No thermo, particles missing, or a last step other than ``last_step``: the reason, else None."""
    if not table:
        return "no thermo output in the log"
    atoms = int(table["Atoms"][-1])
    if atoms != plan.pile.particles:
        return f"{atoms} particles in the box, {plan.pile.particles} expected"
    if int(table["Step"][-1]) != last_step:
        return f"stopped at step {int(table['Step'][-1])} of {last_step}"
    return None


#: the thermo observables of the run's steady-state test: name → thermo column (LIGGGHTS heads v_vx "vx")
THERMO_OBSERVABLES = {"kinetic_energy": "KinEng", "mean_velocity": "vx"}


def _thermo_series(table: dict, steps_per_unit: float) -> tuple[np.ndarray, dict]:
    """(time in (d/g)^½, {observable: series}) of the steady-state test from a thermo table."""
    return table["Step"] / steps_per_unit, {name: table[column] for name, column in THERMO_OBSERVABLES.items()}


def _steady_state(table: dict, steps_per_unit: float, tolerance: float) -> SteadyState:
    """The trend test of the flow stage's thermo: total kinetic energy and the mean downslope velocity
    of the flowing particles."""
    return steady_state(*_thermo_series(table, steps_per_unit), tolerance=tolerance)


def save_final_state(run_dir, name: str, directory) -> list[str]:
    """Store the flowing pile a completed run saved as the initial state ``name`` in ``directory``.

    The pile is the one ``outputs.final_state`` saved; the state is stored as :mod:`dem_cases.states` does, its
    history continuing the run's own initial state's.

    Parameters
    ----------
    run_dir : str or path-like
    name : str
    directory : str or path-like

    Returns
    -------
    list of str
        The names written.

    Raises
    ------
    InputError
        For a bad name, a run not completed, or a scene that did not save its final state.
    """
    if not isinstance(name, str) or not NAME_PATTERN.match(name):
        raise InputError(f"name={name!r}: expected a name of letters, digits, '-' and '_' (at most 64)", field="name")
    run_dir = Path(run_dir)
    record = RunRecord.read(run_dir / RUN_FILE)
    if not record.completed:
        raise InputError(f"{run_dir}: the run is {record.status!r}, not 'completed'; no state to store")
    if "final_state" not in record.plan["files"]:
        raise InputError(f"{run_dir}: the scene did not save its final state (outputs.final_state=false)")
    restart = (run_dir / record.plan["files"]["final_state"]).read_bytes()
    origin = record.plan.get("initial_state")
    history = list(load_state(origin).history) if origin else []
    history.append({"scene_hash": record.scene_hash, "youngs_modulus": record.scene["material"]["youngs_modulus"],
                    "flow_time": record.scene["numerics"]["flow_time"], "initial_state": origin})
    state = StateRecord(name=name, scene=record.scene, particles=record.particles,
                        flow_time=float(sum(h["flow_time"] for h in history)), history=history,
                        restart=f"{name}.restart.gz", sha256=hashlib.sha256(restart).hexdigest(),
                        liggghts_version=record.liggghts_version,
                        steady=record.steady.to_dict() if record.steady else None)
    return save_state(state, restart, directory)
