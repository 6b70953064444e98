"""Coarse-graining kernels in y (the profiles are averaged over x, z and time).

Everything here is dimensionless (lengths in d). A kernel maps particles to the points of a fixed
grid in y through sparse weights: each particle touches ``m`` consecutive grid points, so a field is
one ``np.bincount`` over the (N, m) index and weight arrays.

``width`` is one number per kernel:

* ``heaviside`` — half the bin width: bins [y_k − w, y_k + w]; a particle counts with the exact
  volume of the sphere inside the slab (sphere–slab intersection), divided by the bin width. These
  volume sums are compiled (:mod:`analysis.profiles.binning`); here are the bins' line weights (contacts).
* ``gauss`` — the standard deviation σ of a Gaussian, truncated at 5σ (a mass fraction of 6 × 10⁻⁷).
* ``lucy`` — the half-support c of the Lucy kernel φ(r) = 5/(4c) (1 + 3|r|/c)(1 − |r|/c)³.

For the smooth kernels a particle counts as a point (its volume times φ), and the grid spacing is
σ/2 (gauss) or c/4 (lucy), fine enough that the trapezoidal integral of ν over the grid equals the
particles' volume to better than 10⁻⁴.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from scipy.special import ndtr

from surfaceflow.infra.errors import InputError, check_real

KERNELS = ("heaviside", "gauss", "lucy")
DEFAULT_WIDTH = {"heaviside": 0.5, "gauss": 0.5, "lucy": 1.0}
#: The pipeline's kernel (verify, coarse-grain): Lucy with half-support 1 d had the smallest profile
#: error (bias against 0.5 d bins and noise together) of `surfaceflow cost default` (docs/cost/default.md).
DEFAULT_KERNEL = "lucy"
_GAUSS_CUTOFF = 5.0


@dataclass(frozen=True)
class Kernel:
    """A kernel and its grid: points ``y`` (n,) from ``y_low`` to at least ``y_high``."""

    name: str
    width: float
    y_low: float
    y_high: float

    def __post_init__(self):
        if self.name not in KERNELS:
            raise InputError(f"kernel={self.name!r}: expected one of {', '.join(KERNELS)}", field="kernel")
        check_real("width", self.width, 0.0, 50.0, high_open=False)

    @property
    def spacing(self) -> float:
        return {"heaviside": 2.0, "gauss": 0.5, "lucy": 0.25}[self.name] * self.width

    @property
    def support(self) -> float:
        """Half-extent of a particle's influence beyond its centre (the radius added for bins)."""
        return {"heaviside": self.width, "gauss": _GAUSS_CUTOFF * self.width, "lucy": self.width}[self.name]

    @cached_property
    def y(self) -> np.ndarray:
        """Grid points (bin centres for heaviside)."""
        if self.name == "heaviside":
            n = max(1, math.ceil((self.y_high - self.y_low) / self.spacing))
            return self.y_low + self.spacing * (np.arange(n) + 0.5)
        start = self.y_low - self.support
        n = math.ceil((self.y_high + self.support - start) / self.spacing) + 1
        return start + self.spacing * np.arange(n)

    def _neighbours(self, y, reach):
        """First grid index and count m so that points first..first+m−1 cover y ± reach."""
        grid0 = self.y[0]
        h = self.spacing
        offset = 0.5 * h if self.name == "heaviside" else 0.0
        first = np.floor((y - reach - grid0 + offset) / h).astype(np.int64)
        # an interval of length ℓ meets at most ⌈ℓ/h⌉ + 1 bins (or grid points)
        m = int(math.ceil(2.0 * float(np.max(reach, initial=0.0)) / h)) + 1
        return first, m

    def volume_weights(self, y, radius):
        """Weights such that ν(y_k) = Σ_i w_ik / A: particle i adds weight[i, j] to point index[i, j].

        heaviside: w_ik = V(sphere i ∩ bin k) / (2w); smooth: w_ik = V_i φ(y_k − y_i).

        Parameters
        ----------
        y : array_like, shape (..., N)
        radius : array_like, shape (..., N)

        Returns
        -------
        index, weight : numpy.ndarray, shape (..., N, m)
            Indices outside the grid get weight 0 (and index 0).

        Raises
        ------
        ValueError
            For heaviside (its volume sums are compiled: analysis.profiles.binning).
        """
        if self.name == "heaviside":
            raise ValueError("heaviside volume sums are compiled: analysis.profiles.binning")
        y = np.asarray(y, dtype=float)
        radius = np.asarray(radius, dtype=float)
        first, m = self._neighbours(y, np.full_like(y, self.support))
        k = first[..., None] + np.arange(m)
        volume = (np.pi / 6.0) * (2.0 * radius[..., None]) ** 3
        w = volume * self.point_value(self.y[0] + k * self.spacing - y[..., None])
        return self._clip(k, w)

    def point_weights(self, y):
        """Weights φ(y_k − y_i) for point quantities (forces on walls).

        Parameters
        ----------
        y : array_like, shape (..., N)

        Returns
        -------
        index, weight : numpy.ndarray

        Raises
        ------
        ValueError
            For heaviside: its form (1/(2w) in the bin of the centre) is compiled in analysis.profiles.binning.
        """
        if self.name == "heaviside":
            raise ValueError("heaviside point sums are compiled: analysis.profiles.binning")
        y = np.asarray(y, dtype=float)
        first, m = self._neighbours(y, np.full_like(y, self.support))
        k = first[..., None] + np.arange(m)
        return self._clip(k, self.point_value(self.y[0] + k * self.spacing - y[..., None]))

    def line_weights(self, ya, yb):
        """The share of a branch from ya to yb at point k (the contact-stress line integral).

        weight = ∫₀¹ φ(y_k − (ya + s(yb − ya))) ds.

        Parameters
        ----------
        ya, yb : array_like
            The branch's ends.

        Returns
        -------
        index, weight : numpy.ndarray
        """
        ya, yb = np.asarray(ya, dtype=float), np.asarray(yb, dtype=float)
        lo_y, hi_y = np.minimum(ya, yb), np.maximum(ya, yb)
        mid, half = 0.5 * (lo_y + hi_y), 0.5 * (hi_y - lo_y)
        first, m = self._neighbours(mid, half + (0.0 if self.name == "heaviside" else self.support))
        k = first[..., None] + np.arange(m)
        dy = (hi_y - lo_y)[..., None]
        short = dy < 1e-9
        safe = np.where(short, 1.0, dy)
        if self.name == "heaviside":
            edge = self.y[0] - 0.5 * self.spacing + k * self.spacing
            overlap = np.clip(np.minimum(hi_y[..., None], edge + self.spacing) - np.maximum(lo_y[..., None], edge), 0.0, None)
            inside = (mid[..., None] >= edge) & (mid[..., None] < edge + self.spacing)
            w = np.where(short, inside, overlap / safe) / self.spacing
        else:
            yk = self.y[0] + k * self.spacing
            cdf = self.cumulative(yk - lo_y[..., None]) - self.cumulative(yk - hi_y[..., None])
            w = np.where(short, self.point_value(yk - mid[..., None]), cdf / safe)
        return self._clip(k, w)

    def point_value(self, r):
        """φ(r), normalised to ∫φ dr = 1 (smooth kernels).

        Parameters
        ----------
        r : array_like

        Returns
        -------
        numpy.ndarray
        """
        if self.name == "gauss":
            s = self.width
            return np.where(np.abs(r) <= _GAUSS_CUTOFF * s,
                            np.exp(-0.5 * (r / s) ** 2) / (math.sqrt(2 * math.pi) * s), 0.0)
        c = self.width
        q = np.minimum(np.abs(r) / c, 1.0)
        return 1.25 / c * (1.0 + 3.0 * q) * (1.0 - q) ** 3

    def cumulative(self, r):
        """Φ(r) = ∫_{-∞}^r φ (smooth kernels).

        Parameters
        ----------
        r : array_like

        Returns
        -------
        numpy.ndarray
        """
        if self.name == "gauss":
            return ndtr(r / self.width)
        q = np.clip(r / self.width, -1.0, 1.0)
        a = np.abs(q)
        # ∫₀^a 5/4 (1+3t)(1−t)³ dt = 5/4 (a − 2a³ + 2a⁴ − 3a⁵/5)
        half = 1.25 * (a - 2.0 * a ** 3 + 2.0 * a ** 4 - 0.6 * a ** 5)
        return 0.5 + np.sign(q) * half

    def _clip(self, k, w):
        n = self.y.size
        outside = (k < 0) | (k >= n)
        if np.any(outside):
            w = np.where(outside, 0.0, w)
            k = np.where(outside, 0, k)
        return k, w


