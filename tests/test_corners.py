"""Every path that builds the theory's parameters itself, tried at the corners of the ranges box (issue 34):
each input at its smallest and largest accepted value (``RANGES``; e just inside (0, 1), α just above its
lowest value and just below k(e)), tan θ at 0, just above tan θ_stop, 1 and 100. At every corner a path returns
its documented result (numbers, or a status and a message where there is no solution), never an exception,
never NaN or inf, and never a message naming as the user's field (``mu_w=``, ``--W=``) a value the user did
not give: the prediction and its CLI, the sweep in tan θ with its shallow start and continuation in W, the
wall-law homotopy, the band's ± σ shifts, the ladder of wrong theories and calibration's cases."""
import itertools
import json
import math
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from analysis.judging.ladder import ladder
from analysis.judging.prediction import predict
from analysis.records import Comparison, Parameter
from analysis.studies.calibration_cases import campaign_cases
from dem_cases.campaign import load_campaign
from surfaceflow.analytical import TAN_THETA_MAX, critical_stress_ratio, stopping_angle
from surfaceflow.cli import main
from surfaceflow.parameters import RANGES, TheoryParameters
from surfaceflow.prediction import analytical_prediction, full_prediction
from surfaceflow.wall_law import WallFrictionLaw

#: e just inside its open range (0, 1)
E_ENDS = (1e-6, 1.0 - 1e-6)
#: a name of the theory's inputs written as a field is given (``mu_w=``, ``--mu-w=``, ``tan_theta=``)
AS_A_FIELD = re.compile(r"(?<![\w-])(--)?(e|alpha|c|mu[_-]w|W|delta|tan[_-]theta)=")
#: loose solver settings that still take every step of the full solution's paths (sweep, W, wall law)
LOOSE = {"tol": 1e-2, "max_nodes": 1000, "max_solves": 1}


def alpha_ends(e: float) -> tuple[float, float]:
    """α at its lowest accepted value and just below k(e), the top of its range for this e."""
    return RANGES["alpha"][0], float(critical_stress_ratio(e)) * (1.0 - 1e-6)


def corners(delta: bool = True) -> list[TheoryParameters]:
    """Every corner of the ranges box (δ at both ends, or at 0 when ``delta`` is False)."""
    out = []
    for e, top, c, mu_w, W, d in itertools.product(E_ENDS, (False, True), RANGES["c"], RANGES["mu_w"], RANGES["W"],
                                                   RANGES["delta"] if delta else (0.0,)):
        out.append(TheoryParameters(e=e, alpha=alpha_ends(e)[top], c=c, mu_w=mu_w, W=W, delta=d))
    return out


def angles(params: TheoryParameters) -> list[float]:
    """0, just above tan θ_stop (where that is accepted), 1 and the largest accepted tan θ."""
    stop = float(stopping_angle(params)) * (1.0 + 1e-6) + 1e-9
    return sorted({0.0, 1.0, TAN_THETA_MAX, *([stop] if stop <= TAN_THETA_MAX else [])})


def label(params: TheoryParameters) -> str:
    return ", ".join(f"{k}={v:g}" for k, v in params.as_dict().items())


def finite_everywhere(value) -> bool:
    """Whether every number in a nested structure of dicts, lists and numbers is finite."""
    if isinstance(value, dict):
        return all(finite_everywhere(v) for v in value.values())
    if isinstance(value, (list, tuple, np.ndarray)):
        return all(finite_everywhere(v) for v in value)
    if isinstance(value, (float, np.floating)):
        return math.isfinite(value)
    return True


def no_field_named(text: str, case: str) -> None:
    assert not AS_A_FIELD.search(text), f"{case}: a value the user did not give named as their field: {text}"


def test_the_box_has_the_corners_the_issue_asks_for():
    box = corners()
    assert len(box) == 2 ** 6 and len({tuple(p.as_dict().values()) for p in box}) == 64
    for name, (low, high) in RANGES.items():
        if high is not None:  # α's top is k(e), just below which it sits
            assert {getattr(p, name) for p in box} == {low, high}
    assert {p.alpha for p in box} == {RANGES["alpha"][0], *(alpha_ends(e)[1] for e in E_ENDS)}
    assert {a for p in box for a in angles(p)} >= {0.0, 1.0, TAN_THETA_MAX}
    # the flag a corner's refusal would name: each end is accepted, one step beyond it is not
    assert main(["predict", "--tan-theta", "0.5", "--mu-w", "1e-6", "--W", "1e6", "--c", "1e6"]) == 0
    assert main(["predict", "--tan-theta", "0.5", "--mu-w", "9e-7"]) == 2


