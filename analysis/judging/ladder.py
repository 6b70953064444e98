"""The verdict tried on a ladder of wrong theories: what it can reject, in the theory's own terms.

Each rung changes the right theory (the measured inputs) in one way — e ± 0.02 and ± 0.05, c × 1.5 and × 2,
μ_w ± 5 % and ± 10 %, no correlation length (L = 1), and the μ(I) comparator (Jop et al. 2005 with the
glass-bead constants and the measured μ_w) — and is judged with the right theory's windows: its headline
numbers against the DEM with the right theory's bounds, and the joint test's χ² with the right theory's
covariance (:mod:`analysis.judging.joint`). A rung is caught marginally when a headline number the right theory
passes fails for it, and jointly when its χ² exceeds the right theory's by more than the 1-dof critical
value at ``CONFIDENCE`` (a likelihood-ratio test of one changed parameter), the difference divided by the
right theory's χ² per degree of freedom where that exceeds 1 (the Birge ratio of a misspecified model), so the
ladder stays informative, and calibrated, where the right theory is itself rejected. ``expected``: the rung moves q or u_s by more than that number's
window, so a sharp verdict must catch it. ``Ladder.tells`` gives, per input, the smallest change caught.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.stats import chi2

from surfaceflow.infra.errors import InvalidParameter
from surfaceflow.mu_i import MuIRheology
from surfaceflow.parameters import internal_parameters

from ..criteria import CONFIDENCE
from ..records import Comparison, Ladder, Prediction, Rung
from .joint import joint_verdict
from .prediction import full_solution, theory_numbers_at, theory_parameters
from .resolution import in_window

HEADLINE = ("holdup", "flow_rate", "surface_velocity")
SHIFTED = ("flow_rate", "surface_velocity")


@dataclass(frozen=True)
class WrongTheory:
    """One rung: its ``name``, the input it changes (``family``) and by how much (``size``, for ``tells``)."""

    name: str
    family: str
    size: str
    change: dict
    options: dict


def rungs(inputs) -> list[WrongTheory]:
    """The ladder's rungs for the right theory's ``inputs``.

    Parameters
    ----------
    inputs : dict of str to Parameter
        Values of e, c, μ_w.

    Returns
    -------
    list of WrongTheory
        e ± 0.02 and ± 0.05, c × 1.5 and × 2, μ_w ± 5 % and ± 10 %, and L = 1.
    """
    e, c, mu_w = (inputs[k].value for k in ("e", "c", "mu_w"))
    out = [WrongTheory(f"e {'+' if d > 0 else '-'} {abs(d):g}", "e", f"{abs(d):g}", {"e": e + d}, {})
           for d in (0.02, -0.02, 0.05, -0.05)]
    out += [WrongTheory(f"c x {f:g}", "c", f"x {f:g}", {"c": c * f}, {}) for f in (1.5, 2.0)]
    out += [WrongTheory(f"mu_w {'+' if f > 0 else '-'} {100 * abs(f):g} %", "mu_w", f"{100 * abs(f):g} %",
                        {"mu_w": mu_w * (1 + f)}, {}) for f in (0.05, -0.05, 0.10, -0.10)]
    out.append(WrongTheory("L = 1", "L", "L = 1", {}, {"correlation_length": False}))
    return out


def _mu_i_numbers(mu_w: float, W: float, tan_theta: float) -> dict:
    law = MuIRheology(mu_w=mu_w, W=W)
    h = float(law.flowing_depth(tan_theta)[0])
    # at constant φ every depth (ν = 0.5, 0.1, the surface) is the flowing depth h
    return {"flow_rate": float(law.flow_rate(tan_theta)[0]), "surface_velocity": float(law.surface_velocity(tan_theta)[0]),
            "holdup": law.phi * h, "depth_paper": h, "depth_nu=0.5": h, "depth_nu=0.1": h}


def _unsolved(name: str, change: str, why: str) -> Rung:
    return Rung(name=name, change=change, shift={}, verdicts={}, joint_statistic=None, joint_p=None,
                caught_marginal=False, caught_joint=False, expected=False, note=why)


def _caught(verdicts: dict, right: dict) -> bool:
    return any(verdicts[k] == "disagree" and right.get(k) is True for k in verdicts)


VERDICT = {True: "agree", False: "disagree", None: "not comparable"}


def ladder(theory: Prediction, comparisons: list[Comparison], joint, tan_theta: float, W: float) -> Ladder | None:
    """The ladder of wrong theories around the right one, judged with its windows and its joint test.

    Parameters
    ----------
    theory : Prediction
        The right theory, with its band terms.
    comparisons : list of Comparison
        Its verdicts, whose bounds are the windows.
    joint : JointSetting or None
        Its joint test (:class:`analysis.judging.joint.JointSetting`).
    tan_theta, W : float
        The case's inclination and gap.

    Returns
    -------
    Ladder or None
        None where the right theory was not solved.
    """
    if theory.solution == "none":
        return None
    by_name = {c.name: c for c in comparisons}
    right = {k: in_window(by_name[k].dem, by_name[k].theory, by_name[k].bound) for k in HEADLINE if k in by_name}
    critical = float(chi2.ppf(CONFIDENCE, 1))
    base = {}  # the right theory's (χ², members) with and without its profiles

    def right_chi2(with_profiles: bool):
        if with_profiles not in base:
            args = (theory.profiles.get("y"), theory.profiles) if with_profiles else ()
            value, _, used = joint.chi2(theory.numbers, *args)
            base[with_profiles] = (value, used)
        return base[with_profiles]

    start = full_solution(theory_parameters(theory.inputs, W), tan_theta)  # every rung is guessed from it
    out = []
    for rung in [*rungs(theory.inputs), None]:
        profiles_y, profiles, note = None, {}, ""
        if rung is None:  # the μ(I) comparator
            name, change = "mu(I)", "the mu(I) comparator: Jop et al. (2005), glass-bead constants, the measured mu_w"
            try:
                numbers = _mu_i_numbers(theory.inputs["mu_w"].value, W, tan_theta)
            except InvalidParameter as exc:
                out.append(_unsolved(name, change, str(exc.in_step("the ladder's mu(I) comparator"))))
                continue
            except ValueError as exc:
                out.append(_unsolved(name, change, str(exc)))
                continue
            note = "no profiles: the joint test is on the numbers alone"
        else:
            name, change = rung.name, ", ".join(f"{k} = {v:.4g}" for k, v in rung.change.items()) or rung.name
            step = f"the ladder's rung {name}"
            try:
                params = internal_parameters(theory_parameters(theory.inputs, W), step, **rung.change)
                # from ``start`` only the direct solve: a bounded cost per rung
                solved = theory_numbers_at(params, tan_theta, True, guess=start, options=rung.options,
                                           continuation=start is None)
            except InvalidParameter as exc:  # the rung leaves the theory's range: its own step, not the user's input
                out.append(_unsolved(name, change, str(exc.in_step(step))))
                continue
            numbers, note = solved.numbers, solved.message
            if solved.solution == "full":
                profiles_y, profiles = solved.profiles["y"], solved.profiles
            else:
                note = f"the full solution failed, the {solved.solution} one stands in" + (f" ({note})" if note else "")
        shift = {k: (numbers[k] / theory.numbers[k] - 1.0 if theory.numbers.get(k) else None) for k in SHIFTED}
        verdicts = {k: VERDICT[in_window(by_name[k].dem, numbers.get(k), by_name[k].bound)] for k in HEADLINE
                    if k in by_name}
        statistic = p = None
        caught_joint = False
        if joint is not None:
            with_profiles = profiles_y is not None
            statistic, _, used = joint.chi2(numbers, *((profiles_y, profiles) if with_profiles else ()))
            reference, _ = right_chi2(with_profiles)
            if np.isfinite(statistic) and np.isfinite(reference) and used > 1:
                p, _ = joint_verdict(statistic, used - 1)
                # a rejected right theory is misspecified: its χ² per degree of freedom (Birge ratio) scales the test
                caught_joint = (statistic - reference) / max(1.0, reference / (used - 1)) > critical
            else:
                statistic = None
        windows = {k: by_name[k].resolution.window for k in SHIFTED
                   if k in by_name and by_name[k].resolution is not None and by_name[k].resolution.window}
        expected = any(shift.get(k) is not None and abs(shift[k]) > windows[k] for k in windows)
        out.append(Rung(name=name, change=change, shift=shift, verdicts=verdicts, joint_statistic=statistic, joint_p=p,
                        caught_marginal=_caught(verdicts, right), caught_joint=bool(caught_joint), expected=expected,
                        note=note))
    right_value = right_chi2(True)[0] if joint is not None else None
    specs, tells = rungs(theory.inputs), {}
    for r, w in zip(out, specs):  # the rungs of a family run from the smallest change up
        if (r.caught_joint or r.caught_marginal) and w.family not in tells:
            tells[w.family] = w.size
    for w in specs:
        tells.setdefault(w.family, "not within the ladder")
    caught = [r.name for r in out if r.caught_joint or r.caught_marginal]
    missed = [r.name for r in out if r.expected and not (r.caught_joint or r.caught_marginal)]
    summary = (f"{len(caught)} of {len(out)} wrong theories caught ({', '.join(caught) or 'none'})"
               + (f"; missed although they move q or u_s beyond its window: {', '.join(missed)}" if missed else "")
               + (f"; the right theory's own chi2 is {right_value:.4g} on {len(joint.members.names) - 1} degrees of "
                  "freedom" if right_value is not None and np.isfinite(right_value) else ""))
    return Ladder(rungs=out, tells=tells, summary=summary)
