"""What one campaign axis does (analysis.studies.factors): the pairs of cases that differ in one physical field,
ratios with exact first-order errors, and the study of a stored campaign."""
import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from analysis.judging.statistics import ratio
from analysis.records import Parameter, Prediction
from analysis.studies.factors import factors_study, one_field_pairs, theory_ratio, varying_fields, write_factors
from analysis.study_records import CalibrationRecord, FactorsRecord

ROOT = Path(__file__).resolve().parents[1]


def test_pairs_differ_in_one_physical_field_alone_and_neighbour_along_it():
    fields = {
        "a": {"material.friction": 0.0, "inclination.tan_theta": 0.6, "sizing.e": 0.9},
        "b": {"material.friction": 0.5, "inclination.tan_theta": 0.6, "sizing.e": 0.74},  # sizing only sizes
        "c": {"material.friction": 0.0, "inclination.tan_theta": 0.65, "sizing.e": 0.9},
        "d": {"material.friction": 0.5, "inclination.tan_theta": 0.65, "sizing.e": 0.74},
        "e": {"material.friction": 0.0, "inclination.tan_theta": 0.7, "sizing.e": 0.9},
    }
    pairs = one_field_pairs(fields)
    assert sorted(pairs) == sorted([("a", "b", "material.friction"), ("c", "d", "material.friction"),
                                    ("a", "c", "inclination.tan_theta"), ("c", "e", "inclination.tan_theta"),
                                    ("b", "d", "inclination.tan_theta")])  # a-e are not neighbours along tan θ


def test_a_field_a_case_lacks_or_that_is_not_a_number_pairs_without_a_crash():
    fields = {"a": {"geometry.depth": None, "sidewalls.kind": "frictional"},
              "b": {"geometry.depth": 30.0, "sidewalls.kind": "frictional"},
              "c": {"geometry.depth": 30.0, "sidewalls.kind": "frictionless"}}
    assert one_field_pairs(fields) == [("b", "c", "sidewalls.kind")]  # a has no depth: in no pair along it


def test_the_fields_that_vary_leave_out_the_name_sizing_and_outputs():
    scenes = {"a": {"name": "a", "material": {"friction": 0.0}, "sizing": {"e": 0.9}, "outputs": {"contacts": True}},
              "b": {"name": "b", "material": {"friction": 0.5}, "sizing": {"e": 0.74}, "outputs": {"contacts": False}}}
    assert varying_fields(scenes) == {"a": {"material.friction": 0.0}, "b": {"material.friction": 0.5}}


def test_the_theory_ratio_moves_a_common_term_in_both_cases_and_a_measured_input_in_each():
    def theory(q, mu_w_shift, bed_shift):
        inputs = {"mu_w": Parameter(0.3, "measured: the case's own", 0.01), "e": Parameter(0.9, "mapping", 0.0)}
        return Prediction(inputs, "full", {"flow_rate": q}, {"flow_rate": math.hypot(mu_w_shift, bed_shift)}, {},
                          band_terms={"mu_w": {"flow_rate": mu_w_shift}, "bed definition": {"flow_rate": bed_shift}})

    value, stderr = theory_ratio("flow_rate", theory(10.0, 1.0, 0.5), theory(20.0, 1.5, 1.0), ["a", "b"])
    # each μ_w its case's own: 1/10 and 1.5/20 in quadrature; the bed shifts both by 5 %: it cancels in the ratio
    assert value == pytest.approx(2.0) and stderr == pytest.approx(2.0 * math.hypot(0.1, 0.075), rel=1e-12)
    no_terms = Prediction({}, "full", {"flow_rate": 10.0}, {"flow_rate": 1.0}, {})
    assert theory_ratio("flow_rate", no_terms, no_terms, ["a", "b"])[1] == pytest.approx(math.sqrt(2) * 0.1)
    stopped = Prediction({}, "analytical", {"flow_rate": 0.0}, {"flow_rate": 0.1}, {})
    assert theory_ratio("flow_rate", stopped, no_terms, ["a", "b"]) == [None, None]


def test_a_ratio_of_independent_numbers_carries_their_relative_errors_in_quadrature():
    value, stderr = ratio([6.0, 0.3], [2.0, 0.04])
    assert value == pytest.approx(3.0) and stderr == pytest.approx(3.0 * math.hypot(0.05, 0.02), rel=1e-12)
    assert ratio([0.0, 0.1], [2.0, 0.1]) == pytest.approx([0.0, 0.05])  # a zero keeps its error
    assert ratio([6.0, 0.3], [0.0, 0.1]) == [None, None] and ratio([None, None], [2.0, 0.1]) == [None, None]
    assert ratio([6.0, None], [2.0, 0.1]) == [3.0, None] and ratio([math.nan, 0.1], [2.0, 0.1]) == [None, None]


