"""The sidewall friction law: its limits in the theory (a saturated law is the constant K μ_max; no
friction at rest), the fit recovering the law a synthetic profile was built with, and the real profiles."""
import functools
import math
import tomllib
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from synthetic import campaign_directory, profiles_meta

from analysis.profiles.coarse_grain import CoarseGrainResults
from analysis.profiles.profile_file import read_profiles
from analysis.studies.wall_law import chi2_per_point, fit_wall_law, pooled_fit, wall_law_study, write_wall_law
from analysis.study_records import CampaignWallLawRecord, WallLawFit, WallLawRecord
from dem_cases import builtin_scene_text, scene_from_mapping
from surfaceflow.full import solve_full, solve_with_wall_law
from surfaceflow.infra.errors import InvalidParameter
from surfaceflow.parameters import TheoryParameters
from surfaceflow.wall_law import WallFrictionLaw

DATA = Path(__file__).parent / "data"
PARAMS = TheoryParameters(e=0.744, alpha=0.229, mu_w=0.215, W=10.0)


@functools.cache
def constant():
    sol = solve_full(PARAMS, 0.65)
    assert sol.success, sol.message
    return sol


def test_the_law_is_zero_at_rest_and_saturates_at_k_mu_max():
    law = WallFrictionLaw(0.3, 2.0, 0.8, 0.94)
    assert law(0.0) == 0.0 and law(1e6) == pytest.approx(0.3 * 0.94, rel=1e-12)
    assert law(2.0) == pytest.approx(0.94 * 0.3 * (1 - math.exp(-1.0)), rel=1e-12)
    assert np.all(np.diff(law(np.linspace(0, 50, 200))) >= 0)
    with pytest.raises(InvalidParameter, match="xi_0"):
        WallFrictionLaw(0.3, 0.0)


def test_a_saturated_law_in_the_theory_is_the_constant_friction_k_mu_max():
    saturated = solve_with_wall_law(PARAMS, 0.65, WallFrictionLaw(0.3, 1e-6, 1.0, 0.94), constant())
    same = solve_full(TheoryParameters(e=0.744, alpha=0.229, mu_w=0.3 * 0.94, W=10.0), 0.65)
    assert saturated.success and same.success
    assert saturated.holdup == pytest.approx(same.holdup, rel=1e-3) and saturated.q == pytest.approx(same.q, rel=1e-3)


def test_a_law_that_lets_the_slow_bed_slip_freely_holds_more_than_its_saturated_value():
    law = WallFrictionLaw(0.3, 2.0, 0.8, 0.94)
    sol = solve_with_wall_law(PARAMS, 0.65, law, constant())
    saturated = solve_with_wall_law(PARAMS, 0.65, WallFrictionLaw(0.3, 1e-6, 1.0, 0.94), constant())
    assert sol.success and sol.holdup > saturated.holdup  # less wall support: a deeper layer at the same angle


def test_a_law_the_direct_solve_misses_is_reached_from_the_constant_friction():
    # W = 6, tan θ = 0.5 with the law pooled over the scaling campaign's five steady W = 6 and 10 cases: from the
    # constant-μ_w solution the direct solve meets a singular Jacobian (and so did the saturated law K μ_max)
    params = TheoryParameters(e=0.9, alpha=0.18205325803948194, mu_w=0.19859859714268213, W=6.0)
    law = WallFrictionLaw(0.3, 1.370798439864575, 0.9829000417520024, 1.025715147051085)
    start = solve_full(params, 0.5)
    assert start.success, start.message
    assert not solve_full(params, 0.5, guess=start, wall_friction_law=law).success  # the continuation is needed
    sol = solve_with_wall_law(params, 0.5, law, start)
    # the same solution by another path: ξ₀ stepped up from 1.26, where the direct solve converges
    chain = start
    for xi_0 in (1.26, 1.30, 1.33, law.xi_0):
        chain = solve_full(params, 0.5, guess=chain, wall_friction_law=replace(law, xi_0=xi_0))
        assert chain.success, chain.message
    assert sol.success, sol.message
    assert sol.holdup == pytest.approx(chain.holdup, rel=1e-3) and sol.q == pytest.approx(chain.q, rel=1e-3)


