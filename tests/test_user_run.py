"""Runs the suite did not write: tiny LIGGGHTS dumps written here (text and binary, shuffled columns, a rotated
frame, cgs units, radius by column or by diameter, optional columns missing), ingested with a description
file and checked exactly; every refusal is one line naming the user's field."""
import json
import struct
import tomllib
from pathlib import Path

import h5py
import numpy as np
import pytest

from analysis.judging.measured import particle_restitution
from analysis.particles.store import ParticleStore
from analysis.particles.user_description import load_description
from analysis.particles.user_records import UserRun
from analysis.particles.user_run import ingest_user_run
from analysis.profiles.coarse_grain import CoarseGrainer
from analysis.profiles.profile_file import read_profiles, write_profiles
from dem_cases.scene import scene_from_mapping
from surfaceflow.cli import main
from surfaceflow.infra.errors import InputError

D = 1e-3  # m
N = 24
L, H, W = 6 * D, 12 * D, 5 * D  # the user's run: flow along +z (period L), bed normal +y, walls at x = 0 and W
DT = 1e-5
STEPS = (1000, 1500, 2000, 2500)  # the snapshots of most tests (one every 500 steps)
G = [0.0, -0.8, 0.4]  # tan(theta) = 0.5 along +z


def particles(seed=0, n=N):
    """One snapshot's user-frame data: positions inside the walls, radii about d/2, velocities, spins, forces."""
    rng = np.random.default_rng(seed)
    r = rng.uniform(0.45, 0.55, n) * D
    data = {"id": rng.permutation(np.arange(1, n + 1)).astype(float), "type": np.ones(n),
            "x": rng.uniform(r, W - r), "y": rng.uniform(r, H - r), "z": rng.uniform(0, L, n),
            "vx": rng.normal(0, 0.01, n), "vy": rng.normal(0, 0.01, n), "vz": rng.normal(0.1, 0.02, n),
            "omegax": rng.normal(0, 10, n), "omegay": rng.normal(0, 10, n), "omegaz": rng.normal(0, 10, n),
            "radius": r, "fx": rng.normal(0, 1e-5, n), "fy": rng.normal(0, 1e-5, n), "fz": rng.normal(0, 1e-5, n)}
    touching_low, touching_high = data["x"] < 1.5 * D, data["x"] > W - 1.5 * D
    for w, on in (("a", touching_low), ("b", touching_high)):  # wall a at x = 0, wall b at x = W
        for i, c in enumerate("xyz"):
            data[f"f_force_wall_{w}[{i + 1}]"] = np.where(on, rng.normal(0, 1e-5, n), 0.0)
    data["f_force_wall_a[1]"] = np.abs(data["f_force_wall_a[1]"])  # pushes the particle away from x = 0
    data["f_force_wall_b[1]"] = -np.abs(data["f_force_wall_b[1]"])
    return data


def _row(values) -> str:
    return " ".join(f"{float(v):.17g}" for v in values) + " \n"


def write_text_dump(path, snapshots, columns, box=((0.0, W), (0.0, H), (0.0, L)), kind="ATOMS"):
    """LIGGGHTS' dump custom (kind ATOMS) or dump local (kind ENTRIES) text: ``snapshots`` [(step, data)]."""
    out = []
    for step, data in snapshots:
        n = len(data[columns[0]])
        out.append(f"ITEM: TIMESTEP\n{step}\nITEM: NUMBER OF {'ATOMS' if kind == 'ATOMS' else 'ENTRIES'}\n{n}\n"
                   "ITEM: BOX BOUNDS ff fm pp\n" + "".join(f"{lo!r} {hi!r}\n" for lo, hi in box)
                   + f"ITEM: {kind} {' '.join(columns)} \n")
        out += [_row(row) for row in np.column_stack([data[c] for c in columns])]
    path.write_text("".join(out))


def write_binary_dump(path, snapshots, columns, box=((0.0, W), (0.0, H), (0.0, L))):
    """LIGGGHTS' binary dump custom (a .bin file): per snapshot step, n, triclinic, 6 boundary codes, the box,
    columns per row, one chunk of n × columns doubles."""
    with open(path, "wb") as fh:
        for step, data in snapshots:
            table = np.column_stack([data[c] for c in columns]).astype("<f8")
            fh.write(struct.pack("<qqi6i", step, table.shape[0], 0, 1, 1, 1, 2, 0, 0))
            fh.write(np.asarray(box, "<f8").tobytes())
            fh.write(struct.pack("<ii", len(columns), 1))
            fh.write(struct.pack("<i", table.size))
            fh.write(table.tobytes())


