"""Coarse-graining real LIGGGHTS output: a static pile balances its weight; binary = text dumps."""
import shutil
import tomllib

import numpy as np
import pytest

from analysis.particles.store import ParticleStore, ingest_run
from analysis.profiles.coarse_grain import CoarseGrainer
from dem_cases import builtin_scene_text, scene_from_mapping
from liggghts_inputs.run import run_scene

pytestmark = pytest.mark.skipif(shutil.which("liggghts") is None, reason="LIGGGHTS is not installed")

TAN_THETA = 0.1


def pile_scene(fmt="text"):
    data = tomllib.loads(builtin_scene_text("smoke"))
    data["name"] = "static_pile"
    # frictional monodisperse particles (e_n = 0.6, friction 0.5), far below their angle of repose at TAN_THETA
    data["material"].update(restitution=0.6, friction=0.5)
    data["material"].pop("size_spread", None)
    data["sidewalls"] = {"kind": "none", "gap": 5.0}  # z periodic: no wall carries any weight
    data["geometry"].update(length=5.0, particles=400)
    data["inclination"]["tan_theta"] = TAN_THETA  # far below the angle of repose: the pile stays put
    data["numerics"].update(settle_time=12.0, flow_time=6.0)  # smoke: steady_state = false
    data["outputs"].update(wall_forces=False, snapshot_format=fmt)
    return scene_from_mapping(data)


@pytest.fixture(scope="module")
def pile(tmp_path_factory):
    out = tmp_path_factory.mktemp("pile")
    record = run_scene(pile_scene(), out / "run", progress=False)
    assert record.status == "completed", record.reason
    ingest_run(out / "run", out / "p.h5")
    return out


def test_static_pile_contact_stress_balances_the_weight(pile):
    with ParticleStore(pile / "p.h5") as store:
        res = CoarseGrainer(store, "heaviside", 0.5, t_start=0.0).run().results
    f, e = res.fields, res.stderr
    cos = 1 / np.sqrt(1 + TAN_THETA ** 2)
    nu = f["volume_fraction"]
    dy = res.y[1] - res.y[0]
    # P_yy(y_k) = cos θ ∫_{y_k}^top ν dy, with the bin averages of ν (second-order accurate)
    weight_above = cos * (np.cumsum(nu[::-1])[::-1] - 0.5 * nu) * dy
    top = res.y[nu > 0.3].max()
    bulk = (res.y > 3.0) & (res.y < top - 1.5)
    assert bulk.sum() >= 3
    p = f["stress_yy"][bulk]
    assert np.all(np.abs(p - weight_above[bulk]) <= 3 * e["stress_yy"][bulk] + 0.06 * weight_above[bulk])
    # and the shear holds the downslope weight: s/p = tan θ (Eq. 4 without walls)
    np.testing.assert_allclose(f["stress_ratio"][bulk], TAN_THETA, atol=0.02)
    assert np.all(f["kinetic_stress_yy"][bulk] < 1e-3 * p)  # static: the contacts carry it all


def test_binary_and_text_dumps_give_the_same_store(pile, tmp_path):
    record = run_scene(pile_scene("binary"), tmp_path / "run", progress=False)
    assert record.status == "completed", record.reason
    ingest_run(tmp_path / "run", tmp_path / "b.h5")
    with ParticleStore(pile / "p.h5") as text, ParticleStore(tmp_path / "b.h5") as binary:
        assert text.time.size == binary.time.size
        last = text.time.size - 1
        a = text.frames(last, last + 1, ["position", "velocity"])
        b = binary.frames(last, last + 1, ["position", "velocity"])
        np.testing.assert_allclose(a["position"], b["position"], rtol=1e-5, atol=1e-9)  # text keeps 6 digits
        np.testing.assert_allclose(a["velocity"], b["velocity"], rtol=1e-4, atol=1e-7)
