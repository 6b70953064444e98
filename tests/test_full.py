"""The full boundary-value solution (THEORY.md §4): cutoff independence, convergence under refinement,
the global energy balance, the scaling with W, the limits it uses, and the hard cases."""
import math

import numpy as np
import pytest

from surfaceflow import constitutive as ct
from surfaceflow.full import CONTINUOUS_G_COEFFICIENT, _System, solve_full, sweep_full, volume_fraction
from surfaceflow.parameters import TheoryParameters

REF = TheoryParameters()


@pytest.fixture(scope="module")
def at_half():
    return solve_full(REF, 0.5)


def test_converges_and_reports_success(at_half):
    assert at_half.success and at_half.status == 0 and "converged" in at_half.message
    assert at_half.holdup == pytest.approx(at_half.p_0 * math.sqrt(1.25))
    assert 0 < at_half.q and all(v > 0 for v in at_half.depths.values())


def test_results_do_not_depend_on_the_surface_cutoff():
    a, b = solve_full(REF, 0.5, cutoff=1e-6), solve_full(REF, 0.5, cutoff=1e-9)
    assert a.holdup == pytest.approx(b.holdup, rel=1e-5)
    assert a.q == pytest.approx(b.q, rel=1e-4)
    assert a.depths["nu=0.1"] == pytest.approx(b.depths["nu=0.1"], rel=1e-4)


def test_tolerance_refinement_converges():
    coarse, fine = solve_full(REF, 0.5, tol=1e-3), solve_full(REF, 0.5, tol=1e-5)
    assert coarse.success and fine.success
    assert coarse.holdup == pytest.approx(fine.holdup, rel=1e-5)
    assert coarse.q == pytest.approx(fine.q, rel=1e-3)


def test_global_energy_balance_closes(at_half):
    """∫ (s du/dy − Γ) dy over the layer equals the net flux through its boundaries, Q_top − Q_bed = −Q_0."""
    pr = at_half.profiles
    system = _System(REF, 0.5, CONTINUOUS_G_COEFFICIENT, True, True)
    nu, eta, kappa, L, gamma = system.closures(pr["p"], pr["T"], pr["s"])
    source = (pr["s"] ** 2 / eta - gamma) / (nu * system.cos)  # per unit p (dy = dp / (ν cos θ))
    produced = np.trapezoid(source, pr["p"])
    assert produced == pytest.approx(-(pr["Q"][-1] - pr["Q"][0]), rel=2e-3)
    assert pr["Q"][-1] < 0  # energy flows into the bed


def test_the_profiles_meet_the_boundary_conditions(at_half):
    pr = at_half.profiles
    assert abs(pr["s"][0]) < 1e-12 and abs(pr["Q"][0]) < 1e-12 and abs(pr["u"][-1]) < 1e-12
    assert pr["stress_ratio"][-1] == pytest.approx(REF.alpha, rel=1e-6)
    assert pr["y"][-1] == 0 and np.all(np.diff(pr["y"]) < 0)  # y falls from the top to the bed
    assert 0.55 < pr["nu"][-1] < 0.6 and pr["nu"][0] < 1e-3


def test_scaling_with_W_at_fixed_inclination():
    small, large = solve_full(TheoryParameters(W=57), 0.5), solve_full(TheoryParameters(W=570), 0.5)
    assert small.depths["nu=0.5"] / 57 == pytest.approx(large.depths["nu=0.5"] / 570, rel=0.05)
    assert small.q / 57 ** 2.5 == pytest.approx(large.q / 570 ** 2.5, rel=0.1)


def test_the_solver_uses_the_constitutive_limits():
    system = _System(REF, 0.5, CONTINUOUS_G_COEFFICIENT, True, True)
    p, T = np.array([1e-7]), np.array([2.0])
    nu, eta, kappa, L, gamma = system.closures(p, T, np.array([0.0]))
    assert nu[0] == pytest.approx(p[0] / T[0], rel=1e-5)  # dilute: ν → p/T
    e = REF.e
    assert eta[0] == pytest.approx(5 * math.sqrt(math.pi * 2.0) / (4 * (13 + 12 * e - e * e)), rel=1e-4)
    assert kappa[0] == pytest.approx(25 * math.sqrt(math.pi * 2.0) / (4 * (1 + e) * (9 + 7 * e)), rel=1e-4)
    assert L[0] == 1.0
    r = np.array([0.3, 3.0, 30.0])
    nu = volume_fraction(r, e, CONTINUOUS_G_COEFFICIENT)
    np.testing.assert_allclose(nu * (1 + 2 * (1 + e) * ct.radial_distribution(nu, CONTINUOUS_G_COEFFICIENT)), r, rtol=1e-9)


def test_continuation_crosses_k_and_q_increases():
    t = np.arange(0.54, 0.66, 0.02)
    sols = sweep_full(REF, t)
    assert all(s.success for s in sols)
    q = [s.q for s in sols]
    assert all(b > a for a, b in zip(q, q[1:]))
    assert all(np.isfinite(s.holdup) for s in sols)


def test_converges_just_above_the_stopping_angle():
    from surfaceflow.analytical import stopping_angle
    t = float(stopping_angle(REF))
    near = [solve_full(REF, t + dt) for dt in (1e-4, 1e-3, 1e-2)]
    assert all(s.success for s in near)
    holdups = [s.holdup for s in near]
    assert holdups[0] < holdups[1] < holdups[2] and holdups[0] > 0