@pytest.mark.parametrize("params", corners(), ids=label)
def test_the_analytical_prediction_and_its_cli_at_every_corner(params, capsys):
    result = analytical_prediction(params, angles(params))
    json.dumps(result, allow_nan=False)  # no NaN or inf anywhere
    assert len(result["solutions"]) == len(angles(params))
    argv = ["predict", "--json", "--tan-theta", *map(repr, angles(params)),
            *itertools.chain.from_iterable((f"--{k.replace('_', '-')}", repr(v)) for k, v in params.as_dict().items()
                                           if k != "delta")]
    assert main(argv) == 0, capsys.readouterr().err
    assert json.loads(capsys.readouterr().out)["solutions"][0]["tan_theta"] == 0.0


#: corners with a flowing angle the full solution can take; δ is not a term of the full solution
FLOWING = [p for p in corners(delta=False) if float(stopping_angle(p)) < TAN_THETA_MAX]
#: beside the corners (where the shallow start's W = 190 μ_w is never inside W's range and below W), the two
#: sides of that start: its W just at W's lower end (μ_w = 1/190) and inside it (the reference μ_w), at the
#: largest gap, where tan θ = 0.45 flows at the shallow start and is continued from there in W
EDGES = [TheoryParameters(mu_w=1.0 / 190.0, W=RANGES["W"][1]), TheoryParameters(W=RANGES["W"][1])]
EDGE_ANGLES = [0.0, 0.45, TAN_THETA_MAX]


@pytest.mark.parametrize("params", FLOWING + EDGES, ids=label)
def test_the_full_sweep_its_continuation_in_w_and_the_wall_law_at_every_flowing_corner(params):
    # each angle's sweep (in tan θ, from the shallow start, in W) and, where it converges, the wall law's
    # homotopy from it: one prediction takes every path
    law = WallFrictionLaw(mu_max=params.mu_w, xi_0=1.0, n=1.0, janssen=1.0)
    result = full_prediction(params, EDGE_ANGLES if params in EDGES else angles(params), wall_law=law, **LOOSE)
    json.dumps(result, allow_nan=False)
    for row in result["solutions"]:
        case = f"{label(params)}, tan θ = {row['tan_theta']:g}"
        assert isinstance(row["status"], int) and row["message"], case
        no_field_named(row["message"], case)
        numbers = [row[k] for k in ("H", "h", "p_0", "q")]
        if row["status"] == 0:
            assert all(v is not None and math.isfinite(v) for v in numbers), case
        else:  # no solution: a status and a message, and no number
            assert all(v is None for v in numbers), case


def measured(params: TheoryParameters) -> dict[str, Parameter]:
    """``params`` as measured inputs whose uncertainties reach beyond the range: α ± α/2 and μ_w ± μ_w (below
    its range), e ± 2e-6 (outside (0, 1) at its ends)."""
    return {"e": Parameter(params.e, "mapping 'seed' from material.restitution", 2e-6),
            "alpha": Parameter(params.alpha, "measured: s/p at the bed", 0.5 * params.alpha),
            "c": Parameter(params.c, "the paper's reference value"),
            "mu_w": Parameter(params.mu_w, "measured: integral of tau_w over integral of sigma_yy", params.mu_w)}


@pytest.mark.parametrize("params", corners(), ids=label)
def test_the_band_of_every_corner_whose_shifts_leave_the_range(params):
    # the analytical solution takes the same band path (± σ of each input) as the full one, at a fraction of its cost
    inputs = measured(params)
    for tan_theta in angles(params):
        pred = predict(inputs, tan_theta, params.W, full=False)
        case = f"{label(params)}, tan θ = {tan_theta:g}"
        assert pred.error is None and pred.solution == "analytical", case
        assert finite_everywhere(pred.numbers) and finite_everywhere(pred.band), case
        # the solution's own profiles (a shifted one's, placed on its heights, is NaN above its layer, as documented)
        assert finite_everywhere({k: pred.profiles[k] for k in ("y", "u", "nu", "T", "stress_ratio")
                                  if k in pred.profiles}), case
        if pred.regime != "no_flow":  # a side outside the range is missing, named: μ_w − σ = 0, e ± σ beyond
            leave = {"mu_w", "e", *(["alpha"] if params.alpha > RANGES["alpha"][0] else [])}  # (0, 1), α + σ ≥ k(e)
            assert set(pred.band_incomplete) >= leave, case


