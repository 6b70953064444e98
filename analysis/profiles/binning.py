"""Compiled (numba) sums for the Heaviside kernel: the exact sphere–slab volume of each particle in
each bin, accumulated for several fields in one pass over the particles.

numpy needs about 15 array passes per field for this scatter (≈ 3 M particle-snapshots/s for both
coarse-graining passes); one compiled loop does it at memory speed. Bins are [y0 + k h, y0 + (k+1) h],
k = 0 … n−1; a particle of radius R at y contributes V(sphere ∩ bin)/h, which sums to its volume / h
over the bins it meets (V(t) = π(R² t − t³/3 + 2R³/3) is the volume below y + t).
"""
from __future__ import annotations

import math

import numba
import numpy as np

_THIRD = 1.0 / 3.0  # multiplications: divisions are several times slower in the inner loops


@numba.njit(cache=True, error_model="numpy", fastmath=True)
def _cumulative_volume(t, R):
    if t > R:
        t = R
    elif t < -R:
        t = -R
    return math.pi * (t * (R * R - t * t * _THIRD) + 2.0 * _THIRD * R * R * R)


@numba.njit(cache=True, error_model="numpy", fastmath=True)
def _slab_weights(yc, R, y0, h, inv_h, weights):
    """V(sphere ∩ bin)/h for the bins the sphere meets, into ``weights``; returns the first bin and
    their count (at most weights.size: the caller sizes it as ⌈2R/h⌉ + 1)."""
    first = int(math.floor((yc - R - y0) * inv_h))
    count = int(math.floor((yc + R - y0) * inv_h)) - first + 1
    prev = 0.0
    for j in range(count):
        cum = _cumulative_volume(y0 + (first + j + 1) * h - yc, R)
        weights[j] = (cum - prev) * inv_h
        prev = cum
    return first, count


def weight_buffer(radius, h) -> np.ndarray:
    """Room for the slab weights of the largest particle.

    Parameters
    ----------
    radius : numpy.ndarray
    h : float
        The bin width.

    Returns
    -------
    numpy.ndarray
    """
    return np.empty(int(np.ceil(2.0 * float(np.max(radius, initial=0.0)) / h)) + 2)


@numba.njit(cache=True, error_model="numpy", fastmath=True)
def first_pass(position, radius, velocity, y0, h, weights, out):
    """out (4, F, n) += Σ_i V_ik/h · (1, v_x, v_y, v_z).

    Parameters
    ----------
    position, velocity : numpy.ndarray, shape (F, N, 3)
    radius : numpy.ndarray, shape (F, N)
    y0 : float
        The lower edge of the first bin.
    h : float
        The bin width.
    weights : numpy.ndarray
        Of :func:`weight_buffer`.
    out : numpy.ndarray, shape (4, F, n)
        Added to in place.
    """
    F, N = radius.shape
    n = out.shape[2]
    inv_h = 1.0 / h
    for f in range(F):
        for i in range(N):
            first, count = _slab_weights(position[f, i, 1], radius[f, i], y0, h, inv_h, weights)
            for j in range(count):
                k = first + j
                if 0 <= k < n:
                    w = weights[j]
                    out[0, f, k] += w
                    out[1, f, k] += w * velocity[f, i, 0]
                    out[2, f, k] += w * velocity[f, i, 1]
                    out[3, f, k] += w * velocity[f, i, 2]


@numba.njit(cache=True, error_model="numpy", fastmath=True)
def second_pass(position, radius, velocity, mean_velocity, y0, h, wall_lo, wall_hi, has_walls, weights, out):
    """out (8, F, n) += the kinetic sums Σ V_ik/h · (v'_x², v'_y², v'_z², v'_x v'_y).

    v' is the velocity less mean_velocity interpolated linearly to the particle; when has_walls, also the slip sums
    Σ V_ik/h · (touching, touching · v_x) (rows 4, 5) and the wall sums Σ_{bin of the centre} (|F_lo,z| + |F_hi,z|,
    −(F_lo,x + F_hi,x)) / h (rows 6, 7).

    Parameters
    ----------
    position, velocity : numpy.ndarray, shape (F, N, 3)
    radius : numpy.ndarray, shape (F, N)
    mean_velocity : numpy.ndarray, shape (n, 3)
        At the bin centres.
    y0 : float
        The lower edge of the first bin.
    h : float
        The bin width.
    wall_lo, wall_hi : numpy.ndarray, shape (F, N, 3)
    has_walls : bool
    weights : numpy.ndarray
        Of :func:`weight_buffer`.
    out : numpy.ndarray, shape (8, F, n)
        Added to in place.
    """
    F, N = radius.shape
    n = out.shape[2]
    inv_h = 1.0 / h
    for f in range(F):
        for i in range(N):
            yc = position[f, i, 1]
            s = (yc - y0) * inv_h - 0.5  # position in units of bins from the first centre
            if s <= 0.0 or n == 1:
                k0, frac = 0, 0.0
            elif s >= n - 1:
                k0, frac = n - 2, 1.0
            else:
                k0 = int(s)
                frac = s - k0
            k1 = min(k0 + 1, n - 1)
            vx = velocity[f, i, 0] - (mean_velocity[k0, 0] * (1.0 - frac) + mean_velocity[k1, 0] * frac)
            vy = velocity[f, i, 1] - (mean_velocity[k0, 1] * (1.0 - frac) + mean_velocity[k1, 1] * frac)
            vz = velocity[f, i, 2] - (mean_velocity[k0, 2] * (1.0 - frac) + mean_velocity[k1, 2] * frac)
            touching = 0.0
            if has_walls:
                if (abs(wall_lo[f, i, 0]) + abs(wall_lo[f, i, 1]) + abs(wall_lo[f, i, 2])
                        + abs(wall_hi[f, i, 0]) + abs(wall_hi[f, i, 1]) + abs(wall_hi[f, i, 2])) > 0.0:
                    touching = 1.0
                kc = int(math.floor((yc - y0) * inv_h))
                if 0 <= kc < n:
                    out[6, f, kc] += (abs(wall_lo[f, i, 2]) + abs(wall_hi[f, i, 2])) * inv_h
                    out[7, f, kc] += -(wall_lo[f, i, 0] + wall_hi[f, i, 0]) * inv_h
            first, count = _slab_weights(yc, radius[f, i], y0, h, inv_h, weights)
            for j in range(count):
                k = first + j
                if 0 <= k < n:
                    w = weights[j]
                    out[0, f, k] += w * vx * vx
                    out[1, f, k] += w * vy * vy
                    out[2, f, k] += w * vz * vz
                    out[3, f, k] += w * vx * vy
                    if touching > 0.0:
                        out[4, f, k] += w
                        out[5, f, k] += w * velocity[f, i, 0]


def empty_walls(shape) -> np.ndarray:
    """A placeholder wall-force array for runs without sidewall forces (numba needs an array).

    Parameters
    ----------
    shape : tuple of int
        The position array's shape.

    Returns
    -------
    numpy.ndarray, shape (F, N, 3)
        Zeros.
    """
    return np.zeros(shape[:2] + (3,))
