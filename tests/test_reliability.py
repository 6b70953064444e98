"""Faults lose nothing and run nothing (issue 8): a kill mid-write, a full disk, two runners on one
directory, planted links, particles lost in LIGGGHTS, and fuzzed scenes and dumps."""
import dataclasses
import os
import shutil
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from synthetic import write_run

from analysis.particles.readers import BinaryDumpReader, TextDumpReader
from dem_cases import builtin_scene_text, get_scene, scene_from_mapping
from dem_cases.scene import SCHEMA, load_scene
from liggghts_inputs.render import render
from liggghts_inputs.run import run_rendered
from surfaceflow.infra.errors import InputError

HAS_LIGGGHTS = shutil.which("liggghts") is not None
DATA = Path(__file__).parent / "data"


def cli(*args, **kw):
    return subprocess.run([sys.executable, "-m", "surfaceflow", *args], capture_output=True, text=True, **kw)


def big_run(tmp_path, frames=60, n=3000):
    rng = np.random.default_rng(0)
    fr = [{"position": rng.uniform(0.5, 9.5, (n, 3)), "velocity": rng.normal(size=(n, 3))} for _ in range(frames)]
    return write_run(tmp_path / "run", fr, (10, 12, 10))


def test_a_killed_ingest_leaves_the_previous_store_intact_and_the_next_one_cleans_up(tmp_path):
    run = big_run(tmp_path)
    target = tmp_path / "particles.h5"
    target.write_bytes(b"previous good store")
    proc = subprocess.Popen([sys.executable, "-m", "surfaceflow", "ingest", str(run), "-o", str(target)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 30
    while not list(tmp_path.glob(".particles.h5.tmp-*")) and time.time() < deadline:
        time.sleep(0.01)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert target.read_bytes() == b"previous good store"
    assert list(tmp_path.glob(".particles.h5.tmp-*"))  # the killed writer's temporary
    again = cli("ingest", str(run), "-o", str(target))
    assert again.returncode == 0, again.stderr
    assert not list(tmp_path.glob(".particles.h5.tmp-*")) and target.read_bytes()[:4] == b"\x89HDF"


@pytest.fixture
def tiny_disk(tmp_path):
    mount = tmp_path / "disk"
    mount.mkdir()
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(mount)], capture_output=True)
    if done.returncode != 0:
        pytest.skip(f"cannot mount a small tmpfs here ({done.stderr.decode().strip()})")
    yield mount
    subprocess.run(["umount", str(mount)], check=False)


def test_a_full_disk_is_a_clear_error_and_leaves_nothing_half_written(tiny_disk):
    result = cli("compare", str(DATA / "frictional_profiles.h5"), "-o", str(tiny_disk / "report"))
    assert result.returncode == 1
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "no space left" in lines[0] and "Traceback" not in result.stderr
    leftovers = [p.name for p in (tiny_disk / "report").iterdir()] if (tiny_disk / "report").exists() else []
    assert not [name for name in leftovers if ".tmp-" in name]  # no temporary taken for a result


def test_planted_links_are_refused(tmp_path):
    outside = tmp_path / "outside.txt"
    outside.write_text("not yours")
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    (run_dir / "particles.dump").symlink_to(outside)
    scene = get_scene("smoke")
    with pytest.raises(InputError, match="symbolic link"):
        run_rendered(render(scene), scene, run_dir, progress=False)
    assert outside.read_text() == "not yours"


@pytest.mark.skipif(not HAS_LIGGGHTS, reason="LIGGGHTS is not installed")
def test_a_second_runner_on_the_same_directory_is_refused(tmp_path):
    data = tomllib.loads(builtin_scene_text("smoke"))
    data["numerics"]["flow_time"] = 2000.0
    scene_file = tmp_path / "long.toml"
    from dem_cases.scene import dump_toml
    scene_file.write_text(dump_toml(data))
    out = tmp_path / "run"
    first = subprocess.Popen([sys.executable, "-m", "surfaceflow", "run", str(scene_file), "-o", str(out), "--quiet"],
                             stderr=subprocess.DEVNULL, stdout=subprocess.DEVNULL, start_new_session=True)
    try:
        deadline = time.time() + 30
        while not (out / "run.json").exists() and time.time() < deadline:
            time.sleep(0.1)
        second = cli("run", "smoke", "-o", str(out))
        assert second.returncode == 2
        assert "in use by another surfaceflow process" in second.stderr and len(second.stderr.strip().splitlines()) == 1
    finally:
        os.killpg(first.pid, signal.SIGKILL)
        first.wait()


@pytest.mark.skipif(not HAS_LIGGGHTS, reason="LIGGGHTS is not installed")
def test_lost_particles_make_the_run_failed(tmp_path):
    data = tomllib.loads(builtin_scene_text("smoke"))
    data["outputs"]["wall_forces"] = False
    scene = scene_from_mapping(data)
    rendered = render(scene)
    # forced past validation: no upper sidewall, so particles leave through the fixed z boundary
    flow = "".join(line + "\n" for line in rendered.flow.splitlines() if not line.startswith("fix wall_hi"))
    assert flow != rendered.flow
    record = run_rendered(dataclasses.replace(rendered, flow=flow), scene, tmp_path, progress=False)
    assert record.status == "failed"
    assert "Lost atoms" in record.reason or "lost" in record.reason.lower(), record.reason
    result = cli("ingest", str(tmp_path), "-o", str(tmp_path / "p.h5"))
    assert result.returncode == 2 and "'failed'" in result.stderr and not (tmp_path / "p.h5").exists()


