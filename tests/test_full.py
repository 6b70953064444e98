"""The full boundary-value solution (THEORY.md §4): cutoff independence, convergence under refinement,
the global energy balance, the scaling with W, the limits it uses, and the hard cases."""
import math
from dataclasses import replace

import numpy as np
import pytest

from surfaceflow import constitutive as ct
from surfaceflow.branch import sweep_full
from surfaceflow.full import (
    CONTINUOUS_G_COEFFICIENT,
    FullSystem,
    atmosphere_exponent,
    solve_full,
    solve_with_wall_stress,
    volume_fraction,
)
from surfaceflow.parameters import TheoryParameters

REF = TheoryParameters()


@pytest.fixture(scope="module")
def at_half():
    return solve_full(REF, 0.5)


def test_converges_and_reports_success(at_half):
    assert at_half.success and at_half.status == 0 and "converged" in at_half.message
    assert at_half.holdup == pytest.approx(at_half.p_0 * math.sqrt(1.25))
    assert 0 < at_half.q and all(v > 0 for v in at_half.depths.values())


def test_both_solutions_report_depths_under_the_same_keys(at_half):
    from surfaceflow.analytical import solve_analytical
    assert set(solve_analytical(REF, [0.5]).depths()) == set(at_half.depths) - {"dense_layer"}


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
    system = FullSystem(REF, 0.5, CONTINUOUS_G_COEFFICIENT, True, True)
    c = system.closures(pr["p"], pr["T"], pr["s"])
    source = (pr["s"] ** 2 / c.eta - c.gamma) / (c.nu * system.cos)  # per unit p (dy = dp / (ν cos θ))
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
    system = FullSystem(REF, 0.5, CONTINUOUS_G_COEFFICIENT, True, True)
    p, T = np.array([1e-7]), np.array([2.0])
    c = system.closures(p, T, np.array([0.0]))
    assert c.nu[0] == pytest.approx(p[0] / T[0], rel=1e-5)  # dilute: ν → p/T
    e = REF.e
    assert c.eta[0] == pytest.approx(5 * math.sqrt(math.pi * 2.0) / (4 * (13 + 12 * e - e * e)), rel=1e-4)
    assert c.kappa[0] == pytest.approx(25 * math.sqrt(math.pi * 2.0) / (4 * (1 + e) * (9 + 7 * e)), rel=1e-4)
    assert c.L[0] == 1.0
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


@pytest.mark.parametrize("params", [REF, TheoryParameters(e=0.3), TheoryParameters(e=0.95, alpha=0.2),
                                    TheoryParameters(W=5), TheoryParameters(W=1000.0), TheoryParameters(mu_w=0.05),
                                    TheoryParameters(mu_w=1)],
                         ids=["reference", "e=0.3", "e=0.95", "W=5", "W=1000", "mu_w=0.05", "mu_w=1"])
def test_converges_just_above_the_stopping_angle(params):
    from surfaceflow.analytical import stopping_angle
    t = float(stopping_angle(params))
    near = [solve_full(params, t + dt) for dt in (1e-4, 1e-3, 1e-2)]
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


@pytest.mark.parametrize("params", [TheoryParameters(e=0.3), TheoryParameters(e=0.8), TheoryParameters(W=5),
                                    TheoryParameters(mu_w=1.0), TheoryParameters(e=0.95, alpha=0.2)],
                         ids=["e=0.3", "e=0.8", "W=5", "mu_w=1", "e=0.95"])
