"""The mappings from a contact model's (e_n, β₀, μ) to the theory's effective restitution: the values
the seed states, their limits, and a refusal outside each mapping's range."""
import math

import pytest

from surfaceflow.infra.errors import InvalidParameter
from surfaceflow.restitution import MAPPINGS, effective_restitution, no_solution_interval, seed_dissipation


@pytest.mark.parametrize("e_n, beta0, e", [(0.95, 0.0, 0.68), (0.95, 0.35, 0.65), (0.9, 0.0, 0.60), (0.6, -0.5, 0.31)])
def test_the_seeds_equation_gives_the_values_the_seed_states(e_n, beta0, e):
    assert effective_restitution("seed", e_n, friction=0.5, beta0=beta0) == pytest.approx(e, abs=0.006)


def test_frictionless_contacts_keep_their_normal_restitution():
    for e_n in (0.3, 0.6, 0.95):
        assert effective_restitution("seed", e_n, friction=0.0, beta0=-1.0) == pytest.approx(e_n, rel=1e-12)
        assert effective_restitution("chialvo-sundaresan", e_n, friction=0.0) == pytest.approx(e_n, rel=1e-12)
        assert effective_restitution("normal", e_n, friction=0.0) == e_n


def test_the_seeds_equation_solved_back():
    e = effective_restitution("seed", 0.9, friction=0.5, beta0=0.2)
    b = 1.2 / 7
    assert (1 - e * e) / 4 == pytest.approx((1 - 0.81) / 4 + b - b * b * (1 + 5 * 1.2 / (14 - 5 * 1.2)), rel=1e-12)


def test_chialvo_sundaresan_reduces_most_at_a_third():
    reduction = [0.9 - effective_restitution("chialvo-sundaresan", 0.9, friction=mu) for mu in (0.3, 1 / 3, 0.37)]
    assert reduction[1] > reduction[0] and reduction[1] > reduction[2]
    assert reduction[1] == pytest.approx(0.5 * math.exp(-1.0), rel=1e-12)
    assert effective_restitution("chialvo-sundaresan", 0.9, friction=0.5) == pytest.approx(0.9 - 0.75 * math.exp(-1.5))


@pytest.mark.parametrize("mapping, kw, message", [
    ("seed", dict(e_n=0.6, friction=0.5, beta0=0.0), "seed"),            # no solution: 1 - e^2 > 1
    ("seed", dict(e_n=0.9, friction=0.5, beta0=1.5), "beta0"),           # beta0 outside [-1, 1]
    ("seed", dict(e_n=0.9, friction=0.5, beta0=None), "beta0"),          # needs the measured beta0
    ("normal", dict(e_n=0.9, friction=0.5), "normal"),                   # frictionless only
    ("chialvo-sundaresan", dict(e_n=0.1, friction=0.3), "chialvo-sundaresan"),  # e_eff <= 0
    ("walton", dict(e_n=0.9, friction=0.5), "e_mapping"),                # no such mapping
])
def test_a_mapping_outside_its_range_is_an_error_naming_it(mapping, kw, message):
    with pytest.raises(InvalidParameter) as err:
        effective_restitution(mapping, **kw)
    assert message in str(err.value) and "\n" not in str(err.value)


def test_the_mappings_are_named():
    assert MAPPINGS == ("seed", "chialvo-sundaresan", "normal")


def test_the_seed_has_no_solution_on_one_interval_of_beta0_whose_ends_dissipate_exactly_a_quarter():
    low, high = no_solution_interval(0.6)
    assert -0.3 < low < -0.25 and 0.7 < high < 0.75  # THEORY.md §8: e_n = 0.6 needs beta0 < -0.3 (about)
    for end in (low, high):
        assert seed_dissipation(0.6, end) == pytest.approx(0.25, abs=1e-12)
    assert effective_restitution("seed", 0.6, 0.5, high + 0.01) > 0.0  # beyond the interval: a solution again
    with pytest.raises(InvalidParameter, match=r"no solution for beta0 in \[-0.266, 0.716\]"):
        effective_restitution("seed", 0.6, 0.5, 0.0)
    assert no_solution_interval(0.9) is None
