"""Exported snapshots parse back to the store's numbers; an OVITO that is installed opens them."""
import numpy as np
import pytest
from test_store_readers import small_run

from analysis.export import export
from analysis.store import ParticleStore, ingest_run
from infra.errors import InputError


@pytest.fixture()
def store(tmp_path):
    run, _ = small_run(tmp_path, n_frames=4)
    ingest_run(run, tmp_path / "p.h5")
    with ParticleStore(tmp_path / "p.h5") as s:
        yield s


def test_a_lammps_dump_parses_back_to_the_store(store, tmp_path):
    assert export(store, tmp_path, "lammps-dump", "1:3") == "snapshots.dump"
    frames = (tmp_path / "snapshots.dump").read_text().split("ITEM: TIMESTEP\n")[1:]
    assert len(frames) == 2
    for k, text in zip((1, 2), frames):
        rows = np.array([line.split() for line in text.split("ITEM: ATOMS")[1].splitlines()[1:]], dtype=float)
        want = store.frames(k, k + 1, ["position", "velocity", "radius", "id"])
        np.testing.assert_array_equal(rows[:, 0], want["id"][0])
        np.testing.assert_array_equal(rows[:, 2:5], want["position"][0])
        np.testing.assert_array_equal(rows[:, 5:8], want["velocity"][0])
        np.testing.assert_array_equal(rows[:, 8], want["radius"][0])
        assert int(text.splitlines()[0]) == int(store.particles["step"][k])


def test_extended_xyz_parses_back_to_the_store(store, tmp_path):
    export(store, tmp_path, "extxyz", "-1")
    lines = (tmp_path / "snapshots.xyz").read_text().splitlines()
    n = int(lines[0])
    assert 'Properties=species:I:1:pos:R:3:velo:R:3:radius:R:1' in lines[1] and 'pbc="T F F"' in lines[1]
    rows = np.array([line.split() for line in lines[2:2 + n]], dtype=float)
    want = store.frames(3, 4, ["position", "velocity"])
    np.testing.assert_array_equal(rows[:, 1:4], want["position"][0])
    np.testing.assert_array_equal(rows[:, 4:7], want["velocity"][0])


def test_ovito_opens_the_dump(store, tmp_path):
    io = pytest.importorskip("ovito.io", reason="OVITO is not installed here (pip install ovito)")
    export(store, tmp_path, "lammps-dump")
    pipeline = io.import_file(str(tmp_path / "snapshots.dump"))
    data = pipeline.compute(0)
    assert data.particles.count == 20


@pytest.mark.parametrize("fmt, frames, field", [("pdb", None, "format"), ("extxyz", "9", "frames"),
                                                ("extxyz", "a:b", "frames"), ("extxyz", "::0", "frames")])
def test_bad_choices_are_one_line(store, tmp_path, fmt, frames, field):
    with pytest.raises(InputError) as err:
        export(store, tmp_path, fmt, frames)
    assert err.value.field == field and "\n" not in str(err.value)
    assert not list(tmp_path.glob("snapshots.*"))