def _toml(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, list):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    return repr(value)


def write_description(path, data: dict):
    lines = [f"{k} = {_toml(v)}" for k, v in data.items() if not isinstance(v, dict)]

    def table(prefix, t):
        lines.extend(["", f"[{prefix}]"] + [f"{k} = {_toml(v)}" for k, v in t.items() if not isinstance(v, dict)])
        for k, v in t.items():
            if isinstance(v, dict):
                table(f"{prefix}.{k}", v)

    for k, v in data.items():
        if isinstance(v, dict):
            table(k, v)
    path.write_text("\n".join(lines) + "\n")
    return path


#: the dump columns of the user's run, in the user's own order (the suite writes id type x y z vx ...)
USER_COLUMNS = ("x", "vz", "id", "z", "omegay", "vy", "radius", "omegaz", "y", "vx", "omegax", "type",
                "f_force_wall_a[1]", "f_force_wall_a[2]", "f_force_wall_a[3]", "f_force_wall_b[1]",
                "f_force_wall_b[2]", "f_force_wall_b[3]")


def base_description(**changes):
    data = {
        "version": 1, "name": "user_heap", "units": "si",
        "dumps": {"pattern": "dump*.heap"},
        "columns": {k: k for k in ("id", "type", "x", "y", "z", "vx", "vy", "vz", "omegax", "omegay", "omegaz",
                                   "radius")},
        "time": {"timestep": DT},
        "frame": {"downslope": "+z", "normal": "+y"},
        "geometry": {"walls": [0.0, W], "gap": W},
        "gravity": {"magnitude": 9.81, "vector": G},
        "material": {"density": 2500.0, "restitution": 0.9, "friction": 0.0, "wall_friction": 0.3},
        "walls": {"low": [f"f_force_wall_a[{i}]" for i in (1, 2, 3)],
                  "high": [f"f_force_wall_b[{i}]" for i in (1, 2, 3)]},
    }
    for dotted, value in changes.items():
        *parents, key = dotted.split(".")
        where = data
        for p in parents:
            where = where.setdefault(p, {})
        if value is DELETE:
            where.pop(key, None)
        else:
            where[key] = value
    return data


DELETE = object()


def user_run(tmp_path, dump_columns=USER_COLUMNS, snapshots=4, per_file=True, **changes):
    """Dumps of one file per snapshot (as ``dump ... dump*.heap`` writes them) and the description."""
    snaps = [(1000 + 500 * k, particles(k)) for k in range(snapshots)]
    if per_file:
        for step, data in snaps:
            write_text_dump(tmp_path / f"dump{step}.heap", [(step, data)], dump_columns)
    else:
        write_text_dump(tmp_path / "dump.heap", snaps, dump_columns)
    return write_description(tmp_path / "user_run.toml", base_description(**changes)), snaps


def expected_suite_frame(data):
    """The user's snapshot in the suite's frame: x' = z, y' = y, z' = W − x (across = +z × +y = −x)."""
    order = np.argsort(data["id"])
    pos = np.stack([data["z"], data["y"], W - data["x"]], axis=1)[order]
    vel = np.stack([data["vz"], data["vy"], -data["vx"]], axis=1)[order]
    omega = np.stack([data["omegaz"], data["omegay"], -data["omegax"]], axis=1)[order]

    def force(w):
        return np.stack([data[f"f_force_wall_{w}[3]"], data[f"f_force_wall_{w}[2]"], -data[f"f_force_wall_{w}[1]"]],
                        axis=1)[order]
    # wall a (user x = 0) is at z' = W: the suite's hi wall
    return {"position": pos, "velocity": vel, "angular_velocity": omega, "radius": data["radius"][order],
            "wall_force_lo": force("b"), "wall_force_hi": force("a"), "id": data["id"][order]}


