"""The comparison with the theory: agreement on profiles built from the theory with known noise, and
disagreement when the theory is given a wrong parameter on real LIGGGHTS profiles."""
import functools
import math
import tomllib
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from synthetic import profiles_meta

from analysis.criteria import REALISATION_DOF, REALISATION_SPREAD
from analysis.judging.compare import compare
from analysis.judging.measured import per_block_numbers
from analysis.profiles.coarse_grain import CoarseGrainResults
from analysis.profiles.profile_file import read_profiles
from analysis.records import Parameter
from dem_cases import builtin_scene_text, scene_from_mapping
from liggghts_inputs.collisions import CollisionRecord
from surfaceflow.branch import sweep_full
from surfaceflow.infra.timeseries import blocked_stderr, with_extra_variance
from surfaceflow.parameters import TheoryParameters
from surfaceflow.restitution import effective_restitution

DATA = Path(__file__).parent / "data"
TAN, W, MU_W, BED = 0.62, 57.0, 0.25, 6.0


@functools.cache
def full_solution():
    sol = sweep_full(TheoryParameters(W=W, mu_w=MU_W), list(np.linspace(0.45, TAN, 6)))[-1]
    assert sol.success, sol.message
    return sol


@functools.cache
def built_to_agree():
    """The comparison of the case built to agree (computed once: each comparison solves the theory
    fifteen times for its bands)."""
    return compare(theory_results()[0], e=0.6, c=0.5)


def theory_results(noise=0.01, blocks=40, seed=0, drift=0.0):
    """Profiles that are the full solution's (reference set, W = 57) above a static bed at y = BED, with
    Gaussian noise of relative size ``noise`` per block."""
    data = tomllib.loads(builtin_scene_text("frictional"))
    data["numerics"].pop("initial_state", None)  # another gap: not the stored pile's scene
    data["sidewalls"].update(gap=W, friction=MU_W)
    data["inclination"]["tan_theta"] = TAN
    scene = scene_from_mapping(data)
    sol = full_solution()
    order = np.argsort(sol.profiles["y"])
    prof = {k: v[order] for k, v in sol.profiles.items()}
    y = np.arange(0.25, BED + sol.depths["paper"] + 6.0, 0.5)
    above = y - BED
    cos = 1 / math.sqrt(1 + TAN ** 2)

    def th(values, below):
        out = np.interp(above, prof["y"], values, right=0.0)
        return np.where(above < 0, below, out)

    p = th(prof["p"], sol.p_0 + 0.6 * cos * (BED - y))
    ratio = th(prof["stress_ratio"], 0.4)
    fields = {"volume_fraction": th(prof["nu"], 0.6), "velocity_x": th(prof["u"], 0.0),
              "granular_temperature": th(prof["T"], 0.0), "stress_yy": p, "stress_zz": p, "stress_xx": p,
              "shear_stress": ratio * p, "stress_ratio": ratio, "wall_normal_stress": p,
              "wall_shear_stress": MU_W * p, "wall_friction": np.full(y.shape, MU_W), "wall_slip_velocity": th(prof["u"], 0.0),
              "wall_contact_slip_velocity": th(prof["u"], 0.0), "wall_shear_stress_y": np.zeros(y.shape),
              "stress_zz_with_walls": p}
    fields["stress_xy"] = -fields["shear_stress"]
    rng = np.random.default_rng(seed)
    # each block is one point of the time series (a frame, in a real run); ``drift`` ramps the velocities
    ramp = 1 + drift * (np.arange(blocks) / (blocks - 1) - 0.5)
    per_block = {k: v[None, :] * (1 + noise * rng.standard_normal((blocks, y.size))) for k, v in fields.items()}
    for k in ("velocity_x", "wall_slip_velocity"):
        per_block[k] = per_block[k] * ramp[:, None]
    mean = {k: v.mean(axis=0) for k, v in per_block.items()}
    stderr = {k: v.std(axis=0, ddof=1) / math.sqrt(blocks) for k, v in per_block.items()}
    meta = profiles_meta(scene, blocks=blocks, kernel="heaviside", width=0.25, grid_spacing=0.5)
    blocked = CoarseGrainResults(y, mean, stderr, per_block, meta, {}, {})
    rows = per_block_numbers(blocked, TAN, W)
    series = {k: np.array([np.nan if r.get(k) is None else r[k] for r in rows]) for k in rows[0]}
    series["time"] = np.arange(blocks, dtype=float)
    series["kinetic_energy"] = np.array([0.5 * np.sum(b * b) for b in per_block["velocity_x"]])
    return CoarseGrainResults(y, mean, stderr, per_block, meta, series, {}), sol


