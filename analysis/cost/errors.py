"""Error measures of the cost study: how far a setting's numbers and profiles are from its family's
reference, with the standard error of that difference, and whether the setting is acceptable.

Headline numbers (holdup, flow rate q, surface velocity): the relative change from the reference ±
its standard error (of two runs: the errors combined; of one run coarse-grained twice: the scatter of
the blocks' differences, in which the shared noise cancels). Profiles: the root mean square over the
reference's flowing layer of Δu / u_surface and Δν / max ν, with the rms of its noise.
"""
from __future__ import annotations

import math

import numpy as np

from ..judging.measured import dem_numbers, per_block_numbers
from ..profiles.coarse_grain import CoarseGrainResults

HEADLINE = ("holdup", "flow_rate", "surface_velocity")
PROFILES = (("velocity", "velocity_x"), ("volume_fraction", "volume_fraction"))


def relative_change(value, err, ref, ref_err):
    """The relative change of value against ref and its standard error.

    Parameters
    ----------
    value, err : float or None
    ref, ref_err : float or None

    Returns
    -------
    change : float or None
    stderr : float or None
        (None, None) where either value is missing or ref is 0.
    """
    if value is None or ref is None or ref == 0:
        return None, None
    sigma = math.hypot(err or 0.0, ref_err or 0.0)
    return value / ref - 1.0, sigma / abs(ref)


def block_count(res: CoarseGrainResults) -> int:
    """The number of blocks of ``res``.

    Parameters
    ----------
    res : CoarseGrainResults

    Returns
    -------
    int
    """
    return next(iter(res.blocks.values())).shape[0]


def number_errors(numbers: dict, errs: dict, ref_numbers: dict, ref_errs: dict) -> dict:
    """Relative change of each headline number from the reference and its standard error.

    The errors of the two combined (of two runs, of the theory, or of the theory against the DEM).

    Parameters
    ----------
    numbers, errs : dict
    ref_numbers, ref_errs : dict

    Returns
    -------
    dict
        name → {"error", "stderr"}.
    """
    out = {}
    for name in HEADLINE:
        change, sigma = relative_change(numbers.get(name), errs.get(name), ref_numbers.get(name), ref_errs.get(name))
        out[name] = {"error": change, "stderr": sigma}
    return out


def headline_errors(res: CoarseGrainResults, ref: CoarseGrainResults, ref_numbers: dict, ref_errs: dict,
                     tan: float, W: float, paired: bool) -> dict:
    """:func:`number_errors` of two profile sets.

    Of one run coarse-grained twice (``paired``, same blocks) the standard error is the scatter of the blocks'
    differences (the shared noise cancels).

    Parameters
    ----------
    res, ref : CoarseGrainResults
    ref_numbers, ref_errs : dict
    tan : float
    W : float
    paired : bool

    Returns
    -------
    dict
    """
    out = number_errors(*dem_numbers(res, tan, W), ref_numbers, ref_errs)
    if paired and block_count(res) == block_count(ref):
        blocks, ref_blocks = per_block_numbers(res, tan, W), per_block_numbers(ref, tan, W)
        for name, e in out.items():
            if e["error"] is None:
                continue
            diff = [None if a.get(name) is None or b.get(name) is None else a[name] - b[name]
                    for a, b in zip(blocks, ref_blocks)]
            e["stderr"] = None if None in diff else float(np.std(diff, ddof=1) / math.sqrt(len(diff))
                                                           / abs(ref_numbers[name]))
    return out