def test_a_rotated_run_with_shuffled_columns_is_the_suite_frame_exactly(tmp_path):
    desc, snaps = user_run(tmp_path)
    report = ingest_user_run(desc, tmp_path / "p.h5")
    assert report.frames == 4 and report.particles == N and report.problems == []
    assert report.notes[0].startswith("frame: downslope +z, normal +y, across -x; tan(theta) = 0.5 "
                                      "(from gravity.vector)")
    with ParticleStore(tmp_path / "p.h5") as store:
        assert store.diameter == pytest.approx(np.mean(2 * snaps[0][1]["radius"]), rel=1e-12)  # d from the radii
        assert store.density == 2500.0 and store.gravity == 9.81
        np.testing.assert_allclose(store.time, (np.array(STEPS) - STEPS[0]) * DT, rtol=1e-12)
        assert sorted(store.elements) == ["angular_velocity", "id", "position", "radius", "species", "velocity",
                                          "wall_force_hi", "wall_force_lo"]
        for k, (_, data) in enumerate(snaps):
            got = store.frames(k, k + 1, store.elements)
            want = expected_suite_frame(data)
            for name, value in want.items():
                np.testing.assert_allclose(got[name][0], value, rtol=1e-12, atol=1e-18, err_msg=name)
            np.testing.assert_allclose(got["edges"][0], [L, H, W], rtol=1e-12)
        assert store.run.completed and store.run.sidewalls == "frictional" and store.run.steady_since is None
        assert store.run.plan["unknown"] == ["material.youngs_modulus", "material.poisson_ratio"]
        attrs = store.file["parameters/surfaceflow"].attrs
        described = UserRun.from_json(attrs["user_run"])  # the description, typed, kept in the store
        assert described.frame.across == "-x" and described.walls.low[0] == "f_force_wall_a[1]"
        boundary = [b.decode() if isinstance(b, bytes) else b for b in store.particles["box"].attrs["boundary"]]
        assert boundary == ["periodic", "none", "none"]
    with h5py.File(tmp_path / "p.h5") as h5:
        scene = h5["parameters/surfaceflow"].attrs["scene_toml"]
    assert "# not known from the description (placeholders): material.youngs_modulus" in scene


def test_another_frame_down_minus_x_normal_z_walls_normal_to_y(tmp_path):
    """The same particles in a user frame where the flow runs along -x, the bed normal is +z and the walls are the
    planes y = 0 and y = W: (x, y, z) = (L - z_0, W - x_0, y_0) of the first frame, a proper rotation."""
    snaps = []
    for step, seed in zip(STEPS, range(4)):
        old = particles(seed)
        new = {"id": old["id"], "type": old["type"], "radius": old["radius"],
               "x": L - old["z"], "y": W - old["x"], "z": old["y"]}
        for prefix in ("v", "omega"):
            new[prefix + "x"], new[prefix + "y"], new[prefix + "z"] = (-old[prefix + "z"], -old[prefix + "x"],
                                                                       old[prefix + "y"])
        for w, other in (("a", "hi"), ("b", "lo")):  # wall a (old x = 0) is the new y = W wall
            f = [old[f"f_force_wall_{w}[{i}]"] for i in (1, 2, 3)]
            for i, c in enumerate((-f[2], -f[0], f[1])):
                new[f"wall_{other}_{i}"] = c
        snaps.append((step, old, new))
        write_text_dump(tmp_path / f"dump{step}.heap", [(step, new)], tuple(new),
                        box=((0.0, L), (0.0, W), (0.0, H)))
    desc = write_description(tmp_path / "user_run.toml", base_description(**{
        "frame": {"downslope": "-x", "normal": "+z"}, "gravity.vector": [-0.4, 0.0, -0.8],
        "walls.low": [f"wall_lo_{i}" for i in range(3)], "walls.high": [f"wall_hi_{i}" for i in range(3)]}))
    report = ingest_user_run(desc, tmp_path / "p.h5")
    assert report.notes[0].startswith("frame: downslope -x, normal +z, across +y; tan(theta) = 0.5 ")
    with ParticleStore(tmp_path / "p.h5") as store:
        for k, (_, old, _) in enumerate(snaps):
            got = store.frames(k, k + 1, store.elements)
            for name, value in expected_suite_frame(old).items():
                np.testing.assert_allclose(got[name][0], value, rtol=1e-12, atol=1e-18, err_msg=name)
            np.testing.assert_allclose(got["edges"][0], [L, H, W], rtol=1e-12)


def test_the_scene_is_synthesised_in_the_suites_units(tmp_path):
    desc, snaps = user_run(tmp_path, **{"material.diameter": D})
    ingest_user_run(desc, tmp_path / "p.h5")
    with ParticleStore(tmp_path / "p.h5") as store:
        scene = scene_from_mapping(tomllib.loads(str(store.file["parameters/surfaceflow"].attrs["scene_toml"])))
        assert store.diameter == D  # given: the unit of length, whatever the radii
    assert scene.name == "user_heap" and scene.tan_theta == pytest.approx(0.5, rel=1e-12)
    assert scene["sidewalls.kind"] == "frictional" and scene["sidewalls.friction"] == 0.3
    assert scene["sidewalls.gap"] == pytest.approx(5.0) and scene["geometry.length"] == pytest.approx(6.0)
    assert scene["geometry.particles"] == N and scene["material.restitution"] == 0.9
    interval = 500 * DT / np.sqrt(D / 9.81)
    assert scene["outputs.snapshot_interval"] == pytest.approx(interval) and scene["outputs.wall_forces"]
    assert not scene["outputs.contacts"] and not scene["numerics.steady_state"]