def test_agrees_on_a_case_built_to_agree_and_its_ladder_catches_every_rung_that_moves_q_or_u_s_beyond_its_window():
    report = built_to_agree()
    verdicts = {c.name: c.verdict for c in report.comparisons}
    assert verdicts["flow_rate"] == "agree"
    # holdup and u_s: windows of 1-2 %, below twice the 2 % drift the steady-state test could miss
    for name in ("holdup", "surface_velocity", "depth_nu=0.5", "depth_nu=0.1"):
        assert verdicts[name] in ("agree", "inconclusive"), (name, report.comparisons)
        if verdicts[name] == "inconclusive":
            assert "drift" in report.comparison(name).resolution.reason
    # (depth_paper, to nu = 0.01, is not asserted: at a 1 % window the DEM's convention and the theory's differ,
    # docs/decisions/0003)
    joint = report.joint
    assert joint.dof == len(joint.members) - 1 and joint.bed_offset is not None
    rungs = {r.name: r for r in report.ladder.rungs}
    assert set(rungs) >= {"e + 0.02", "e - 0.05", "c x 2", "mu_w + 10 %", "L = 1", "mu(I)"}
    expected = [r for r in rungs.values() if r.expected]
    missed = [r for r in expected if not (r.caught_joint or r.caught_marginal)]
    assert len(expected) >= 10 and not missed, missed
    assert report.ladder.tells["e"] == "0.02" and report.ladder.tells["mu_w"] == "5 %"
    assert report.parameters["alpha"].value == pytest.approx(0.4, abs=0.02)
    assert report.parameters["mu_w"].source.startswith("measured")
    assert report.theory_scene.inputs["mu_w"].source.startswith("scene") and report.theory.solution == "full"
    assert report.comparison("flow_rate").verdict_scene == "agree"  # the scene's mu_w is the true one here
    assert report.comparison("holdup").verdict_scene in ("agree", "inconclusive")
    profiles = {q.name: q for q in report.profiles}
    assert profiles["volume_fraction"].verdict == "agree" and profiles["stress_ratio"].verdict == "agree"
    # u near the bed moves with where the bed is put (the bed-definition term): a window just above the target
    velocity = profiles["velocity"]
    assert velocity.verdict == "agree" or (velocity.verdict == "inconclusive" and velocity.resolution.window < 0.15)
    wall = report.walls.effective_friction  # a window of 0.02 %: only the drift the test could miss limits it
    assert wall.verdict == "agree" or (wall.verdict == "inconclusive" and "drift" in wall.resolution.reason)


def test_a_doubled_wall_friction_disagrees_on_the_case_built_to_agree():
    res, _ = theory_results()
    report = compare(res, e=0.6, c=0.5, mu_w=2 * MU_W, wrong_theories=False)
    verdicts = {c.name: c.verdict for c in report.comparisons}
    assert verdicts["holdup"] == "disagree" and verdicts["depth_paper"] == "disagree"
    assert report.parameters["mu_w"] == Parameter(2 * MU_W, "given")


def test_a_wrong_restitution_disagrees_on_the_case_built_to_agree():
    report = compare(theory_results()[0], e=0.95, c=0.5, wrong_theories=False)
    verdicts = {c.name: c.verdict for c in report.comparisons}
    assert verdicts["flow_rate"] == "disagree" or report.theory.error  # e = 0.95 leaves no dense layer or a wrong q


@functools.cache
def real(mu_w=None):
    """The comparison of the profiles of a real LIGGGHTS run of `default` (its stored verify output)."""
    collisions = CollisionRecord.read(DATA / "frictional_collisions.json")
    return (compare(read_profiles(DATA / "frictional_profiles.h5"), mu_w=mu_w, collisions=collisions,
                    wrong_theories=False), collisions)


def test_real_profiles_a_steady_window_inputs_from_their_sources_and_closed_balances():
    report, collisions = real()
    assert report.steady_state.steady and all(abs(d.relative) <= 0.02 for d in report.steady_state.drift.values())
    e = report.parameters["e"]
    assert e.value == pytest.approx(effective_restitution("seed", 0.9, 0.5, collisions.beta0()), rel=1e-12)
    assert e.source.startswith("mapping 'seed'") and 0 < e.uncertainty < 0.05
    assert report.parameters["mu_w"].source.startswith("measured: integral of tau_w over integral of sigma_yy above y_k")
    assert report.theory.solution == "full" and report.theory_scene.solution == "full"
    assert report.momentum_balance.verdict == "agree"  # the coarse-grained stresses balance the weight
    # the walls mobilise less than their friction, and the theory with the scene's μ_w is too shallow
    assert report.walls.effective_friction.verdict == "disagree" and report.walls.effective_friction.dem < 0.3
    assert report.comparison("holdup").verdict_scene == "disagree"