def profile_errors(res: CoarseGrainResults, ref: CoarseGrainResults, ref_numbers: dict, paired: bool) -> dict:
    """rms over the reference's flowing layer of the profile differences (Δu/u_surface, Δν/max ν).

    Also of their noise floor (standard errors combined, or of the blocks' differences when ``paired``).

    Parameters
    ----------
    res, ref : CoarseGrainResults
    ref_numbers : dict
    paired : bool

    Returns
    -------
    dict
        name → {"error", "stderr", "excess", "noise"}: ``excess`` = √(rms² − floor²), the part of the difference
        that noise does not explain; ``noise`` = the rms of ``res``'s own standard errors over that layer, on its own
        grid (same scale). All None without a reference bed, surface or surface velocity.
    """
    y0, ys, us = ref_numbers.get("bed"), ref_numbers.get("surface"), ref_numbers.get("surface_velocity")
    if y0 is None or ys is None or not us:
        return {name: {"error": None, "stderr": None, "excess": None, "noise": None} for name, _ in PROFILES}
    flowing = (ref.y > y0) & (ref.y < ys)
    own_layer = (res.y > y0) & (res.y < ys)
    paired = paired and block_count(res) == block_count(ref)
    out = {}
    for name, field in PROFILES:
        scale = us if name == "velocity" else float(np.nanmax(ref.fields[field]))
        own = res.stderr[field][own_layer]
        own = own[np.isfinite(own)]
        noise_own = float(np.sqrt(np.mean(own ** 2)) / scale) if own.size else None
        value = np.interp(ref.y, res.y, res.fields[field], left=np.nan, right=np.nan)
        diff = (value - ref.fields[field])[flowing] / scale
        if paired:  # a loop over blocks (tens), each interpolation over the whole grid
            d = np.array([np.interp(ref.y, res.y, b, left=np.nan, right=np.nan) for b in res.blocks[field]])
            d = (d - ref.blocks[field])[:, flowing]
            noise = np.std(d, axis=0, ddof=1) / math.sqrt(d.shape[0]) / scale
        else:
            err = np.interp(ref.y, res.y, res.stderr[field], left=np.nan, right=np.nan)
            noise = np.hypot(err, ref.stderr[field])[flowing] / scale
        ok = np.isfinite(diff) & np.isfinite(noise)
        if not ok.any():
            out[name] = {"error": None, "stderr": None, "excess": None, "noise": noise_own}
            continue
        rms, floor = float(np.sqrt(np.mean(diff[ok] ** 2))), float(np.sqrt(np.mean(noise[ok] ** 2)))
        out[name] = {"error": rms, "stderr": floor, "excess": math.sqrt(max(rms * rms - floor * floor, 0.0)),
                     "noise": noise_own}
    return out


def setting_errors(res, ref, tan, W, paired: bool) -> dict:
    """The headline and profile errors of ``res`` against ``ref``.

    Parameters
    ----------
    res, ref : CoarseGrainResults
    tan : float
    W : float
    paired : bool

    Returns
    -------
    dict
        :func:`headline_errors` and :func:`profile_errors` together.
    """
    ref_numbers, ref_errs = dem_numbers(ref, tan, W)
    return {**headline_errors(res, ref, ref_numbers, ref_errs, tan, W, paired),
            **profile_errors(res, ref, ref_numbers, paired)}


def acceptable(errors: dict, tolerance: float) -> bool:
    """Whether a setting is acceptable.

    Every headline change within the tolerance and resolved to it (σ ≤ tolerance: a comparison noisier than the
    tolerance cannot vouch for a setting); every profile's excess over its noise within it.

    Parameters
    ----------
    errors : dict
    tolerance : float

    Returns
    -------
    bool
    """
    for e in errors.values():
        if e["error"] is None:
            return False
        if "excess" in e:
            if e["excess"] > tolerance:
                return False
        elif abs(e["error"]) > tolerance or e["stderr"] is None or e["stderr"] > tolerance:
            return False
    return True


def worst_error(errors: dict) -> float | None:
    """The largest |error| of ``errors``.

    Parameters
    ----------
    errors : dict

    Returns
    -------
    float or None
        None where none has one.
    """
    values = [abs(e["error"]) for e in errors.values() if e["error"] is not None]
    return max(values) if values else None
