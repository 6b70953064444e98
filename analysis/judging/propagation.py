"""An input's uncertainty carried into the numbers it moves, by finite differences: one rule for every band.

For inputs x_i with standard uncertainties σ_i and numbers f(x), the signed shift of a number per input is
the central difference

    δ_i = [f(x + σ_i e_i) − f(x − σ_i e_i)] / 2 ≈ σ_i ∂f/∂x_i,

a linearisation: the band of f is √Σ_i δ_i² and the covariance of the numbers Σ_i δ_i δ_iᵀ. Where one side has
no value (e.g. α − σ below the stopping angle, where the theory has no flowing solution), the one-sided
difference from the centre, f(x ± σ_i e_i) − f(x), stands for δ_i (the same first-order estimate, from one
side: the difference of one σ taken once, where the central one halves a difference of two). Where both
sides fail the input is *failed*: it has no shift, and :class:`Propagation` names it beside the one-sided
ones, so a band lacking a term says so. An input whose σ is 0 or None is exact: not shifted, not named.

Across cases (a ratio of two cases, an exponent in W), a combination Σ_i a_i ln n_i carries the same terms:
a term common to the cases shifts them together, a case's own term that case alone
(:func:`band_sources`, :func:`log_combination_error`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, Mapping, Sequence

import numpy as np

#: the sides of one input, in the order :func:`sides` lists them
SIGNS = (1.0, -1.0)


@dataclass(frozen=True)
class Propagation:
    """The signed shift δ_i of every output per input (``shifts``: input → output → δ, a float or an array as
    the outputs are), and the inputs that took the one-sided difference (``one_sided``) or have no shift
    (``failed``), each in the inputs' order."""

    shifts: dict[str, dict[str, Any]]
    one_sided: tuple[str, ...] = ()
    failed: tuple[str, ...] = ()

    @property
    def incomplete(self) -> tuple[str, ...]:
        """The inputs whose shift is one-sided or missing."""
        return self.one_sided + self.failed

    @property
    def message(self) -> str:
        """What the band lacks, in one clause ('' when every input was shifted both ways)."""
        parts = []
        if self.one_sided:
            parts.append(f"{', '.join(self.one_sided)} from one side (the other shifted solve failed)")
        if self.failed:
            parts.append(f"without {', '.join(self.failed)} (both shifted solves failed)")
        return "band " + "; ".join(parts) if parts else ""

    def band(self, outputs) -> dict[str, float]:
        """√Σ_i δ_i² of each of ``outputs``, over the inputs that have a shift of it.

        Parameters
        ----------
        outputs : iterable of str
            Scalar outputs.

        Returns
        -------
        dict of str to float
        """
        return {k: math.sqrt(sum(t[k] ** 2 for t in self.shifts.values() if k in t)) for k in outputs}


def sides(sigmas: Mapping[str, float | None]) -> list[tuple[str, float]]:
    """The shifted points the rule needs: (input, +σ) and (input, −σ) for every input with a σ, in order.

    Parameters
    ----------
    sigmas : mapping
        Input name → its standard uncertainty σ (0 or None: exact, not shifted).

    Returns
    -------
    list of (str, float)
        (input, signed shift) pairs, the + side before the − side of each input.
    """
    return [(name, sign * sigma) for name, sigma in sigmas.items() if sigma for sign in SIGNS]