def synthetic(law: WallFrictionLaw, blocks=20, noise=0.01, seed=3):
    """Profiles whose wall friction τ_w/σ_w is law.mobilised(u/T^½) μ_max with noise, u and T given."""
    data = tomllib.loads(builtin_scene_text("frictional"))
    data["numerics"].pop("initial_state")
    scene = scene_from_mapping(data)
    y = np.arange(0.125, 40.0, 0.25)
    u = np.where(y > 10, 0.02 * (y - 10) ** 2, 0.001 * np.exp(y - 10))
    T = 0.01 + 0.01 * np.clip(y - 10, 0, None)
    nu = np.where(y < 35, 0.58, 0.0)
    sw = np.clip(35 - y, 0.0, None)
    mob = law.mobilised(u / np.sqrt(T)) * law.mu_max
    fields = {"volume_fraction": nu, "velocity_x": u, "granular_temperature": T, "wall_normal_stress": sw,
              "stress_yy": sw / law.janssen, "wall_shear_stress": mob * sw, "wall_friction": mob,
              "shear_stress": 0.4 * sw, "stress_ratio": np.full(y.shape, 0.4), "wall_shear_stress_y": 0.0 * sw,
              "stress_zz_with_walls": sw, "wall_slip_velocity": u, "wall_contact_slip_velocity": u}
    rng = np.random.default_rng(seed)
    per_block = {k: v[None, :] * (1 + noise * rng.standard_normal((blocks, y.size))) for k, v in fields.items()}
    per_block["wall_contact_slip_velocity"] = per_block["velocity_x"]  # contact points sliding with the mean flow
    mean = {k: v.mean(axis=0) for k, v in per_block.items()}
    stderr = {k: v.std(axis=0, ddof=1) / math.sqrt(blocks) for k, v in per_block.items()}
    meta = profiles_meta(scene, blocks=blocks, kernel="heaviside", width=0.125, grid_spacing=0.25)
    return CoarseGrainResults(y, mean, stderr, per_block, meta, {}, {})


def test_the_fit_recovers_the_law_the_profiles_were_built_with():
    law = WallFrictionLaw(0.3, 2.0, 0.8, 0.94)
    fit = fit_wall_law(synthetic(law))
    assert fit.success, fit.message
    assert fit.xi_0 == pytest.approx(2.0, abs=3 * fit.xi_0_stderr + 0.02)
    assert fit.n == pytest.approx(0.8, abs=3 * fit.n_stderr + 0.02)
    assert fit.mu_max == 0.3 and fit.janssen == pytest.approx(0.94, rel=0.01)
    assert 0.3 < fit.chi2_per_dof < 3.0 and fit.slip_chi2_per_dof is not None  # slip = u here: the same fit
    assert fit.slip_chi2_per_dof == pytest.approx(fit.chi2_per_dof, rel=1e-6)


@functools.cache
def real():
    return wall_law_study(read_profiles(DATA / "frictional_profiles.h5"), e=0.744)


def test_real_profiles_give_a_law_and_both_theories_against_the_dem(tmp_path):
    record = real()
    assert record.fit.success and 0 < record.fit.xi_0 < 20 and record.fit.points >= 10
    names = {c.name for c in record.constant}
    assert {"holdup", "flow_rate", "depth_paper"} <= names
    assert {c.name for c in record.law} == names
    for c in record.constant + record.law:
        assert c.verdict in ("agree", "disagree", "not comparable")
    written = write_wall_law(record, tmp_path)
    assert WallLawRecord.read(tmp_path / "wall_law.json") == record
    assert (tmp_path / written[1]).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_command_writes_the_study_and_refuses_bad_input_in_one_line(tmp_path):
    import json
    import subprocess
    import sys
    profiles = str(DATA / "frictional_profiles.h5")
    out = subprocess.run([sys.executable, "-m", "surfaceflow", "wall-law", profiles, "-o", str(tmp_path / "w"), "--e", "0.744",
                          "--json"], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout)["fit"]["points"] == real().fit.points
    bad = subprocess.run([sys.executable, "-m", "surfaceflow", "wall-law", profiles, "-o", str(tmp_path / "b"), "--e", "1"],
                         capture_output=True, text=True)
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1 and "--e=" in bad.stderr
    assert not (tmp_path / "b").exists()