def test_real_profiles_walls_slide_fully_only_above_the_dense_layer_so_the_theory_with_their_friction_is_shallow():
    report, _ = real()
    sliding, whole = report.parameters["mu_w"], report.measured["wall_friction_on_p"]
    # where the walls slide (s/p >= k) they carry more friction than averaged over the creeping dense layer
    assert sliding.source.startswith("measured") and "where s/p = k" in sliding.source
    assert sliding.value - whole.value > 2 * math.hypot(sliding.uncertainty, whole.stderr)
    holdup = report.comparison("holdup")
    assert holdup.verdict == "disagree" and holdup.theory < holdup.dem  # the constant mu_w drags the dense layer too
    doubled, _ = real(mu_w=2 * sliding.value)
    assert doubled.comparison("holdup").verdict == "disagree" and doubled.comparison("depth_paper").verdict == "disagree"
    assert doubled.comparison("holdup").theory < holdup.theory


def test_a_drifting_window_gets_no_verdict():
    res, _ = theory_results(drift=0.08)  # u rises by 8 % across the window
    report = compare(res, e=0.6, c=0.5, wrong_theories=False)
    assert not report.steady_state.steady and report.steady_state.verdict == "drifting"
    assert report.steady_state.drift["flow_rate"].relative == pytest.approx(0.08, abs=0.02)
    assert {c.verdict for c in report.comparisons} <= {"not steady", "not comparable"}
    assert {c.verdict_scene for c in report.comparisons} <= {"not steady", "not comparable"}  # the scene's μ_w too
    assert {q.verdict for q in report.profiles} == {"not steady"}
    assert report.walls.effective_friction.verdict == "not steady"
    steady = built_to_agree()
    assert steady.steady_state.steady and steady.comparison("flow_rate").verdict == "agree"


def test_errors_come_from_each_numbers_own_series_with_student_t():
    res, _ = theory_results()
    report = built_to_agree()
    holdup = report.measured["holdup"]
    x = res.series["holdup"]
    blocked = blocked_stderr(x)
    assert blocked.dof >= 9 and blocked.stderr == pytest.approx(np.std(x, ddof=1) / np.sqrt(x.size), rel=0.5)
    # the blocked error and the scatter between realisations, which one run's series cannot see
    both = with_extra_variance(blocked, REALISATION_SPREAD * abs(blocked.mean), REALISATION_DOF, "")
    assert (holdup.stderr, holdup.dof) == (pytest.approx(both.stderr, rel=1e-12), both.dof)
    c = report.comparison("holdup")
    from scipy.stats import t
    assert c.bound == pytest.approx(t.ppf(0.975, holdup.dof) * holdup.stderr + 1.959963984540054 * c.theory_band)
    assert c.theory_band > 0  # alpha's spread over the bed definitions propagates through the full solution


def test_profile_verdicts_count_one_point_per_kernel_support():
    res, _ = theory_results()
    report = built_to_agree()
    u = report.profile("velocity")
    flowing = int(np.sum(u.in_flowing_layer))
    # heaviside half-width 0.25 on a 0.5 grid: bins of 0.5 d are independent; a lucy half-support of 1 d on
    # 0.25-spaced points counts every 8th
    assert 0 < u.points <= flowing
    lucy = replace(res, meta=res.meta.replace(kernel="lucy", width=1.0, grid_spacing=0.25))
    assert compare(lucy, e=0.6, c=0.5, wrong_theories=False).profile("velocity").points <= (flowing + 7) // 8 + 1


def test_the_shear_rate_bed_is_where_an_exponential_creep_has_slowed_its_shear_to_one_percent():
    from analysis.profiles.observables import shear_rate_bed
    # u' = a above y1 and a exp((y - y1)/lam) below: du/dy = 1 % of its largest value at y1 + lam ln 0.01
    y = np.arange(0.0, 40.0, 0.02)
    a, lam, y1 = 0.5, 2.0, 25.0
    u = np.where(y < y1, a * lam * np.exp((y - y1) / lam), a * lam + a * (y - y1))
    assert shear_rate_bed(y, u, 35.0) == pytest.approx(y1 + lam * math.log(0.01), abs=2e-3)
    assert shear_rate_bed(y, np.zeros_like(y), 35.0) is None  # no shear, no bed


def test_the_bed_definition_term_spans_the_creep_beds_the_shear_rate_bed_among_them():
    report, _ = real()
    assert report.measured["alpha_bed_shear"].value is not None
    assert "bed definition" in report.theory.band_terms or "bed definition" in report.theory.band_incomplete
    assert report.parameters["alpha"].components == {"statistical": report.parameters["alpha"].uncertainty}


