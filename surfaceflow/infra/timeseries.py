"""Statistics of correlated time series (one number per DEM snapshot or thermo row), shared by the run
stage (is the flow steady?) and the analysis (standard errors, drifts, the averaging-time study).

* :func:`integrated_autocorrelation_time` — τ_int of a series (Sokal's windowing).
* :func:`blocking_levels` and :func:`blocked_stderr` — the standard error of a mean by blocking
  (Flyvbjerg & Petersen, J. Chem. Phys. 91, 461, 1989): the series is halved into pair means level by
  level; the naive standard error of the block means rises with the block size until blocks are longer
  than the correlation, then stays on a plateau, read at the first level whose rise is within its own
  uncertainty, SE/√(2(B−1)), with at least ``MIN_BLOCKS`` blocks; intervals use Student's t with the blocks' degrees of freedom.
* :func:`with_extra_variance` — a blocked error combined with an independent error of known degrees of
  freedom (Welch–Satterthwaite).
* :func:`blocked_correlation` — the correlation of several series' means, from their block means.
* :func:`relative_drift` — the least-squares drift across a window, slope × window length / |mean|,
  with its standard error from the block means at the plateau's block size.
* :func:`averaging_time_errors` — the standard error of an average against the averaging time.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.stats import t as student_t

#: A standard error is read on the plateau only where at least this many blocks remain.
MIN_BLOCKS = 10
#: The 1/√t law of a time average is used from this many correlation times on.
HOLDS_FROM = 5.0


def integrated_autocorrelation_time(series: np.ndarray) -> float:
    """τ_int/Δt = 1/2 + Σ_{k≥1} ρ(k), summed up to the smallest window M ≥ 5 τ(M) (Sokal).

    Parameters
    ----------
    series : numpy.ndarray, shape (n,)

    Returns
    -------
    float
        At least 0.5 (0.5 for fewer than 4 values or no variance).
    """
    x = np.asarray(series, dtype=float)
    x = x - x.mean()
    n = x.size
    var = float(np.dot(x, x)) / n
    if n < 4 or var == 0.0:
        return 0.5
    f = np.fft.rfft(x, 2 * n)
    acf = np.fft.irfft(f * np.conj(f))[:n] / (var * n * np.ones(n))
    tau = 0.5 + np.cumsum(acf[1:])
    for M in range(1, n - 1):
        if M >= 5.0 * tau[M - 1]:
            return float(max(tau[M - 1], 0.5))
    return float(max(tau[-1], 0.5))


@dataclass(frozen=True)
class BlockingLevel:
    """One level of the blocking transform: ``blocks`` means of ``block_size`` consecutive values, the
    naive standard error of the mean from them, and that estimate's own uncertainty, SE/√(2(blocks−1))."""

    block_size: int
    blocks: int
    stderr: float
    stderr_uncertainty: float