# -- fuzzing ------------------------------------------------------------------------------------------
scalars = st.one_of(st.none(), st.booleans(), st.integers(-10 ** 6, 10 ** 6), st.floats(allow_nan=True),
                    st.text(max_size=12))
tables = st.dictionaries(st.text(max_size=16), scalars, max_size=6)
SMOKE = tomllib.loads(builtin_scene_text("smoke"))


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.dictionaries(st.sampled_from([*SMOKE, "extra", "name"]), st.one_of(tables, scalars), max_size=8))
def test_random_scene_mappings_give_a_scene_or_a_one_line_input_error(data):
    data = {k: (v if v is not None else {}) for k, v in data.items()}
    try:
        scene_from_mapping(data)
    except InputError as exc:
        assert "\n" not in str(exc) and str(exc)


@settings(max_examples=300, deadline=None)
@given(st.sampled_from(sorted(f"{s}.{k}" for s, t in SMOKE.items() if isinstance(t, dict) for k in t)), scalars)
def test_one_mutated_field_of_a_valid_scene(dotted, value):
    section, key = dotted.split(".")
    data = tomllib.loads(builtin_scene_text("smoke"))
    if value is None:
        del data[section][key]
    else:
        data[section][key] = value
    try:
        scene = scene_from_mapping(data)
    except InputError as exc:
        assert "\n" not in str(exc) and any(f"{s}." in str(exc) or f"{s}:" in str(exc) for s in SCHEMA), str(exc)
        return
    text = render(scene)
    for line in (text.prepare + text.flow).splitlines():
        assert not line.startswith(("shell", "include", "print", "python", "variable a")), line


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.binary(min_size=1, max_size=40), st.integers(0, 10 ** 6))
def test_mutated_scene_files_never_crash(tmp_path_factory, junk, where):
    text = builtin_scene_text("smoke").encode()
    where %= len(text)
    path = tmp_path_factory.mktemp("fuzz") / "scene.toml"
    path.write_bytes(text[:where] + junk + text[where:])
    try:
        load_scene(path)
    except InputError as exc:
        assert "\n" not in str(exc)


@pytest.fixture(scope="module")
def dump_bytes(tmp_path_factory):
    rng = np.random.default_rng(2)
    frames = [{"position": rng.uniform(0.5, 3.5, (12, 3)), "velocity": rng.normal(size=(12, 3))} for _ in range(4)]
    run = write_run(tmp_path_factory.mktemp("dump") / "run", frames, (4, 6, 4))
    return (run / "particles.dump").read_bytes()


def _valid(snapshots, n=12):
    for snap in snapshots:
        assert len(snap.columns) == len(snap.data) and all(len(v) == len(snap) for v in snap.data.values())
        assert all(np.all(np.isfinite(v)) for v in snap.data.values())


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.lists(st.tuples(st.integers(0, 10 ** 6), st.binary(max_size=8), st.integers(0, 8)), min_size=1, max_size=4))
def test_mutated_text_dumps_never_crash_and_never_yield_unreadable_data(tmp_path_factory, dump_bytes, edits):
    data = bytearray(dump_bytes)
    for where, junk, cut in edits:
        where %= len(data) + 1
        data[where:where + cut] = junk
    path = tmp_path_factory.mktemp("fuzz") / "particles.dump"
    path.write_bytes(bytes(data))
    reader = TextDumpReader(path)
    _valid(list(reader))


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.integers(0, 10 ** 6), st.binary(max_size=16))
def test_mutated_binary_dumps_never_crash(tmp_path_factory, where, junk):
    rng = np.random.default_rng(3)
    import struct
    columns = ("id", "x", "y")
    blob = b""
    for step in range(3):
        table = rng.normal(size=(5, 3))
        blob += struct.pack("<qqi6i", step, 5, 0, 0, 0, 1, 3, 1, 1) + np.zeros(6).tobytes()
        blob += struct.pack("<ii", 3, 1) + struct.pack("<i", 15) + table.tobytes()
    where %= len(blob) + 1
    path = tmp_path_factory.mktemp("fuzz") / "particles.bin"
    path.write_bytes(blob[:where] + junk + blob[where + len(junk):])
    _valid(list(BinaryDumpReader(path, columns)))


@pytest.mark.parametrize("stage", ["coarse-grain", "compare"])
def test_a_kill_during_coarse_graining_or_report_writing_keeps_the_previous_results(tmp_path, stage):
    run = big_run(tmp_path, frames=40)
    store = tmp_path / "particles.h5"
    assert cli("ingest", str(run), "-o", str(store)).returncode == 0
    target = tmp_path / ("profiles.h5" if stage == "coarse-grain" else "report")
    args = ([str(store), "-o", str(target)] if stage == "coarse-grain"
            else [str(DATA / "frictional_profiles.h5"), "-o", str(target)])
    assert cli(stage, *args).returncode == 0
    before = {p.name: p.read_bytes() for p in ([target] if target.is_file() else sorted(target.iterdir()))}
    for delay in (0.2, 0.6, 1.0):  # kill at several moments: whatever was being written, nothing old is damaged
        proc = subprocess.Popen([sys.executable, "-m", "surfaceflow", stage, *args],
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        time.sleep(delay)
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        now = [target] if target.is_file() else sorted(p for p in target.iterdir() if ".tmp-" not in p.name)
        for p in now:
            assert p.read_bytes() == before[p.name] or proc.returncode == 0
    again = cli(stage, *args)
    assert again.returncode == 0
    leftovers = tmp_path.glob(".*.tmp-*") if target.is_file() else target.glob(".*.tmp-*")
    assert not list(leftovers)