def test_a_periodic_across_axis_has_no_sidewalls(tmp_path):
    desc, _ = user_run(tmp_path, **{"geometry.walls": "periodic", "geometry.gap": DELETE, "walls": DELETE,
                                    "material.wall_friction": DELETE})
    ingest_user_run(desc, tmp_path / "p.h5")
    with ParticleStore(tmp_path / "p.h5") as store:
        assert store.run.sidewalls == "none" and "wall_force_lo" not in store.elements
        boundary = [b.decode() if isinstance(b, bytes) else b for b in store.particles["box"].attrs["boundary"]]
        assert boundary == ["periodic", "none", "periodic"]
        np.testing.assert_allclose(store.particles["box/edges/value"][0], [L, H, W], rtol=1e-12)
    desc, _ = user_run(tmp_path, **{"geometry.walls": "periodic", "geometry.gap": 2 * W, "walls": DELETE,
                                    "material.wall_friction": DELETE})
    with pytest.raises(InputError, match=r"^geometry.gap=0.01 disagrees with the box across \('-x'\): 0.005"):
        ingest_user_run(desc, tmp_path / "q.h5")


def test_binary_dumps_give_the_text_dumps_store(tmp_path):
    (tmp_path / "t").mkdir()
    (tmp_path / "b").mkdir()
    desc, snaps = user_run(tmp_path / "t", per_file=False, **{"dumps.pattern": "dump.heap"})
    ingest_user_run(desc, tmp_path / "t.h5")
    write_binary_dump(tmp_path / "b" / "dump.bin", snaps, USER_COLUMNS)
    bdesc = write_description(tmp_path / "b" / "user_run.toml", base_description(
        **{"dumps.pattern": "dump.bin", "dumps.columns": list(USER_COLUMNS)}))
    assert load_description(bdesc).dumps.format == "binary"  # from the .bin suffix
    ingest_user_run(bdesc, tmp_path / "b.h5")
    with ParticleStore(tmp_path / "t.h5") as t, ParticleStore(tmp_path / "b.h5") as b:
        assert t.elements == b.elements and t.time.size == b.time.size == 4
        for name in t.elements:
            np.testing.assert_array_equal(t.particles[name]["value"][()], b.particles[name]["value"][()])


def test_cgs_units_and_a_diameter_column_are_converted_to_si(tmp_path):
    snaps = [(step, particles(seed)) for step, seed in zip(STEPS, range(4))]
    cgs = []
    for step, data in snaps:
        c = {k: v.copy() for k, v in data.items()}
        for k in ("x", "y", "z", "vx", "vy", "vz"):
            c[k] = data[k] * 100.0
        c["diameter"] = data["radius"] * 200.0
        for k in [k for k in data if k.startswith("f_force")]:
            c[k] = data[k] * 1e5  # N -> dyne
        cgs.append((step, c))
    columns = tuple("diameter" if c == "radius" else c for c in USER_COLUMNS)
    write_text_dump(tmp_path / "dump.heap", cgs, columns, box=((0.0, W * 100), (0.0, H * 100), (0.0, L * 100)))
    desc = write_description(tmp_path / "user_run.toml", base_description(**{
        "units": "cgs", "dumps.pattern": "dump.heap", "columns.radius": DELETE, "columns.diameter": "diameter",
        "geometry.walls": [0.0, W * 100], "geometry.gap": W * 100, "gravity.magnitude": 981.0,
        "material.density": 2.5, "material.youngs_modulus": 5e7}))
    ingest_user_run(desc, tmp_path / "p.h5")
    with ParticleStore(tmp_path / "p.h5") as store:
        assert store.density == pytest.approx(2500.0) and store.gravity == pytest.approx(9.81)
        assert store.diameter == pytest.approx(np.mean(2 * snaps[0][1]["radius"]), rel=1e-12)
        for k, (_, data) in enumerate(snaps):
            got = store.frames(k, k + 1, store.elements)
            for name, value in expected_suite_frame(data).items():
                np.testing.assert_allclose(got[name][0], value, rtol=1e-12, atol=1e-18, err_msg=name)
        assert store.run.scene["material"]["youngs_modulus"] == pytest.approx(5e6)  # dyn/cm^2 -> Pa


