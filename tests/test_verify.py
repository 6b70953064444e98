"""`surfaceflow verify --quick` end to end with the real LIGGGHTS; stage reuse; bad options."""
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
    out = tmp_path_factory.mktemp("verify")
    result = run("verify", "--quick", "-o", str(out))
    return out, result


def test_verify_quick_writes_a_report_that_parses(quick):
    out, result = quick
    assert result.returncode == 0, result.stderr[-2000:]
    report = json.loads((out / "report.json").read_text())
    assert report["scene"] == "smoke"
    assert set(report["stages"]) == {"collide", "run", "ingest", "coarse-grain", "compare"}
    assert report["versions"]["liggghts"].startswith("LIGGGHTS-PUBLIC 3.8")
    assert {c["name"] for c in report["comparisons"]} >= {"holdup", "flow_rate", "depth_paper"}
    assert all(c["verdict"] in ("agree", "disagree", "inconclusive", "not comparable", "not steady")
               for c in report["comparisons"])
    assert report["steady_state"]["verdict"] in ("steady", "drifting")
    assert report["parameters"]["e"]["source"].startswith("mapping 'seed'")
    assert (out / "report.md").read_text().startswith("# surfaceflow verification: scene `smoke`")
    for stage in ("[1/5] collide", "[2/5] run", "[3/5] ingest", "[4/5] coarse-grain", "[5/5] compare"):
        assert stage in result.stderr
    assert (out / "particles.h5").exists() and (out / "profiles.h5").exists()
    for name in ("profiles.png", "flow_snapshot.png", "yz_maps.png", "wall_friction.png"):
        if name == "profiles.png" and not report["profiles"]:
            continue  # no theory to draw the profiles against
        png = (out / name).read_bytes()
        width, height = int.from_bytes(png[16:20], "big"), int.from_bytes(png[20:24], "big")
        assert png[:8] == b"\x89PNG\r\n\x1a\n" and width > 300 and height > 300, name
    md = (out / "report.md").read_text()
    assert "![the flow](flow_snapshot.png)" in md and md.lower().index("steady") < md.index("## Theory inputs")
    # Table I height by height: its section and closures.json, or the reason there are none
    assert (out / "wall_law.json").exists() and "## The sidewall friction law" in md
    if (out / "closures.json").exists():
        assert "## Table I, height by height" in md and (out / "closure_viscosity.png").exists()
    else:
        assert "compare: no closures (" in result.stderr


def test_stages_done_with_the_same_inputs_are_reused(quick):
    out, _ = quick
    again = run("verify", "--quick", "-o", str(out))
    assert again.returncode == 0, again.stderr[-2000:]
    for stage in ("collide", "run", "ingest", "coarse-grain"):
        assert f"{stage}: reused" in again.stderr
    report = json.loads((out / "report.json").read_text())
    assert report["stages"]["run"]["status"] == "reused"


def test_profiles_of_an_older_layout_are_coarse_grained_again(quick, tmp_path):
    import shutil

    from analysis.records import ProfilesMeta
    out = tmp_path / "v"
    shutil.copytree(quick[0], out)
    stages = json.loads((out / "stages.json").read_text())
    key = stages["coarse-grain"]["key"]
    assert key.endswith(f":profiles-v{ProfilesMeta.LAYOUT_VERSION}")
    stages["coarse-grain"]["key"] = key.replace(f"v{ProfilesMeta.LAYOUT_VERSION}", f"v{ProfilesMeta.LAYOUT_VERSION - 1}")
    (out / "stages.json").write_text(json.dumps(stages))
    again = run("verify", "--quick", "-o", str(out))
    assert again.returncode == 0, again.stderr[-2000:]
    assert "ingest: reused" in again.stderr and "coarse-grain: reused" not in again.stderr


@pytest.mark.parametrize("args, field", [(["--mu-w", "-1"], "--mu-w=-1"), (["--e", "2"], "--e=2"), (["--np", "0"], "--np=0"),
                                         (["--width", "-1"], "--width=-1"), (["--kernel", "box"], "--kernel='box'"),
                                         (["--t-start", "-5"], "--t-start=-5"),
                                         (["--e-mapping", "walton"], "--e-mapping='walton'"),
                                         (["--mu-w", "1e300"], "--mu-w=1e+300"), (["--c", "1e300"], "--c=1e+300"),
                                         (["--alpha", "1e-300"], "--alpha=1e-300")])
def test_bad_options_are_one_line_exit_2(tmp_path, args, field):
    result = run("verify", "--quick", "-o", str(tmp_path / "v"), *args)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and field in lines[0] and "Traceback" not in result.stderr
    assert not (tmp_path / "v").exists()  # refused before anything is written
