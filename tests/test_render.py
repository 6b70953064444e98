"""Rendering: golden files for every built-in scene, and only the commands a scene calls for."""
import os
import re
import tomllib
from pathlib import Path

import pytest

from dem_cases import builtin_scene_names, builtin_scene_text, get_scene, scene_from_mapping
from liggghts_inputs.render import render
from liggghts_inputs.timestep import MAX_STABLE_FRACTION, hertz_time, rayleigh_time, stable_timestep

GOLDEN = Path(__file__).parent / "golden"
UPDATE = os.environ.get("SURFACEFLOW_UPDATE_GOLDEN") == "1"

#: Every command a rendered input may contain. Nothing that runs programs or reads other files.
ALLOWED_COMMANDS = {
    "atom_style", "atom_modify", "boundary", "newton", "communicate", "units", "processors", "region",
    "create_box", "neighbor", "neigh_modify", "fix", "pair_style", "pair_coeff", "timestep", "thermo_style",
    "thermo", "thermo_modify", "run", "unfix", "group", "velocity", "set", "reset_timestep",
    "write_restart", "read_restart", "variable", "compute", "dump", "dump_modify",
}


def commands(text):
    return [line for line in text.splitlines() if line and not line.startswith("#")]


@pytest.mark.parametrize("name", builtin_scene_names())
def test_golden_inputs(name):
    rendered = render(get_scene(name))
    for stage, text in (("prepare", rendered.prepare), ("flow", rendered.flow)):
        path = GOLDEN / name / f"{stage}.in"
        if text is None:  # the flow starts from a stored state: nothing to prepare
            if UPDATE:
                path.unlink(missing_ok=True)
            assert not path.exists(), f"{path}: the scene starts from a stored state"
            continue
        if UPDATE:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(text)
        assert text == path.read_text(), f"{path} differs: rerun with SURFACEFLOW_UPDATE_GOLDEN=1 if intended"


@pytest.mark.parametrize("name", builtin_scene_names())
def test_only_allowed_commands_and_no_free_text(name):
    rendered = render(get_scene(name))
    for text in filter(None, (rendered.prepare, rendered.flow)):
        for line in commands(text):
            assert line.split()[0] in ALLOWED_COMMANDS, line
            assert "$" not in line and "&" not in line and "#" not in line, line
        variables = [line for line in commands(text) if line.startswith("variable")]
        assert variables in ([], ["variable vx equal vcm(flow,x)"])
        # lost particles stop the run: the only thermo_modify policy rendered is "lost error"
        assert re.findall(r"thermo_modify lost (\w+)", text) == ["error"]


def scene(**changes):
    data = tomllib.loads(builtin_scene_text("smoke"))
    for dotted, value in changes.items():
        section, key = dotted.split("__")
        if value is None:
            data[section].pop(key, None)
        else:
            data[section][key] = value
    return scene_from_mapping(data)


def test_outputs_off_render_no_output_commands():
    r = render(scene(outputs__contacts=False, outputs__wall_forces=False))
    assert "pair/gran/local" not in r.flow and "dump contacts" not in r.flow
    assert "store_force" not in r.flow and "reduce" not in r.flow and "ave/time" not in r.flow
    assert "f_force_wall" not in r.flow
    r = render(scene(outputs__contacts=False, outputs__wall_forces=False, outputs__snapshots=False))
    assert "dump" not in r.flow
    r = render(scene())
    assert "compute contacts all pair/gran/local pos id force contactPoint" in r.flow
    assert "store_force yes" in r.flow and "file wall_forces.txt" in r.flow


def test_no_walls_renders_no_walls_and_a_periodic_z():
    r = render(scene(sidewalls__kind="none", sidewalls__friction=None, sidewalls__rolling_friction=None,
                     outputs__wall_forces=False))
    for text in (r.prepare, r.flow):
        assert "zplane" not in text and "boundary p fm p" in text
        assert "coefficientFriction peratomtypepair 1 0.0" in text  # one material type only
    assert "create_box 1 box" in r.prepare


def test_frictionless_walls_have_zero_wall_friction():
    r = render(scene(material__friction=0.5, sidewalls__kind="frictionless", sidewalls__friction=None,
                     sidewalls__rolling_friction=None, outputs__wall_forces=False))
    assert "coefficientFriction peratomtypepair 2 0.5 0.0 0.0 0.5" in r.flow
    assert "zplane" in r.flow


def test_rolling_friction_only_when_given():
    assert "rolling" not in render(scene(sidewalls__rolling_friction=None)).flow
    r = render(scene(material__rolling_friction=0.1, sidewalls__rolling_friction=None))
    assert "rolling_friction cdt" in r.flow and "coefficientRollingFriction peratomtypepair 2 0.1" in r.flow


