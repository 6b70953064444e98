"""Campaigns: stable planning and hashing, resume after a kill mid-case (real LIGGGHTS)."""
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time
import tomllib

import pytest

from analysis.campaigns.campaign import layout, machine_cores, plan_rows
from dem_cases.campaign import campaign_from_mapping
from liggghts_inputs.render import render
from liggghts_inputs.steady import MIN_WINDOW
from surfaceflow.infra.errors import InputError, InvalidParameter

TINY = """
name = "tiny"
base = "smoke"
combine = "grid"
[overrides.numerics]
flow_time = 6.0
[[axes]]
field = "inclination.tan_theta"
values = [0.6, 0.7]
[[axes]]
field = "sidewalls.gap"
values = [4.0, 5.0]
"""
#: TINY zipped: two cases, so that a kill and a resume cost two verify processes
TWO = TINY.replace('combine = "grid"', 'combine = "zip"')


def test_grid_and_zip_and_stable_directories():
    grid = campaign_from_mapping(tomllib.loads(TINY))
    assert [c.label for c in grid.cases] == ["tan_theta-0p6_gap-4", "tan_theta-0p6_gap-5", "tan_theta-0p7_gap-4",
                                              "tan_theta-0p7_gap-5"]
    again = campaign_from_mapping(tomllib.loads(TINY))
    assert [c.directory for c in grid.cases] == [c.directory for c in again.cases]
    assert grid.cases[0].scene.tan_theta == 0.6 and grid.cases[1].scene["sidewalls.gap"] == 5.0
    assert all(c.scene["numerics.flow_time"] == 6.0 for c in grid.cases)
    zipped = campaign_from_mapping(tomllib.loads(TWO))
    assert [c.label for c in zipped.cases] == ["tan_theta-0p6_gap-4", "tan_theta-0p7_gap-5"]
    assert zipped.cases[0].directory == grid.cases[0].directory  # the directory is the scene's, not the campaign's
    rows = plan_rows(grid)
    assert all(r["atom_steps"] == r["particles"] * r["steps"] > 0 for r in rows)
    assert all(r["max_steps"] == r["steps"] and r["max_atom_steps"] == r["atom_steps"] for r in rows)


def test_a_chunked_case_is_planned_from_its_shortest_steady_window_to_its_cap(tmp_path):
    """numerics.max_flow_time: at least ceil(min_steady_window / flow_time) chunks of flow_time, at most the cap."""
    chunked = TINY.replace("flow_time = 6.0", "flow_time = 40.0\nmax_flow_time = 200.0\nmin_steady_window = 90.0\nsteady_state = true")
    campaign = campaign_from_mapping(tomllib.loads(chunked))
    for row, case in zip(plan_rows(campaign), campaign.cases):
        plan = render(case.scene).plan
        assert row["steps"] == plan.settle_steps + 3 * plan.flow_steps  # 90 needs 3 chunks of 40
        assert row["max_steps"] == plan.settle_steps + plan.max_flow_steps
        assert row["max_atom_steps"] == row["particles"] * row["max_steps"]
    (tmp_path / "chunked.toml").write_text(chunked)
    shown = subprocess.run([sys.executable, "-m", "surfaceflow", "campaign", "plan", str(tmp_path / "chunked.toml")],
                           capture_output=True, text=True, check=True).stdout
    rows = plan_rows(campaign)
    assert (f"{sum(r['atom_steps'] for r in rows):.3e} to {sum(r['max_atom_steps'] for r in rows):.3e} atom-steps"
            in shown)
    assert f"{rows[0]['steps']:10d} {rows[0]['max_steps']:10d}" in shown
    default = TINY.replace("flow_time = 6.0", "flow_time = 40.0\nmax_flow_time = 200.0\nsteady_state = true")
    for row, case in zip(plan_rows(campaign_from_mapping(tomllib.loads(default))), campaign.cases):
        plan = render(case.scene).plan  # without min_steady_window: the shortest steady window, one chunk of 40
        assert row["steps"] == plan.settle_steps + math.ceil(MIN_WINDOW / 40.0) * plan.flow_steps


