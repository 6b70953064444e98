"""Steady-state detection, log parsing and the progress line, on synthetic series and log text with known answers."""
import math
import re

import numpy as np
import pytest
from scipy.stats import t as student_t

from liggghts_inputs.steady import (
    CONFIDENCE,
    FALSE_ALARM_RATE,
    GROSS_DRIFT,
    STEADY_TOLERANCE,
    chunk_decision,
    effective_samples,
    relative_precision,
    steady_state,
    window_state,
)
from liggghts_inputs.thermo import failure_reason, liggghts_version, thermo_table


def noisy(t, level, seed, relative=0.01, phi=0.8):
    """``level`` (array over t) times 1 + AR(1) noise of the given relative size."""
    from scipy.signal import lfilter
    e = lfilter([1.0], [1.0, -phi], np.random.default_rng(seed).standard_normal(t.size)) * math.sqrt(1 - phi ** 2)
    return level * (1 + relative * e)


def test_ramp_then_plateau_is_steady_from_the_end_of_the_ramp():
    t = np.arange(0, 300, 0.5)
    ke = noisy(t, np.where(t < 60, 0.2 + t / 75, 1.0), 1)
    vx = noisy(t, np.where(t < 60, 0.02 * t + 0.1, 1.3), 2)
    state = steady_state(t, {"kinetic_energy": ke, "mean_velocity": vx})
    # the window with the most effectively independent values starts where the ramp ends
    assert state.steady and state.verdict == "steady" and 60.0 <= state.since <= 80.0
    assert np.mean(np.where(t < 60, 0.2 + t / 75, 1.0)[t >= state.since]) == 1.0
    assert set(state.drift) == {"kinetic_energy", "mean_velocity"}
    assert all(abs(d.relative) <= d.detectable for d in state.drift.values())


def test_a_flow_that_keeps_accelerating_is_drifting():
    t = np.arange(0, 300, 0.5)
    vx = noisy(t, 1 + t / 100, 3)  # +3 % per 10 (d/g)^1/2: no window of 40 is within 2 %
    state = steady_state(t, {"kinetic_energy": vx ** 2, "mean_velocity": vx})
    assert not state.steady and state.verdict == "drifting" and state.since is None
    assert state.drift["mean_velocity"].relative > STEADY_TOLERANCE
    assert "drifting" in state.message


def test_a_planted_slow_drift_within_the_window_is_caught():
    # the case: +7.5 % of q across a 100-long window, noise about 1 %: drifting by both rules
    t = np.arange(200, 300, 1.0)
    q = noisy(t, 24.1 * (1 + 0.075 * (t - 200) / 100), 4)
    state = window_state(t, {"flow_rate": q})
    assert not state.steady and state.drift["flow_rate"].relative == pytest.approx(0.075, abs=0.02)
    flat = window_state(t, {"flow_rate": noisy(t, np.full(t.size, 24.1), 4)})
    assert flat.steady and abs(flat.drift["flow_rate"].relative) < STEADY_TOLERANCE


def test_a_resolved_drift_is_drifting_only_beyond_the_tolerance():
    t = np.arange(0, 2000, 0.5)
    small = noisy(t, 1 + 0.015 * t / t[-1], 5, relative=0.002)  # 1.5 %: far beyond its noise, within 2 %
    state = window_state(t, {"x": small})
    assert state.steady and state.drift["x"].relative == pytest.approx(0.015, abs=0.003)
    assert not window_state(t, {"x": small}, tolerance=0.01).steady  # a tighter tolerance is respected
    large = noisy(t, 1 + 0.03 * t / t[-1], 5, relative=0.002)
    assert not window_state(t, {"x": large}).steady


def test_a_large_but_unresolved_drift_is_not_called_drifting_and_says_how_large_a_drift_would_have_been():
    # 5 % planted across the window against AR(1) noise of 10 %: beyond the tolerance, not beyond the noise
    t = np.arange(0, 300, 0.5)
    state = window_state(t, {"x": noisy(t, 1 + 0.05 * t / t[-1], 12, relative=0.1)})
    d = state.drift["x"]
    assert state.steady and abs(d.relative) > STEADY_TOLERANCE
    t_sigma = student_t.ppf(1 - (1 - CONFIDENCE) / 2, d.dof) * d.stderr
    assert d.detectable == pytest.approx(min(max(STEADY_TOLERANCE, t_sigma), GROSS_DRIFT * STEADY_TOLERANCE))
    assert d.detectable > abs(d.relative) and f"{100 * d.detectable:.1f} %" in state.message


