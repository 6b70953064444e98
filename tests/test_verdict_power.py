"""What a verdict can reject: its resolution and budget, the joint test, the ladder of wrong theories, and
replicas — exact answers on tiny inputs, then the case built to agree and the positive control."""
import math
import shutil

import numpy as np
import pytest
from scipy.stats import chi2
from test_compare import control

from analysis.criteria import THEORY_Z
from analysis.judging.joint import chi_square, joint_test, student_variance
from analysis.judging.resolution import INCONCLUSIVE, judged, resolution, theory_variances
from analysis.records import Parameter, Prediction
from analysis.studies.replicas import replica_number
from dem_cases import get_scene
from dem_cases.campaign import replica_campaign
from surfaceflow.infra.errors import InputError


def test_a_window_is_the_bound_over_the_theory_and_its_budget_the_shares_of_its_variance():
    res = resolution(2.0, 10.0, 1.0, {"alpha: statistical": 3.0}, target=0.1, detectable=None)
    assert res.window == 0.2 and res.budget == {"DEM noise": 0.25, "alpha: statistical": 0.75}
    assert res.dominant == "alpha: statistical" and not res.conclusive and "wider than" in res.reason
    assert resolution(0.5, -10.0, 0.5, {}, target=0.1, detectable=None).window == 0.05


def test_a_wide_window_cannot_agree_but_can_disagree_and_a_missed_drift_decides_neither():
    wide = resolution(2.0, 10.0, 1.0, {}, target=0.1, detectable=None)
    assert judged("agree", wide) == INCONCLUSIVE and judged("disagree", wide, 0.5) == "disagree"
    sharp = resolution(0.5, 10.0, 0.5, {}, target=0.1, detectable=None)
    assert sharp.conclusive and judged("agree", sharp) == "agree"
    drifting = resolution(0.5, 10.0, 0.5, {}, target=0.1, detectable=0.04)  # 0.04 > half of 0.05
    assert judged("agree", drifting) == INCONCLUSIVE
    assert judged("disagree", drifting, 0.08) == INCONCLUSIVE  # within 0.05 + 0.04: a missed drift explains it
    assert judged("disagree", drifting, 0.10) == "disagree"
    assert judged("not steady", drifting) == "not steady"


def test_an_inputs_term_is_split_over_its_named_parts_by_their_variances():
    inputs = {"alpha": Parameter(0.2, "measured", 5.0, {"statistical": 3.0, "bed": 4.0})}
    prediction = Prediction(inputs=inputs, solution="full", numbers={}, band={}, analytical={})
    parts = theory_variances(prediction, {"alpha": 1.0, "discretisation": 0.5})
    z2 = THEORY_Z ** 2
    assert parts["alpha: statistical"] == pytest.approx(z2 * 9 / 25)
    assert parts["alpha: bed"] == pytest.approx(z2 * 16 / 25)
    assert parts["theory discretisation"] == pytest.approx(z2 * 0.25)


def test_the_joint_statistic_is_the_residual_in_the_combined_covariance():
    assert chi_square(np.array([1.0, 2.0]), np.array([1.0, 4.0]), np.zeros((0, 2))) == pytest.approx(2.0)
    # a theory term along the first member adds its square there: C = diag(2, 4)
    assert chi_square(np.array([1.0, 2.0]), np.array([1.0, 4.0]), np.array([[1.0, 0.0]])) == pytest.approx(1.5)
    # a term along (1, 1) explains a residual along it: only the DEM's share is left
    shift = np.array([[10.0, 10.0]])
    assert chi_square(np.array([10.0, 10.0]), np.ones(2), shift) == pytest.approx(200 / 201)
    test = joint_test(["a", "b"], [1.0, 2.0], [1.0, 4.0], np.zeros((0, 2)), {"agree": 2, "disagree": 0})
    assert test.dof == 2 and test.p_value == pytest.approx(chi2.sf(2.0, 2)) and test.verdict == "agree"
    assert student_variance(np.array([1.0]), 4)[0] == pytest.approx(2.0)  # ν/(ν − 2)
    assert joint_test([], [], [], np.zeros((0, 0)), {}).verdict == "not comparable"


def test_every_verdict_of_the_control_states_its_resolution_and_the_ladder_is_in_its_report():
    report = control()
    for item in [*report.comparisons, *report.profiles, report.walls.effective_friction]:
        if item.verdict == "not comparable":
            continue
        res = item.resolution
        assert res is not None and res.target == 0.1 and res.reason, item.name
        assert res.window is None or (res.budget and abs(sum(res.budget.values()) - 1) < 1e-9)
        if item.verdict == "agree":
            assert res.conclusive
    flow = report.comparison("flow_rate").resolution
    assert flow.dominant.startswith("mu_w")  # q follows the sliding walls' friction; the bed moves only α
    assert report.joint is not None and report.joint.dof == len(report.joint.members) - 1
    assert report.ladder is not None and len(report.ladder.rungs) == 12
    assert set(report.ladder.tells) == {"e", "c", "mu_w", "L"}


