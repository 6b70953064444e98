"""The theory the calibration fits: every case's numbers at a set of the fitted inputs, solved by the full
solution in worker processes, each case warm-started from its last accepted solution; its Jacobian by forward
differences; and the shifts G of each case's numbers by its measured inputs' uncertainties
(:func:`analysis.judging.propagation.combine`: central differences, one-sided where a side leaves the case's
solution)."""
from __future__ import annotations

import numpy as np

from surfaceflow.infra.errors import InvalidParameter
from surfaceflow.parameters import TheoryParameters

from ..judging.prediction import theory_numbers_at
from ..judging.propagation import combine, sides
from .calibration_cases import INPUTS, OBSERVABLES, CaseData

#: the box the fit stays in: the theory's range of each input, with a margin from its singular ends; c from
#: half the paper's 0.5, because below it the full solution fails from the analytical guess (measured on the
#: scaling cases W = 6 and 14 at c = 0.05–0.2: it fails at e = 0.9 and 0.96, and at W = 14 at 0.85 too)
BOUNDS = {"e": (0.05, 0.98), "c": (0.25, 5.0), "alpha": (0.02, 1.5), "mu_w": (0.01, 2.0)}
#: forward-difference steps of the Jacobian: large against the solver's relative tolerance (1e-4)
STEPS = {"e": 2e-3, "c": 5e-3, "alpha": 2e-3, "mu_w": 2e-3}


def solve_points(task):
    """Worker: the observables of one case at several input sets, each warm-started from ``guess``.

    Parameters
    ----------
    task : tuple
        (W, tan θ, a list of input dicts, a FullSolution to start from or None).

    Returns
    -------
    numbers : list
        Per input set, the ``OBSERVABLES``' values, or None where the theory does not apply.
    solutions : list of str
        Per input set, 'full', 'analytical' or 'none'.
    first : FullSolution or None
        The first set's full solution (a warm start for the next evaluation).
    """
    W, tan_theta, points, guess = task
    out, solutions, first = [], [], None
    for i, values in enumerate(points):
        try:
            solved = theory_numbers_at(TheoryParameters(W=W, **values), tan_theta, True, guess)
        except InvalidParameter:
            out.append(None)
            solutions.append("none")
            continue
        out.append([solved.numbers[k] for k in OBSERVABLES])
        solutions.append(solved.solution)
        if i == 0:
            first = solved.full_solution
    return out, solutions, first


def step(name: str, value: float) -> float:
    """The forward-difference step of a fitted input.

    Parameters
    ----------
    name : str
        The input (a key of ``STEPS``).
    value : float
        Where it is.

    Returns
    -------
    float
        ``STEPS[name]`` × max(1, |value|), negative (inward) where the step would leave ``BOUNDS``.
    """
    h = STEPS[name] * max(1.0, abs(value))
    return -h if value + h > BOUNDS[name][1] else h


def as_array(rows) -> np.ndarray:
    """Rows of observables as one array.

    Parameters
    ----------
    rows : iterable
        Per case the ``OBSERVABLES``' values, or None where not solved.

    Returns
    -------
    ndarray, shape (rows, observables)
        NaN where not solved.
    """
    return np.array([[np.nan] * len(OBSERVABLES) if r is None else r for r in rows], dtype=float)


def clip(theta, fit) -> np.ndarray:
    """The fitted inputs moved into ``BOUNDS``.

    Parameters
    ----------
    theta : array_like
        The values of the inputs ``fit``, in order.
    fit : sequence of str

    Returns
    -------
    ndarray
    """
    return np.array([min(max(x, BOUNDS[n][0]), BOUNDS[n][1]) for x, n in zip(theta, fit)])


