"""The comparison with the theory: agreement on profiles built from the theory with known noise, and
disagreement when the theory is given a wrong parameter on real LIGGGHTS profiles."""
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest
from synthetic import profiles_meta

from analysis.coarse_grain import CoarseGrainResults, read_profiles
from analysis.compare import compare
from analysis.records import Parameter
from dem_cases import builtin_scene_text, scene_from_mapping
from surfaceflow.analytical import solve_analytical
from surfaceflow.parameters import TheoryParameters

DATA = Path(__file__).parent / "data"
TAN, W, MU_W, BED = 0.62, 57.0, 0.25, 6.0


def theory_results(noise=0.01, blocks=10, seed=0):
    """Profiles that are the theory's (reference set, W = 57) above a static bed at y = BED, with
    Gaussian noise of relative size ``noise`` per block."""
    data = tomllib.loads(builtin_scene_text("default"))
    data["sidewalls"].update(gap=W, friction=MU_W)
    data["inclination"]["tan_theta"] = TAN
    scene = scene_from_mapping(data)
    params = TheoryParameters(W=W, mu_w=MU_W)
    sol = solve_analytical(params, [TAN])
    prof = sol.profiles(n_dense=400, n_diffuse=100)
    y = np.arange(0.25, BED + sol.h[0] + 6.0, 0.5)
    above = y - BED
    cos = 1 / math.sqrt(1 + TAN ** 2)

    def th(values, below):
        out = np.interp(above, prof.y[0], values[0], right=0.0)
        return np.where(above < 0, below, out)

    p = th(prof.p, sol.p_0[0] + 0.6 * cos * (BED - y))
    ratio = th(prof.stress_ratio, 0.4)
    fields = {"volume_fraction": th(prof.nu, 0.6), "velocity_x": th(prof.u, 0.0),
              "granular_temperature": th(prof.T, 0.0), "stress_yy": p, "stress_zz": p, "stress_xx": p,
              "shear_stress": ratio * p, "stress_ratio": ratio, "wall_normal_stress": p,
              "wall_shear_stress": MU_W * p, "wall_friction": np.full(y.shape, MU_W), "wall_slip_velocity": th(prof.u, 0.0)}
    fields["stress_xy"] = -fields["shear_stress"]
    rng = np.random.default_rng(seed)
    per_block = {k: v[None, :] * (1 + noise * rng.standard_normal((blocks, y.size))) for k, v in fields.items()}
    mean = {k: v.mean(axis=0) for k, v in per_block.items()}
    stderr = {k: v.std(axis=0, ddof=1) / math.sqrt(blocks) for k, v in per_block.items()}
    return CoarseGrainResults(y, mean, stderr, per_block, profiles_meta(scene)), sol


def test_agrees_on_a_case_built_to_agree():
    res, sol = theory_results()
    report = compare(res, e=0.6, c=0.5)
    verdicts = {c.name: c.verdict for c in report.comparisons}
    for name in ("holdup", "flow_rate", "surface_velocity", "depth_paper", "depth_nu=0.5", "depth_nu=0.1"):
        assert verdicts[name] == "agree", (name, report.comparisons)
    assert report.parameters["alpha"].value == pytest.approx(0.4, abs=0.02)
    assert report.parameters["mu_w"].source.startswith("scene")
    profiles = {q.name: q.verdict for q in report.profiles}
    assert profiles["velocity"] == "agree" and profiles["volume_fraction"] == "agree"
    assert report.walls.effective_friction.verdict == "agree"


def test_a_doubled_wall_friction_disagrees_on_the_case_built_to_agree():
    res, _ = theory_results()
    report = compare(res, e=0.6, c=0.5, mu_w=2 * MU_W)
    verdicts = {c.name: c.verdict for c in report.comparisons}
    assert verdicts["holdup"] == "disagree" and verdicts["depth_paper"] == "disagree"
    assert report.parameters["mu_w"] == Parameter(2 * MU_W, "given")


def test_real_profiles_agree_with_the_measured_wall_friction_and_not_with_twice_it():
    res = read_profiles(DATA / "default_profiles.h5")  # coarse-grained from a real LIGGGHTS run of `default`
    first = compare(res)
    eff = first.walls.effective_friction.dem
    assert 0.05 < eff < first.parameters["mu_w"].value  # the walls do not mobilise their friction
    assert first.momentum_balance.verdict == "agree"  # the coarse-grained stresses balance the weight
    good = {c.name: c.verdict for c in compare(res, mu_w=eff).comparisons}
    bad = {c.name: c.verdict for c in compare(res, mu_w=2 * eff).comparisons}
    assert good["holdup"] == "agree" and good["depth_paper"] == "agree"
    assert bad["holdup"] == "disagree" and bad["depth_paper"] == "disagree"