@pytest.mark.parametrize("outside, expected", [
    ({"mu_w": -1.12e-4}, "the measured μ_w = -0.000112 is outside the theory's range [1e-06, 1e+06]: the walls carry "
                         "no shear where they slide, so the theory's wall term does not apply"),
    ({"mu_w": 2e6}, "the measured μ_w = 2e+06 is outside the theory's range [1e-06, 1e+06]: the theory does not "
                    "apply to this flow"),
    ({"alpha": 0.0}, "the measured α = 0 is outside the theory's range [1e-06, inf): the bed carries no shear"),
    ({"alpha": 0.7}, "the measured α = 0.7 is outside the theory's range [1e-06, k(e)), k(e) = 0.58 for the mapped "
                     "e = 0.6: the bed's stress ratio reaches the top of the dense layer's"),
    ({"e": None}, "no e: mapping 'seed' does not apply"),
])
def test_a_measured_input_outside_the_range_is_a_finding_at_every_angle(outside, expected):
    inputs = measured(TheoryParameters())
    inputs.update({k: Parameter(v, inputs[k].source if v is not None else "mapping 'seed' does not apply: no "
                                "measured β₀") for k, v in outside.items()})
    for tan_theta in (0.0, 0.5, 1.0, TAN_THETA_MAX):
        pred = predict(inputs, tan_theta, 57.0)
        assert pred.solution == "none" and pred.error.startswith(expected), pred.error
        no_field_named(pred.error, str(outside))
        assert ladder(pred, [], None, tan_theta, 57.0) is None  # no right theory: no wrong ones


def right_theory(params: TheoryParameters, tan_theta: float):
    """The analytical prediction of ``params`` as the right theory, and comparisons whose DEM is that theory."""
    theory = predict(measured(params), tan_theta, params.W, full=False)
    comparisons = [Comparison(name=k, dem=v, dem_stderr=0.0, theory=v, bound=0.1 * abs(v) + 1e-12, verdict="agree")
                   for k, v in theory.numbers.items()]
    return theory, comparisons


#: corners whose rungs leave the range: e + 0.02 above 1 or (α just below k(e)) leaving no dense layer, c × 2
#: above 1e6, μ_w − 10 % below 1e-6; tan θ just above tan θ_stop
LADDER_CORNERS = [TheoryParameters(e=0.99, alpha=RANGES["alpha"][0], c=RANGES["c"][1], mu_w=RANGES["mu_w"][0], W=1.0),
                  TheoryParameters(e=0.6, alpha=alpha_ends(0.6)[1], c=RANGES["c"][1], mu_w=RANGES["mu_w"][0],
                                   W=RANGES["W"][1])]


@pytest.mark.parametrize("params, steep", [(LADDER_CORNERS[0], False), (LADDER_CORNERS[0], True),
                                           (LADDER_CORNERS[1], False)],
                         ids=lambda x: label(x) if isinstance(x, TheoryParameters) else ("tan 1" if x else "tan stop"))
def test_the_ladders_rungs_that_leave_the_range_are_unsolved_steps_not_the_users_fields(params, steep):
    tan_theta = 1.0 if steep else angles(params)[1]  # at tan θ = 1 the μ(I) comparator has no steady flow either
    theory, comparisons = right_theory(params, tan_theta)
    result = ladder(theory, comparisons, None, tan_theta, params.W)
    by_name = {r.name: r for r in result.rungs}
    left = {"c x 2", "mu_w - 10 %", "mu_w - 5 %", "e + 0.02", "e + 0.05"}
    for name in left:
        rung = by_name[name]
        assert rung.note.startswith(f"internal step 'the ladder's rung {name}'") and not rung.verdicts, rung
        no_field_named(rung.note, name)
    if steep:
        assert by_name["mu(I)"].note.startswith("internal step 'the ladder's mu(I) comparator': tan θ = 1 is outside")
    for rung in result.rungs:
        assert finite_everywhere(rung.shift) and (rung.joint_statistic is None or math.isfinite(rung.joint_statistic))
        no_field_named(rung.note, rung.name)


def test_a_calibration_case_with_a_measured_input_outside_the_range_is_excluded_with_the_finding(tmp_path):
    root = tmp_path / "scaling"
    shutil.copytree(Path(__file__).parents[1] / "docs" / "campaigns" / "scaling-confounded", root)
    campaign = load_campaign(root / "campaign.toml")
    planted = campaign.cases[4]
    path = root / planted.directory / "report.json"
    report = json.loads(path.read_text())
    report["parameters"]["mu_w"]["value"] = -1.12e-4  # the walls carried no shear
    path.write_text(json.dumps(report))
    cases, excluded = campaign_cases(campaign, root, fit=("e", "c"))
    assert planted.label not in [c.label for c in cases]
    assert excluded[planted.label].startswith("the measured μ_w = -0.000112 is outside the theory's range")
    no_field_named(excluded[planted.label], planted.label)
    # fitted, its measured value is not used: the case stays
    fitted, _ = campaign_cases(campaign, root, fit=("e", "c", "mu_w"))
    assert planted.label in [c.label for c in fitted]
