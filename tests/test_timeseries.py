"""Time-series statistics on synthetic series with known answers: AR(1) (whose variance of the mean is
known exactly), a planted linear drift, and white noise."""
import math

import numpy as np
import pytest
from scipy.signal import lfilter
from scipy.stats import t as student_t

from surfaceflow.infra.timeseries import blocked_stderr, blocking_levels, relative_drift


def ar1(phi, n, seed, mean=10.0, sigma=1.0):
    return mean + sigma * lfilter([1.0], [1.0, -phi], np.random.default_rng(seed).standard_normal(n))


def ar1_stderr_of_mean(phi, n, sigma=1.0):
    """Exact standard error of the mean of n AR(1) values (innovations of std σ), to O(1/n²)."""
    var = sigma ** 2 / (1 - phi ** 2)
    k = np.arange(1, n)
    return math.sqrt(var / n * (1 + 2 * np.sum((1 - k / n) * phi ** k)))


def test_blocking_levels_halve_the_series_and_start_from_the_naive_error():
    x = np.arange(16.0)
    levels = blocking_levels(x)
    assert [lv.block_size for lv in levels] == [1, 2, 4, 8]
    assert [lv.blocks for lv in levels] == [16, 8, 4, 2]
    assert levels[0].stderr == pytest.approx(np.std(x, ddof=1) / 4)
    assert levels[1].stderr == pytest.approx(np.std(x.reshape(8, 2).mean(axis=1), ddof=1) / math.sqrt(8))


@pytest.mark.parametrize("phi", [0.0, 0.5, 0.9])
def test_the_plateau_gives_the_exact_error_of_an_ar1_mean(phi):
    n = 2 ** 15
    ratios = []
    for seed in range(8):
        r = blocked_stderr(ar1(phi, n, seed))
        assert r.plateau and r.blocks >= 10 and r.dof == r.blocks - 1
        ratios.append(r.stderr / ar1_stderr_of_mean(phi, n))
    # each estimate has a sampling error of about 1/sqrt(2 dof); their mean is within a few per cent
    assert np.mean(ratios) == pytest.approx(1.0, abs=0.08)
    assert all(0.6 < q < 1.5 for q in ratios)


def test_the_interval_is_student_t_with_the_blocks_degrees_of_freedom():
    r = blocked_stderr(ar1(0.5, 4096, 1))
    assert r.half_width(0.95) == pytest.approx(student_t.ppf(0.975, r.dof) * r.stderr)


def test_a_series_without_a_plateau_says_how_few_blocks_it_had():
    walk = np.cumsum(np.random.default_rng(2).standard_normal(1024))  # not stationary: the error keeps rising
    r = blocked_stderr(walk)
    assert not r.plateau and f"{r.blocks} blocks" in r.note and r.blocks < 10


def test_a_constant_series_has_zero_error_and_no_drift():
    r = blocked_stderr(np.full(100, 3.0))
    assert r.stderr == 0.0
    d = relative_drift(np.arange(100.0), np.full(100, 3.0))
    assert d.relative == 0.0 and d.stderr == 0.0


def test_a_planted_drift_is_measured_with_its_error():
    n, t = 4000, np.arange(4000) * 0.25
    noise = ar1(0.8, n, 5, mean=0.0, sigma=0.1)
    for planted in (0.0, 0.03, -0.08):
        x = 10.0 * (1 + planted * (t - t.mean()) / (t[-1] - t[0])) + noise
        d = relative_drift(t, x)
        assert d.relative == pytest.approx(planted, abs=4 * d.stderr + 1e-3)
        assert 0 < d.stderr < 0.01 and d.dof >= 8


def test_drift_errors_are_calibrated_on_pure_noise():
    # without a drift, |drift| / stderr is Student-t: about 5 % beyond its 97.5 % quantile
    t = np.arange(2000) * 1.0
    z = []
    for seed in range(200):
        d = relative_drift(t, ar1(0.7, t.size, 100 + seed, mean=5.0, sigma=0.2))
        z.append(abs(d.relative) / d.stderr > student_t.ppf(0.975, d.dof))
    assert 0.01 <= np.mean(z) <= 0.12


def test_the_correlation_of_two_means_is_recovered_from_correlated_ar1_series():
    # y = rho a + sqrt(1 - rho^2) b with a, b independent AR(1) of one phi: the means correlate by rho exactly
    from surfaceflow.infra.timeseries import blocked_correlation
    rng = np.random.default_rng(11)
    n, phi, rho = 2 ** 17, 0.9, 0.8  # ~500 blocks at the plateau: r scatters by (1 - r^2)/sqrt(500)
    a, b = (lfilter([1.0], [1.0, -phi], rng.standard_normal(n)) for _ in range(2))
    y = rho * a + math.sqrt(1 - rho ** 2) * b
    R = blocked_correlation([a, y, b])
    assert R.shape == (3, 3) and np.allclose(np.diag(R), 1.0) and np.allclose(R, R.T)
    assert R[0, 1] == pytest.approx(rho, abs=0.05) and R[0, 2] == pytest.approx(0.0, abs=0.15)
    assert R[1, 2] == pytest.approx(math.sqrt(1 - rho ** 2), abs=0.1)


def test_the_correlation_is_that_of_the_block_means_at_the_slowest_series_block_size():
    from surfaceflow.infra.timeseries import blocked_correlation
    rng = np.random.default_rng(3)
    slow = lfilter([1.0], [1.0, -0.95], rng.standard_normal(4096))
    fast = rng.standard_normal(4096) + 0.1 * slow
    size = max(blocked_stderr(s).block_size for s in (slow, fast))
    assert size > 1
    means = [s[: 4096 // size * size].reshape(-1, size).mean(axis=1) for s in (slow, fast)]
    np.testing.assert_allclose(blocked_correlation([slow, fast]), np.corrcoef(means), rtol=1e-12)
    # a constant series correlates with nothing
    R = blocked_correlation([slow, np.ones(4096)])
    assert R[0, 1] == 0.0 and R[1, 1] == 1.0


def test_an_extra_independent_error_adds_in_quadrature_on_welch_satterthwaite_degrees_of_freedom():
    from surfaceflow.infra.timeseries import BlockedError, with_extra_variance
    base = BlockedError(10.0, 3.0, 4, 11, 10, True)
    combined = with_extra_variance(base, 4.0, 3, "between realisations")
    assert combined.stderr == 5.0 and combined.mean == 10.0 and combined.note == "between realisations"
    # ν = 25² / (3⁴/10 + 4⁴/3) = 625 / 93.43 = 6.69 → 6
    assert combined.dof == 6
    assert with_extra_variance(base, 0.0, 3, "none") == base
