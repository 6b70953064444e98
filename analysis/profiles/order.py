"""Local order against y: the Steinhardt bond-orientational order q₆ and the layering of the centres.

Shear-induced order (particles in layers that slide over each other, or crystallites) lowers a dense
flow's viscosity and leaves the theory's closures, written for a disordered fluid, without their
ground. Three measures per height, each a ratio of per-frame sums on the kernel grid (so that the time
and block averages of :mod:`analysis.profiles.coarse_grain` apply to them unchanged):

* ``steinhardt_q6``: the mean of each particle's q₆ (Steinhardt, Nelson & Ronchetti 1983),
  q₆,i = [4π/13 Σ_m |q₆ₘ,i|²]^½, q₆ₘ,i = (1/N_b,i) Σ_j Y₆ₘ(r̂_ij), over its N_b,i neighbours within
  ``NEIGHBOUR_CUTOFF`` mean diameters (the first minimum of g(r) of dense sphere packings), computed by
  freud (``freud.order.Steinhardt``) in a box periodic in x only (in y and z its period exceeds the
  pile by more than the cutoff); weighted by the kernel's point
  weights φ_ik at the centres, over the particles with at least ``MIN_NEIGHBOURS`` neighbours (fewer
  leave q₆ undefined in practice: the dilute top). Exact values: FCC 0.5745, HCP 0.4848.
* ``layering_y``: the bed-normal layering Λ_y = max_λ (|Σ_i h_ik e^{2πi y_i/λ}|² − Σ_i h_ik²) /
  ((Σ_i h_ik)² − Σ_i h_ik²), λ over ``WAVELENGTHS``: the squared amplitude of the centres' density
  oscillation across y near height y_k, relative to its mean — the structure factor along the normal,
  i.e. the Fourier transform of the pair correlation in Δy, with its self term removed. The window is
  a Hann window h_ik = cos²(π (y_i − y_k) / (2a)), |y_i − y_k| < a = ``LAYER_WINDOW``, whose own
  transform at the scanned wavenumbers is below 1 % of its integral, so that a uniform density adds
  less than 10⁻⁴ to Λ (a narrow smooth kernel would leak its shape into Λ). Λ is 1 for centres on planes
  λ apart and has expectation ≈ 0 for centres placed independently (the self term removed, the
  estimator is unbiased for them up to that leak; the maximum over λ adds a bias of order 1/n_eff,
  n_eff = (Σh)²/Σh²); undefined where a frame holds fewer than ``MIN_LAYER_PARTICLES`` particles'
  worth of window, n_eff.
* ``layering_z``: the same across the gap, in the distance ζ from the nearer sidewall (so that the two
  walls' layers are in phase), each centre also weighted by the Hann taper sin²(2π ζ / W) over the half
  gap (zero at the wall and in the middle, where the distance folds, so that the fold adds no edge),
  written when the run has sidewalls.
"""
from __future__ import annotations

import freud
import numpy as np

from ..criteria import ORDERED_LAYERING, ORDERED_Q6
from ..records import OrderSummary
from .kernels import Kernel, accumulate, centre_weights

#: neighbour cutoff of q₆, in mean diameters: the first minimum of g(r) of dense sphere packings
NEIGHBOUR_CUTOFF = 1.4
#: particles with fewer neighbours than this inside the cutoff carry no q₆
MIN_NEIGHBOURS = 6
#: layer spacings scanned by the layering measures, d (close-packed planes 0.816, square ones 1)
WAVELENGTHS = np.linspace(0.7, 1.2, 26)
#: half-width a of the Hann window in y of the layering measures, d
LAYER_WINDOW = 2.0
#: layering is measured where a frame has at least this many particles' worth of window, (Σh)²/Σh²
MIN_LAYER_PARTICLES = 20
#: per-frame sums behind the order fields (the layering powers are (F, n, wavelengths))
ORDER = ("order_weight", "order_q6", "layer_y_power", "layer_y_norm", "layer_y_self")
WALL_ORDER = ("layer_z_power", "layer_z_norm", "layer_z_self")
FIELDS = ("steinhardt_q6", "layering_y", "layering_z")
LONG_NAMES = {
    "steinhardt_q6": f"Steinhardt q6 (neighbours within {NEIGHBOUR_CUTOFF:g} mean diameters, freud)",
    "layering_y": "bed-normal layering: squared relative amplitude of the centres' density oscillation across y",
    "layering_z": "wall-normal layering: squared relative amplitude of the centres' density oscillation "
                  "across the distance from the nearer sidewall"}