def test_missing_optional_columns_are_absent_and_downstream_copes(tmp_path):
    """Radius from material.diameter, no omega, no wall forces, no contacts: coarse-grain, compare, closures and
    export run; compare says in one line that mu_w is not measured."""
    columns = ("id", "z", "y", "x", "vz", "vy", "vx")
    desc, snaps = user_run(tmp_path, dump_columns=columns, **{
        "columns": {k: k for k in columns}, "walls": DELETE, "material.diameter": D,
        "material.restitution": DELETE, "material.friction": DELETE})
    report = ingest_user_run(desc, tmp_path / "p.h5")
    assert any(n.startswith("no sidewall forces") for n in report.notes)
    assert any(n.startswith("no angular velocity") for n in report.notes)
    with ParticleStore(tmp_path / "p.h5") as store:
        assert sorted(store.elements) == ["id", "position", "radius", "species", "velocity"]
        np.testing.assert_array_equal(store.particles["radius/value"][()], 0.5 * D)
        np.testing.assert_array_equal(store.particles["species/value"][()], 1)
        assert store.run.plan["unknown"] == ["material.youngs_modulus", "material.poisson_ratio",
                                             "material.restitution", "material.friction"]
        results = CoarseGrainer(store, "heaviside", 0.5, t_start=0.0, block_snapshots=1).run().results
        write_profiles(results, store, tmp_path / "profiles.h5")
    assert "wall_friction" not in results.fields and results.fields["volume_fraction"].max() > 0
    e = particle_restitution(read_profiles(tmp_path / "profiles.h5").meta, "seed", None)
    assert e.value is None and "gives no material.restitution and material.friction" in e.source

    assert main(["export", str(tmp_path / "p.h5"), "-o", str(tmp_path / "ovito")]) == 0
    assert (tmp_path / "ovito" / "snapshots.dump").stat().st_size > 0


def test_compare_without_wall_forces_says_mu_w_is_not_measured(tmp_path, capsys):
    columns = ("id", "z", "y", "x", "vz", "vy", "vx", "radius")
    desc, _ = user_run(tmp_path, dump_columns=columns, snapshots=16, **{"columns": {k: k for k in columns},
                                                                  "walls": DELETE})
    assert main(["ingest", str(desc), "-o", str(tmp_path / "p.h5")]) == 0
    out = capsys.readouterr()
    assert "wrote" in out.out and "no sidewall forces" in out.err
    assert main(["coarse-grain", str(tmp_path / "p.h5"), "-o", str(tmp_path / "profiles.h5"), "--kernel", "heaviside",
                 "--t-start", "0"]) == 0
    capsys.readouterr()
    assert main(["compare", str(tmp_path / "profiles.h5"), "-o", str(tmp_path / "report"), "--e", "0.9"]) == 0
    lines = capsys.readouterr().out.splitlines()
    theory = [line for line in lines if line.strip().startswith("theory: not solved")]
    assert len(theory) == 1 and "no wall forces in this run; give mu_w" in theory[0], lines
    report = json.loads((tmp_path / "report" / "report.json").read_text())
    assert report["parameters"]["mu_w"]["value"] is None


def test_a_separate_wall_dump_and_one_force_for_both_walls(tmp_path):
    """The wall forces of one fix covering both walls, in a dump of their own with fewer rows (the particles
    touching a wall), found by id and split by the particle's side of the channel."""
    desc, snaps = user_run(tmp_path, **{"walls": {"pattern": "walls.dump", "id": "ID",
                                                  "force": ["fwx", "fwy", "fwz"]}})
    wall_snaps = []
    for step, data in snaps:
        both = {c: data[f"f_force_wall_a[{i + 1}]"] + data[f"f_force_wall_b[{i + 1}]"] for i, c in enumerate("xyz")}
        touching = np.flatnonzero(np.abs(both["x"]) + np.abs(both["y"]) + np.abs(both["z"]) > 0)
        rows = touching[::-1]
        wall_snaps.append((step, {"ID": data["id"][rows], "fwx": both["x"][rows], "fwy": both["y"][rows],
                                  "fwz": both["z"][rows]}))
    write_text_dump(tmp_path / "walls.dump", wall_snaps, ("fwz", "ID", "fwx", "fwy"))
    ingest_user_run(desc, tmp_path / "p.h5")
    with ParticleStore(tmp_path / "p.h5") as store:
        for k, (_, data) in enumerate(snaps):
            got = store.frames(k, k + 1, ["wall_force_lo", "wall_force_hi"])
            want = expected_suite_frame(data)
            for name in ("wall_force_lo", "wall_force_hi"):
                np.testing.assert_allclose(got[name][0], want[name], rtol=1e-12, atol=1e-18, err_msg=name)


