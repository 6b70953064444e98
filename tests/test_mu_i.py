"""The μ(I) comparator of Jop et al. (2005) against a direct numerical integration."""
import math

import numpy as np
import pytest
from scipy.integrate import quad

from surfaceflow.infra.errors import InvalidParameter
from surfaceflow.mu_i import MuIRheology

RHEO = MuIRheology()


def _direct(rheo, t):
    """u(z) = ∫_z^h γ̇ dz', q = φ ∫_0^h u dz with γ̇ = I(μ(z)) (φ cos θ z)^½ — by nested quadrature."""
    cos = 1 / math.sqrt(1 + t * t)
    h = (t - rheo.mu_s) * rheo.W / rheo.mu_w

    def gamma_dot(z):
        mu = t - rheo.mu_w * z / rheo.W
        return rheo.I_0 * (mu - rheo.mu_s) / (rheo.mu_2 - mu) * math.sqrt(rheo.phi * cos * z)

    def u(z):
        return quad(gamma_dot, z, h, epsrel=1e-12)[0]

    return h, u(0.0), rheo.phi * quad(u, 0.0, h, epsrel=1e-10)[0]


@pytest.mark.parametrize("t", [0.40, 0.5, 0.6, 0.64])
def test_depth_velocity_and_flow_rate_match_direct_integration(t):
    h, u0, q = _direct(RHEO, t)
    assert RHEO.flowing_depth([t])[0] == pytest.approx(h, rel=1e-12)
    assert RHEO.surface_velocity([t])[0] == pytest.approx(u0, rel=1e-8)
    assert RHEO.flow_rate([t])[0] == pytest.approx(q, rel=1e-7)


def test_default_parameters_are_the_glass_bead_values():
    assert math.degrees(math.atan(RHEO.mu_s)) == pytest.approx(20.9)
    assert math.degrees(math.atan(RHEO.mu_2)) == pytest.approx(32.76)
    assert RHEO.I_0 == 0.279


def test_exact_scaling_with_W():
    t = np.array([0.45, 0.6])
    small, large = MuIRheology(W=10.0), MuIRheology(W=1000.0)
    np.testing.assert_allclose(small.flowing_depth(t) / 10, large.flowing_depth(t) / 1000, rtol=1e-12)
    np.testing.assert_allclose(small.surface_velocity(t) / 10 ** 1.5, large.surface_velocity(t) / 1000 ** 1.5, rtol=1e-12)
    np.testing.assert_allclose(small.flow_rate(t) / 10 ** 2.5, large.flow_rate(t) / 1000 ** 2.5, rtol=1e-12)


def test_no_flow_below_mu_s_and_no_steady_flow_from_mu_2():
    assert RHEO.flow_rate([0.1, RHEO.mu_s])[0] == 0.0
    assert RHEO.flowing_depth([RHEO.mu_s])[0] == 0.0
    with pytest.raises(InvalidParameter, match="tan_theta"):
        RHEO.flow_rate([RHEO.mu_2])
    with pytest.raises(InvalidParameter, match="mu_2"):
        MuIRheology(mu_s=0.5, mu_2=0.4)


@pytest.mark.parametrize("field, value", [("W", 0.99), ("W", 1.1e6), ("mu_w", 9e-7), ("mu_w", 1.1e6)])
def test_the_sidewall_inputs_out_of_the_theorys_ranges_are_refused(field, value):
    with pytest.raises(InvalidParameter, match=f"^{field}={value!r} is out of range: allowed \\["):
        MuIRheology(**{field: value})


def test_flow_rate_increases_with_inclination():
    t = np.linspace(RHEO.mu_s, RHEO.mu_2, 500)[:-1]
    assert np.all(np.diff(RHEO.flow_rate(t)) > 0)
