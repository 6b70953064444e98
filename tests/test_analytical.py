"""The analytical solution, Eqs. (4)–(24): the paper's stated values and independent computations."""
from dataclasses import replace

import numpy as np
import pytest
from scipy.integrate import quad, solve_ivp

from surfaceflow import constitutive as ct
from surfaceflow.analytical import (
    DENSE,
    DENSE_DIFFUSE,
    DEPTH_LEVELS,
    NO_FLOW,
    algebraic_correlation_length,
    algebraic_G,
    critical_stress_ratio,
    depth_key,
    solve_analytical,
    stopping_angle,
    stopping_height,
)
from surfaceflow.infra.errors import InvalidParameter
from surfaceflow.parameters import TheoryParameters

REF = TheoryParameters()


def test_k_and_the_transition_depth_stated_in_the_paper():
    k = critical_stress_ratio(0.6)
    assert round(float(k), 3) == 0.580
    assert round(float((k - REF.alpha) / REF.mu_w), 2) == 0.72


def test_k_is_the_stress_ratio_of_Eq7_where_Eq6_gives_L_equal_1():
    for e, c in [(0.4, 0.3), (0.6, 0.5), (0.7, 1.7)]:
        G_H = algebraic_G(critical_stress_ratio(e), e, c)
        assert algebraic_correlation_length(G_H, e, c) == pytest.approx(1.0, rel=1e-12)


def test_Eqs_5_to_7_follow_from_Table_I_with_the_c_over_2_reading():
    """Algebraic balance s u' = Γ with Table I (dense F, J) reproduces Eqs. (5)–(7)."""
    e, c, G = 0.6, 0.5, 40.0
    jh = ct.viscosity_function_dense(e)
    gamma_ratio = (15 * (1 - e * e) / (jh * c * np.cbrt(G))) ** (1 / 3)  # u'/T^½, Eq. (5)
    T = 0.7
    shear = gamma_ratio * np.sqrt(T)
    L = ct.correlation_length(G, shear, T, c)
    assert L == pytest.approx(algebraic_correlation_length(G, e, c), rel=1e-12)  # Eq. (6)
    nu = 0.6
    eta = 8 * jh / (5 * np.sqrt(np.pi)) * nu * G * np.sqrt(T)
    gamma = ct.dissipation_rate(nu, G, e, T, L)
    assert eta * shear ** 2 == pytest.approx(gamma, rel=1e-12)  # production = dissipation
    p = 4 * nu * G * (1 + e) / 2 * T
    assert eta * shear / p == pytest.approx(float(algebraic_G(1.0, e, c) ** (1 / 9) / G ** (1 / 9)), rel=1e-12)


def test_depths_follow_Eqs_10_and_13():
    t = np.array([0.45, 0.58, 0.7])
    sol = solve_analytical(REF, t)
    k = sol.k
    np.testing.assert_allclose(sol.H, (np.minimum(k, t) - 0.4) / 0.25 * 57)
    np.testing.assert_allclose(sol.h - sol.H, 2 * (np.maximum(k, t) - k) / 0.25 * 57)
    np.testing.assert_array_equal(sol.regime, [DENSE, DENSE, DENSE_DIFFUSE])


def test_Eq4_at_the_bed_gives_alpha_and_at_H_gives_k():
    t = np.array([0.62, 0.9])
    sol = solve_analytical(REF, t)
    cos = 1 / np.sqrt(1 + t * t)
    np.testing.assert_allclose(t - REF.mu_w * sol.p_0 / (0.6 * REF.W * cos), REF.alpha, rtol=1e-12)
    np.testing.assert_allclose(t - REF.mu_w * sol.p_H / (0.6 * REF.W * cos), sol.k, rtol=1e-12)


def _u_of_p(sol, i, p):
    t = sol.tan_theta[i]
    cos = 1 / np.sqrt(1 + t * t)
    wall = REF.mu_w / (0.6 * REF.W * cos)
    A, p0 = sol.A[i], sol.p_0[i]
    return 2 / 3 * A * t * (p0 ** 1.5 - p ** 1.5) - 0.4 * wall * A * (p0 ** 2.5 - p ** 2.5)  # Eq. (17)


@pytest.mark.parametrize("t", [0.45, 0.55, 0.6, 0.8, 1.5])
def test_Eq18_equals_the_numerical_integral_of_Eq17(t):
    sol = solve_analytical(REF, [t])
    cos = 1 / np.sqrt(1 + t * t)
    H, p0 = sol.H[0], sol.p_0[0]
    q_num, _ = quad(lambda y: 0.6 * _u_of_p(sol, 0, p0 - 0.6 * y * cos), 0.0, H, epsabs=0, epsrel=1e-12)
    assert sol.q_H[0] == pytest.approx(q_num, rel=1e-9)