def test_effects_switch_explicitly():
    # without wall friction (W → ∞) a steady flow of finite depth does not exist, and without the
    # correlation length the stress ratio cannot fall from k to α: both are reported, not returned as numbers
    base = solve_full(REF, 0.5)
    for effect in ({"wall_friction": False}, {"correlation_length": False}):
        sol = solve_full(REF, 0.5, guess=base, **effect)
        assert not sol.success and sol.status != 0 and sol.message and math.isnan(sol.q)
    # the paper's discontinuous G (0.63) against the continuous one: converged at tol 1e-3, a measured
    # difference far below the model error
    paper = solve_full(REF, 0.5, tol=1e-3, dense_coefficient=0.63)
    assert paper.success
    assert paper.holdup == pytest.approx(base.holdup, rel=1e-3) and paper.q == pytest.approx(base.q, rel=1e-3)
    assert paper.holdup != base.holdup


@pytest.mark.parametrize("params, t", [(TheoryParameters(e=0.3), 0.8), (TheoryParameters(W=5), 0.62),
                                        (TheoryParameters(W=1000), 0.5), (TheoryParameters(mu_w=0.05), 0.45),
                                        (TheoryParameters(mu_w=1.0), 0.6)])
def test_hard_cases_converge_or_say_why(params, t):
    sol = solve_full(params, t)
    if sol.success:
        assert np.isfinite(sol.holdup) and sol.holdup > 0 and sol.q > 0
    else:
        assert sol.status != 0 and sol.message and math.isnan(sol.holdup)


def test_accuracy_table_and_files(tmp_path):
    import json

    from surfaceflow.accuracy import accuracy_table, write_accuracy
    table = accuracy_table(angles=(0.5, 0.65), tolerances=(1e-3, 1e-4))
    assert [r["converged"] for r in table["rows"]] == [True, True]
    err = table["rows"][0]["analytical_error"]
    assert set(err) == {"holdup", "q", "depth_nu=0.5", "depth_nu=0.1", "depth_nu=0.01", "depth_paper"}
    assert abs(err["holdup"]) < 0.05  # the analytical holdup is close; q is not (the model error, measured)
    written = write_accuracy(tmp_path, table)
    assert json.loads((tmp_path / "accuracy.json").read_text())["rows"][1]["tan_theta"] == 0.65
    assert (tmp_path / "accuracy.png").read_bytes()[:4] == b"\x89PNG" and "accuracy.md" in written


def test_the_density_gradient_flux_enters_the_temperature_equation_exactly():
    # a made-up T(p): Q = −κ dT/dy − λ dν/dy with d/dy = −ν cos θ d/dp, then dT/dp back from Q
    from surfaceflow.constitutive import density_gradient_conductivity, radial_distribution
    from surfaceflow.full import _System, volume_fraction

    params = TheoryParameters()
    system = _System(params, 0.55, CONTINUOUS_G_COEFFICIENT, True, True, density_gradient_flux=True)
    p = np.linspace(0.05, 3.0, 400)
    def temperature(pp):
        return 0.3 + 0.2 * pp + 0.05 * pp ** 2

    T, dT, h = temperature(p), 0.2 + 0.1 * p, 1e-6
    nu = volume_fraction(p / T, params.e, CONTINUOUS_G_COEFFICIENT)
    dnu = (volume_fraction((p + h) / temperature(p + h), params.e, CONTINUOUS_G_COEFFICIENT)
           - volume_fraction((p - h) / temperature(p - h), params.e, CONTINUOUS_G_COEFFICIENT)) / (2 * h)
    nu_, eta, kappa, L, gamma = system.closures(p, T, 0.3 * p)
    lam = density_gradient_conductivity(nu, radial_distribution(nu, CONTINUOUS_G_COEFFICIENT), params.e, T)
    Q = nu * system.cos * (kappa * dT + lam * dnu)
    assert np.allclose(system.temperature_slope(p, T, nu, kappa, Q), dT, rtol=1e-5)
    off = _System(params, 0.55, CONTINUOUS_G_COEFFICIENT, True, True)
    assert np.allclose(off.temperature_slope(p, T, nu, kappa, nu * system.cos * kappa * dT), dT)


@pytest.mark.parametrize("params, angles", [(TheoryParameters(mu_w=0.05), [0.45, 0.55, 0.65]),
                                            (TheoryParameters(W=1000.0), [0.45, 0.5, 0.6, 0.65])])
def test_deep_layers_converge_by_continuation_in_W(params, angles):
    # angle continuation alone fails above tan θ ≈ 0.55 for these depth scales W/μ_w (1140 and 4000);
    # from the reference depth scale and continued in W, every angle converges
    sols = sweep_full(params, angles)
    assert all(s.success for s in sols), [s.message for s in sols]
    holdup, q = [s.holdup for s in sols], [s.q for s in sols]
    assert np.all(np.diff(holdup) > 0) and np.all(np.diff(q) > 0)
    assert all(s.residual < 1e-3 for s in sols)
    # deep layers scale with W/μ_w: far deeper than the reference set at the same angle
    reference = sweep_full(REF, angles)
    assert all(s.holdup > 3 * r.holdup for s, r in zip(sols, reference) if r.success)
