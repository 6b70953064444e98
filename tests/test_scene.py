"""Scenes: strict validation with one-line errors, the built-in scenes, pile sizing from the theory."""
import math
import tomllib

import numpy as np
import pytest

from dem_cases import builtin_scene_names, builtin_scene_text, get_scene, scene_from_mapping
from dem_cases.sizing import PILE_PACKING, size_pile, sizing_theory
from dem_cases.units import DemUnits
from surfaceflow.analytical import solve_analytical
from surfaceflow.infra.errors import InputError


def base():
    return tomllib.loads(builtin_scene_text("smoke"))


def with_(**changes):
    data = base()
    for dotted, value in changes.items():
        section, key = dotted.split("__")
        if value is None:
            data[section].pop(key, None)
        else:
            data.setdefault(section, {})[key] = value
    return data


def test_builtin_scenes_include_smoke_and_default_and_all_load():
    names = builtin_scene_names()
    assert {"smoke", "default"} <= set(names) and len(names) >= 4
    for name in names:
        scene = get_scene(name)
        assert scene.name == name


def test_builtin_sizes():
    assert 100 <= size_pile(get_scene("smoke")).particles <= 200
    default = get_scene("frictional")
    assert 8000 <= size_pile(default).particles <= 9000
    assert default["sidewalls.gap"] == 10.0


def test_toml_round_trip_keeps_the_scene_and_its_hash():
    scene = get_scene("frictional")
    again = scene_from_mapping(tomllib.loads(scene.to_toml()))
    assert again == scene and again.scene_hash() == scene.scene_hash()


def test_hash_changes_with_any_field():
    a = scene_from_mapping(base())
    b = scene_from_mapping(with_(inclination__tan_theta=0.66))
    assert a.scene_hash() != b.scene_hash() and len(a.scene_hash()) == 16


@pytest.mark.parametrize("changes, message", [
    ({"material__diamter": 0.001}, "unknown key material.diamter (did you mean material.diameter?)"),
    ({"materials__x": 1}, "unknown section or key 'materials' (did you mean material?)"),
    ({"material__diameter": -1.0}, "material.diameter=-1.0 is out of range: allowed a number in [1e-06, 1] m"),
    ({"material__diameter": 0.0}, "material.diameter=0.0 is out of range"),
    ({"material__diameter": "1mm"}, "material.diameter='1mm': expected a number in [1e-06, 1] m"),
    ({"material__restitution": 1.5}, "material.restitution=1.5 is out of range: allowed a number in (0, 1]"),
    ({"material__friction": -0.1}, "material.friction=-0.1 is out of range"),
    ({"sidewalls__gap": 1.5}, "sidewalls.gap=1.5 is out of range: allowed a number in [2, 1000] d"),
    ({"sidewalls__kind": "glass"}, 'sidewalls.kind=\'glass\': expected one of "frictional", "frictionless", "none"'),
    ({"inclination__tan_theta": 0.0}, "inclination.tan_theta=0.0 is out of range"),
    ({"inclination__tan_theta": 2.0}, "inclination.tan_theta=2.0 is out of range: allowed a number in (0, 1.5]"),
    ({"inclination__degrees": 30.0}, "give exactly one of inclination.tan_theta"),
    ({"numerics__timestep_fraction": 0.5}, "numerics.timestep_fraction=0.5 is out of range: allowed a number in (0, 0.25]"),
    ({"numerics__seed": 1.5}, "numerics.seed=1.5: expected an integer"),
    ({"outputs__snapshots": "yes"}, "outputs.snapshots='yes': expected true or false"),
    ({"sidewalls__friction": None}, "sidewalls.friction is required"),
    ({"sidewalls__kind": "frictionless"}, "sidewalls.friction is not allowed"),
    ({"geometry__depth": 20.0}, "give at most one of geometry.depth and geometry.particles"),
    ({"outputs__snapshots": False}, "outputs.contacts=true needs outputs.snapshots=true"),
    ({"material__density": float("nan")}, "material.density=nan is out of range"),
    ({"material__size_spread": 0.3}, "material.size_spread=0.3 is out of range: allowed a number in [0, 0.3)"),
    ({"sidewalls__kind": "frictionless", "sidewalls__friction": None, "sidewalls__rolling_friction": 0.5},
     'sidewalls.rolling_friction is not allowed for sidewalls.kind="frictionless"'),
])
def test_bad_scenes_give_one_line_naming_the_field(changes, message):
    with pytest.raises(InputError) as info:
        scene_from_mapping(with_(**changes))
    text = str(info.value)
    assert message in text and "\n" not in text


