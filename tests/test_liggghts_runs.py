"""Real LIGGGHTS runs (never a mock): the smoke scene end to end, on 2 MPI ranks, and failures."""
import dataclasses
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import pytest

from dem_cases import builtin_scene_text, get_scene, scene_from_mapping
from liggghts_inputs.records import RunRecord
from liggghts_inputs.render import render
from liggghts_inputs.run import run_rendered, run_scene
from liggghts_inputs.thermo import thermo_table

pytestmark = pytest.mark.skipif(shutil.which("liggghts") is None,
                                reason="LIGGGHTS is not installed (scripts/setup.sh installs it)")


@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("smoke")
    record = run_scene(get_scene("smoke"), out, np_ranks=1, progress=False)
    return out, record


def test_smoke_scene_runs_end_to_end(smoke_run):
    out, record = smoke_run
    assert record.status == "completed", record.reason
    on_disk = json.loads((out / "run.json").read_text())
    assert on_disk["status"] == "completed" and on_disk["scene_hash"] == get_scene("smoke").scene_hash()
    for name in ("scene.toml", "prepare.in", "flow.in", "pile.restart", "particles.dump", "contacts.dump",
                 "wall_forces.txt", "log.prepare", "log.flow"):
        assert (out / name).stat().st_size > 0, name
    assert on_disk["stages"]["flow"]["atoms"] == 150
    assert on_disk["stages"]["flow"]["steps"] == on_disk["plan"]["flow_steps"]
    assert on_disk["liggghts_version"].startswith("LIGGGHTS-PUBLIC 3.8")
    assert on_disk["atom_steps_per_s"] > 0 and on_disk["wall_time_s"] > 0
    assert on_disk["steady"]["steady"] in (True, False) and on_disk["steady"]["message"]


def test_liggghts_confirms_the_timestep_fraction(smoke_run):
    out, record = smoke_run
    table = thermo_table((out / "log.flow").read_text())
    fraction = get_scene("smoke")["numerics.timestep_fraction"]
    assert table["ts[1]"][-1] == pytest.approx(fraction, rel=1e-3)  # dt / Rayleigh time, LIGGGHTS' own check
    assert 0 < table["ts[2]"][-1] <= fraction


def test_snapshots_have_the_expected_columns_and_count(smoke_run):
    out, record = smoke_run
    text = (out / "particles.dump").read_text()
    headers = re.findall(r"ITEM: ATOMS (.*)", text)
    plan = record.plan
    assert len(headers) == plan["flow_steps"] // plan["snapshot_every"] + 1
    assert headers[0].split()[:5] == ["id", "type", "x", "y", "z"] and "f_force_wall_lo[3]" in headers[0]
    assert all(n == "150" for n in re.findall(r"ITEM: NUMBER OF ATOMS\n(\d+)", text))


def test_two_mpi_ranks(tmp_path):
    if shutil.which("mpirun") is None:
        pytest.skip("mpirun is not installed")
    record = run_scene(get_scene("smoke"), tmp_path, np_ranks=2, progress=False)
    assert record.status == "completed", record.reason
    assert record.np == 2 and record.stages["flow"].command.startswith("mpirun")
    assert record.stages["flow"].atoms == 150
    assert "2 procs" in (tmp_path / "log.flow").read_text()


def test_an_impossible_timestep_is_reported_failed(tmp_path):
    scene = get_scene("smoke")
    rendered = render(scene)
    dt = rendered.plan.timestep["timestep"]
    # forced past validation: 40 times the stable step in the flow input only
    forced = rendered.flow.replace(f"timestep {dt!r}", f"timestep {dt * 40!r}")
    assert forced != rendered.flow
    record = run_rendered(dataclasses.replace(rendered, flow=forced), scene, tmp_path, progress=False)
    assert record.status == "failed"
    assert record.reason.startswith("flow stage:")
    assert json.loads((tmp_path / "run.json").read_text())["status"] == "failed"


def _long_smoke(tmp_path):
    data = tomllib.loads(builtin_scene_text("smoke"))
    data["numerics"]["flow_time"] = 2000.0
    path = tmp_path / "long.toml"
    from dem_cases.scene import dump_toml
    path.write_text(dump_toml(data))
    return path


def descendants(pid: int) -> list[int]:
    """Every process below ``pid`` (only this test's LIGGGHTS is killed, never another run's)."""
    children = [int(c) for c in subprocess.run(["pgrep", "-P", str(pid)], capture_output=True, text=True).stdout.split()]
    return children + [d for c in children for d in descendants(c)]


