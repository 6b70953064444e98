"""Table I and THEORY.md §2: values the paper and the notes state, and the limits of each function."""
import numpy as np
import pytest

from surfaceflow import constitutive as ct

E = np.array([0.3, 0.45, 0.6, 0.8, 0.95])


def test_dense_limits_at_e_0_6_match_the_stated_values():
    assert ct.viscosity_function_dense(0.6) == pytest.approx(0.8811, abs=5e-5)
    assert ct.conductivity_function_dense(0.6) == pytest.approx(0.9371, abs=5e-5)


@pytest.mark.parametrize("G, expected", [(1.0, 1.687), (5.0, 1.050), (20.0, 0.9636)])
def test_conductivity_function_at_stated_G(G, expected):
    assert ct.conductivity_function(0.6, G) == pytest.approx(expected, abs=6e-4)


def test_M_tends_to_the_papers_M0_as_G_grows():
    for G in (1e6, 1e9):
        np.testing.assert_allclose(ct.conductivity_function(E, G), ct.conductivity_function_dense(E), rtol=1e-5)
    # and the approach is monotone in 1/G: the error falls by ~10x per decade of G
    err = np.abs(ct.conductivity_function(0.6, np.array([1e2, 1e3, 1e4])) - ct.conductivity_function_dense(0.6))
    assert np.all(np.diff(np.log10(err)) < -0.9)


def test_J_tends_to_J_H_as_G_grows():
    np.testing.assert_allclose(ct.viscosity_function(E, 1e9), ct.viscosity_function_dense(E), rtol=1e-7)


def test_elastic_limit_is_classical_enskog():
    G = np.array([0.05, 0.5, 3.0, 40.0])
    np.testing.assert_allclose(ct.viscosity_function(1.0, G), 1.0 + np.pi / 12.0 * (1.0 + 5.0 / (8.0 * G)) ** 2)
    np.testing.assert_allclose(ct.conductivity_function(1.0, G), 1.0 + 9.0 * np.pi / 32.0 * (1.0 + 5.0 / (12.0 * G)) ** 2)


def test_dilute_limits_of_eta_kappa_gamma():
    # J → 25π/{32[24 − 6(1−e)² − 5(1−e²)]ν²} (Sec. III D) and M → 25π/[16(1+e)(9+7e)ν²] (THEORY.md §2)
    # as G → ν: η and κ tend to the dilute values below
    nu = np.array([1e-4, 1e-6])
    G = ct.radial_distribution(nu)
    np.testing.assert_allclose(G, nu, rtol=3e-4)  # G → ν
    for e in E:
        T = 2.0
        eta0 = 5.0 * np.sqrt(np.pi * T) / (4.0 * (13.0 + 12.0 * e - e * e))
        kappa0 = 25.0 * np.sqrt(np.pi * T) / (4.0 * (1.0 + e) * (9.0 + 7.0 * e))
        np.testing.assert_allclose(ct.shear_viscosity(nu, G, e, T), eta0, rtol=1e-3)
        np.testing.assert_allclose(ct.conductivity(nu, G, e, T), kappa0, rtol=1e-3)
        gamma = ct.dissipation_rate(nu, G, e, T, 1.0)
        np.testing.assert_allclose(gamma / nu ** 2, 12.0 / np.sqrt(np.pi) * (1 - e * e) * T ** 1.5, rtol=1e-3)
    # F → 1/(4ν): p → ν T, the ideal gas
    np.testing.assert_allclose(ct.pressure(nu, G, 0.6, 1.7), nu * 1.7, rtol=1e-3)


def test_J_denominator_is_13_plus_12e_minus_e2():
    # the printed forms 24 − 6(1−e)² − 5(1−e²) and 24 − (1−e)(11−e) are the same number
    J_inf = ct.viscosity_function(E, 1e12)
    expected = (1 + E) / 2 + np.pi / 4 * (3 * E - 1) * (1 + E) ** 2 / (13 + 12 * E - E * E)
    np.testing.assert_allclose(J_inf, expected, rtol=1e-9)


def test_radial_distribution_branches_and_the_jump_at_0_49():
    assert ct.radial_distribution(0.49) == pytest.approx(0.49 * (1 - 0.245) / 0.51 ** 3)
    assert ct.radial_distribution(0.49) == pytest.approx(2.789, abs=5e-4)
    assert ct.radial_distribution(0.49 + 1e-12) == pytest.approx(2.806, abs=5e-4)
    assert ct.radial_distribution(0.49 + 1e-12, dense_coefficient=0.6261) == pytest.approx(2.789, abs=1e-3)
    nu = np.linspace(0.01, 0.599, 200)
    assert np.all(np.diff(ct.radial_distribution(nu)) > 0)


