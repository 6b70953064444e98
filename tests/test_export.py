"""Exported snapshots parse back to the store's numbers, and the readers users have (OVITO 3, ASE) open
them with every number exact: count, positions, velocities, radii, ids, types and the box."""
import ase.io
import numpy as np
import pytest
from ovito.io import import_file
from test_store_readers import small_run

from analysis.particles.export import export
from analysis.particles.store import ParticleStore, ingest_run
from surfaceflow.infra.errors import InputError


@pytest.fixture()
def store(tmp_path):
    run, _ = small_run(tmp_path, n_frames=4)
    ingest_run(run, tmp_path / "p.h5")
    with ParticleStore(tmp_path / "p.h5") as s:
        yield s


@pytest.fixture(params=["frictional", "none"])
def any_store(request, tmp_path):
    """A store with sidewalls (z fixed) and one without (z periodic)."""
    run, _ = small_run(tmp_path, n_frames=4, walls=request.param)
    ingest_run(run, tmp_path / "p.h5")
    with ParticleStore(tmp_path / "p.h5") as s:
        yield s


ELEMENTS = ["position", "velocity", "radius", "id", "species"]


def _frame(store, k):
    """Frame k of the store: its arrays, the box edges, the step and the time."""
    fr = {key: v[0] for key, v in store.frames(k, k + 1, ELEMENTS).items()}
    return fr, int(store.particles["step"][k]), float(store.time[k])


def _pbc(store):
    return (True, False, store.run.sidewalls == "none")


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
    assert "Properties=species:S:1:pos:R:3:velo:R:3:radius:R:1:id:I:1:atom_type:I:1" in lines[1]
    assert 'pbc="T F F"' in lines[1] and 'Lattice="0.004 0 0 0 0.006 0 0 0 0.004"' in lines[1]
    cells = [line.split() for line in lines[2:2 + n]]
    assert {c[0] for c in cells} == {"X"}
    rows = np.array([c[1:] for c in cells], dtype=float)
    want = store.frames(3, 4, ["position", "velocity", "radius", "id", "species"])
    np.testing.assert_array_equal(rows[:, 0:3], want["position"][0])
    np.testing.assert_array_equal(rows[:, 3:6], want["velocity"][0])
    np.testing.assert_array_equal(rows[:, 6], want["radius"][0])
    np.testing.assert_array_equal(rows[:, 7], want["id"][0])
    np.testing.assert_array_equal(rows[:, 8], want["species"][0])


@pytest.mark.parametrize("fmt", ["lammps-dump", "extxyz"])
def test_every_number_is_a_plain_decimal(store, tmp_path, fmt):
    name = export(store, tmp_path, fmt)
    text = (tmp_path / name).read_text()
    assert "np." not in text and "float64" not in text and "(" not in text
    if fmt == "lammps-dump":
        assert "ITEM: BOX BOUNDS pp ff ff\n0 0.004\n0 0.006\n0 0.004\nITEM: ATOMS id type x y z vx vy vz radius\n" \
            in text


@pytest.mark.parametrize("fmt", ["lammps-dump", "extxyz"])
def test_ovito_reads_every_frame_exactly(any_store, tmp_path, fmt):
    store = any_store
    name = export(store, tmp_path, fmt, "1:4")
    pipeline = import_file(str(tmp_path / name))
    assert pipeline.source.num_frames == 3
    for frame, k in enumerate((1, 2, 3)):
        want, step, time = _frame(store, k)
        data = pipeline.compute(frame)
        particles = data.particles
        assert particles.count == len(want["id"]) == 20
        np.testing.assert_array_equal(particles.positions[...], want["position"])
        np.testing.assert_array_equal(particles.velocities[...], want["velocity"])
        # OVITO keeps radii in float32 (its display precision): exact to that
        assert particles["Radius"].dtype == np.float32
        np.testing.assert_array_equal(particles["Radius"][...], want["radius"].astype(np.float32))
        np.testing.assert_array_equal(particles.identifiers[...], want["id"])
        cell = data.cell[...]
        np.testing.assert_array_equal(cell[:, :3], np.diag(want["edges"]))
        np.testing.assert_array_equal(cell[:, 3], np.zeros(3))
        assert tuple(data.cell.pbc) == _pbc(store)
        if fmt == "lammps-dump":
            assert data.attributes["Timestep"] == step
            np.testing.assert_array_equal(particles.particle_types[...], want["species"])
        else:
            assert data.attributes["Step"] == step and data.attributes["Time"] == time
            assert [t.name for t in particles.particle_types.types] == ["X"]
            np.testing.assert_array_equal(particles["atom_type"][...], want["species"])


def test_ase_reads_every_extended_xyz_frame_exactly(any_store, tmp_path):
    store = any_store
    export(store, tmp_path, "extxyz")
    frames = ase.io.read(tmp_path / "snapshots.xyz", index=":", format="extxyz")
    assert len(frames) == 4
    for k, atoms in enumerate(frames):
        want, step, time = _frame(store, k)
        assert len(atoms) == 20 and set(atoms.get_chemical_symbols()) == {"X"}
        np.testing.assert_array_equal(atoms.positions, want["position"])
        np.testing.assert_array_equal(atoms.arrays["velo"], want["velocity"])
        np.testing.assert_array_equal(atoms.arrays["radius"], want["radius"])
        np.testing.assert_array_equal(atoms.arrays["id"], want["id"])
        np.testing.assert_array_equal(atoms.arrays["atom_type"], want["species"])
        np.testing.assert_array_equal(atoms.cell.array, np.diag(want["edges"]))
        assert tuple(atoms.pbc) == _pbc(store)
        assert atoms.info["Step"] == step and atoms.info["Time"] == time


@pytest.mark.parametrize("fmt, frames, field", [("pdb", None, "format"), ("extxyz", "9", "frames"),
                                                ("extxyz", "a:b", "frames"), ("extxyz", "::0", "frames")])
def test_bad_choices_are_one_line(store, tmp_path, fmt, frames, field):
    with pytest.raises(InputError) as err:
        export(store, tmp_path, fmt, frames)
    assert err.value.field == field and "\n" not in str(err.value)
    assert not list(tmp_path.glob("snapshots.*"))