def test_hard_cases_converge_at_every_angle_across_k(params):
    # nine angles from 0.45 to 1 (from α + 0.01 for e = 0.95, whose k is 0.22): every one converges, the
    # layer flows above the stopping angle and not below it, and holdup and q grow with the angle
    from surfaceflow.analytical import critical_stress_ratio, stopping_angle
    from surfaceflow.full import NO_LAYER_PRESSURE
    angles = np.linspace(max(0.45, params.alpha + 0.01), 1.0, 9)
    assert angles[0] < critical_stress_ratio(params.e) < angles[-1] or critical_stress_ratio(params.e) < angles[0]
    sols = sweep_full(params, angles)
    assert all(s.success for s in sols), [s.message for s in sols]
    t_stop = float(stopping_angle(params))
    flowing = [s for t, s in zip(angles, sols) if t > t_stop]
    assert all(s.p_0 < NO_LAYER_PRESSURE for t, s in zip(angles, sols) if t < t_stop)
    assert flowing and all(s.p_0 > 1.0 for s in flowing)
    assert np.all(np.diff([s.holdup for s in flowing]) > 0) and np.all(np.diff([s.q for s in flowing]) > 0)
    assert all(np.isfinite(s.q) and s.residual < 1e-3 for s in sols)


def test_the_trivial_solution_is_a_failure_above_the_stopping_angle():
    # p₀ → 0 solves the equations at every angle; from it, a case above the stopping angle (0.562 at
    # W = 5) must not come back as a converged "no flow"
    narrow = TheoryParameters(W=5)
    resting = solve_full(narrow, 0.45)
    assert resting.success and resting.holdup < 1e-3
    sol = solve_full(narrow, 0.7, guess=resting)
    assert (not sol.success and sol.status == 4 and "trivial" in sol.message) or sol.p_0 > 1.0
    flowing = sweep_full(narrow, [0.45, 0.7])[1]
    assert flowing.success and flowing.holdup > 1.0


def test_a_solution_flowing_up_the_slope_is_a_failure_not_a_result():
    # the flowing layer is sheared down the slope: u(bed) = 0 and du/dy = s/η ≥ 0, so u ≥ 0 and s ≥ 0
    # everywhere; from the μ_w = 0.05 solution at 0.5 the collocation at 0.75 converges (residuals within
    # tol) to a branch with s < 0 and u down to −153, q = −32, which must not come back as a result
    deep = TheoryParameters(mu_w=0.05)
    start = solve_full(deep, 0.5)
    assert start.success and np.min(start.profiles["u"]) >= -1e-9 * np.max(start.profiles["u"])
    sol = solve_full(deep, 0.75, guess=start)
    assert not sol.success and sol.status == 4 and "up the slope" in sol.message, sol.message
    assert math.isnan(sol.q)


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
    from surfaceflow.full import FullSystem, volume_fraction

    params = TheoryParameters()
    system = FullSystem(params, 0.55, CONTINUOUS_G_COEFFICIENT, True, True, density_gradient_flux=True)
    p = np.linspace(0.05, 3.0, 400)
    def temperature(pp):
        return 0.3 + 0.2 * pp + 0.05 * pp ** 2

    T, dT, h = temperature(p), 0.2 + 0.1 * p, 1e-6
    nu = volume_fraction(p / T, params.e, CONTINUOUS_G_COEFFICIENT)
    dnu = (volume_fraction((p + h) / temperature(p + h), params.e, CONTINUOUS_G_COEFFICIENT)
           - volume_fraction((p - h) / temperature(p - h), params.e, CONTINUOUS_G_COEFFICIENT)) / (2 * h)
    c = system.closures(p, T, 0.3 * p)
    assert np.array_equal(c.nu, nu)
    lam = density_gradient_conductivity(nu, radial_distribution(nu, CONTINUOUS_G_COEFFICIENT), params.e, T,
                                        system.blend)
    Q = nu * system.cos * (c.kappa * dT + lam * dnu)
    assert np.allclose(system.temperature_slope(p, T, Q, c), dT, rtol=1e-5)
    off = FullSystem(params, 0.55, CONTINUOUS_G_COEFFICIENT, True, True)
    assert np.allclose(off.temperature_slope(p, T, nu * system.cos * c.kappa * dT, c), dT)


@pytest.mark.parametrize("params, angles", [(TheoryParameters(mu_w=0.05), [0.45, 0.55, 0.65]),
                                            (TheoryParameters(W=1000.0), [0.45, 0.6])])