def points_on(xi_0, n, xi, noise=0.0, seed=0):
    """A fit's points exactly on the law (ξ₀, n), with relative σ = 1 %, shifted by ``noise`` σ at random."""
    xi = np.asarray(xi, float)
    y = 1 - np.exp(-((xi / xi_0) ** n))
    s = 0.01 * y
    y = y + noise * s * np.random.default_rng(seed).standard_normal(xi.size)
    return WallLawFit(success=True, message="synthetic", mu_max=0.3, xi_0=xi_0, xi_0_stderr=0.1, n=n, n_stderr=0.1,
                      correlation=0.0, chi2_per_dof=1.0, points=int(xi.size), janssen=0.94, xi=xi.tolist(),
                      mobilised=y.tolist(), mobilised_stderr=s.tolist())


def test_one_law_pooled_from_cases_on_it_is_that_law_and_a_case_on_another_stands_out():
    a, b = points_on(3.0, 0.9, np.geomspace(0.5, 20, 9)), points_on(3.0, 0.9, np.geomspace(1, 40, 7))
    pooled = pooled_fit([a, b, WallLawFit.failed("no walls", 0.3)])
    assert pooled.success and pooled.points == 16 and pooled.janssen is None and pooled.mu_max == 0.3
    assert pooled.xi_0 == pytest.approx(3.0, rel=1e-6) and pooled.n == pytest.approx(0.9, rel=1e-6)
    assert chi2_per_point(a, pooled.xi_0, pooled.n) < 1e-9
    other = points_on(9.0, 0.9, np.geomspace(1, 40, 7))
    mixed = pooled_fit([a, other])
    assert mixed.chi2_per_dof > 100 and "does not fit every case" in mixed.message  # two laws do not pool into one
    assert "consistent with one law" in pooled.message
    assert chi2_per_point(other, mixed.xi_0, mixed.n) > 100 and chi2_per_point(other, 9.0, 0.9) < 1e-9
    assert not pooled_fit([WallLawFit.failed("no walls", 0.3)]).success


def test_the_campaign_command_pools_its_cases_and_feeds_the_one_law_to_each_case(tmp_path):
    import subprocess
    import sys
    text = 'name = "pool"\nbase = "frictional"\ndrop = ["numerics.initial_state"]\n' \
           '[[axes]]\nfield = "sidewalls.gap"\nvalues = [9.0, 10.0, 11.0]\n'
    root = campaign_directory(tmp_path / "c", text, drifting_label="gap-11")  # every case the same profiles
    out = subprocess.run([sys.executable, "-m", "surfaceflow", "campaign", "wall-law", str(root)], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    record = CampaignWallLawRecord.read(root / "campaign_wall_law.json")
    own = real().fit
    # the same profiles twice: the pooled law is each case's own
    assert record.pooled.points == 2 * own.points
    assert record.pooled.xi_0 == pytest.approx(own.xi_0, rel=1e-4) and record.pooled.n == pytest.approx(own.n, rel=1e-4)
    assert set(record.cases) == {"gap-9", "gap-10"} and "not steady" in record.excluded["gap-11"]
    for case in record.cases.values():
        assert case.law_source.startswith("fitted to campaign pool")
        assert {c.name for c in case.law} == {c.name for c in real().law}
        assert [c.theory for c in case.law] == pytest.approx([c.theory for c in real().law], rel=1e-3)
    assert (root / "campaign_wall_law.md").read_text().count("| gap-") == 2
    assert "one law for 2 case(s)" in out.stdout


def test_the_law_band_shifts_along_the_principal_axes_of_xi_0_and_n():
    from analysis.studies.wall_law import law_shape_axes
    s0, sn, rho = 0.7, 0.12, 0.9
    C = np.array([[s0 ** 2, rho * s0 * sn], [rho * s0 * sn, sn ** 2]])
    axes = law_shape_axes(s0, sn, rho)
    np.testing.assert_allclose(sum(sig ** 2 * np.outer(v, v) for sig, v in axes), C, rtol=1e-12, atol=1e-15)
    # a linear response g·(ξ₀, n): the central differences along the axes add up to gᵀ C g exactly
    g = np.array([3.0, -20.0])
    band2 = sum((0.5 * ((g @ (sig * v)) - (g @ (-sig * v)))) ** 2 for sig, v in axes)
    assert band2 == pytest.approx(g @ C @ g, rel=1e-12)
    assert band2 < (g[0] * s0) ** 2 + (g[1] * sn) ** 2  # shifted one at a time the shared error counts twice