@pytest.mark.parametrize("edit, message", [
    (lambda d: d.update(base="../etc/passwd"), "base='../etc/passwd': expected a built-in scene name"),
    (lambda d: d["axes"][0].update(field="inclination.tan_thta"), "did you mean inclination.tan_theta"),
    (lambda d: d["axes"][0].update(values=[0.6, 2.0]), "case tan_theta-2_gap-4: inclination.tan_theta=2.0 is out of range"),
    (lambda d: d.update(combine="zip", axes=[d["axes"][0], {"field": "sidewalls.gap", "values": [4.0]}]), "equal length"),
    (lambda d: d.update(sweep=1), "unknown campaign key 'sweep'"),
])
def test_bad_campaigns_are_one_line_errors(edit, message):
    data = tomllib.loads(TINY)
    edit(data)
    with pytest.raises(InputError, match=None) as info:
        campaign_from_mapping(data)
    assert message in str(info.value) and "\n" not in str(info.value)


def test_the_layout_fills_the_cores_and_refuses_more_ranks_than_cores():
    assert layout(9, 2) == (2, 1)  # independent cases first: they scale perfectly
    assert layout(1, 8) == (1, 8) and layout(3, 8) == (3, 2)  # spare cores become ranks
    assert layout(9, 8, np_ranks=2) == (4, 2) and layout(9, 8, jobs=2) == (2, 4) and layout(9, 2, 1, 1) == (1, 1)
    with pytest.raises(InvalidParameter, match="at most the machine's 2 cores"):
        layout(9, 2, jobs=2, np_ranks=2)


def test_too_many_ranks_for_the_machine_are_one_line_and_nothing_is_written(tmp_path):
    campaign_file = tmp_path / "tiny.toml"
    campaign_file.write_text(TINY)
    out = subprocess.run([sys.executable, "-m", "surfaceflow", "campaign", "run", str(campaign_file), "-o",
                          str(tmp_path / "c"), "--jobs", str(machine_cores() + 1)], capture_output=True, text=True)
    assert out.returncode == 2 and out.stderr.count("\n") == 1 and "--jobs=" in out.stderr, out.stderr
    assert not (tmp_path / "c").exists()


@pytest.mark.skipif(shutil.which("liggghts") is None, reason="LIGGGHTS is not installed")
def test_a_campaign_killed_mid_case_resumes_and_finishes_every_case(tmp_path):
    campaign_file = tmp_path / "tiny.toml"
    campaign_file.write_text(TWO)
    out = tmp_path / "campaign"
    cmd = [sys.executable, "-m", "surfaceflow", "campaign", "run", str(campaign_file), "-o", str(out), "--jobs", "1"]
    runner = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    deadline = time.time() + 60
    first = out / campaign_from_mapping(tomllib.loads(TWO)).cases[0].directory
    while not (first / "run" / "log.flow").exists() and time.time() < deadline:
        time.sleep(0.1)
    os.killpg(runner.pid, signal.SIGKILL)  # the runner and its verify and LIGGGHTS, mid-case
    runner.wait()
    status = subprocess.run([sys.executable, "-m", "surfaceflow", "campaign", "status", str(out)],
                            capture_output=True, text=True)
    assert status.returncode == 0 and "done" not in status.stdout.splitlines()[0]
    resumed = subprocess.run(cmd, capture_output=True, text=True)
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    assert "campaign wall time" in resumed.stdout and "1 job(s) x " in resumed.stdout
    campaign = campaign_from_mapping(tomllib.loads(TWO))
    for case in campaign.cases:
        report = json.loads((out / case.directory / "report.json").read_text())
        assert report["scene_hash"] == case.scene.scene_hash() and report["tan_theta"] == case.scene.tan_theta
    final = subprocess.run([sys.executable, "-m", "surfaceflow", "campaign", "status", str(out)],
                           capture_output=True, text=True)
    assert final.stdout.strip().splitlines()[-1] == "2 done"
    summary = subprocess.run([sys.executable, "-m", "surfaceflow", "campaign", "summary", str(out)],
                             capture_output=True, text=True)
    assert summary.returncode == 0, summary.stderr
    import h5py
    with h5py.File(out / "summary.h5") as h5:
        cases = h5["cases"]
        assert cases["tan_theta"].shape == (2,) and {"holdup", "holdup_stderr", "flow_rate", "analytical_q",
                                                      "effective_wall_friction", "W"} <= set(cases)
        assert sorted(cases["W"][()]) == [4.0, 5.0]
    assert (out / "flow_rate.png").exists() and (out / "scaling.png").exists()
