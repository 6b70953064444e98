"""Steady-state detection, log parsing and the progress line, on synthetic series and log text with known answers."""
import re

import numpy as np
import pytest

from liggghts_inputs.steady import steady_time
from liggghts_inputs.thermo import failure_reason, liggghts_version, thermo_table


def test_ramp_then_plateau_is_steady_from_the_end_of_the_ramp():
    t = np.arange(0, 200, 0.5)
    ke = np.where(t < 60, t / 60, 1.0)
    rng = np.random.default_rng(1)
    vx = np.where(t < 60, 0.02 * t, 1.2) * (1 + 0.01 * rng.standard_normal(t.size))
    since = steady_time(t, ke, vx, window=10)
    assert since == pytest.approx(60.0)


def test_a_growing_flow_is_never_steady():
    t = np.arange(0, 200, 0.5)
    assert steady_time(t, np.exp(t / 50), 1 + t) is None


def test_too_short_a_run_is_not_called_steady():
    t = np.arange(0, 25, 0.5)
    assert steady_time(t, np.ones_like(t), np.ones_like(t), window=10) is None
    assert steady_time(np.arange(0, 50, 0.5), np.ones(100), np.ones(100), window=10) == 0.0


def test_a_late_jump_resets_the_steady_time():
    t = np.arange(0, 200, 1.0)
    ke = np.where(t < 150, 1.0, 2.0)
    assert steady_time(t, ke, np.ones_like(t), window=10) == pytest.approx(150.0)


LOG = """LIGGGHTS (Version LIGGGHTS-PUBLIC 3.8.0, compiled 2022-01-26-19:42:32 by buildd, git commit unknown)
    Step    Atoms         KinEng             vx          ts[1]          ts[2]
       0      120  3.7902164e-07   -0.007883956              0              0
     500      120  8.1100755e-08    0.009266076     0.15882448    0.046191602
Loop time of 0.11256 on 1 procs for 500 steps with 120 atoms
    Step    Atoms         KinEng             vx          ts[1]          ts[2]
     500      120  8.1100755e-08    0.009266076     0.15882448    0.046191602
    1000      119  6.7601642e-08    0.017714508     0.15882448    0.043216891
"""


def test_thermo_table_joins_runs_and_keeps_a_repeated_step_once():
    table = thermo_table(LOG)
    np.testing.assert_array_equal(table["Step"], [0, 500, 1000])
    assert table["Atoms"][-1] == 119 and table["vx"][1] == pytest.approx(0.009266076)
    assert liggghts_version(LOG).startswith("LIGGGHTS-PUBLIC 3.8.0")


@pytest.mark.parametrize("line, reason", [
    ("ERROR: Lost atoms: original 150 current 149 (thermo.cpp:389)", "LIGGGHTS error"),
    ("WARNING: Particle insertion: Less insertions than requested (fix_insert.cpp:814)", "fewer particles"),
    ("ERROR on proc 0: Cannot open restart file pile.restart", "LIGGGHTS error"),
])
def test_failure_reasons(line, reason):
    assert failure_reason(LOG + line + "\n").startswith(reason)
    assert failure_reason(LOG) is None


def test_the_progress_line_has_no_eta_before_the_first_step(capsys):
    from liggghts_inputs.run import _Progress
    progress = _Progress("flow", 1000, 10.0, enabled=True)
    progress.update(0)
    first = capsys.readouterr().err
    assert "ETA      - s" in first and "nan" not in first
    progress.update(500)
    assert re.search(r"50\.0%.*ETA +\d+\.\d s", capsys.readouterr().err)