def test_deep_layers_converge_by_continuation_in_W(params, angles):
    # angle continuation alone fails above tan θ ≈ 0.55 for these depth scales W/μ_w (1140 and 4000);
    # from the reference depth scale and continued in W, these angles converge
    sols = sweep_full(params, angles)
    assert all(s.success for s in sols), [s.message for s in sols]
    holdup, q = [s.holdup for s in sols], [s.q for s in sols]
    assert np.all(np.diff(holdup) > 0) and np.all(np.diff(q) > 0)
    assert all(s.residual < 1e-3 for s in sols)
    # deep layers scale with W/μ_w: far deeper than the reference set at the same angle
    reference = sweep_full(REF, angles)
    assert all(s.holdup > 3 * r.holdup for s, r in zip(sols, reference) if r.success)


GD_SET = TheoryParameters(e=0.9, alpha=0.2)  # k = 0.305, atmosphere exponent b = 0.14


@pytest.fixture(scope="module")
def gd_sweep():
    angles = [0.25, 0.294, 0.337, 0.381]  # k = 0.305: two below, two above
    return angles, sweep_full(GD_SET, angles), sweep_full(GD_SET, angles, density_gradient_flux=True)


def test_the_garzo_dufty_flux_converges_across_k_and_does_not_depend_on_the_cutoff(gd_sweep):
    angles, without, with_flux = gd_sweep
    assert all(s.success and "Cutoff check" in s.message for s in with_flux), [s.message for s in with_flux]
    for t, a, b in zip(angles, without, with_flux):
        coarser = solve_full(GD_SET, t, cutoff=3e-6, guess=b, density_gradient_flux=True)  # checked at 3e-9
        assert coarser.holdup == pytest.approx(b.holdup, rel=1e-4) and coarser.q == pytest.approx(b.q, rel=1e-3)
        # the flux changes the answer (a small, measured effect) and it is not the run without it
        assert b.q != a.q and b.holdup == pytest.approx(a.holdup, rel=0.01) and b.q == pytest.approx(a.q, rel=0.03)
    # above k the zero-flux surface is hot without bound: T ∝ p^(−b) towards the top
    top = with_flux[-1].profiles
    b_exp = atmosphere_exponent(GD_SET.e)
    slope = np.log(top["T"][5] / top["T"][0]) / np.log(top["p"][5] / top["p"][0])
    assert slope == pytest.approx(-b_exp, rel=0.05)


def test_the_garzo_dufty_flux_fails_its_cutoff_check_where_the_atmosphere_is_singular():
    # e = 0.6 (b = 0.87): the hot atmosphere's wall drag makes its viscous heating non-integrable
    # (s ∝ p^(1−b), heating ∝ p^(1−2.5b)); above k the case must fail, not return a cutoff's answer
    assert atmosphere_exponent(0.6) == pytest.approx(0.4651 / 0.5349, rel=1e-3)
    base = solve_full(REF, 0.6, guess=sweep_full(REF, [0.5, 0.6])[1])
    sol = solve_full(REF, 0.6, guess=base, density_gradient_flux=True)
    # where the collocation meets its tolerance, the hot top's wall drag (2 μ_w T/W per unit p) has turned s
    # negative there: caught as a flow up the slope (status 4) before the cutoff check (6)
    assert not sol.success and sol.status in (1, 2, 4, 6) and math.isnan(sol.holdup)
    assert sol.status != 4 or "up the slope" in sol.message
    below = solve_full(REF, 0.5, density_gradient_flux=True)
    assert below.success and "Cutoff check" in below.message