def steinhardt_q6(position, length_x: float, cutoff: float) -> tuple[np.ndarray, np.ndarray]:
    """Each particle's q₆ and its number of neighbours within ``cutoff``.

    Parameters
    ----------
    position : (N, 3) array
        Centres in d; x is periodic with period ``length_x``, y and z are open (bed, free surface, walls).
    length_x : float
        Periodic length along x, d.
    cutoff : float
        Neighbour distance, d.

    Returns
    -------
    q6 : (N,) array
        q₆,i (0 where a particle has no neighbour).
    neighbours : (N,) array of int
        N_b,i.
    """
    position = np.asarray(position, dtype=np.float64)
    lo, hi = position.min(axis=0), position.max(axis=0)
    # freud 3.4 runs no pair query in a partly periodic box, so y and z get periods longer than the
    # pile by more than the cutoff: no neighbour reaches across them, and the box is periodic in x only
    span = hi - lo + 2.0 * cutoff + 1.0
    box = freud.box.Box(float(length_x), float(span[1]), float(span[2]))
    centred = position - (lo + 0.5 * (hi - lo))
    centred[:, 0] = position[:, 0] - length_x * np.floor(position[:, 0] / length_x) - 0.5 * length_x
    points = centred.astype(np.float32)
    nlist = freud.locality.AABBQuery(box, points).query(
        points, {"r_max": float(cutoff), "exclude_ii": True}).toNeighborList()
    counts = np.asarray(nlist.neighbor_counts, dtype=np.int64)
    if counts.size < points.shape[0]:  # freud counts up to the last particle that has a neighbour
        counts = np.concatenate([counts, np.zeros(points.shape[0] - counts.size, np.int64)])
    steinhardt = freud.order.Steinhardt(6)
    steinhardt.compute((box, points), neighbors=nlist)
    q6 = np.nan_to_num(np.asarray(steinhardt.particle_order, dtype=float), nan=0.0)
    return q6, counts


def hann_window(kernel: Kernel, y) -> tuple[np.ndarray, np.ndarray]:
    """(index, weight) (..., N, m) of the centres y (..., N) on the grid points within ``LAYER_WINDOW``:
    h_ik = cos²(π (y_i − y_k) / (2a)), 0 off the grid."""
    grid, h = kernel.y, kernel.spacing
    m = int(np.ceil(2.0 * LAYER_WINDOW / h)) + 1
    first = np.ceil((np.asarray(y) - LAYER_WINDOW - grid[0]) / h).astype(np.int64)
    k = first[..., None] + np.arange(m)
    offset = grid[0] + k * h - np.asarray(y)[..., None]
    weight = np.where(np.abs(offset) < LAYER_WINDOW, np.cos(0.5 * np.pi * offset / LAYER_WINDOW) ** 2, 0.0)
    outside = (k < 0) | (k >= grid.size)
    return np.where(outside, 0, k), np.where(outside, 0.0, weight)