def test_a_band_whose_one_side_leaves_the_flowing_regime_takes_the_one_sided_difference():
    from analysis.judging.prediction import predict
    # e = 0.9 at tan θ = 0.5, W = 10: alpha − 0.1 puts the stopping angle above tan θ (no flow), alpha + 0.1 flows
    inputs = {"e": Parameter(0.9, "given"), "alpha": Parameter(0.1672, "given", 0.1), "c": Parameter(0.5, "given"),
              "mu_w": Parameter(0.2233, "given")}
    pred = predict(inputs, 0.5, 10.0)
    assert pred.solution == "full" and pred.band_incomplete == ["alpha"]
    shifted = predict({**inputs, "alpha": Parameter(0.2672, "given")}, 0.5, 10.0)
    for k in ("holdup", "flow_rate"):  # the same solve from another guess: equal to the collocation's tolerance
        assert pred.band[k] == pytest.approx(abs(shifted.numbers[k] - pred.numbers[k]), rel=2e-3)


@functools.cache
def control(**given):
    """The comparison of the real LIGGGHTS profiles of the `default` scene, the positive control
    (frictionless spheres, its main job's verify output: tests/data/default_profiles.h5)."""
    collisions = CollisionRecord.read(DATA / "default_collisions.json")
    return compare(read_profiles(DATA / "default_profiles.h5"), collisions=collisions, wrong_theories=not given, **given)


def test_the_positive_control_with_the_friction_of_its_sliding_walls_flows_too_slowly():
    report = control()
    assert report.steady_state.steady and all(abs(d.relative) <= 0.02 for d in report.steady_state.drift.values())
    e = report.parameters["e"]
    assert e.value == 0.9 and e.uncertainty == 0.0 and "beta0 = -1 for frictionless contacts" in e.source
    assert report.theory.solution == "full"
    # the walls slide above y_k and mobilise nearly their friction 0.3 there, against 0.22 over the whole layer
    mu_w = report.parameters["mu_w"]
    assert report.measured["wall_friction_on_p"].value < mu_w.value - 2 * mu_w.uncertainty < 0.3
    assert report.measured["sliding_base"].value > report.measured["bed"].value + 5
    for name in ("flow_rate", "surface_velocity"):  # no bed moves mu_w: windows of tens of per cent, not 70 %
        c = report.comparison(name)
        assert c.verdict == "disagree" and c.theory < c.dem and c.resolution.window < 0.3, c
        assert c.resolution.dominant.startswith("mu_w")
    assert report.comparison("depth_paper").verdict == "disagree"
    assert report.momentum_balance.verdict == "agree"


def test_the_positive_control_disagrees_with_fully_mobilised_walls_and_with_a_wrong_restitution():
    report = control()
    # the theory's own assumption, μ_w = the particle-wall friction 0.3: averaged over the layer the walls mobilise 0.22
    assert report.walls.effective_friction.verdict == "disagree"
    assert report.comparison("flow_rate").verdict_scene == "disagree"
    assert control(mu_w=0.3).comparison("flow_rate").verdict == "disagree"
    wrong_e = control(e=0.6)
    assert wrong_e.comparison("flow_rate").verdict == "disagree" and wrong_e.comparison("depth_paper").verdict == "disagree"


def test_a_measured_wall_friction_outside_the_theorys_range_is_a_finding_not_a_refused_flag():
    from analysis.judging.prediction import predict
    inputs = {"e": Parameter(0.9, "given"), "alpha": Parameter(0.17, "given"), "c": Parameter(0.5, "given"),
              "mu_w": Parameter(-1e-4, "measured: integral of tau_w over integral of sigma_yy")}
    pred = predict(inputs, 0.5, 10.0)
    assert pred.solution == "none" and pred.error.startswith("the measured μ_w = -0.0001 is outside the theory's range")
    assert "the walls carry no shear" in pred.error and "--mu-w" not in pred.error
    given = predict({**inputs, "mu_w": Parameter(-1e-4, "given")}, 0.5, 10.0)
    assert given.error == "mu_w=-0.0001 is out of range: allowed [1e-06, 1e+06]"


def test_the_comparison_report_round_trips():
    # here, beside the case it round-trips, so that the module's cached comparison serves it
    from analysis.records import ComparisonReport
    report = built_to_agree()
    back = ComparisonReport.from_json(report.to_json())
    assert back.to_dict() == report.to_dict()
    assert back.comparison("holdup").verdict == report.comparison("holdup").verdict
    assert back.walls.effective_friction.theory == report.walls.effective_friction.theory