def test_contacts_are_rotated_and_kept_as_dumped(tmp_path):
    desc, snaps = user_run(tmp_path, **{"contacts": {"pattern": "contacts.dump", "columns": {
        k: f"c_c[{i + 1}]" for i, k in enumerate(("x1", "y1", "z1", "x2", "y2", "z2", "id1", "id2", "periodic",
                                                  "fx", "fy", "fz"))}}})
    local, want = [], []
    for step, data in snaps:
        index = {int(i): k for k, i in enumerate(data["id"])}
        pairs = np.array([[1, 2], [3, 4], [5, 9]])
        i, j = (np.array([index[p] for p in pairs[:, s]]) for s in (0, 1))
        f = np.array([[1e-4, 2e-4, 3e-4], [-1e-4, 0.0, 5e-5], [2e-5, -3e-5, 1e-5]])
        rows = {"c_c[1]": data["x"][i], "c_c[2]": data["y"][i], "c_c[3]": data["z"][i], "c_c[4]": data["x"][j],
                "c_c[5]": data["y"][j], "c_c[6]": data["z"][j], "c_c[7]": pairs[:, 0].astype(float),
                "c_c[8]": pairs[:, 1].astype(float), "c_c[9]": np.array([0.0, 1.0, 0.0]), "c_c[10]": f[:, 0],
                "c_c[11]": f[:, 1], "c_c[12]": f[:, 2]}
        local.append((step, rows))
        want.append({"position_i": np.stack([data["z"][i], data["y"][i], W - data["x"][i]], axis=1),
                     "force": np.stack([f[:, 2], f[:, 1], -f[:, 0]], axis=1), "id_j": pairs[:, 1]})
    write_text_dump(tmp_path / "contacts.dump", local, tuple(f"c_c[{k}]" for k in range(1, 13)), kind="ENTRIES")
    report = ingest_user_run(desc, tmp_path / "p.h5")
    assert report.contacts == 12
    with ParticleStore(tmp_path / "p.h5") as store:
        for k, w in enumerate(want):
            got = store.contacts(k)
            assert "contact_point" not in got and list(got["periodic"]) == [0, 1, 0]
            for name, value in w.items():
                np.testing.assert_allclose(got[name], value, rtol=1e-12, atol=1e-18, err_msg=name)
        CoarseGrainer(store, "heaviside", 0.5, t_start=0.0, block_snapshots=1).run()  # contact stresses from them


def test_files_are_read_in_the_order_of_their_steps_and_start_step_skips(tmp_path):
    """dump500.heap, dump1000.heap, dump10000.heap sort by step, not by name; time.start_step is t = 0."""
    steps = (500, 1000, 10000)
    for step, seed in zip(steps, range(3)):
        write_text_dump(tmp_path / f"dump{step}.heap", [(step, particles(seed))], USER_COLUMNS)
    desc = write_description(tmp_path / "user_run.toml", base_description(**{"time.start_step": 1000}))
    ingest_user_run(desc, tmp_path / "p.h5")
    with ParticleStore(tmp_path / "p.h5") as store:
        assert list(store.particles["step"][()]) == [1000, 10000]
        np.testing.assert_allclose(store.time, [0.0, 9000 * DT])


def test_particles_still_being_inserted_are_refused_naming_start_step(tmp_path):
    write_text_dump(tmp_path / "dump.heap", [(0, particles(0, n=12)), (500, particles(1))], USER_COLUMNS)
    desc = write_description(tmp_path / "user_run.toml", base_description(**{"dumps.pattern": "dump.heap"}))
    with pytest.raises(InputError) as exc:
        ingest_user_run(desc, tmp_path / "p.h5")
    assert exc.value.field == "time.start_step" and "step 500 has 24 particles, 12 before it" in str(exc.value)
    assert not (tmp_path / "p.h5").exists()


def _refusal(tmp_path, changes=None, columns=USER_COLUMNS, at_load=True, edit=None):
    desc, _ = user_run(tmp_path, dump_columns=columns, **(changes or {}))
    if edit is not None:
        desc.write_text(edit(desc.read_text()))
    with pytest.raises(InputError) as exc:
        (load_description if at_load else lambda p: ingest_user_run(p, tmp_path / "p.h5"))(desc)
    message = str(exc.value)
    assert "\n" not in message and not (tmp_path / "p.h5").exists()
    return exc.value