def _family(seed, n, phi, relative, drift=0.0, observables=6):
    t = np.arange(n) * 0.5
    rng = np.random.default_rng(seed)
    return t, {f"x{k}": noisy(t, 1 + drift * t / t[-1], int(rng.integers(2 ** 31)), relative, phi)
               for k in range(observables)}


@pytest.mark.parametrize("n, phi, relative", [(580, 0.9, 0.03), (580, 0.9, 0.01), (2000, 0.9, 0.05), (200, 0.8, 0.02)])
def test_a_stationary_flow_is_called_drifting_at_most_at_the_stated_rate(n, phi, relative):
    # six stationary AR(1) observables, windows shaped like the main job's (580 snapshots, correlation time
    # about 10 of them, drift errors of 0.4-2.4 % at the first): the family-wise false-alarm rate over 200
    # windows is within 3 binomial standard errors of FALSE_ALARM_RATE (with the tolerance alone it is 99 %
    # at 5 % noise)
    windows = 200
    alarms = sum(not window_state(*_family(seed, n, phi, relative)).steady for seed in range(windows))
    bound = FALSE_ALARM_RATE
    assert alarms / windows <= bound + 3 * math.sqrt(bound * (1 - bound) / windows)


def test_a_drift_of_four_times_the_tolerance_is_caught_in_every_window():
    # the same windows with +8 % planted in every observable, noise 1 %: the drift's error is about 0.4 %
    windows = 50
    caught = sum(not window_state(*_family(seed, 580, 0.9, 0.01, drift=0.08)).steady for seed in range(windows))
    assert caught == windows


def test_too_short_a_run_is_not_called_steady():
    t = np.arange(0, 25, 0.5)
    assert not steady_state(t, {"x": np.ones_like(t)}).steady
    assert steady_state(np.arange(0, 50, 0.5), {"x": np.ones(100)}).since == 0.0


def test_a_late_jump_moves_the_steady_time():
    t = np.arange(0, 300, 0.5)
    x = noisy(t, np.where(t < 150, 1.0, 2.0), 6)
    state = steady_state(t, {"x": x})
    assert state.steady and 150.0 <= state.since <= 160.0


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


def test_a_chunks_eta_is_its_own_steps_rate_times_the_steps_left(capsys, monkeypatch):
    from liggghts_inputs import run
    clock = iter([100.0, 110.0])  # the chunk starts at 100 s and has run 10 s at the update
    monkeypatch.setattr(run.time, "monotonic", lambda: next(clock))
    progress = run._Progress("flow 2", 2000, 10.0, enabled=True, first_step=1000)
    progress.update(1250)  # 250 steps in 10 s, 750 left: 30 s; the chunk counts from its own first step
    assert re.search(r"25\.0%  t = +25\.0 / 100\.0 .*elapsed +10\.0 s +ETA +30\.0 s", capsys.readouterr().err)


def test_a_chunked_run_stops_when_steady_and_precise_continues_otherwise_and_fails_not_steady_at_its_cap():
    t = np.arange(0, 100, 0.5)
    flat = {"kinetic_energy": noisy(t, np.ones(t.size), 6), "mean_velocity": noisy(t, np.full(t.size, 2.0), 7)}
    stop = chunk_decision(t, flat, STEADY_TOLERANCE, None, 100.0, 400.0, 0.5, 1)
    assert stop.action == "stop" and stop.steady.steady and "after 100 (d/g)^1/2 of flow in 1 chunk(s)" in stop.reason
    worst, relative = relative_precision(t, flat, stop.steady.since)
    assert 0.0 < relative < 0.01  # 1 % AR(1) noise over 200 values: its mean is known to a fraction of it
    assert chunk_decision(t, flat, STEADY_TOLERANCE, 2 * relative, 100.0, 400.0, 0.5, 1).action == "stop"
    more = chunk_decision(t, flat, STEADY_TOLERANCE, relative / 2, 100.0, 400.0, 0.5, 1)
    assert more.action == "continue" and f"{worst} known to" in more.reason
    short = chunk_decision(t, flat, STEADY_TOLERANCE, relative / 2, 400.0, 400.2, 0.5, 4)
    assert short.action == "stop" and "above numerics.target_stderr" in short.reason  # less than a thermo step left
    rising = {"kinetic_energy": noisy(t, 1 + t / 100, 8), "mean_velocity": noisy(t, 1 + t / 100, 9)}
    assert chunk_decision(t, rising, STEADY_TOLERANCE, None, 100.0, 400.0, 0.5, 1).action == "continue"
    fail = chunk_decision(t, rising, STEADY_TOLERANCE, None, 400.0, 400.0, 0.5, 4)
    assert fail.action == "fail" and fail.reason.startswith("not steady within numerics.max_flow_time=400")