def test_pressure_and_viscosity_are_the_forms_of_Table_I():
    # p = 4νGFT and η = (2J/5π^½) p/(F T^½) with F = (1+e)/2 + 1/(4G)
    nu, e, T = 0.55, 0.7, 0.3
    G = ct.radial_distribution(nu)
    F = (1 + e) / 2 + 1 / (4 * G)
    p = ct.pressure(nu, G, e, T)
    assert p == pytest.approx(4 * nu * G * F * T, rel=1e-14)
    eta_p = 2 * ct.viscosity_function(e, G) / (5 * np.sqrt(np.pi)) * p / (F * np.sqrt(T))
    assert ct.shear_viscosity(nu, G, e, T) == pytest.approx(eta_p)


@pytest.mark.parametrize("dense_coefficient", [ct.G_DENSE_COEFFICIENT, 0.626])
def test_pressure_derivative_is_the_derivative_of_the_pressure(dense_coefficient):
    nu = np.array([0.01, 0.2, 0.4, 0.48, 0.5, 0.55, 0.58])  # away from the jump of the slope at 0.49
    e, T, h = 0.7, 1.3, 1e-7
    def p(v):
        return ct.pressure(v, ct.radial_distribution(v, dense_coefficient), e, T)

    numeric = (p(nu + h) - p(nu - h)) / (2 * h)
    G = ct.radial_distribution(nu, dense_coefficient)
    np.testing.assert_allclose(ct.pressure_derivative(nu, G, e, T), numeric, rtol=1e-6)


def test_correlation_length_is_at_least_one():
    assert ct.correlation_length(10.0, 1e-9, 1.0, 0.5) == 1.0
    assert ct.correlation_length(8.0, 4.0, 1.0, 0.5) == pytest.approx(0.25 * 2.0 * 4.0)


# -- the Garzó–Dufty density-gradient flux (off in the paper) -------------------------------------
def test_garzo_dufty_conductivity_is_proportional_to_the_papers_M():
    # κ* of Garzó & Dufty (c* = 0) against ν G M of THEORY.md §2: one constant for every e and ν
    from surfaceflow.constitutive import conductivity_function, radial_distribution
    ratios = []
    for e in (0.3, 0.6, 0.95, 1.0):
        nu = np.linspace(0.01, 0.59, 30)
        G = radial_distribution(nu)
        chi = G / nu
        zeta = (5 / 12) * chi * (1 - e * e)
        nu_kappa = (chi / 3) * (1 + e) * (1 + 33 * (1 - e) / 16)
        kappa_k = (2 / 3) * (1 + 0.6 * G * (1 + e) ** 2 * (2 * e - 1)) / (nu_kappa - 2 * zeta)
        kappa = kappa_k * (1 + 1.2 * G * (1 + e)) + 256 / (25 * np.pi) * nu * G * (1 + e)
        ratios.append(kappa / (nu * G * conductivity_function(e, G)))
    ratios = np.concatenate(ratios)
    assert np.allclose(ratios, 512 / (25 * np.pi), rtol=1e-12)


def test_garzo_dufty_ratio_limits():
    from surfaceflow.constitutive import garzo_dufty_ratio, radial_distribution
    nu = np.array([1e-9, 0.1, 0.3, 0.45, 0.5, 0.55, 0.59])
    G = radial_distribution(nu)
    # elastic spheres: no heat flux driven by a density gradient
    assert np.all(garzo_dufty_ratio(1.0, nu, G) == 0.0)
    # dilute: μ*/κ* = 2ζ*/(2ν_κ* − 3ζ*) = 20(1 − e)/(19 − 3e)
    for e in (0.3, 0.6, 0.95):
        assert garzo_dufty_ratio(e, nu[:1], G[:1])[0] == pytest.approx(20 * (1 - e) / (19 - 3 * e), rel=1e-6)
        assert np.all(np.isfinite(garzo_dufty_ratio(e, nu, G)))


def test_contact_value_log_slope_is_the_derivative_of_ln_chi():
    from surfaceflow.constitutive import contact_value_log_slope, radial_distribution
    nu = np.array([0.05, 0.2, 0.4, 0.48, 0.5, 0.55, 0.58])
    h = 1e-6
    chi = lambda v: radial_distribution(v) / v
    numeric = nu * (np.log(chi(nu + h)) - np.log(chi(nu - h))) / (2 * h)
    assert np.allclose(contact_value_log_slope(nu), numeric, rtol=1e-6)
