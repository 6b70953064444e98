"""The W-scaling study (analysis.studies.scaling): exponents of a power law with exact answers, their errors
carried by the slope's linear weights, and the study of the stored scaling campaign's cases."""
import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from analysis.studies.scaling import (
    exponent,
    local_exponents,
    scaling_study,
    slope_weights,
    variant_exponents,
    write_scaling,
)
from analysis.study_records import ScalingRecord

ROOT = Path(__file__).resolve().parents[1]
W = np.array([4.0, 6.0, 10.0, 14.0])


def test_a_pure_power_law_gives_its_exponent_and_the_slope_error_of_its_relative_errors():
    values, rel = 0.3 * W ** 2.4, 0.02
    fit = exponent(W, values, np.full(4, rel))
    assert fit.value == pytest.approx(2.4, abs=1e-12) and fit.chi2_per_dof == pytest.approx(0.0, abs=1e-20)
    x = np.log(W)
    # no scatter: no Birge inflation, the stated slope error sigma / sqrt(S_xx)
    assert fit.stderr == pytest.approx(rel / math.sqrt(np.sum((x - x.mean()) ** 2)), rel=1e-12)


def test_scatter_beyond_the_errors_inflates_the_dem_exponent_by_the_birge_ratio():
    values = 0.3 * W ** 2.4 * np.array([1.1, 0.9, 1.1, 0.9])
    rel = 0.01
    fit = exponent(W, values, np.full(4, rel))
    x, y = np.log(W), np.log(values)
    b = np.polyfit(x, y, 1)[0]  # equal relative errors: the ordinary least-squares slope
    chi2 = np.sum((y - np.polyval(np.polyfit(x, y, 1), x)) ** 2) / rel ** 2
    assert fit.value == pytest.approx(b, rel=1e-12) and fit.chi2_per_dof == pytest.approx(chi2 / 2, rel=1e-10)
    assert fit.stderr == pytest.approx(rel / math.sqrt(np.sum((x - x.mean()) ** 2)) * math.sqrt(chi2 / 2), rel=1e-10)


def test_the_theory_exponent_carries_independent_and_coherent_sources_exactly():
    values = 2.0 * W ** 1.8
    weights = slope_weights(W, np.full(4, 0.01))
    assert weights.sum() == pytest.approx(0.0, abs=1e-12) and weights @ np.log(W) == pytest.approx(1.0)
    # a shift of 1 % of every case together (a pooled input) moves no exponent; 1 % of one case moves it by a_i/100
    coherent = 0.01 * values
    single = np.where(np.arange(4) == 3, 0.01 * values, 0.0)
    fit = exponent(W, values, np.full(4, 0.01), sources={"pooled": coherent, "case 4": single})
    assert fit.value == pytest.approx(1.8, abs=1e-12) and fit.chi2_per_dof is None
    assert fit.stderr == pytest.approx(abs(weights[3]) * 0.01, rel=1e-10)
    assert fit.terms["pooled"] == pytest.approx(0.0, abs=1e-14)


def test_local_exponents_between_neighbouring_gaps_with_their_errors():
    values = 2.0 * W ** np.array([1.0, 1.5, 2.0, 2.5])  # not a power law: the local slopes show it
    local = local_exponents(W, values, np.full(4, 0.01))
    expected = np.diff(np.log(values)) / np.diff(np.log(W))
    assert [x.value for x in local] == pytest.approx(list(expected), rel=1e-12)
    assert [x.stderr for x in local] == pytest.approx(list(0.01 * math.sqrt(2) / np.diff(np.log(W))), rel=1e-10)


def test_fewer_than_three_gaps_is_a_status_never_a_number():
    fit = exponent(W[:2], W[:2] ** 2, np.full(2, 0.01))
    assert fit.value is None and fit.stderr is None and "3 gaps" in fit.message and fit.gaps == [4.0, 6.0]


def test_a_gap_without_a_positive_number_is_left_out_and_named_and_nothing_is_nan():
    """A theory that stops at one gap (no flow: 0) is fitted over the others; 2 left are a status."""
    values = 0.3 * W ** 2.4
    stopped = np.where(W == 4.0, 0.0, values)
    band = {"mu_w": 0.05 * values, "W = 14: e": np.where(W == 14.0, 0.02 * values, 0.0)}
    fit = exponent(W, stopped, np.full(4, 0.01), sources=band)
    rest = W != 4.0
    assert fit.gaps == [6.0, 10.0, 14.0] and "W = 4 left out" in fit.message
    assert fit.value == pytest.approx(2.4, abs=1e-12)
    weights = slope_weights(W[rest], np.full(3, 0.01))
    assert fit.stderr == pytest.approx(abs(weights[-1]) * 0.02, rel=1e-10)  # the coherent 5 % moves no slope
    assert [x.W for x in fit.local] == [[6.0, 10.0], [10.0, 14.0]]
    assert all(math.isfinite(x.value) and math.isfinite(x.stderr) for x in fit.local)
    again = exponent(W, np.array([1.0, 2.0, np.nan, 0.0]), np.full(4, 0.1))
    assert again.value is None and "W = 10, W = 14 left out" in again.message and again.gaps == [4.0, 6.0]