def test_the_confounded_campaign_gives_each_axis_at_the_others_fixed(tmp_path):
    """The first scaling campaign is a grid of W x tan θ: each pair differs in W or in tan θ alone, and its
    ratios are those of its cases' reports."""
    root = ROOT / "docs" / "campaigns" / "scaling-confounded"
    record = factors_study(root, observables=("flow_rate",))
    assert {p.field for p in record.pairs} == {"sidewalls.gap", "inclination.tan_theta"}
    reports = {c.label: json.loads((root / c.directory / "report.json").read_text()) for c in record.cases}
    for pair in record.pairs:
        a, b = ({x["name"]: x for x in reports[label]["comparisons"]}["flow_rate"] for label in pair.cases)
        (effect,) = pair.effects
        assert effect.dem[0] == pytest.approx(b["dem"] / a["dem"], rel=1e-12)
        assert effect.theory[0] == pytest.approx(b["theory"] / a["theory"], rel=1e-12)
        assert effect.agreement[0] == pytest.approx(effect.dem[0] / effect.theory[0], rel=1e-12)
        assert effect.dem[1] == pytest.approx(effect.dem[0] * math.hypot(a["dem_stderr"] / a["dem"],
                                                                         b["dem_stderr"] / b["dem"]), rel=1e-12)
        assert pair.low < pair.high
    shown = subprocess.run([sys.executable, "-m", "surfaceflow", "campaign", "factors", str(root), "-o", str(tmp_path)],
                           capture_output=True, text=True, check=True).stdout
    assert f"{len(record.cases)} case(s), {len(record.pairs)} pair(s)" in shown
    assert FactorsRecord.read(tmp_path / "factors.json").pairs == factors_study(root).pairs
    written = write_factors(record, tmp_path)
    assert set(written) == {"factors.json", "factors.md"}
    assert FactorsRecord.read(tmp_path / "factors.json") == record


def test_no_theory_ratio_is_formed_across_two_solvers(tmp_path):
    stored = ROOT / "docs" / "campaigns" / "scaling-confounded"
    root = tmp_path / "grid"
    root.mkdir()
    shutil.copy(stored / "campaign.toml", root)
    names = [p.name for p in sorted(stored.iterdir()) if p.name.startswith(("gap-10_tan_theta-0p45", "gap-10_tan_theta-0p5-"))]
    for name in names:
        shutil.copytree(stored / name, root / name)
    report = root / names[0] / "report.json"
    data = json.loads(report.read_text())
    data["theory"]["solution"] = "analytical"  # as where the full solution fails and the analytical one stands in
    report.write_text(json.dumps(data))
    (pair,) = factors_study(root, observables=("flow_rate",)).pairs
    (effect,) = pair.effects
    assert effect.theory == [None, None] and effect.agreement == [None, None] and effect.dem[0] is not None
    assert "analytical" in pair.note and "full" in pair.note


def test_the_stored_friction_angle_campaign_separates_friction_from_angle_as_the_findings_say():
    """Its factors.json is its reports' study; at each angle friction lowers the DEM's q beyond the theory's
    with its measured inputs, by more than five standard errors of the agreement; and the stored calibration
    (c alone; a check of the stored data the findings quote, not of ``calibrate``) leaves a significant trend of
    DEM/theory in friction."""
    root = ROOT / "docs" / "campaigns" / "friction-angle"
    record = factors_study(root)
    assert FactorsRecord.read(root / "factors.json").pairs == record.pairs
    friction = [p for p in record.pairs if p.field == "material.friction"]
    assert [(p.low, p.high) for p in record.pairs if p.field == "inclination.tan_theta"] == [(0.6, 0.65)] * 2
    assert len(friction) == 2 and not any(c.order.ordered for c in record.cases)
    for pair in friction:
        q = {e.observable: e for e in pair.effects}["flow_rate"]
        assert q.dem[0] < 0.3 < 0.6 < q.theory[0]
        assert q.agreement[0] + 5 * q.agreement[1] < 1.0
    calibration = CalibrationRecord.read(root / "calibration.json")
    assert calibration.fitted == ["c"] and calibration.model_error["flow_rate"].lower > 0.3
    trend = {(t.observable, t.variable): t for t in calibration.trends}["flow_rate", "friction"]
    assert trend.significant and trend.change < -0.5
