"""One rule for every band (analysis.judging.propagation): central differences, one-sided from the centre
where one side fails, an input failing on both sides named, never dropped; exact on linear and quadratic
functions."""
import numpy as np
import pytest

from analysis.judging.propagation import combine, propagate, sides

CENTRE = {"x": 1.0, "y": 2.0}


def linear(name, delta):
    """f(x, y) = (a = 2x + 3y, b = −x, p = [x, y, x y]) with ``name`` moved by ``delta``."""
    v = {**CENTRE, name: CENTRE[name] + delta}
    return {"a": 2 * v["x"] + 3 * v["y"], "b": -v["x"], "p": np.array([v["x"], v["y"], v["x"] * v["y"]])}


def test_central_differences_of_a_linear_function_are_sigma_times_its_gradient():
    result = propagate(linear, {"x": 0.1, "y": 0.2}, linear("x", 0.0))
    assert result.one_sided == result.failed == () and result.message == ""
    assert result.shifts["x"]["a"] == pytest.approx(0.2, rel=1e-12) and result.shifts["x"]["b"] == pytest.approx(-0.1)
    assert result.shifts["y"]["a"] == pytest.approx(0.6, rel=1e-12) and result.shifts["y"]["b"] == 0.0
    # array outputs shift element by element: ∂(x y)/∂x σ_x = y σ_x, exact for a bilinear term
    np.testing.assert_allclose(result.shifts["x"]["p"], [0.1, 0.0, 0.2], rtol=1e-12, atol=1e-15)
    assert result.band(["a", "b"]) == pytest.approx({"a": np.hypot(0.2, 0.6), "b": 0.1}, rel=1e-12)


def quadratic(name, delta):
    return {"f": (1.0 + delta) ** 2}


def test_the_central_difference_is_exact_on_a_quadratic_and_one_side_adds_half_its_curvature():
    both = propagate(quadratic, {"x": 0.1}, {"f": 1.0})
    assert both.shifts["x"]["f"] == pytest.approx(0.2, rel=1e-12)  # σ f′(1) = 0.1 · 2
    minus_fails = propagate(lambda n, d: quadratic(n, d) if d > 0 else None, {"x": 0.1}, {"f": 1.0})
    assert minus_fails.one_sided == ("x",) and minus_fails.failed == ()
    assert minus_fails.shifts["x"]["f"] == pytest.approx(0.21, rel=1e-12)  # f(1.1) − f(1) = σ f′ + σ² f″/2
    plus_fails = propagate(lambda n, d: quadratic(n, d) if d < 0 else None, {"x": 0.1}, {"f": 1.0})
    assert plus_fails.shifts["x"]["f"] == pytest.approx(0.19, rel=1e-12)  # f(1) − f(0.9)
    assert "x from one side" in plus_fails.message


def test_an_input_failing_on_both_sides_is_named_failed_and_has_no_shift_and_an_exact_one_is_not_shifted():
    calls = []

    def evaluate(name, delta):
        calls.append((name, delta))
        return None if name == "y" else linear(name, delta)

    result = propagate(evaluate, {"x": 0.1, "y": 0.2, "z": 0.0, "w": None}, linear("x", 0.0))
    assert calls == [("x", 0.1), ("x", -0.1), ("y", 0.2), ("y", -0.2)]
    assert result.failed == ("y",) and result.incomplete == ("y",) and list(result.shifts) == ["x"]
    assert result.message == "band without y (both shifted solves failed)"
    assert result.band(["a"])["a"] == pytest.approx(0.2, rel=1e-12)


def test_combine_takes_the_results_in_the_order_of_sides_and_refuses_a_short_list():
    sigmas = {"x": 0.1, "y": 0.2}
    assert sides(sigmas) == [("x", 0.1), ("x", -0.1), ("y", 0.2), ("y", -0.2)]
    results = [linear(n, d) for n, d in sides(sigmas)]
    scalars = [{k: r[k] for k in ("a", "b")} for r in results]
    assert combine(linear("x", 0.0), sigmas, scalars) == propagate(linear, sigmas, {"a": 8.0, "b": -1.0})
    with pytest.raises(ValueError):
        combine(linear("x", 0.0), sigmas, results[:3])
    # an output a side lacks gets no shift from that input
    partial = combine({"a": 1.0, "b": 2.0}, {"x": 0.1}, [{"a": 1.5}, {"a": 0.5, "b": 2.0}])
    assert partial.shifts == {"x": {"a": 0.5}}