def test_the_slope_band_does_not_change_the_results(gd_sweep):
    # the Garzó–Dufty flux needs a continuous slope of ln χ at ν = 0.49 (GD_SLOPE_BLEND): halving or
    # doubling the band changes holdup and q by less than 1e-3
    angles, _, with_flux = gd_sweep
    for width in (0.01, 0.04):
        other = solve_full(GD_SET, angles[-1], guess=with_flux[-1], density_gradient_flux=True, slope_blend=width)
        assert other.success
        assert other.holdup == pytest.approx(with_flux[-1].holdup, rel=1e-3)
        assert other.q == pytest.approx(with_flux[-1].q, rel=1e-3)


def test_the_dense_top_is_where_the_correlation_ratio_crosses_one_between_nodes():
    from surfaceflow.full import dense_top
    # f = 1 + (xi - 0.35)·4 crosses one at xi = 0.35, between the nodes 0.3 and 0.4; p, y, u linear in xi
    xi = np.linspace(0.0, 1.0, 11)
    p, y, u = 10.0 * xi, 5.0 * (1.0 - xi), 2.0 - xi
    k, p_top, y_top, u_top = dense_top(p, y, u, 1.0 + 4.0 * (xi - 0.35))
    assert k == 4 and p_top == pytest.approx(3.5) and y_top == pytest.approx(3.25) and u_top == pytest.approx(1.65)
    # L > 1 at the surface: the top node; nowhere: the bed
    assert dense_top(p, y, u, np.full(11, 2.0)) == (0, 0.0, 5.0, 2.0)
    assert dense_top(p, y, u, np.full(11, 0.5)) == (10, 10.0, 0.0, 1.0)


def test_the_papers_depth_moves_smoothly_with_the_inputs():
    # the top of the dense layer interpolated between nodes: no jump of a node spacing as c changes
    # (measured before: steps of -0.012, -0.003, -0.030 between equal steps of c at W = 6)
    depth = np.array([solve_full(TheoryParameters(W=6.0, e=0.8645, alpha=0.182, mu_w=0.199, c=c), 0.5).depths["paper"]
                      for c in np.linspace(0.49, 0.51, 9)])
    steps = np.diff(depth)
    assert np.all(steps < 0) and np.ptp(steps) < 0.1 * np.abs(steps).mean()


def test_a_prescribed_wall_stress_mu_p_is_the_constant_wall_friction_when_mu_is_constant():
    params = TheoryParameters(e=0.9, alpha=0.17, mu_w=0.22, W=10.0)
    constant = solve_full(params, 0.5)
    assert constant.success, constant.message
    same = solve_with_wall_stress(params, 0.5, lambda p: np.full_like(p, 0.22), constant)
    # the same problem solved again from its own solution: equal to the collocation tolerance (1e-4 in the residual)
    assert same.success and same.q == pytest.approx(constant.q, rel=1e-3)
    doubled = solve_with_wall_stress(params, 0.5, lambda p: np.full_like(p, 0.44), constant)
    reference = solve_full(replace(params, mu_w=0.44), 0.5)
    assert doubled.success and reference.success
    assert doubled.q == pytest.approx(reference.q, rel=1e-3) and doubled.holdup == pytest.approx(reference.holdup,
                                                                                                  rel=1e-3)


def test_a_sweep_whose_reference_depth_would_leave_ws_range_says_so_in_its_status_not_as_the_users_flag(capsys):
    from surfaceflow.cli import main
    # W/mu_w = 1e12: the shallow start W = 190 mu_w = 1.9e-4 would be below W's range
    sol = sweep_full(TheoryParameters(W=1e6, mu_w=1e-6), [0.9])[0]
    step = "internal step 'shallow start of the sweep, W = 190 mu_w': W = 0.00019 is outside the theory's range [1, 1e+06]"
    assert not sol.success and step in sol.message and "W=" not in sol.message
    assert main(["predict", "--method", "full", "--W", "1e6", "--mu-w", "1e-6", "--tan-theta", "0.9"]) == 0
    out = capsys.readouterr()
    assert "tan_theta = 0.9000: not solved (status" in out.out and step in out.out and not out.err
    assert "--W=" not in out.out