def combine(central: Mapping[str, Any], sigmas: Mapping[str, float | None], results) -> Propagation:
    """The shifts of the module docstring from the outputs at the points of :func:`sides`.

    Parameters
    ----------
    central : mapping
        The outputs at the unshifted inputs, output name → value (a float or an array).
    sigmas : mapping
        Input name → σ, as given to :func:`sides`.
    results : sequence
        The outputs at each point of ``sides(sigmas)``, in its order: a mapping like ``central``, or None where
        the function has no value there. An output a result lacks gets no shift from that input.

    Raises
    ------
    ValueError
        Where ``results`` does not hold one entry per point of ``sides(sigmas)``.

    Returns
    -------
    Propagation
        δ_i per input and output: central, one-sided from the centre where one side is None; the inputs
        with both sides None are ``failed``.
    """
    by_input = {}
    for (name, _), result in zip(sides(sigmas), results, strict=True):
        by_input.setdefault(name, []).append(result)
    shifts, one_sided, failed = {}, [], []
    for name, (plus, minus) in by_input.items():
        if plus is None and minus is None:
            failed.append(name)
            continue
        if plus is not None and minus is not None:
            shifts[name] = {k: 0.5 * (plus[k] - minus[k]) for k in central if k in plus and k in minus}
            continue
        one_sided.append(name)
        if minus is None:
            shifts[name] = {k: plus[k] - central[k] for k in central if k in plus}
        else:
            shifts[name] = {k: central[k] - minus[k] for k in central if k in minus}
    return Propagation(shifts, tuple(one_sided), tuple(failed))


def propagate(evaluate: Callable[[str, float], Mapping[str, Any] | None], sigmas: Mapping[str, float | None],
              central: Mapping[str, Any]) -> Propagation:
    """Each input's σ carried into the outputs by the rule of the module docstring, one point at a time.

    Parameters
    ----------
    evaluate : callable
        ``evaluate(name, delta)``: the outputs with input ``name`` moved by ``delta`` (the others at the
        centre), a mapping like ``central``, or None where there is no value there.
    sigmas : mapping
        Input name → σ (0 or None: exact, not shifted).
    central : mapping
        The outputs at the unshifted inputs.

    Returns
    -------
    Propagation
        As :func:`combine` gives it.
    """
    return combine(central, sigmas, [evaluate(name, delta) for name, delta in sides(sigmas)])


def band_sources(term_sets: Sequence[Mapping[str, Mapping[str, float]]], observable: str,
                 coherent: Callable[[int, str], bool], labels: Sequence[str]) -> dict[str, np.ndarray]:
    """The independent sources of the theory's band over several cases, as signed shifts of one observable.

    Parameters
    ----------
    term_sets : sequence of mapping, one per case
        Each case's band terms (:attr:`analysis.records.Prediction.band_terms`): term → observable → shift.
    observable : str
    coherent : callable (case index, term) → bool
        Whether the term is common to the cases (the same input or definition moves them all).
    labels : sequence of str
        Names of the cases, for the keys of their own sources.

    Returns
    -------
    dict
        Source → (cases,) shifts: a coherent term is one source over every case (key: the term), any other one
        source per case (key: ``"<label>: <term>"``, one non-zero entry). Missing or non-finite shifts are 0.
    """
    sources: dict[str, np.ndarray] = {}
    for i, terms in enumerate(term_sets):
        for name, shifts in terms.items():
            value = shifts.get(observable)
            if value is None or not math.isfinite(value):
                continue
            key = name if coherent(i, name) else f"{labels[i]}: {name}"
            sources.setdefault(key, np.zeros(len(term_sets)))[i] += value
    return sources


def log_combination_error(weights, values, sources: Mapping[str, Any]) -> tuple[float, dict[str, float]]:
    """The first-order standard error of Σ_i a_i ln n_i from independent sources of signed shifts.

    Each source s shifts the numbers by δ_s,i, so the combination by Σ_i a_i δ_s,i / n_i; the sources add in
    quadrature. Cases with a_i = 0 do not enter (their numbers may be missing).

    Parameters
    ----------
    weights : array_like, shape (cases,)
        a_i.
    values : array_like, shape (cases,)
        n_i, positive where a_i ≠ 0.
    sources : mapping
        Source → (cases,) shifts (:func:`band_sources`).

    Returns
    -------
    stderr : float
    terms : dict
        Source → its signed shift of the combination.
    """
    a, n = np.asarray(weights, dtype=float), np.asarray(values, dtype=float)
    used = a != 0
    terms = {name: float(np.sum(a[used] * np.nan_to_num(np.asarray(shift, dtype=float)[used]) / n[used]))
             for name, shift in sources.items()}
    return math.sqrt(sum(t * t for t in terms.values())), terms

