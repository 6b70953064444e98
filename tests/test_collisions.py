"""Binary collisions in the real LIGGGHTS against the contact model's known limits: frictionless
contacts keep their tangential velocity (β = −1), normal impacts rebound with the e_n that was set,
and sliding impacts follow Walton's line with the friction that was set."""
import shutil
import subprocess
import sys
import tomllib

import pytest

from dem_cases import builtin_scene_text, scene_from_mapping
from liggghts_inputs.collisions import CollisionRecord, run_collisions

pytestmark = pytest.mark.skipif(shutil.which("liggghts") is None,
                                reason="LIGGGHTS is not installed (scripts/setup.sh installs it)")


def smoke(friction=None, restitution=0.6):
    """The smoke scene with particles of ``restitution`` and, if ``friction`` is given, that friction between
    frictionless walls; else particle friction 0.5 between its frictional walls (0.3), without rolling friction."""
    data = tomllib.loads(builtin_scene_text("smoke"))
    data["material"]["restitution"] = restitution
    if friction is not None:
        data["material"]["friction"] = friction
        data["sidewalls"] = {"kind": "frictionless", "gap": 4.0}
        data["outputs"]["wall_forces"] = False
    else:
        data["material"]["friction"] = 0.5
        data["sidewalls"].pop("rolling_friction", None)
    return scene_from_mapping(data)


def test_frictionless_contacts_give_beta_minus_one_and_normal_impacts_the_set_restitution(tmp_path):
    record = run_collisions(smoke(friction=0.0, restitution=0.8), tmp_path)
    for impact in record.impacts:
        if impact.tangential_restitution is None:
            continue
        if impact.kind == "wall":  # a flat wall's normal never turns: -1 to the dump's precision
            assert impact.tangential_restitution == pytest.approx(-1.0, abs=1e-4), impact
        else:  # two spheres' line of centres turns by about the overlap over d while they touch
            assert impact.tangential_restitution == pytest.approx(-1.0, abs=0.05), impact
        if impact.angle == 0.0:
            assert impact.normal_restitution == pytest.approx(0.8, abs=2e-3), impact
    assert set(record.summary) == {"pair", "wall"} and record.summary["pair"]["sliding_friction"] is None


def test_frictional_impacts_stick_near_normal_incidence_and_slide_with_the_set_friction(tmp_path):
    record = run_collisions(smoke(), tmp_path)  # particle friction 0.5, wall friction 0.3
    pair, wall = record.summary["pair"], record.summary["wall"]
    assert pair["normal_restitution"] == pytest.approx(0.6, abs=2e-3)
    assert -0.3 < pair["beta0"] < 0.3 and -0.3 < wall["beta0"] < 0.3
    assert pair["sliding_friction"] == pytest.approx(0.5, rel=0.1)
    assert wall["sliding_friction"] == pytest.approx(0.3, rel=0.1)
    assert CollisionRecord.read(tmp_path / "collisions.json") == record
    assert (tmp_path / "collisions.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_command_prints_the_summary(tmp_path):
    out = subprocess.run([sys.executable, "-m", "surfaceflow", "collide", "smoke", "-o", str(tmp_path)], capture_output=True,
                         text=True)
    assert out.returncode == 0, out.stderr
    assert "pair impacts: e_n = 0.899" in out.stdout and "(set 0.9), beta0 = " in out.stdout


@pytest.mark.parametrize("name, e, spread", [
    # default, frictionless: no tangential force, so beta0 = -1 and every mapping gives e = e_n exactly
    ("default", 0.9, 0.0),
    # smoke: default's particles with soft contacts, so that the quick look has a theory
    ("smoke", 0.9, 0.0),
    # glass: chosen so that the seed's mapping with the measured beta0 gives the paper's e = 0.6, and
    # Chialvo-Sundaresan's within 0.01 of it
    ("glass", 0.61, 0.005),
])
def test_the_built_in_materials_map_to_the_effective_restitution_their_scenes_state(tmp_path, name, e, spread):
    from analysis.judging.measured import mapped_restitution
    from dem_cases import get_scene

    scene = get_scene(name)
    record = run_collisions(scene, tmp_path)
    mapped = mapped_restitution(scene, "seed", record)
    assert mapped.value == pytest.approx(e, abs=0.005), mapped.source
    assert mapped.uncertainty <= spread, mapped.source
    if name in ("default", "smoke"):
        assert "beta0 = -1 for frictionless contacts" in mapped.source