@pytest.mark.parametrize("changes, field, text", [
    ({"columns.vx": DELETE}, "columns.vx", "columns.vx is required"),
    ({"material.density": DELETE}, "material.density", "material.density is required"),
    ({"columns.radius": DELETE}, "material.diameter", "material.diameter is required"),
    ({"dumps": DELETE}, "dumps", "[dumps] is required"),
    ({"units": DELETE}, "units", "units is required"),
    ({"units": "metal"}, "units", "units='metal': expected one of 'si', 'cgs'"),
    ({"columns.vxx": "vx"}, "columns.vxx", "unknown key columns.vxx (did you mean columns.vx?)"),
    ({"colums": {}}, "colums", "unknown section or key 'colums' (did you mean columns?)"),
    ({"columns.omegay": DELETE}, "columns.omegay", "columns.omegay is required with columns.omegax"),
    ({"columns.y": "x"}, "columns.y", "columns.y='x': the same column as columns.x"),
    ({"geometry.gap": 0.006}, "geometry.gap", "geometry.gap=0.006 disagrees with geometry.walls=[0.0, 0.005]"),
    ({"geometry.walls": DELETE}, "geometry.walls", "geometry.walls is required"),
    ({"geometry.walls": [0.0]}, "geometry.walls", "geometry.walls=[0.0]: expected"),
    ({"frame.normal": "-z"}, "frame.normal", "frame.normal='-z': the same axis as frame.downslope='+z'"),
    ({"frame.across": "+x"}, "frame.across", "frame.across='+x': the across axis is downslope x normal = '-x'"),
    ({"frame.downslope": "down"}, "frame.downslope", "frame.downslope='down': expected one of the user's axes"),
    ({"gravity.vector": [0.1, -0.8, 0.4]}, "gravity.vector", "along the across axis '-x'"),
    ({"gravity.vector": [0.0, 0.8, 0.4]}, "gravity.vector", "does not point into the bed"),
    ({"inclination.tan_theta": 0.5}, "inclination", "give exactly one of"),
    ({"gravity": DELETE}, "inclination", "give exactly one of"),
    ({"gravity": DELETE, "inclination.tan_theta": 2.0}, "inclination.tan_theta",
     "inclination.tan_theta=2.0 is out of range: allowed (0, 1.5]"),
    ({"dumps.columns": ["x"]}, "dumps.columns", 'dumps.columns=[\'x\']: only for format = "binary"'),
    ({"dumps.pattern": "dump.bin"}, "dumps.columns", 'dumps.columns is required for format = "binary"'),
    ({"material.wall_friction": DELETE}, "material.wall_friction", "material.wall_friction is required"),
    ({"geometry.walls": "periodic", "geometry.gap": DELETE, "material.wall_friction": DELETE},
     "walls", '[walls] is not allowed with geometry.walls = "periodic"'),
    ({"walls.high": DELETE}, "walls.high", "walls.high is required"),
    ({"time.timestep": -1e-5}, "time.timestep", "time.timestep=-1e-05 is out of range: allowed (0, inf) s"),
    ({"material.density": 0.5}, "material.density", "material.density=0.5 is out of range: allowed [1, 100000] kg/m^3"),
    ({"version": 2}, "version", "version=2: this surfaceflow reads description files of version 1..1"),
    ({"contacts": {"pattern": "c.dump", "columns": {"x1": "c[1]"}}}, "contacts.columns.y1",
     "contacts.columns.y1 is required"),
    ({"contacts": {"pattern": "c.dump", "columns": {"x3": "c[1]"}}}, "contacts.columns.x3",
     "unknown key contacts.columns.x3 (did you mean contacts.columns.x2?)"),
    ({"contacts": {"pattern": "c.dump"}}, "contacts.columns", "[contacts.columns] is required"),
])
def test_a_faulty_description_is_refused_at_load_in_one_line_naming_the_field(tmp_path, changes, field, text):
    exc = _refusal(tmp_path, changes)
    assert exc.field == field and text in str(exc), str(exc)
    assert str(exc).startswith((field, f"[{field}]", "unknown")), str(exc)


def test_malformed_toml_is_one_line(tmp_path):
    exc = _refusal(tmp_path, edit=lambda text: text + "\n[frame\n")
    assert "malformed TOML" in str(exc)