def test_tables_of_consecutive_runs_join_with_each_step_once():
    from liggghts_inputs.thermo import join_on_step
    first = {"Step": np.array([0.0, 10.0, 20.0]), "KinEng": np.array([1.0, 2.0, 3.0])}
    second = {"Step": np.array([20.0, 30.0]), "KinEng": np.array([3.5, 4.0])}  # a continuation repeats step 20
    joined = join_on_step([first, second])
    np.testing.assert_array_equal(joined["Step"], [0, 10, 20, 30])
    np.testing.assert_array_equal(joined["KinEng"], [1.0, 2.0, 3.0, 4.0])
    empty = {"step": np.array([]), "x": np.array([])}
    assert join_on_step([empty, {"step": np.array([5.0]), "x": np.array([1.0])}], key="step")["x"].tolist() == [1.0]


def test_a_chunked_run_continues_until_its_steady_window_is_as_long_as_the_scene_asks():
    t = np.arange(0, 100, 0.5)
    flat = {"kinetic_energy": noisy(t, np.ones(t.size), 6), "mean_velocity": noisy(t, np.full(t.size, 2.0), 7)}
    assert chunk_decision(t, flat, STEADY_TOLERANCE, None, 100.0, 400.0, 0.5, 1, min_window=90.0).action == "stop"
    longer = chunk_decision(t, flat, STEADY_TOLERANCE, None, 100.0, 400.0, 0.5, 1, min_window=150.0)
    assert longer.action == "continue" and "shorter than the 150 (d/g)^1/2" in longer.reason
    t2 = np.arange(0, 200, 0.5)
    flat2 = {"kinetic_energy": noisy(t2, np.ones(t2.size), 6), "mean_velocity": noisy(t2, np.full(t2.size, 2.0), 7)}
    done = chunk_decision(t2, flat2, STEADY_TOLERANCE, None, 200.0, 400.0, 0.5, 2, min_window=150.0)
    assert done.action == "stop" and done.steady.since <= 50.0  # a window of at least 150 of the 200


def test_a_steady_window_longer_than_the_cap_is_refused():
    import tomllib

    from dem_cases import builtin_scene_text, scene_from_mapping
    from surfaceflow.infra.errors import InputError
    data = tomllib.loads(builtin_scene_text("frictional"))
    data["numerics"]["min_steady_window"] = 500.0  # above max_flow_time = 400
    with pytest.raises(InputError, match=r"^numerics.min_steady_window=500.0 needs numerics.max_flow_time"):
        scene_from_mapping(data)


@pytest.mark.parametrize("phi", [0.0, 0.8])
def test_effective_samples_of_ar1_noise_are_its_length_over_its_statistical_inefficiency(phi):
    # on average over 20 series (one blocked error read on about 10 blocks is itself uncertain by ~25 %), within
    # 20 %: the plateau is read a little early, so the blocked error is low by ~7 % and N_eff high by ~15 %
    t = np.arange(0, 2000, 0.5)
    counts = [effective_samples({"x": (x := noisy(t, np.ones(t.size), seed, phi=phi)), "wider": 1 + 2 * (x - 1)})
              for seed in range(20)]
    expected = t.size * (1 - phi) / (1 + phi)  # g = (1 + φ)/(1 − φ) for AR(1)
    assert np.mean(counts) == pytest.approx(expected, rel=0.2)
    assert effective_samples({"x": x, "constant": np.ones(t.size)}) == effective_samples({"x": x})