def test_replica_statistics_are_exact():
    n = replica_number("q", [1.0, 2.0, 3.0], [1.0, 1.0, 1.0])
    assert (n.mean, n.replica_sd, n.mean_stderr, n.ratio, n.chi2, n.dof) == (2.0, 1.0, 1.0, 1.0, 2.0, 2)
    assert n.p_value == pytest.approx(math.exp(-1.0))
    assert replica_number("q", [1.0, None], [1.0, None]).mean is None


def test_replicas_are_the_scene_with_consecutive_seeds_the_first_the_scene_itself():
    scene = get_scene("smoke")
    campaign = replica_campaign(scene, 3)
    assert [c.scene["numerics.seed"] for c in campaign.cases] == [1, 2, 3]
    assert campaign.cases[0].scene.scene_hash() == scene.scene_hash()
    assert len({c.directory for c in campaign.cases}) == 3
    with pytest.raises(InputError, match=r"^replicas=1 is out of range"):
        replica_campaign(scene, 1)
    with pytest.raises(InputError, match="numerics.initial_state='default-2400' was itself spun up"):
        replica_campaign(get_scene("frictional"), 2)  # its pile went through two stored piles before


def test_replicas_of_a_scene_from_a_stored_pile_are_re_spun_from_rest_as_its_recipe():
    from dem_cases.states import load_state
    scene = get_scene("default")
    recipe = load_state(scene["numerics.initial_state"]).scene
    campaign = replica_campaign(scene, 2)
    for case, seed in zip(campaign.cases, (recipe["numerics"]["seed"], recipe["numerics"]["seed"] + 1)):
        assert case.scene["numerics.initial_state"] is None and case.scene["numerics.seed"] == seed
        for key in ("settle_time", "flow_time", "max_flow_time", "min_steady_window"):
            assert case.scene[f"numerics.{key}"] == recipe["numerics"][key]
        assert case.scene["outputs.snapshots"] and case.scene["outputs.contacts"] == scene["outputs.contacts"]


@pytest.mark.skipif(shutil.which("liggghts") is None, reason="LIGGGHTS is not installed")
def test_verify_replicas_runs_each_seed_in_liggghts_and_counts_the_verdicts(tmp_path):
    import subprocess
    import sys

    from analysis.study_records import ReplicaSummary

    out = tmp_path / "replicas"
    done = subprocess.run([sys.executable, "-m", "surfaceflow", "verify", "--quick", "--replicas", "2", "-o", str(out)],
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    summary = ReplicaSummary.read(out / "replicas.json")
    assert summary.done == 2 and len(summary.directories) == 2
    assert all(sum(counts.values()) == 2 for counts in summary.verdicts.values())
    holdup = next(n for n in summary.numbers if n.name == "holdup")
    assert len(holdup.values) == 2 and holdup.values[0] != holdup.values[1]  # independent seeds, different piles
    assert (out / "replicas.md").read_text().startswith("# Replicas of scene `smoke`")
    refused = subprocess.run([sys.executable, "-m", "surfaceflow", "verify", "--quick", "--replicas", "1", "-o",
                              str(tmp_path / "no")], capture_output=True, text=True)
    assert refused.returncode == 2 and refused.stderr.count("\n") == 1 and "replicas" in refused.stderr
    assert not (tmp_path / "no").exists()


def test_the_averaging_a_window_needs_follows_its_statistical_share():
    from analysis.judging.resolution import averaging_for, statistical_share
    from analysis.records import Resolution
    res = Resolution(window=0.2, target=0.1, detectable_drift=None, conclusive=False, reason="wide", dominant="DEM noise",
                     budget={"DEM noise": 0.5, "mu_w: statistical": 0.25, "mu_w: normal stress": 0.25})
    assert statistical_share(res) == 0.75
    # w² = 0.04: 0.01 stays, 0.03 falls as 1/T; a window of 0.1 needs 0.03 T / (0.01 - 0.01): never
    assert averaging_for(res, 100.0, 0.1) is None
    # a window of 0.15: 0.0225 - 0.01 = 0.0125 -> T = 100 * 0.03 / 0.0125 = 240
    assert averaging_for(res, 100.0, 0.15) == pytest.approx(240.0)
    assert averaging_for(res, 100.0, 0.2) == pytest.approx(100.0)
