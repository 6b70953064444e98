"""The quick look, `surfaceflow verify --quick` (the smoke scene), with the real LIGGGHTS: the theory applies
to its particles, so its report has the theory's numbers and verdicts, and compare, closures and wall-law
on its output use the e that verify used (issue 32)."""
import json
import shutil
import subprocess
import sys

import pytest

pytestmark = pytest.mark.skipif(shutil.which("liggghts") is None, reason="LIGGGHTS is not installed")


def run(*args):
    return subprocess.run([sys.executable, "-m", "surfaceflow", *args], capture_output=True, text=True)


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("quick")
    result = run("verify", "--quick", "-o", str(out))
    assert result.returncode == 0, result.stderr[-2000:]
    return out, json.loads((out / "report.json").read_text())


def test_the_quick_look_has_the_theory_and_its_verdicts(quick):
    out, report = quick
    assert report["scene"] == "smoke"
    e = report["parameters"]["e"]  # frictionless particles: the seed's mapping gives e = e_n exactly
    assert e["value"] == 0.9 and "beta0 = -1 for frictionless contacts" in e["source"]
    assert all(report["parameters"][name]["value"] is not None for name in ("e", "alpha", "c", "mu_w"))
    assert report["parameters"]["mu_w"]["value"] > 0  # the walls resist the flow (their contacts resist rolling)
    assert report["theory"]["error"] is None and report["theory"]["solution"] in ("full", "analytical")
    comparisons = {c["name"]: c for c in report["comparisons"]}
    for name in ("holdup", "flow_rate", "surface_velocity", "depth_paper"):
        assert comparisons[name]["theory"] is not None, name
    verdicts = [c["verdict"] for c in report["comparisons"]] + [p["verdict"] for p in report["profiles"]]
    assert report["profiles"] and any(v != "not comparable" for v in verdicts)
    assert (out / "profiles.png").exists() and (out / "closures.json").exists()


@pytest.mark.parametrize("command, written", [("compare", "report.json"), ("closures", "closures.json"),
                                              ("wall-law", "wall_law.json")])
def test_the_studies_of_its_profiles_use_the_e_verify_used(quick, tmp_path, command, written):
    out, report = quick
    result = run(command, str(out / "profiles.h5"), "-o", str(tmp_path), "--json")
    assert result.returncode == 0, result.stderr[-2000:]
    record = json.loads(result.stdout)
    e = {"compare": lambda r: r["parameters"]["e"], "closures": lambda r: r["e"],
         "wall-law": lambda r: r["inputs"]["e"]}[command](record)
    # the same value and source: the source names beta0 as measured in collide/collisions.json beside the profiles
    assert e == report["parameters"]["e"] and "surfaceflow collide measured" in e["source"]
    assert (tmp_path / written).exists()