@pytest.mark.parametrize("name", ["a\nshell rm -rf /", "x; include evil", "$(whoami)", "${x}", "#", "../up", "/abs", ""])
def test_scene_names_that_could_reach_liggghts_are_rejected(name):
    data = base()
    data["name"] = name
    with pytest.raises(InputError, match="^name="):
        scene_from_mapping(data)


def test_depth_is_sized_from_the_theory_when_not_given():
    scene = get_scene("frictional")
    size = size_pile(scene)
    theory = sizing_theory(scene)
    assert theory.mu_w == pytest.approx(0.5 * 0.3)
    h = float(solve_analytical(theory, [0.65]).h[0])
    assert size.source == "theory" and size.predicted_flowing_depth == pytest.approx(h)
    assert size.depth == pytest.approx(2.0 + h + 24.0)
    assert size.particles == round(size.depth * PILE_PACKING * 16 * 10 / (math.pi / 6))


def test_frictionless_walls_need_an_explicit_depth():
    data = with_(sidewalls__kind="frictionless", sidewalls__friction=None, sidewalls__rolling_friction=None,
                 geometry__particles=None)
    with pytest.raises(InputError, match="geometry.depth or geometry.particles is required"):
        scene_from_mapping(data)


def test_units_convert_in_one_place():
    u = DemUnits(diameter=0.002, density=2500.0, gravity=9.81)
    assert u.to_si("time", 1.0) == pytest.approx(math.sqrt(0.002 / 9.81))
    assert u.to_si("stress", 1.0) == pytest.approx(2500 * 9.81 * 0.002)
    assert u.from_si("velocity", u.to_si("velocity", 3.0)) == pytest.approx(3.0)
    assert u.to_si("flow_rate", 1.0) == pytest.approx(0.002 ** 1.5 * 9.81 ** 0.5)


@pytest.mark.parametrize("numerics, message", [
    ({"target_stderr": 0.01}, r"numerics.target_stderr=0.01 needs numerics.max_flow_time"),
    ({"max_flow_time": 50.0, "flow_time": 100.0}, r"numerics.max_flow_time=50.0 is out of range: allowed >= "
                                                   r"numerics.flow_time=100"),
    ({"max_flow_time": 400.0, "steady_state": False}, r"numerics.max_flow_time needs numerics.steady_state=true"),
    ({"max_flow_time": 400.0, "target_stderr": 0.0}, r"numerics.target_stderr=0.0 is out of range"),
    ({"max_flow_time": 400.0, "target_stderr": -0.01}, r"numerics.target_stderr=-0.01 is out of range"),
])
def test_a_chunked_run_needs_a_cap_above_its_first_chunk_and_a_positive_target(numerics, message):
    data = base()
    data["numerics"].update(flow_time=100.0, steady_state=True)
    data["numerics"].update(numerics)
    with pytest.raises(InputError, match=message):
        scene_from_mapping(data)


def test_a_flow_stage_too_short_for_a_steady_state_is_refused():
    data = base()
    data["numerics"].update(flow_time=30.0, steady_state=True)
    with pytest.raises(InputError, match=r"numerics.flow_time=30.0 is too short .* allowed >= 40"):
        scene_from_mapping(data)
    data["numerics"]["steady_state"] = False
    assert scene_from_mapping(data)["numerics.flow_time"] == 30.0


@pytest.mark.parametrize("spread", [0.05, 0.1, 0.25])
def test_size_classes_have_mean_d_and_the_given_relative_spread(spread):
    s = scene_from_mapping(with_(material__size_spread=spread))
    x = np.array(s.size_classes)
    assert x.size == 5 and x.mean() == pytest.approx(1.0, abs=1e-15)
    assert x.std() == pytest.approx(spread, rel=1e-12)  # number-weighted, the classes equally numerous
    assert s.mean_particle_volume == pytest.approx(np.mean(x ** 3), rel=1e-15)
    mono = scene_from_mapping(with_(material__size_spread=None))
    assert mono.size_classes == (1.0,) and mono.mean_particle_volume == 1.0


def test_a_polydisperse_pile_of_the_same_depth_has_fewer_particles_in_proportion_to_its_mean_volume():
    mono = scene_from_mapping(with_(geometry__particles=None, geometry__depth=20.0, material__size_spread=None))
    poly = scene_from_mapping(with_(geometry__particles=None, geometry__depth=20.0,
                                     material__size_spread=0.2))
    ratio = size_pile(mono).particles / size_pile(poly).particles
    assert ratio == pytest.approx(poly.mean_particle_volume, rel=2e-3)
