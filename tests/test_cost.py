"""`surfaceflow cost`: the blocking analysis on a series with a known correlation time, the error
measures on synthetic profiles with a known change, the acceptance rule, and the quick study end to
end on the smoke scene with the real LIGGGHTS."""
import json
import shutil
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest
from scipy.signal import lfilter
from test_compare import TAN, W, theory_results

from analysis.cost.errors import HEADLINE, acceptable, setting_errors
from analysis.judging.measured import dem_numbers
from surfaceflow.infra.timeseries import averaging_time_errors


def run(*args):
    return subprocess.run([sys.executable, "-m", "surfaceflow", *args], capture_output=True, text=True)


def test_blocking_on_an_exponentially_correlated_series_follows_one_over_root_t():
    # AR(1) with coefficient φ: τ_int = (1 + φ) / (2 (1 − φ)) frames, exactly
    phi, n = 0.8, 40_000
    series = 10.0 + lfilter([1.0], [1.0, -phi], np.random.default_rng(3).standard_normal(n))
    windows = [1, 2, 4, 8, 16, 32, 64, 128, 256, 512, 1024]
    r = averaging_time_errors(series, 0.5, windows, 0.03, sigmas=2.0)
    tau_exact = 0.5 * (1 + phi) / (2 * (1 - phi))
    assert r["correlation_time"] == pytest.approx(tau_exact, rel=0.1)
    assert r["slope_past_5tau"] == pytest.approx(-0.5, abs=0.06)
    for w in r["windows"]:
        if w["t"] >= r["holds_from_t"]:  # within 10 % (the law's finite-t bias) and 3σ of sampling
            bound = 0.1 * w["predicted"] + 3 * w["predicted"] / np.sqrt(2 * (w["windows"] - 1))
            assert abs(w["stderr"] - w["predicted"]) <= bound, w
    # below the correlation time the law fails: single frames scatter less than it predicts
    first = r["windows"][0]
    assert first["stderr"] == pytest.approx(r["sigma_single_frame"], rel=1e-3)
    assert first["stderr"] < 0.5 * first["predicted"]
    # the averaging time that gives 3 % at 2σ, from σ₁ √(2τ/t) = 0.015 |mean|
    target = 0.015 * r["mean"]
    assert r["t_for_tolerance"] == pytest.approx(2 * r["correlation_time"] * (r["sigma_single_frame"] / target) ** 2)


def test_profiles_compared_with_themselves_have_no_error_and_paired_noise_cancels():
    res, _ = theory_results(noise=0.01)
    paired = setting_errors(res, res, TAN, W, paired=True)
    for name in (*HEADLINE, "velocity", "volume_fraction"):
        assert paired[name]["error"] == pytest.approx(0.0, abs=1e-12)
        assert paired[name]["stderr"] == pytest.approx(0.0, abs=1e-12)
    independent = setting_errors(res, res, TAN, W, paired=False)
    numbers, errs = dem_numbers(res, TAN, W)  # two runs: the errors add in quadrature
    assert independent["flow_rate"]["stderr"] == pytest.approx(np.sqrt(2) * errs["flow_rate"] / numbers["flow_rate"])
    assert independent["velocity"]["excess"] == 0.0


def test_a_known_velocity_change_is_measured():
    res, _ = theory_results(noise=0.01)
    faster = replace(res, fields={**res.fields, "velocity_x": 1.05 * res.fields["velocity_x"]},
                     blocks={**res.blocks, "velocity_x": 1.05 * res.blocks["velocity_x"]},
                     stderr={**res.stderr, "velocity_x": 1.05 * res.stderr["velocity_x"]})
    e = setting_errors(faster, res, TAN, W, paired=True)
    assert e["flow_rate"]["error"] == pytest.approx(0.05, abs=1e-3)
    assert e["surface_velocity"]["error"] == pytest.approx(0.05, abs=1e-3)
    assert e["holdup"]["error"] == pytest.approx(0.0, abs=1e-9)
    assert e["volume_fraction"]["error"] == pytest.approx(0.0, abs=1e-12)
    # rms over the flowing layer of 0.05 u / u_surface
    assert 0.0 < e["velocity"]["error"] < 0.05
    assert e["velocity"]["excess"] == pytest.approx(e["velocity"]["error"], rel=0.05)
    assert not acceptable(e, 0.03) and acceptable(e, 0.06)


def test_acceptance_needs_a_small_and_resolved_change():
    small = {"holdup": {"error": 0.01, "stderr": 0.005}}
    assert acceptable(small, 0.03)
    assert not acceptable({"holdup": {"error": 0.04, "stderr": 0.005}}, 0.03)  # too large
    assert not acceptable({"holdup": {"error": 0.0, "stderr": 0.04}}, 0.03)  # cannot resolve 3 %
    assert acceptable({"holdup": {"error": 0.0, "stderr": 0.02}}, 0.03)  # resolved at one sigma
    assert not acceptable({"holdup": {"error": None, "stderr": None}}, 0.03)  # undefined
    assert acceptable({"velocity": {"error": 0.05, "stderr": 0.049, "excess": 0.01}}, 0.03)  # noise, not bias
    assert not acceptable({"velocity": {"error": 0.05, "stderr": 0.01, "excess": 0.049}}, 0.03)