def centre_weights(kernel: Kernel, y):
    """The (index, weight) of point quantities at heights y.

    The kernel's point weights, or for heaviside 1/(2w) in the bin of the point.

    Parameters
    ----------
    kernel : Kernel
    y : numpy.ndarray, shape (..., N)

    Returns
    -------
    index, weight : numpy.ndarray
    """
    if kernel.name != "heaviside":
        return kernel.point_weights(y)
    k = np.floor((y - kernel.y[0]) / kernel.spacing + 0.5).astype(np.int64)[..., None]
    inside = (k >= 0) & (k < kernel.y.size)
    return np.where(inside, k, 0), np.where(inside, 1.0 / kernel.spacing, 0.0)


def accumulate(index, weight, values, n_points: int, frame=None, n_frames: int | None = None) -> np.ndarray:
    """Sums on the grid, frame by frame, of K fields, sharing one flattened index.

    Either index, weight (F, N, m) with values (K, F, N) (particles of F frames), or index, weight (M, m) with
    ``frame`` (M,) and values (K, M) (rows such as contacts, each of one frame, F = ``n_frames``).

    Parameters
    ----------
    index, weight : numpy.ndarray
    values : numpy.ndarray
    n_points : int
    frame : numpy.ndarray, shape (M,), optional
    n_frames : int, optional

    Returns
    -------
    numpy.ndarray, shape (K, F, n_points)
        Σ weight · value into the point of each index.
    """
    if frame is None:
        n_frames = index.shape[0]
        point = index + (np.arange(n_frames, dtype=np.int64) * n_points)[:, None, None]
    else:
        point = index + (np.asarray(frame, dtype=np.int64) * n_points)[:, None]
    flat = point.ravel()
    size = n_frames * n_points
    out = np.empty((values.shape[0], size))
    for q, value in enumerate(values):
        out[q] = np.bincount(flat, weights=(weight * value[..., None]).ravel(), minlength=size)
    return out.reshape(values.shape[0], n_frames, n_points)


def interpolate(kernel: Kernel, profile: np.ndarray, y: np.ndarray) -> np.ndarray:
    """``profile`` linearly interpolated to y, constant beyond the ends.

    Parameters
    ----------
    kernel : Kernel
        Gives the grid.
    profile : numpy.ndarray, shape (n_points, C)
    y : numpy.ndarray, shape (...)

    Returns
    -------
    numpy.ndarray, shape (..., C)
    """
    grid = kernel.y
    s = np.clip((y - grid[0]) / kernel.spacing, 0.0, grid.size - 1.0)
    k = np.minimum(s.astype(np.int64), grid.size - 2) if grid.size > 1 else np.zeros(s.shape, np.int64)
    frac = (s - k)[..., None]
    upper = profile[np.minimum(k + 1, grid.size - 1)]
    return profile[k] * (1.0 - frac) + upper * frac