def _layer_sums(index, weight, coordinate, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(|Σ_i h_ik e^{2πi c_i/λ}|² − Σ_i h_ik² (F, n, wavelengths), (Σ h)² − Σ h², Σ h² (F, n)) for
    coordinates c (F, N)."""
    k = 2.0 * np.pi / WAVELENGTHS
    ones = np.ones((1,) + coordinate.shape)
    total = accumulate(index, weight, ones, n)[0]
    squares = accumulate(index, weight * weight, ones, n)[0]
    rows = np.concatenate([np.cos(k[:, None, None] * coordinate[None]), np.sin(k[:, None, None] * coordinate[None])])
    waves = accumulate(index, weight, rows, n)
    cos, sin = waves[:WAVELENGTHS.size], waves[WAVELENGTHS.size:]
    return np.moveaxis(cos * cos + sin * sin, 0, -1) - squares[..., None], total * total - squares, squares


def accumulate_q6(kernel: Kernel, position, radius, length_x: float) -> dict:
    """Per-frame sums ``order_weight`` Σ φ_ik and ``order_q6`` Σ φ_ik q₆,i over the particles with at
    least ``MIN_NEIGHBOURS`` neighbours, (F, n) each, for position (F, N, 3) and radius (F, N) in d,
    by the kernel's point weights at the centres (for heaviside 1/(2w) in the bin of the centre)."""
    index, weight = centre_weights(kernel, position[..., 1])
    q6 = np.empty(radius.shape)
    counted = np.empty(radius.shape)
    for f in range(radius.shape[0]):
        cutoff = NEIGHBOUR_CUTOFF * 2.0 * float(radius[f].mean())
        q, neighbours = steinhardt_q6(position[f], length_x, cutoff)
        counted[f] = neighbours >= MIN_NEIGHBOURS
        q6[f] = np.where(counted[f] > 0, q, 0.0)
    return dict(zip(ORDER[:2], accumulate(index, weight, np.stack([counted, q6]), kernel.y.size)))


def accumulate_layering(kernel: Kernel, position, width_z: float | None) -> dict:
    """Per-frame sums ``layer_y_*`` (and ``layer_z_*`` when ``width_z`` is given: the run has
    sidewalls at z = 0 and z = width_z) of :func:`_layer_sums` in the Hann window of
    :func:`hann_window`, for position (F, N, 3) in d."""
    n = kernel.y.size
    window, h = hann_window(kernel, position[..., 1])
    out = dict(zip(ORDER[2:], _layer_sums(window, h, position[..., 1], n)))
    if width_z is not None:
        wall_distance = np.minimum(position[..., 2], width_z - position[..., 2])
        taper = np.sin(2.0 * np.pi * np.clip(wall_distance, 0.0, 0.5 * width_z) / width_z) ** 2
        out.update(zip(WALL_ORDER, _layer_sums(window, h * taper[..., None], wall_distance, n)))
    return out


def accumulate_order(kernel: Kernel, position, radius, length_x: float, width_z: float | None) -> dict:
    """Per-frame sums of :data:`ORDER` (and :data:`WALL_ORDER` with sidewalls at z = 0 and z = width_z),
    (F, n) or (F, n, wavelengths): :func:`accumulate_q6` and :func:`accumulate_layering`."""
    return {**accumulate_q6(kernel, position, radius, length_x), **accumulate_layering(kernel, position, width_z)}


def order_fields(s: dict) -> dict:
    """``steinhardt_q6``, ``layering_y`` (and ``layering_z``), (n,) each, from (time- or block-)
    averaged sums of :func:`accumulate_order`; NaN where no particle carries them."""
    out = {}
    with np.errstate(divide="ignore", invalid="ignore"):
        if "order_q6" in s:
            out["steinhardt_q6"] = np.where(s["order_weight"] > 0, s["order_q6"] / s["order_weight"], np.nan)
        for axis in ("y", "z"):
            if f"layer_{axis}_power" in s:
                norm = s[f"layer_{axis}_norm"]
                enough = norm > (MIN_LAYER_PARTICLES - 1) * s[f"layer_{axis}_self"]
                best = (s[f"layer_{axis}_power"] / np.where(enough, norm, 1.0)[..., None]).max(axis=-1)
                out[f"layering_{axis}"] = np.where(enough, best, np.nan)
    return out


def ordered_heights(fields: dict) -> np.ndarray | None:
    """(n,) bool: q₆ ≥ ``ORDERED_Q6`` or Λ_y ≥ ``ORDERED_LAYERING`` (criteria); None for profiles
    coarse-grained without the order fields."""
    if "steinhardt_q6" not in fields:
        return None
    with np.errstate(invalid="ignore"):
        return (np.nan_to_num(fields["steinhardt_q6"]) >= ORDERED_Q6) | (
            np.nan_to_num(fields["layering_y"]) >= ORDERED_LAYERING)


def _largest(values, stderr, where):
    values = np.where(where, values, np.nan)
    if not np.isfinite(values).any():
        return None, None
    k = int(np.nanargmax(values))
    return float(values[k]), (float(stderr[k]) if np.isfinite(stderr[k]) else None)


def order_summary(y, fields: dict, stderr: dict, flowing) -> OrderSummary | None:
    """The order of the flowing layer: ``flowing`` (n,) bool marks its independent points; None for
    profiles without the order fields.

    Parameters
    ----------
    y : (n,) array
        Heights of the profile grid, d.
    fields, stderr : dict
        The profiles and their standard errors (:class:`analysis.profiles.coarse_grain.CoarseGrainResults`).
    flowing : (n,) bool array
        The flowing layer's independent points.

    Returns
    -------
    OrderSummary or None
    """
    ordered = ordered_heights(fields)
    if ordered is None:
        return None
    points = np.flatnonzero(flowing)
    runs = np.diff(np.concatenate([[0], ordered[points].astype(int), [0]]))
    layers = [[float(y[points[a]]), float(y[points[b - 1]])]
              for a, b in zip(np.flatnonzero(runs == 1), np.flatnonzero(runs == -1))]
    q6 = _largest(fields["steinhardt_q6"], stderr["steinhardt_q6"], flowing)
    lay_y = _largest(fields["layering_y"], stderr["layering_y"], flowing)
    lay_z = _largest(fields["layering_z"], stderr["layering_z"], flowing) if "layering_z" in fields else (None, None)
    where = ", ".join(f"y = {a:.3g}–{b:.3g} d" if b > a else f"y = {a:.3g} d" for a, b in layers)
    message = (f"ordered layers in the flowing layer at {where} (q6 >= {ORDERED_Q6:g} or layering_y >= "
               f"{ORDERED_LAYERING:g}): there the theory's disordered fluid is not what flows" if layers else
               f"no ordered layer in the flowing layer (q6 <= {q6[0] if q6[0] is not None else float('nan'):.3f}, "
               f"layering_y <= {lay_y[0] if lay_y[0] is not None else float('nan'):.3f}; thresholds "
               f"{ORDERED_Q6:g} and {ORDERED_LAYERING:g})")
    return OrderSummary(ordered=bool(layers), layers=layers, q6_max=q6[0], q6_max_stderr=q6[1],
                        layering_y_max=lay_y[0], layering_y_max_stderr=lay_y[1], layering_z_max=lay_z[0],
                        layering_z_max_stderr=lay_z[1], q6_threshold=ORDERED_Q6, layering_threshold=ORDERED_LAYERING,
                        message=message)