class CampaignModel:
    """The cases' theory numbers at parameter vectors θ (the inputs ``fit``, in order; every other input the
    case's measured one), solved in parallel by ``executor`` (None: here) and warm-started per case."""

    def __init__(self, cases: list[CaseData], fit: tuple[str, ...], executor):
        self.cases, self.fit, self.executor = cases, fit, executor
        self.guesses = [None] * len(cases)
        self.solves = 0
        #: label → what the band of that case's numbers lacks (:attr:`Propagation.message`), at the last G
        self.incomplete: dict[str, str] = {}

    def values(self, case: CaseData, theta) -> dict:
        """The case's inputs at θ: its measured values, the fitted ones replaced.

        Parameters
        ----------
        case : CaseData
        theta : sequence of float
            The fitted parameters, in ``self.fit`` order.

        Returns
        -------
        dict
        """
        v = {k: case.inputs[k].value for k in INPUTS}
        v.update(zip(self.fit, (float(x) for x in theta)))
        return v

    def evaluate(self, point_sets: list[list[dict]]):
        """Per case, the numbers and solution names at each of its input sets, and the first set's full solution.

        The full solution of each case's first set is for :meth:`adopt`.

        Parameters
        ----------
        point_sets : list of list of dict
            Per case, its input sets.

        Returns
        -------
        numbers, solutions, firsts : list
            The three lists of :func:`solve_points`, one entry a case.
        """
        tasks = [(c.W, c.tan_theta, pts, g) for c, pts, g in zip(self.cases, point_sets, self.guesses)]
        self.solves += sum(len(p) for p in point_sets)
        results = list(self.executor.map(solve_points, tasks)) if self.executor else [solve_points(t) for t in tasks]
        return [r[0] for r in results], [r[1] for r in results], [r[2] for r in results]

    def restricted(self, keep: list[int]) -> "CampaignModel":
        """The model of the cases ``keep`` only, with their warm starts and the solves counted so far.

        Parameters
        ----------
        keep : list of int
            Case indices.

        Returns
        -------
        CampaignModel
        """
        sub = CampaignModel([self.cases[i] for i in keep], self.fit, self.executor)
        sub.guesses, sub.solves = [self.guesses[i] for i in keep], self.solves
        return sub

    def adopt(self, firsts) -> None:
        """Warm-start every case from now on from its solution at an accepted point.

        Parameters
        ----------
        firsts : sequence
            Per case, its solution (None keeps the old warm start).
        """
        self.guesses = [first if first is not None else g for first, g in zip(firsts, self.guesses)]

    def at(self, theta):
        """The model at θ: the numbers, solution names and solutions.

        Parameters
        ----------
        theta : sequence of float

        Returns
        -------
        f : numpy.ndarray, shape (cases, observables)
            NaN where the theory does not apply.
        solutions : list of str
        firsts : list
        """
        numbers, solutions, firsts = self.evaluate([[self.values(c, theta)] for c in self.cases])
        return as_array([n[0] for n in numbers]), [s[0] for s in solutions], firsts

    def jacobian(self, theta, f0, solutions):
        """∂f/∂θ by forward differences from f0 = f(θ).

        Parameters
        ----------
        theta : sequence of float
        f0 : numpy.ndarray, shape (cases, observables)
        solutions : list of str
            The solution names of f0.

        Returns
        -------
        numpy.ndarray, shape (cases, observables, fitted)
            NaN where the shifted point was not solved by the same solution as f0 (its rows then leave the fit's step).
        """
        sets = []
        for c in self.cases:
            base = self.values(c, theta)
            sets.append([{**base, name: base[name] + step(name, base[name])} for name in self.fit])
        numbers, shifted, _ = self.evaluate(sets)
        J = np.empty((len(self.cases), len(OBSERVABLES), len(self.fit)))
        for i, (c, per_case) in enumerate(zip(self.cases, numbers)):
            base = self.values(c, theta)
            for j, name in enumerate(self.fit):
                same = shifted[i][j] == solutions[i]
                J[i, :, j] = (as_array([per_case[j]])[0] - f0[i]) / step(name, base[name]) if same else np.nan
        return J

    def input_shifts(self, theta, f0, solutions) -> np.ndarray:
        """G: the signed shift of each case's numbers by each of its measured inputs' σ_m.

        Column m of a case is the shift by its measured input m's σ_m (``INPUTS`` order; zero for fitted or exact
        inputs), so that the measured inputs add G Gᵀ to the covariance of the case's numbers. By
        :func:`analysis.judging.propagation.combine`: a side not solved by the same solution as f0 fails; a case whose
        band is one-sided or lacks an input is named in ``self.incomplete``.

        Parameters
        ----------
        theta : sequence of float
        f0 : numpy.ndarray, shape (cases, observables)
        solutions : list of str
            The solution names of f0.

        Returns
        -------
        numpy.ndarray, shape (cases, observables, inputs)
        """
        sigmas = [{k: c.inputs[k].uncertainty for k in INPUTS if k not in self.fit and c.inputs[k].uncertainty}
                  for c in self.cases]
        bases = [self.values(c, theta) for c in self.cases]
        numbers, names, _ = self.evaluate([[{**base, k: base[k] + delta} for k, delta in sides(sigma)]
                                           for base, sigma in zip(bases, sigmas)])
        G = np.zeros((len(self.cases), len(OBSERVABLES), len(INPUTS)))
        self.incomplete = {}
        for i, (case, sigma) in enumerate(zip(self.cases, sigmas)):
            results = [dict(zip(OBSERVABLES, values)) if values is not None and name == solutions[i] else None
                       for values, name in zip(numbers[i], names[i])]
            band = combine(dict(zip(OBSERVABLES, f0[i])), sigma, results)
            for k, shift in band.shifts.items():
                G[i, :, INPUTS.index(k)] = [shift[o] for o in OBSERVABLES]
            if band.incomplete:
                self.incomplete[case.label] = band.message
        return G


class NoPool:
    """The context of a calibration on one worker: no executor (the model solves in this process)."""

    def __enter__(self):
        return None

    def __exit__(self, *exc):
        return False