def test_gravity_is_tilted_in_x_and_normal_in_y():
    r = render(scene(inclination__tan_theta=0.75))
    assert "fix gravity all gravity 9.81 vector 0.0 -1.0 0.0" in r.prepare
    assert "fix gravity all gravity 9.81 vector 0.6 -0.8 0.0" in r.flow


def test_snapshot_start_splits_the_flow_run():
    r = render(scene(outputs__snapshot_start=2.0))
    runs = [int(line.split()[1]) for line in commands(r.flow) if line.startswith("run")]
    assert len(runs) == 2 and sum(runs) == r.plan.flow_steps
    assert r.flow.index("dump particles") > r.flow.index(f"run {runs[0]}")


def test_timestep_is_the_fraction_of_the_shorter_collision_time():
    r = render(scene(numerics__timestep_fraction=0.1))
    dt = r.plan.timestep
    assert dt["timestep"] == pytest.approx(0.1 * min(dt["rayleigh_time"], dt["hertz_time"]))
    assert re.search(rf"^timestep {re.escape(repr(dt['timestep']))}$", r.flow, re.M)
    assert "check/timestep/gran" in r.flow and "error yes" in r.flow


def test_collision_times_against_closed_forms():
    # Rayleigh: d = 1 mm glass, Y = 5 MPa, ν = 0.45 gives 6.296e-5 s (LIGGGHTS' own check reported 0.1588
    # for a 1e-5 s step with these numbers).
    assert rayleigh_time(1e-3, 2500, 5e6, 0.45) == pytest.approx(1e-5 / 0.15882448, rel=1e-5)
    # Hertz: the duration scales as v^(-1/5) and Y^(-2/5)
    t1, t2 = hertz_time(1e-3, 2500, 5e6, 0.45, 1.0), hertz_time(1e-3, 2500, 5e6, 0.45, 32.0)
    assert t1 / t2 == pytest.approx(2.0)
    assert hertz_time(1e-3, 2500, 5e6, 0.45, 1.0) / hertz_time(1e-3, 2500, 5e6 * 32, 0.45, 1.0) == pytest.approx(4.0)
    with pytest.raises(ValueError, match="unstable"):
        stable_timestep(1e-3, 2500, 5e6, 0.45, 1.0, MAX_STABLE_FRACTION * 1.01)


def test_rolling_friction_on_the_wall_contacts_only():
    r = render(scene(sidewalls__rolling_friction=0.5))
    for text in (r.prepare, r.flow):
        # particle pairs 0, particle-wall 0.5
        assert "coefficientRollingFriction peratomtypepair 2 0.0 0.5 0.5 0.0" in text
        assert "wall/gran model hertz tangential history rolling_friction cdt primitive type 2" in text
    both = render(scene(material__rolling_friction=0.1, sidewalls__rolling_friction=0.5))
    assert "coefficientRollingFriction peratomtypepair 2 0.1 0.5 0.5 0.1" in both.flow
    assert "coefficientRollingFriction peratomtypepair 2 0.1 0.1 0.1 0.1" in render(
        scene(material__rolling_friction=0.1, sidewalls__rolling_friction=None)).flow


def test_a_size_spread_inserts_five_equally_numerous_sizes_and_steps_for_the_smallest():
    mono, poly = render(scene(material__size_spread=None)), render(scene(material__size_spread=0.1))
    radii = [float(x) for x in re.findall(r"particletemplate/sphere \d+ atom_type 1 density constant \S+ radius constant (\S+)",
                                         poly.prepare)]
    d = 1e-3
    a = 0.1 / 2 ** 0.5
    assert radii == pytest.approx([0.5 * d * (1 + a * k) for k in (-2, -1, 0, 1, 2)], rel=1e-12)
    assert re.search(r"particledistribution/discrete/numberbased \d+ 5 template1 0.2 template2 0.2 template3 0.2 "
                     r"template4 0.2 template5 0.2", poly.prepare)
    # the Rayleigh and Hertz times scale with the diameter: the smallest class sets the timestep
    assert poly.plan.timestep["timestep"] / mono.plan.timestep["timestep"] == pytest.approx(1 - 2 * a, rel=1e-9)
    assert len(re.findall("particletemplate/sphere", mono.prepare)) == 1


def test_timestep_fraction_is_honoured_for_the_smallest_class():
    poly = render(scene(material__size_spread=0.2))
    a = 0.2 / 2 ** 0.5
    mat = poly.plan
    smallest = rayleigh_time(1e-3 * (1 - 2 * a), 2500.0, 5e6, 0.45)
    assert mat.timestep["timestep"] <= 0.15 * smallest * (1 + 1e-12)
