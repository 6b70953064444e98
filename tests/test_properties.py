"""Property-based checks over the documented parameter ranges (issue: e ∈ [0.3, 0.95], α ∈ [0.2, 0.6],
c ∈ [0.2, 2], μ_w ∈ [0.02, 1], W ∈ [3, 10⁴], tan θ ∈ [0, 3]), and finiteness over every accepted input
(``surfaceflow.parameters.RANGES``)."""
import itertools

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from surfaceflow.analytical import solve_analytical
from surfaceflow.infra.errors import InvalidParameter
from surfaceflow.parameters import RANGES, TheoryParameters

FIELDS = ("H", "h", "p_H", "p_0", "G_bar", "A", "u_H", "q_H", "q")

params = st.builds(
    TheoryParameters,
    e=st.floats(0.3, 0.95), alpha=st.floats(0.2, 0.6), c=st.floats(0.2, 2.0),
    mu_w=st.floats(0.02, 1.0), W=st.floats(3.0, 1e4))
angles = st.lists(st.floats(0.0, 3.0), min_size=1, max_size=40)


@settings(max_examples=300, deadline=None)
@given(params, angles)
def test_results_are_finite_non_negative_or_a_named_error(p, t):
    try:
        sol = solve_analytical(p, t)
    except InvalidParameter as exc:
        assert exc.name == "e" and "allowed" in str(exc) and "alpha" in str(exc)
        return
    for name in FIELDS:
        x = getattr(sol, name)
        assert np.all(np.isfinite(x)) and np.all(x >= 0), name
    prof = sol.profiles(n_dense=8, n_diffuse=4)
    for name in ("y", "nu", "p", "stress_ratio", "u", "T", "L"):
        x = getattr(prof, name)
        assert np.all(np.isfinite(x)) and np.all(x >= 0), name


@settings(max_examples=200, deadline=None)
@given(st.builds(TheoryParameters, e=st.floats(0.0, 1.0, exclude_min=True, exclude_max=True),
                 **{name: st.floats(low, 0.6 if high is None else high) for name, (low, high) in RANGES.items()}),
       st.lists(st.floats(0.0, 100.0), min_size=1, max_size=10))
def test_every_accepted_input_gives_finite_results_up_to_the_ranges_ends(p, t):
    # W and mu_w enter as W/mu_w, 10^-6 to 10^12 inside the ranges; a q of its 5/2 power stays finite
    try:
        sol = solve_analytical(p, t)
    except InvalidParameter as exc:
        assert exc.name == "e"
        return
    for name in FIELDS:
        assert np.all(np.isfinite(getattr(sol, name))), name


def test_the_ranges_ends_are_accepted_and_finite():
    ends = {name: (low, 0.3 if high is None else high) for name, (low, high) in RANGES.items()}
    for values in itertools.product(*ends.values()):
        sol = solve_analytical(TheoryParameters(e=0.6, **dict(zip(ends, values))), [0.0, 0.5, 100.0])
        prof = sol.profiles(n_dense=8, n_diffuse=4)
        assert all(np.all(np.isfinite(getattr(sol, name))) for name in FIELDS), values
        assert all(np.all(np.isfinite(getattr(prof, name))) for name in ("y", "nu", "p", "u", "T", "L")), values


@settings(max_examples=300, deadline=None)
@given(params, angles)
def test_flow_rate_never_decreases_with_inclination(p, t):
    t = np.sort(np.asarray(t))
    try:
        sol = solve_analytical(p, t)
    except InvalidParameter:
        return
    assert np.all(np.diff(sol.q) >= -1e-12 * np.maximum(sol.q[1:], 1.0))
    assert np.all(np.diff(sol.h) >= -1e-12 * np.maximum(sol.h[1:], 1.0))