def test_a_stored_scaling_case_gives_the_dem_and_both_theory_variants(tmp_path):
    stored = ROOT / "docs" / "campaigns" / "scaling"
    root = tmp_path / "scaling"
    root.mkdir()
    shutil.copy(stored / "campaign.toml", root)
    case = next(p.name for p in sorted(stored.iterdir()) if p.name.startswith("gap-4_"))
    shutil.copytree(stored / case, root / case)  # one case: the others are not done here
    record = scaling_study(root, observables=("flow_rate",))
    assert isinstance(record, ScalingRecord) and len(record.cases) == 1 and len(record.excluded) == 3
    (only,) = record.cases
    report = json.loads((root / case / "report.json").read_text())
    theory = {c["name"]: c for c in report["comparisons"]}["flow_rate"]
    dem, own, pooled = (only.numbers[v]["flow_rate"] for v in ("dem", "own", "pooled"))
    assert dem == pytest.approx([theory["dem"], theory["dem_stderr"]], rel=1e-12)
    assert own == pytest.approx([theory["theory"], theory["theory_band"]], rel=1e-12)  # the verdict's theory and band
    # one case: the pooled mu_w is its own, so the theory solved again is the report's
    assert record.pooled_mu_w.value == pytest.approx(only.mu_w, rel=1e-12)
    assert record.pooled_mu_w.uncertainty == pytest.approx(only.mu_w_uncertainty, rel=1e-12)
    assert pooled == pytest.approx(own, rel=1e-6)
    for variant in ("dem", "own", "pooled"):
        fit = record.exponents[variant]["flow_rate"]
        assert fit.value is None and fit.local == [] and "1 distinct gap" in fit.message
    written = write_scaling(record, tmp_path / "out")
    assert set(written) == {"scaling.json", "scaling.md"}
    assert ScalingRecord.read(tmp_path / "out" / "scaling.json") == record
    assert "pooled" in (tmp_path / "out" / "scaling.md").read_text()


def test_variants_on_different_gaps_are_compared_again_over_the_gaps_all_share():
    W5 = np.array([4.0, 6.0, 10.0, 14.0, 20.0])
    rel = np.array([0.01, 0.02, 0.01, 0.02, 0.01])
    dem, theory = 0.3 * W5 ** 2.5, np.where(W5 == 4.0, 0.0, 0.2 * W5 ** 3.0)  # the theory stops at W = 4
    band = {"mu_w": 0.05 * theory}  # coherent: moves no exponent
    own, common = variant_exponents(W5, rel, {"dem": dem, "own": theory}, {"dem": None, "own": band})
    assert own["dem"].gaps == list(W5) and own["own"].gaps == [6.0, 10.0, 14.0, 20.0]
    assert own["own"].value == pytest.approx(3.0, abs=1e-12) and own["own"].stderr == pytest.approx(0.0, abs=1e-12)
    assert set(common) == {"dem", "own"} and all(c.gaps == [6.0, 10.0, 14.0, 20.0] for c in common.values())
    assert common["dem"].value == pytest.approx(2.5, abs=1e-12)  # the same estimator over the same range
    x, w = np.log(W5[1:]), 1.0 / rel[1:] ** 2
    assert common["dem"].stderr == pytest.approx(math.sqrt(1.0 / np.sum(w * (x - np.sum(w * x) / np.sum(w)) ** 2)),
                                                 rel=1e-10)
    _, none = variant_exponents(W5, rel, {"dem": dem, "own": 0.2 * W5 ** 3.0}, {"dem": None, "own": band})
    assert none == {}


def test_the_stored_campaign_compares_every_variant_over_the_gaps_all_of_them_have(tmp_path):
    """Where a variant has no number at a gap (the theory stops), each variant is fitted again over the gaps all
    three share, so that DEM and theory exponents are one estimator over one range."""
    record = scaling_study(ROOT / "docs" / "campaigns" / "scaling")
    for k in record.observables:
        gaps = {v: record.exponents[v][k].gaps for v in ("dem", "own", "pooled")}
        shared = sorted(set.intersection(*(set(g) for g in gaps.values())))
        if all(g == shared for g in gaps.values()):
            assert k not in record.common.get("dem", {})
        else:
            assert all(record.common[v][k].gaps == shared for v in ("dem", "own", "pooled"))
    write_scaling(record, tmp_path)  # a non-finite number would refuse to be written
    assert ScalingRecord.read(tmp_path / "scaling.json") == record



def test_the_stored_scaling_campaign_spans_four_gaps_as_the_findings_say():
    """A check of the stored data the findings quote, not of the study: ``scaling.json`` is the study of the
    stored cases, each steady without an ordered layer; the DEM's exponent of q is fitted over W = 4–14, the
    theory's with its own μ_w lies within two of their combined σ, the pooled theory's is fitted over W = 6–14
    and falls below the DEM's from W = 10 to 14, and the theory's q is 40–61 % low with its own μ_w at every gap,
    26–35 % low with the pooled one where it flows."""
    root = ROOT / "docs" / "campaigns" / "scaling"
    record = scaling_study(root)
    assert ScalingRecord.read(root / "scaling.json") == record and record.excluded == {}
    for case in record.cases:
        report = json.loads((root / case.directory / "report.json").read_text())
        assert report["steady_state"]["steady"] and not report["order"]["ordered"]
    q = {v: record.exponents[v]["flow_rate"] for v in ("dem", "own", "pooled")}
    assert q["dem"].gaps == [4.0, 6.0, 10.0, 14.0] == q["own"].gaps and q["pooled"].gaps == [6.0, 10.0, 14.0]
    assert abs(q["own"].value - q["dem"].value) < 2 * math.hypot(q["own"].stderr, q["dem"].stderr)
    dem_local, pooled_local = q["dem"].local[-1], q["pooled"].local[-1]
    assert dem_local.W == pooled_local.W == [10.0, 14.0]
    assert pooled_local.value + 4 * math.hypot(pooled_local.stderr, dem_local.stderr) < dem_local.value
    for case in record.cases:
        dem, own, pooled = (case.numbers[v]["flow_rate"][0] for v in ("dem", "own", "pooled"))
        assert 0.385 < own / dem < 0.605
        assert (pooled == 0.0) == (case.W == 4.0) and (pooled == 0.0 or 0.645 < pooled / dem < 0.745)
