"""Readers and the H5MD particle store: layout, atomic writes, faults reported with earlier snapshots kept."""
import json

import h5py
import numpy as np
import pytest
from synthetic import UNITS, write_run

from analysis.particles.readers import TextDumpReader
from analysis.particles.store import LAYOUT_VERSION, ParticleStore, ingest_run
from liggghts_inputs.records import RunRecord
from surfaceflow.infra.errors import InputError


def small_run(tmp_path, n_frames=3, **kw):
    rng = np.random.default_rng(1)
    frames = []
    for _ in range(n_frames):
        pos = rng.uniform(0.5, 3.5, (20, 3))
        frames.append({"position": pos, "velocity": rng.normal(size=(20, 3))})
    return write_run(tmp_path / "run", frames, (4, 6, 4), **kw), frames


def test_h5md_layout(tmp_path):
    run, frames = small_run(tmp_path)
    report = ingest_run(run, tmp_path / "p.h5")
    assert report.frames == 3 and report.particles == 20 and report.problems == []
    with h5py.File(tmp_path / "p.h5") as h5:
        assert list(h5["h5md"].attrs["version"]) == [1, 1]
        assert h5["h5md/creator"].attrs["name"] == "surfaceflow" and "name" in h5["h5md/author"].attrs
        part = h5["particles/all"]
        for name in ("position", "velocity", "angular_velocity", "force", "radius", "id", "species"):
            assert set(part[name]) == {"step", "time", "value"}, name
        assert part["position/value"].shape == (3, 20, 3)
        assert part["position/value"].attrs["unit"] == "m" and part["velocity/value"].attrs["unit"] == "m s-1"
        assert part["position/step"] == part["velocity/step"]  # one shared (hard-linked) step dataset
        assert part["position/time"].attrs["unit"] == "s"
        assert part["position/value"].chunks == (1, 20, 3) and part["position/value"].compression == "lzf"
        assert [b.decode() if isinstance(b, bytes) else b for b in part["box"].attrs["boundary"]] == \
            ["periodic", "none", "none"]
        np.testing.assert_allclose(part["position/value"][1], UNITS.to_si("length", frames[1]["position"]), rtol=1e-9)
        params = h5["parameters/surfaceflow"].attrs
        assert params["layout_version"] == LAYOUT_VERSION and "[material]" in params["scene_toml"]
        assert json.loads(params["run_json"])["status"] == "completed" and params["liggghts_version"] == "synthetic"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["p.h5", "run"]  # no temporary left behind


def test_failed_runs_are_not_ingested(tmp_path):
    run, _ = small_run(tmp_path)
    record = RunRecord.read(run / "run.json")
    record.replace(status="failed", reason="flow stage: lost particles").write(run / "run.json")
    (tmp_path / "p.h5").write_bytes(b"previous")
    with pytest.raises(InputError, match="'failed'.*lost particles"):
        ingest_run(run, tmp_path / "p.h5")
    assert (tmp_path / "p.h5").read_bytes() == b"previous"


def _cut(path, fraction):
    data = path.read_bytes()
    path.write_bytes(data[: int(len(data) * fraction)])


def _garble_last_row(path):
    text = path.read_text().rstrip("\n").rsplit("\n", 1)[0]
    path.write_text(text + "\n1 2 x3 4 \n")


@pytest.mark.parametrize("damage, message", [
    (lambda p: _cut(p, 0.9), "last snapshot skipped: cut short"),
    (_garble_last_row, "last snapshot skipped"),
])
def test_truncated_or_garbled_last_snapshot_is_reported_and_earlier_kept(tmp_path, damage, message):
    run, _ = small_run(tmp_path, n_frames=4)
    damage(run / "particles.dump")
    report = ingest_run(run, tmp_path / "p.h5")
    assert report.frames == 3
    assert any(message in p for p in report.problems), report.problems
    with ParticleStore(tmp_path / "p.h5") as store:
        assert store.time.size == 3


def test_nan_and_missing_columns_are_reported(tmp_path):
    run, _ = small_run(tmp_path, n_frames=3)
    text = (run / "particles.dump").read_text()
    blocks = text.split("ITEM: TIMESTEP\n")
    lines = blocks[2].split("\n")
    lines[10] = " ".join(["nan"] + lines[10].split()[1:]) + " "  # a NaN in snapshot 2
    blocks[2] = "\n".join(lines)
    lines = blocks[3].split("\n")
    lines[12] = " ".join(lines[12].split()[:-2]) + " "  # a row with missing columns in snapshot 3
    blocks[3] = "\n".join(lines)
    (run / "particles.dump").write_text("ITEM: TIMESTEP\n".join(blocks))
    reader = TextDumpReader(run / "particles.dump")
    assert [s.step for s in reader] == [0]
    assert "snapshot 2 skipped: non-finite values in column id" in reader.problems[0]
    assert "last snapshot skipped" in reader.problems[1]


def test_stores_that_are_not_ours_or_from_the_future_are_refused(tmp_path):
    (tmp_path / "x.h5").write_bytes(b"not hdf5 at all")
    with pytest.raises(InputError, match="not an HDF5 file"):
        ParticleStore(tmp_path / "x.h5")
    with h5py.File(tmp_path / "other.h5", "w") as h5:
        h5.create_group("h5md")
    with pytest.raises(InputError, match="not a surfaceflow particle store"):
        ParticleStore(tmp_path / "other.h5")
    run, _ = small_run(tmp_path)
    ingest_run(run, tmp_path / "p.h5")
    with h5py.File(tmp_path / "p.h5", "a") as h5:
        h5["parameters/surfaceflow"].attrs["layout_version"] = LAYOUT_VERSION + 1
    with pytest.raises(InputError, match="newer than this surfaceflow reads"):
        ParticleStore(tmp_path / "p.h5")


def test_profile_files_that_are_not_ours_are_refused(tmp_path):
    from analysis.profiles.profile_file import read_profiles
    (tmp_path / "x.h5").write_text("text")
    with pytest.raises(InputError, match="not an HDF5 file"):
        read_profiles(tmp_path / "x.h5")
    with h5py.File(tmp_path / "y.h5", "w") as h5:
        h5["data"] = [1, 2]
    with pytest.raises(InputError, match="not a surfaceflow profile file"):
        read_profiles(tmp_path / "y.h5")


def test_an_independent_h5md_reader_reads_the_store(tmp_path):
    pyh5md = pytest.importorskip("pyh5md", reason="pyh5md is in the test extras")
    run, frames = small_run(tmp_path)
    ingest_run(run, tmp_path / "p.h5")
    f = pyh5md.File(str(tmp_path / "p.h5"), "r")
    try:
        group = f.particles_group("all")
        position = pyh5md.element(group, "position")
        np.testing.assert_allclose(position.value[1], UNITS.to_si("length", frames[1]["position"]), rtol=1e-9)
        assert position.value.attrs["unit"] == "m" and list(position.step[:]) == [0, 1000, 2000]
        np.testing.assert_allclose(pyh5md.element(group, "velocity").value[2],
                                   UNITS.to_si("velocity", frames[2]["velocity"]), rtol=1e-9)
        assert pyh5md.element(group["box"], "edges").value.shape == (3, 3)
    finally:
        f.close()