def blocking_levels(series) -> list[BlockingLevel]:
    """Every level of the pairwise blocking of ``series`` down to 2 blocks.

    A trailing odd value is dropped at each level.

    Parameters
    ----------
    series : array_like, shape (n,)

    Returns
    -------
    list of BlockingLevel
    """
    x = np.asarray(series, dtype=float)
    levels, size = [], 1
    while x.size >= 2:
        se = float(np.std(x, ddof=1) / math.sqrt(x.size))
        levels.append(BlockingLevel(size, int(x.size), se, se / math.sqrt(2 * (x.size - 1))))
        x = 0.5 * (x[: x.size // 2 * 2:2] + x[1: x.size // 2 * 2:2])
        size *= 2
    return levels


@dataclass(frozen=True)
class BlockedError:
    """The standard error of a mean: ``stderr`` read at ``block_size`` (``blocks`` blocks, ``dof`` =
    blocks − 1); ``plateau`` says whether the blocked error levelled off with ≥ ``MIN_BLOCKS`` blocks,
    ``note`` why not."""

    mean: float
    stderr: float
    block_size: int
    blocks: int
    dof: int
    plateau: bool
    note: str = ""

    def half_width(self, confidence: float = 0.95) -> float:
        """Half-width of the two-sided Student-t interval of the mean.

        Parameters
        ----------
        confidence : float, optional

        Returns
        -------
        float
            inf without degrees of freedom.
        """
        return float(student_t.ppf(0.5 + confidence / 2, self.dof) * self.stderr) if self.dof > 0 else math.inf


def _plateau_level(levels: list[BlockingLevel], min_blocks: int) -> int | None:
    """The first level whose error rose from the level before by no more than its own uncertainty
    (the rise with block size has stopped), among levels with ≥ ``min_blocks`` blocks; None if the
    error keeps rising while that many blocks remain."""
    for k in range(1, len(levels)):
        if levels[k].blocks < min_blocks:
            return None
        if levels[k].stderr - levels[k - 1].stderr <= levels[k].stderr_uncertainty:
            return k
    return None


def blocked_stderr(series, min_blocks: int = MIN_BLOCKS) -> BlockedError:
    """The standard error of the mean of ``series`` from the plateau of its blocking levels.

    Parameters
    ----------
    series : array_like, shape (n,)
    min_blocks : int, optional
        The fewest blocks a plateau level may have.

    Returns
    -------
    BlockedError
        Without a plateau, the largest error seen (the least biased estimate), with a note of how few blocks it had.
    """
    x = np.asarray(series, dtype=float)
    mean = float(x.mean())
    levels = blocking_levels(x)
    if not levels:
        return BlockedError(mean, math.inf, 1, int(x.size), 0, False, f"{x.size} value(s): no error")
    if levels[0].stderr == 0.0:
        return BlockedError(mean, 0.0, 1, levels[0].blocks, levels[0].blocks - 1, True)
    k = _plateau_level(levels, min_blocks)
    if k is not None:
        lv = levels[k]
        return BlockedError(mean, lv.stderr, lv.block_size, lv.blocks, lv.blocks - 1, True)
    # no plateau: the largest error seen is the least biased estimate; say how few blocks it had
    lv = max(levels[:-1] or levels, key=lambda level: level.stderr)
    return BlockedError(mean, lv.stderr, lv.block_size, lv.blocks, lv.blocks - 1, False,
                        f"no plateau of the blocked error with >= {min_blocks} blocks; read at {lv.blocks} blocks "
                        f"of {lv.block_size}")


def with_extra_variance(error: BlockedError, extra: float, extra_dof: int, note: str) -> BlockedError:
    """``error`` with an independent error ``extra`` added in quadrature.

    σ = (σ_b² + σ_x²)^½ on the Welch–Satterthwaite degrees of freedom ν = σ⁴ / (σ_b⁴/ν_b + σ_x⁴/ν_x), rounded down
    (at least 1).

    Parameters
    ----------
    error : BlockedError
    extra : float
        A standard deviation.
    extra_dof : int
        Its degrees of freedom.
    note : str
        Joined to the error's note.

    Returns
    -------
    BlockedError
        ``error`` itself for ``extra`` ≤ 0 or an infinite error.
    """
    if extra <= 0 or not math.isfinite(error.stderr):
        return error
    var = error.stderr ** 2 + extra ** 2
    denominator = (error.stderr ** 4 / error.dof if error.dof > 0 else 0.0) + extra ** 4 / extra_dof
    dof = max(1, int(var ** 2 / denominator)) if denominator > 0 else error.dof
    return BlockedError(error.mean, math.sqrt(var), error.block_size, error.blocks, dof, error.plateau,
                        "; ".join(t for t in (error.note, note) if t))


@dataclass(frozen=True)
class Drift:
    """The relative change across a window: least-squares slope × window length / |mean|, its
    standard error, and the degrees of freedom of that error (block means − 2)."""

    relative: float
    stderr: float
    dof: int
    block_size: int

    def threshold(self, confidence: float) -> float:
        """t·σ: the smallest |drift| that differs from zero at ``confidence`` (two-sided Student t).

        Parameters
        ----------
        confidence : float

        Returns
        -------
        float
        """
        if self.stderr == 0.0 or not math.isfinite(self.stderr):
            return self.stderr
        return float(student_t.ppf(0.5 + confidence / 2, max(self.dof, 1)) * self.stderr)


def blocked_correlation(series, min_blocks: int = MIN_BLOCKS) -> np.ndarray:
    """The correlation matrix of the means of k series of one window.

    The correlation of their block means, at the largest of the series' own plateau block sizes
    (:func:`blocked_stderr`) so that every series' blocks are independent, and at most n/``min_blocks``.
    A series without variation correlates with none (0 off the diagonal).

    Parameters
    ----------
    series : sequence of array_like
        k arrays of n values.
    min_blocks : int, optional

    Returns
    -------
    numpy.ndarray, shape (k, k)
    """
    x = np.array([np.asarray(s, dtype=float) for s in series])
    size = max(1, min(max(blocked_stderr(s, min_blocks).block_size for s in x), x.shape[1] // min_blocks))
    means = x[:, : x.shape[1] // size * size].reshape(x.shape[0], -1, size).mean(axis=2)
    centred = means - means.mean(axis=1, keepdims=True)
    norm = np.sqrt(np.sum(centred ** 2, axis=1))
    with np.errstate(divide="ignore", invalid="ignore"):
        R = (centred @ centred.T) / np.outer(norm, norm)
    R = np.where(np.isfinite(R), R, 0.0)
    np.fill_diagonal(R, 1.0)
    return R


def relative_drift(time, series, min_blocks: int = MIN_BLOCKS) -> Drift:
    """The drift of ``series`` across the window time[0]..time[-1].

    The block size is the plateau's of the detrended series (a drift would otherwise look like a long correlation);
    the slope is fitted to the block means, which are then nearly independent, and its standard error is the ordinary
    least-squares one of those B means (dof = B − 2).

    Parameters
    ----------
    time : array_like, shape (n,)
    series : array_like, shape (n,)
    min_blocks : int, optional

    Returns
    -------
    Drift
        Relative to |mean|; zero for a constant series, a zero mean or an empty span.
    """
    t, x = np.asarray(time, dtype=float), np.asarray(series, dtype=float)
    mean, span = float(x.mean()), float(t[-1] - t[0])
    if np.ptp(x) == 0.0 or mean == 0.0 or span <= 0.0:
        return Drift(0.0, 0.0, max(x.size - 2, 0), 1)
    slope_all, intercept = np.polyfit(t, x, 1)
    size = blocked_stderr(x - (slope_all * t + intercept), min_blocks).block_size
    blocks = x.size // size
    if blocks < 3:
        return Drift(float(slope_all * span / abs(mean)), math.inf, 0, size)
    tb = t[: blocks * size].reshape(blocks, size).mean(axis=1)
    xb = x[: blocks * size].reshape(blocks, size).mean(axis=1)
    slope, icpt = np.polyfit(tb, xb, 1)
    residual = xb - (slope * tb + icpt)
    sxx = float(np.sum((tb - tb.mean()) ** 2))
    se = math.sqrt(float(np.sum(residual ** 2)) / (blocks - 2) / sxx)
    return Drift(float(slope * span / abs(mean)), float(se * span / abs(mean)), blocks - 2, size)


def averaging_time_errors(series: np.ndarray, dt: float, windows, tolerance: float, sigmas: float) -> dict:
    """The standard error of a time average against the averaging time, measured by blocking.

    For each window length w (t = w·dt): the means of the ⌊n/w⌋ non-overlapping windows, whose scatter std(ddof=1)
    is the standard error of an average over t (its own uncertainty: SE/√(2(m−1)) for m windows), beside the
    prediction σ₁ √(2τ/t) that holds for t ≫ τ (σ₁ the scatter of single frames, τ the integrated autocorrelation
    time).

    Parameters
    ----------
    series : numpy.ndarray, shape (n,)
        One number per frame.
    dt : float
        Frames are ``dt`` apart.
    windows : iterable of int
        Window lengths in frames.
    tolerance : float
    sigmas : float

    Returns
    -------
    dict
        ``slope_past_5tau``: the log–log slope of the measured SE over the windows with t ≥ 5τ (``holds_from_t``,
        where the prediction is within about 10 % for an exponentially correlated series) and at least 3 windows
        (−1/2 where the prediction holds); ``t_for_tolerance``: the t at which the predicted ``sigmas`` σ equals
        ``tolerance`` × |mean|; each window's ``consistent``: the measured SE within 2 sampling standard deviations,
        predicted/√(2(m−1)), of the prediction.
    """
    n = series.size
    mean, sigma1 = float(series.mean()), float(series.std(ddof=1))
    tau = integrated_autocorrelation_time(series) * dt
    rows = []
    for w in windows:  # a loop over window lengths (about ten); each is one reshape of the series
        m = n // w
        means = series[:m * w].reshape(m, w).mean(axis=1)
        se = float(means.std(ddof=1))
        predicted = sigma1 * math.sqrt(2 * tau / (w * dt))
        rows.append({"t": w * dt, "windows": m, "stderr": se, "stderr_uncertainty": se / math.sqrt(2 * (m - 1)),
                     "predicted": predicted,
                     # the law holds here if the measured SE is within 2σ of sampling (m windows) of it
                     "consistent": abs(se - predicted) <= 2 * predicted / math.sqrt(2 * (m - 1))})
    past = [r for r in rows if r["t"] >= HOLDS_FROM * tau and r["windows"] >= 3 and r["stderr"] > 0]
    slope = (float(np.polyfit(np.log([r["t"] for r in past]), np.log([r["stderr"] for r in past]), 1)[0])
             if len(past) >= 3 else None)
    target = tolerance * abs(mean) / sigmas
    needed = max(HOLDS_FROM * tau, 2 * tau * (sigma1 / target) ** 2) if target > 0 else None
    return {"mean": mean, "sigma_single_frame": sigma1, "correlation_time": tau, "windows": rows,
            "slope_past_5tau": slope, "holds_from_t": HOLDS_FROM * tau, "t_for_tolerance": needed}