def test_a_killed_liggghts_is_reported_failed(tmp_path):
    scene_file = _long_smoke(tmp_path)
    out = tmp_path / "run"
    cli = subprocess.Popen([sys.executable, "-m", "surfaceflow", "run", str(scene_file), "-o", str(out), "--quiet"],
                           stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 60
    while not (out / "log.flow").exists() and time.time() < deadline:
        time.sleep(0.2)
    time.sleep(0.5)
    assert json.loads((out / "run.json").read_text())["status"] == "running"
    pids = [pid for pid in descendants(cli.pid) if b"liggghts" in Path(f"/proc/{pid}/cmdline").read_bytes()]
    assert pids
    for pid in pids:
        os.kill(int(pid), signal.SIGKILL)
    _, err = cli.communicate(timeout=60)
    assert cli.returncode == 1
    record = RunRecord.read(out / "run.json")
    assert record.status == "failed" and "killed by signal 9" in record.reason
    assert "run failed" in err


def test_missing_liggghts_is_one_line_with_the_install_command(tmp_path):
    env = dict(os.environ, PATH=str(Path(sys.executable).parent))
    out = subprocess.run([sys.executable, "-m", "surfaceflow", "run", "smoke", "-o", str(tmp_path / "r")],
                         capture_output=True, text=True, env=env)
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "apt-get install -y liggghts" in lines[0]
    assert not (tmp_path / "r").exists()


def test_a_finished_pile_is_reused_when_only_the_flow_changes(tmp_path):
    data = tomllib.loads(builtin_scene_text("smoke"))
    first = run_scene(scene_from_mapping(data), tmp_path, progress=False)
    assert first.status == "completed" and not first.stages["prepare"].reused
    restart_mtime = (tmp_path / "pile.restart").stat().st_mtime_ns
    data["inclination"]["tan_theta"] = 0.7
    second = run_scene(scene_from_mapping(data), tmp_path, progress=False)
    assert second.status == "completed" and second.stages["prepare"].reused is True
    assert (tmp_path / "pile.restart").stat().st_mtime_ns == restart_mtime
    data["numerics"]["settle_time"] = 5.0  # a preparation field: the pile is made anew
    third = run_scene(scene_from_mapping(data), tmp_path, progress=False)
    assert third.status == "completed" and not third.stages["prepare"].reused


def test_a_chunked_run_killed_mid_chunk_resumes_from_its_last_chunk_and_keeps_every_chunk_at_its_cap(tmp_path):
    from analysis.particles.readers import ChainedReader, TextDumpReader
    from dem_cases.scene import dump_toml
    from liggghts_inputs.render import chunk_file

    data = tomllib.loads(builtin_scene_text("smoke"))
    # a target no run reaches: the flow must continue to its cap, in three chunks of 40
    data["numerics"].update(steady_state=True, flow_time=40.0, max_flow_time=120.0, target_stderr=1e-9)
    scene_file = tmp_path / "chunked.toml"
    scene_file.write_text(dump_toml(data))
    out = tmp_path / "run"

    def kill_when(started):  # the session ends mid-chunk: no handler runs
        runner = subprocess.Popen([sys.executable, "-m", "surfaceflow", "run", str(scene_file), "-o", str(out),
                                   "--quiet"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                  start_new_session=True)
        deadline = time.time() + 120
        while not started() and time.time() < deadline:
            time.sleep(0.1)
        os.killpg(runner.pid, signal.SIGKILL)
        runner.wait()

    kill_when(lambda: (out / "log.flow").exists())  # in chunk 1: the pile is kept
    pile = (out / "pile.restart").stat().st_mtime_ns
    assert RunRecord.read(out / "run.json").flow_progress() == "pile prepared, no flow chunk finished"
    killed_log = (out / "log.flow").stat().st_mtime_ns
    log = out / "log.flow"
    kill_when(lambda: log.exists() and log.stat().st_mtime_ns != killed_log)  # chunk 1 again, the pile reused
    assert (out / "pile.restart").stat().st_mtime_ns == pile
    assert RunRecord.read(out / "run.json").flow_progress() == "pile prepared, no flow chunk finished"
    kill_when(lambda: (out / chunk_file("log.flow", 2)).exists())
    first_log = (out / "log.flow").stat().st_mtime_ns
    interrupted = RunRecord.read(out / "run.json")  # what a campaign's status shows beside the case
    assert interrupted.status == "running" and interrupted.flow_progress() == (
        "1 flow chunk(s) finished: t = 40 of at most 120 (d/g)^1/2")
    record = run_scene(scene_from_mapping(data), out, np_ranks=1, progress=False)
    assert (out / "log.flow").stat().st_mtime_ns == first_log  # chunk 1 is not run again
    assert [c.reused for c in record.chunks] == [True, False, False] and record.stages["prepare"].reused
    assert len(record.chunks) == 3 and record.flow_chunks == 3
    assert record.flow_progress() == "3 flow chunk(s) finished: t = 120 of at most 120 (d/g)^1/2"
    chunk = record.plan["flow_steps"]
    assert [c.steps for c in record.chunks] == [chunk] * 3 and record.stages["flow"].steps == 3 * chunk
    assert record.stages["flow"].wall_time_s == pytest.approx(sum(c.wall_time_s for c in record.chunks))
    if record.status == "failed":  # the smoke pile accelerates: not steady at the cap, every output kept
        assert record.reason.startswith("not steady within numerics.max_flow_time=120")
    else:
        assert record.status == "completed" and "above numerics.target_stderr=1e-09" in record.stop_reason
    logs = [thermo_table((out / chunk_file("log.flow", k)).read_text()) for k in (1, 2, 3)]
    for k, log in enumerate(logs):  # the step counter goes on from chunk to chunk
        assert log["Step"][0] == k * chunk and log["Step"][-1] == (k + 1) * chunk
    steps = [s.step for s in ChainedReader(TextDumpReader(out / chunk_file("particles.dump", k)) for k in (1, 2, 3))]
    every = record.plan["snapshot_every"]
    assert len(steps) == 3 * chunk // every + 1 and set(np_diff(steps)) == {every}  # each snapshot once
    for k in (1, 2, 3):
        assert (out / chunk_file("contacts.dump", k)).stat().st_size > 0
        assert (out / chunk_file("wall_forces.txt", k)).stat().st_size > 0
        assert (out / chunk_file("chunk.restart", k)).stat().st_size > 0


def np_diff(values):
    return [b - a for a, b in zip(values, values[1:])]