@pytest.mark.parametrize("t", [0.45, 0.7])
def test_Eq17_is_the_integral_of_Eq16(t):
    sol = solve_analytical(REF, [t])
    cos = 1 / np.sqrt(1 + t * t)
    A = sol.A[0]
    rhs = lambda p, u: -A * (t - REF.mu_w * p / (0.6 * REF.W * cos)) * np.sqrt(p)  # Eq. (16)
    out = solve_ivp(rhs, (sol.p_0[0], sol.p_H[0]), [0.0], rtol=1e-11, atol=1e-12)
    assert out.y[0, -1] == pytest.approx(sol.u_H[0], rel=1e-8)


def test_A_is_Eq14_in_the_dense_limit():
    t = 0.5
    sol = solve_analytical(REF, [t])
    e, G, nu = REF.e, sol.G_bar[0], 0.6
    jh = ct.viscosity_function_dense(e)
    # du/dy = [25πF/(16J²νG)]^½ (s/p) p^½ and dp/dy = −ν cos θ, F = (1+e)/2
    A = np.sqrt(25 * np.pi * (1 + e) / 2 / (16 * jh ** 2 * nu * G)) / (nu / np.sqrt(1 + t * t))
    assert sol.A[0] == pytest.approx(A, rel=1e-12)


def test_G_bar_is_taken_at_the_mean_stress_ratio_of_the_dense_layer():
    sol = solve_analytical(REF, [0.5, 0.7])
    np.testing.assert_allclose(sol.G_bar, algebraic_G(np.array([0.45, (sol.k + 0.4) / 2]), 0.6, 0.5))
    with_delta = solve_analytical(replace(REF, delta=2.0), [0.5])
    assert with_delta.G_bar[0] == pytest.approx(float(algebraic_G(0.45 + 0.25 * 2.0 / (2 * 57), 0.6, 0.5)))


def test_Eq23_is_the_positive_root_of_Eq22_with_h_equal_L0():
    for e, alpha in [(0.6, 0.4), (0.4, 0.3), (0.8, 0.35), (0.3, 0.6)]:
        jh = float(ct.viscosity_function_dense(e))
        m0 = float(ct.conductivity_function_dense(e))

        def eq22(L0):
            return 16 * np.sqrt(3 * (1 - e) * m0) / (5 * np.pi * (1 + e) * alpha ** 2 * L0 / jh - 24 * (1 - e))

        hs = float(stopping_height(e, alpha))
        assert hs > 0
        assert eq22(hs) == pytest.approx(hs, rel=1e-12)
        # the other root of L0 (a L0 − b) = c is negative
        a, b = 5 * np.pi * (1 + e) * alpha ** 2 / jh, 24 * (1 - e)
        other = b / a - hs
        assert other < 0


def test_stopping_angle_Eq24_and_the_regimes_around_it():
    ts = float(stopping_angle(REF))
    assert ts == pytest.approx(0.4 + 0.25 / 57 * float(stopping_height(0.6, 0.4)))
    sol = solve_analytical(REF, [ts * (1 - 1e-12), ts, 0.3, 0.0])
    np.testing.assert_array_equal(sol.regime, [NO_FLOW, DENSE, NO_FLOW, NO_FLOW])
    assert sol.h[1] == pytest.approx(float(stopping_height(0.6, 0.4)), rel=1e-9)  # flows stop at h_stop
    assert sol.q[1] > 0
    for name in ("H", "h", "p_0", "p_H", "u_H", "q_H", "q"):
        assert getattr(sol, name)[0] == 0.0 and getattr(sol, name)[2] == 0.0


def test_stopping_angle_falls_with_W_towards_alpha():
    Ws = [3, 10, 57, 1000, 1e6]
    angles = [float(stopping_angle(replace(REF, W=W))) for W in Ws]
    assert all(a > b for a, b in zip(angles, angles[1:]))
    assert angles[-1] == pytest.approx(REF.alpha, abs=1e-5)


def test_h_and_q_continuous_across_tan_theta_equal_k():
    k = float(critical_stress_ratio(0.6))
    for eps in (1e-6, 1e-9):
        sol = solve_analytical(REF, [k - eps, k, k + eps])
        for name in ("h", "q", "H", "u_H", "p_0"):
            x = getattr(sol, name)
            assert np.all(np.isfinite(x))
            assert abs(x[2] - x[0]) <= 50 * eps * max(1.0, abs(x[1])), name


@pytest.mark.parametrize("t", [0.45, 0.5, 0.58, 0.65, 0.9])
def test_h_over_W_and_q_over_W_to_5_halves_do_not_depend_on_W(t):
    sols = [solve_analytical(replace(REF, W=W), [t]) for W in (30.0, 57.0, 570.0, 5700.0)]
    np.testing.assert_allclose([s.h[0] / s.params.W for s in sols], sols[0].h[0] / 30.0, rtol=1e-12)
    np.testing.assert_allclose([s.q[0] / s.params.W ** 2.5 for s in sols], sols[0].q[0] / 30.0 ** 2.5, rtol=1e-11)