needs_liggghts = pytest.mark.skipif(shutil.which("liggghts") is None, reason="LIGGGHTS is not installed")


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("cost")
    return out, run("cost", "--quick", "-o", str(out))


@needs_liggghts
def test_quick_study_measures_every_family_on_the_smoke_scene(quick):
    out, result = quick
    assert result.returncode == 0, result.stderr[-2000:]
    cost = json.loads((out / "cost.json").read_text())
    assert cost["scene"] == "smoke"
    families = {f["family"]: f for f in cost["families"]}
    assert set(families) == {"stiffness", "timestep", "averaging", "coarse-graining", "theory"}
    moduli = sorted(r["youngs_modulus"] for r in families["stiffness"]["rows"])
    assert len(moduli) >= 3 and np.allclose(np.diff(np.log10(moduli)), 1.0)
    assert len(families["timestep"]["rows"]) >= 3
    for fam in ("stiffness", "timestep", "coarse-graining"):
        rows = families[fam]["rows"]
        assert sum(r["recommended"] for r in rows) == 1
        ref = next(r for r in rows if r["reference"])
        assert all(ref["errors"][k]["error"] == 0.0 for k in ("flow_rate", "velocity", "volume_fraction"))
        assert all(r["wall_time_s"] > 0 for r in rows)
    # the runs are real: the timestep follows the fraction, the stiffer run takes more steps
    runs = {r["setting"]: json.loads((out / "dem" / r["setting"] / "run" / "run.json").read_text())
            for r in families["stiffness"]["rows"] + families["timestep"]["rows"]}
    assert all(r["status"] == "completed" for r in runs.values())
    steps = {k: v["stages"]["flow"]["steps"] for k, v in runs.items()}
    assert steps["E5e+07-dt0.15"] > 3 * steps["E5e+06-dt0.15"] > 9 * steps["E5e+05-dt0.15"]
    assert steps["E5e+06-dt0.05"] == pytest.approx(3 * steps["E5e+06-dt0.15"], rel=0.01)
    # LIGGGHTS refuses E < 5e6 Pa unless told: only the soft run says soft_particles
    for label in runs:
        soft = "soft_particles yes" in (out / "dem" / label / "run" / "flow.in").read_text()
        assert soft == label.startswith("E5e+05")
    averaging = families["averaging"]
    assert averaging["quantities"]["flow_rate"]["available"] and averaging["long_run"]["quantities"]["flow_rate"]["available"]
    assert "drift" in averaging["long_run"]["quantities"]["flow_rate"]
    md = (out / "cost.md").read_text()
    assert md.startswith("# What accuracy costs: scene `smoke`")
    assert md.count("\n| stiffness |") == 3 and md.count("\n| coarse-graining |") == len(families["coarse-graining"]["rows"])
    assert (out / "cost.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert set(cost["recommended"]) >= {"youngs_modulus", "timestep_fraction", "kernel", "width"}


@needs_liggghts
def test_a_second_study_reuses_the_runs(quick):
    from analysis.cost import CostStudy
    from dem_cases import get_scene
    out, _ = quick
    scenes = CostStudy(get_scene("smoke"), out).dem_scenes()
    assert len(scenes) == 6 and sorted(p.name for p in (out / "dem").iterdir()) == sorted(scenes)
    for label, scene in scenes.items():  # a second study's verify finds each run done under its own key
        done = json.loads((out / "dem" / label / "stages.json").read_text())
        assert done["run"]["key"] == scene.scene_hash() and done["collide"]["key"] == scene.scene_hash()
        assert json.loads((out / "dem" / label / "run" / "run.json").read_text())["status"] == "completed"


@pytest.mark.parametrize("args, field", [
    (["--tolerance", "0"], "--tolerance"), (["--tolerance", "1.5"], "--tolerance"), (["--np", "0"], "--np"),
    (["no-such-scene"], "no-such-scene")])
def test_bad_options_are_one_line_exit_2(tmp_path, args, field):
    result = run("cost", *args, "-o", str(tmp_path / "out"))
    assert result.returncode == 2
    assert result.stderr.count("\n") == 1 and field in result.stderr and "Traceback" not in result.stderr
    assert not (tmp_path / "out").exists()


def test_every_variant_of_a_chunked_scene_is_one_stage_of_fixed_length(tmp_path):
    from analysis.cost.study import CostStudy
    from dem_cases import get_scene
    scene = get_scene("glass")  # flows in chunks until steady for min_steady_window
    assert scene["numerics.max_flow_time"] is not None and scene["numerics.min_steady_window"] is not None
    variant = CostStudy(scene, tmp_path)._variant(5e6, 0.1)
    assert variant["numerics.max_flow_time"] is None and variant["numerics.min_steady_window"] is None
    assert variant["numerics.flow_time"] == scene["numerics.flow_time"] and variant["material.youngs_modulus"] == 5e6