@pytest.mark.parametrize("changes, columns, field, text", [
    ({"columns.vx": "v_x"}, USER_COLUMNS, "columns.vx",
     "columns.vx='v_x': no such column in the snapshot of step 1000"),
    ({"geometry.walls": [0.0, 0.004], "geometry.gap": DELETE}, USER_COLUMNS, "geometry.walls",
     "geometry.walls=[0.0, 0.004]: a particle centre at x = "),
    ({"geometry.floor": 0.002}, USER_COLUMNS, "geometry.floor", "geometry.floor=0.002: a particle centre at y = "),
    ({"dumps.pattern": "nothing*.heap"}, USER_COLUMNS, "dumps.pattern",
     "dumps.pattern='nothing*.heap': no file matches"),
    ({"walls.low": ["f_force_wall_c[1]", "f_force_wall_a[2]", "f_force_wall_a[3]"]}, USER_COLUMNS, "walls.low",
     "walls.low='f_force_wall_c[1]': no such column"),
    ({"geometry.walls": [0.0, 0.0015], "geometry.gap": DELETE}, USER_COLUMNS, "geometry.walls", "allowed [2, 1000] d"),
    ({"contacts": {"pattern": "dump1000.heap", "columns": {k: k for k in ("x1", "y1", "z1", "x2", "y2", "z2", "id1",
                                                                           "id2", "fx", "fy", "fz")}}},
     USER_COLUMNS, "contacts.columns.x1", "contacts.columns.x1='x1': no such entry in the contact dump of step 1000"),
])
def test_what_the_dumps_contradict_is_refused_at_ingest_in_one_line(tmp_path, changes, columns, field, text):
    exc = _refusal(tmp_path, changes, columns, at_load=False)
    assert exc.field == field and str(exc).startswith(field) and text in str(exc), str(exc)


def test_the_cli_takes_a_dump_directory_and_a_description_elsewhere(tmp_path, capsys):
    (tmp_path / "run").mkdir()
    desc, _ = user_run(tmp_path / "run")
    moved = tmp_path / "described.toml"
    moved.write_text(desc.read_text())
    assert main(["ingest", str(tmp_path / "run"), "--description", str(moved), "-o", str(tmp_path / "p.h5")]) == 0
    assert "4 snapshots of 24 particles" in capsys.readouterr().out
    assert main(["ingest", str(tmp_path), "--description", str(moved), "-o", str(tmp_path / "q.h5")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("surfaceflow: error: dumps.pattern='dump*.heap': no file matches")


def test_the_description_of_the_liggghts_test_matches_its_input():
    """tests/data/user_run/user_run.toml against in.heap (which only test_user_run_liggghts runs): the columns of
    its dump commands, the timestep, the tilted gravity, the walls and the flow's first step."""
    data = Path(__file__).parent / "data" / "user_run"
    run = load_description(data / "user_run.toml")
    commands = {}
    for line in (data / "in.heap").read_text().splitlines():
        words = line.split("#")[0].split()
        if words:
            commands.setdefault(words[0], []).append(words[1:])
    particle_dump, contact_dump = (next(c for c in commands["dump"] if c[0] == name) for name in ("dmp", "dmpc"))
    assert particle_dump[2] == "custom" and particle_dump[4] == run.dumps.pattern
    assert set(run.columns.values()) | set(run.walls.low + run.walls.high) <= set(particle_dump[5:])
    assert contact_dump[2] == "local" and contact_dump[4] == run.contacts.pattern
    entries = contact_dump[5:]
    compute = next(c for c in commands["compute"] if c[0] == "cpgl")
    assert compute[2:] == ["pair/gran/local", "pos", "id", "force"] and len(entries) == 6 + 3 + 3
    assert [run.contacts.columns[k] for k in ("x1", "y1", "z1", "x2", "y2", "z2", "id1", "id2", "periodic", "fx",
                                               "fy", "fz")] == entries
    assert float(commands["timestep"][0][0]) == run.timestep
    tilt = [c for c in commands["fix"] if c[0] == "grav"][-1]  # the gravity of the flow, after the settling
    described = tomllib.loads((data / "user_run.toml").read_text())["gravity"]
    assert [float(v) for v in tilt[-3:]] == described["vector"] and float(tilt[3]) == described["magnitude"]
    assert run.tan_theta == pytest.approx(0.5, rel=1e-12) and run.frame.across == "-x"
    planes = [float(c[-3]) for c in commands["fix"] if "xplane" in c]
    assert planes == run.geometry.walls and particle_dump[3] == "500"
    settle = sum(int(c[0]) for c in commands["run"][:2])
    assert settle == run.start_step and settle % int(particle_dump[3]) == 0
    assert run.contacts is not None and run.walls is not None and run.material.diameter is None