def test_k_not_above_alpha_is_a_clear_error():
    with pytest.raises(InvalidParameter, match=r"^e=0.95 .*allowed \(0, 0.82"):
        solve_analytical(replace(REF, e=0.95), [0.5])
    e_max = 0.8240
    assert float(critical_stress_ratio(e_max)) == pytest.approx(0.4, abs=2e-4)


@pytest.mark.parametrize("bad", [[-0.1], [np.nan], [np.inf]])
def test_bad_tan_theta_is_rejected(bad):
    with pytest.raises(InvalidParameter, match="tan_theta"):
        solve_analytical(REF, bad)


@pytest.mark.parametrize("field, value", [("e", 0.0), ("e", 1.0), ("c", 0.0), ("mu_w", -1.0), ("W", 0.0),
                                          ("alpha", np.nan), ("W", np.inf), ("delta", -1.0), ("alpha", 9e-7),
                                          ("c", 9e-7), ("c", 1.1e6), ("mu_w", 9e-7), ("mu_w", 1.1e6), ("W", 0.99),
                                          ("W", 1.1e6), ("delta", 1.1e6)])
def test_bad_parameters_are_rejected_naming_the_field(field, value):
    with pytest.raises(InvalidParameter, match=f"^{field}="):
        replace(REF, **{field: value})


@pytest.fixture(scope="module")
def sol_prof():
    sol = solve_analytical(REF, TestProfiles.t)
    return sol, sol.profiles(n_dense=4001, n_diffuse=8)


class TestProfiles:
    t = np.array([0.3, 0.5, 0.7])

    def test_boundary_values(self, sol_prof):
        sol, pr = sol_prof
        nd = 4001
        np.testing.assert_allclose(pr.u[1:, 0], 0.0, atol=1e-12)  # no slip at the bed
        np.testing.assert_allclose(pr.u[1:, nd - 1], sol.u_H[1:], rtol=1e-12)
        np.testing.assert_allclose(pr.p[1:, 0], sol.p_0[1:])
        np.testing.assert_allclose(pr.stress_ratio[1:, 0], REF.alpha, rtol=1e-12)
        np.testing.assert_allclose(pr.stress_ratio[1:, nd - 1], np.minimum(self.t[1:], sol.k), rtol=1e-12)
        assert pr.L[2, nd - 1] == pytest.approx(1.0, rel=1e-9)  # L_H = 1 under a diffuse layer
        assert pr.L[1, nd - 1] > 1.0  # and above 1 at the top of a purely dense flow
        np.testing.assert_allclose(pr.y[1:, -1], sol.h[1:])
        assert np.all(pr.u[0] == 0) and np.all(pr.y[0] == 0)  # no_flow

    def test_profile_integral_is_q_H(self, sol_prof):
        sol, pr = sol_prof
        nd = 4001
        q_dense = np.trapezoid(pr.nu[:, :nd] * pr.u[:, :nd], pr.y[:, :nd], axis=1)
        np.testing.assert_allclose(q_dense[1:], sol.q_H[1:], rtol=1e-6)

    def test_temperature_is_the_algebraic_one_and_constant_in_the_diffuse_layer(self, sol_prof):
        sol, pr = sol_prof
        nd = 4001
        T = pr.T[2, nd - 1]
        np.testing.assert_allclose(pr.T[2, nd:], T)
        G_H = algebraic_G(sol.k, 0.6, 0.5)
        assert T == pytest.approx(sol.p_H[2] / (4 * 0.6 * G_H * 0.8))
        np.testing.assert_allclose(pr.nu[2, -1], 0.0, atol=1e-15)
        assert np.all(np.diff(pr.u[2]) >= 0) and np.all(np.diff(pr.y[2]) > 0)

    def test_everything_is_finite(self, sol_prof):
        _, pr = sol_prof
        for name in ("y", "nu", "p", "stress_ratio", "u", "T", "L"):
            assert np.all(np.isfinite(getattr(pr, name))), name


def test_depth_at_a_volume_fraction_level_follows_the_linear_diffuse_layer():
    sol = solve_analytical(REF, [0.5, 0.7])
    d = sol.depth_at_volume_fraction(0.3)  # half of 0.6: the middle of the diffuse layer
    assert d[0] == pytest.approx(sol.h[0])  # no diffuse layer: the free surface
    assert d[1] == pytest.approx(0.5 * (sol.H[1] + sol.h[1]))


def test_depths_report_every_depth_level_and_the_papers_h():
    sol = solve_analytical(REF, [0.5, 0.7])
    depths = sol.depths(1)
    assert list(depths) == [depth_key(level) for level in DEPTH_LEVELS] + ["paper"]
    assert list(depths)[:3] == ["nu=0.5", "nu=0.1", "nu=0.01"]
    for level in DEPTH_LEVELS:
        assert depths[depth_key(level)] == float(sol.depth_at_volume_fraction(level)[1])
    assert depths["paper"] == float(sol.h[1]) and sol.depths() == sol.depths(0)
