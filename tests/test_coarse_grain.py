"""Coarse-graining on synthetic particle data with exactly known fields (issue 4, item 4)."""
import math

import numpy as np
import pytest
from synthetic import write_run

from analysis.particles.store import ParticleStore, ingest_run
from analysis.profiles.coarse_grain import CoarseGrainer, integrated_autocorrelation_time
from analysis.profiles.kernels import Kernel

RNG = np.random.default_rng(7)


def profiles(tmp_path, frames, box, kernel="heaviside", width=None, **kw):
    run = write_run(tmp_path / "run", frames, box, **kw)
    ingest_run(run, tmp_path / "p.h5")
    store = ParticleStore(tmp_path / "p.h5")
    results = CoarseGrainer(store, kernel, width).run().results
    store.close()
    return results


def lattice(L=4, W=4, layers=10, spacing=1.0):
    g = np.arange(0, L, spacing) + 0.5 * spacing
    h = np.arange(0, W, spacing) + 0.5 * spacing
    y = np.arange(layers) * spacing + 0.5
    X, Y, Z = np.meshgrid(g, y, h, indexing="ij")
    return np.column_stack([X.ravel(), Y.ravel(), Z.ravel()])


@pytest.mark.parametrize("width", [0.5, 0.25])
def test_simple_cubic_lattice_has_exactly_pi_over_6_in_every_bin(tmp_path, width):
    pos = lattice()
    frames = [{"position": pos, "velocity": np.zeros_like(pos)} for _ in range(4)]
    res = profiles(tmp_path, frames, (4, 12, 4), width=width)
    inside = (res.y > 0) & (res.y < 10)
    np.testing.assert_allclose(res.fields["volume_fraction"][inside], np.pi / 6, rtol=1e-9)
    np.testing.assert_allclose(res.fields["volume_fraction"][res.y > 10], 0.0, atol=1e-12)


def random_frames(n_frames=40, n=2000, L=8.0, W=8.0, y_low=1.0, y_high=19.0, shear=0.5, T=0.04, seed=3):
    rng = np.random.default_rng(seed)
    frames = []
    for _ in range(n_frames):
        pos = np.column_stack([rng.uniform(0, L, n), rng.uniform(y_low, y_high, n), rng.uniform(0, W, n)])
        vel = rng.normal(0.0, math.sqrt(T), (n, 3))
        vel[:, 0] += shear * pos[:, 1]
        frames.append({"position": pos, "velocity": vel})
    return frames


@pytest.fixture(scope="module")
def shear_frames():
    return random_frames()


@pytest.mark.parametrize("kernel, width", [("heaviside", 0.5), ("gauss", 0.5), ("lucy", 1.0)])
def test_uniform_shear_with_maxwellian_fluctuations(tmp_path, shear_frames, kernel, width):
    res = profiles(tmp_path, shear_frames, (8, 24, 8), kernel=kernel, width=width)
    f, e = res.fields, res.stderr
    inside = (res.y > 3.0) & (res.y < 17.0)  # away from the edges of the particle layer
    y = res.y[inside]
    ux, ux_err = f["velocity_x"][inside], e["velocity_x"][inside]
    assert np.all(np.abs(ux - 0.5 * y) < 5 * ux_err + 1e-3)
    z = (ux - 0.5 * y) / ux_err
    assert abs(np.mean(z)) < 1.0 and 0.3 < np.std(z) < 2.0  # the error bars are honest
    T, T_err = f["granular_temperature"][inside], e["granular_temperature"][inside]
    assert np.all(np.abs(T - 0.04) < 5 * T_err + 1e-3)
    assert np.mean(T) == pytest.approx(0.04, rel=0.02)  # no shear leaks into T
    nu = f["volume_fraction"][inside]
    nu_exact = 2000 * (np.pi / 6) / (8 * 8 * 18)
    assert np.mean(nu) == pytest.approx(nu_exact, rel=0.01)
    np.testing.assert_allclose(f["kinetic_stress_xx"][inside], nu * T, rtol=0.1)
    assert np.all(np.abs(f["kinetic_stress_xy"][inside]) < 5 * e["kinetic_stress_xy"][inside] + 1e-4)
    assert res.meta.blocks >= 2 and res.meta.correlation_time > 0


@pytest.mark.parametrize("kernel, width", [("heaviside", 0.5), ("heaviside", 0.3), ("gauss", 0.4), ("lucy", 1.2)])
def test_mass_conservation(tmp_path, kernel, width):
    frames = random_frames(n_frames=4, n=500, L=5, W=5, y_low=0.6, y_high=12)
    res = profiles(tmp_path, frames, (5, 14, 5), kernel=kernel, width=width)
    nu = res.fields["volume_fraction"]
    integral = nu.sum() * (res.y[1] - res.y[0]) if kernel == "heaviside" else np.trapezoid(nu, res.y)
    assert integral == pytest.approx(500 * (np.pi / 6) / 25, rel=1e-4)


def test_kernels_agree_on_smooth_fields(tmp_path, shear_frames):
    results = {k: profiles(tmp_path / k, shear_frames, (8, 24, 8), kernel=k, width=w)
               for k, w in (("heaviside", 0.5), ("gauss", 0.5), ("lucy", 1.0))}
    y = np.arange(4.0, 16.0, 1.0) + 0.5
    ref = results["heaviside"]
    for name in ("gauss", "lucy"):
        res = results[name]
        for field in ("velocity_x", "volume_fraction", "granular_temperature"):
            a = np.interp(y, ref.y, ref.fields[field])
            b = np.interp(y, res.y, res.fields[field])
            err = np.interp(y, ref.y, ref.stderr[field]) + np.interp(y, res.y, res.stderr[field])
            assert np.all(np.abs(a - b) < 5 * err + 1e-3), (name, field)


def two_particles(x_i, x_j, y_i, y_j, force, periodic, duplicate=False):
    pos = np.array([[x_i, y_i, 2.0], [x_j, y_j, 2.0]])
    frames = [{"position": pos, "velocity": np.zeros_like(pos)} for _ in range(4)]
    rows = {"i": [0, 0] if duplicate else [0], "j": [1, 1] if duplicate else [1],
            "force": np.array([force, force] if duplicate else [force]), "periodic": [periodic] * (2 if duplicate else 1)}
    return frames, [rows] * 4


def test_contact_across_the_periodic_boundary_counted_once_with_the_minimum_image(tmp_path):
    L, W = 6.0, 4.0
    # i at x = 0.3, j at x = L - 0.6: they touch across x = 0 with branch r = x_i - x_j = +0.9
    frames, contacts = two_particles(0.3, L - 0.6, 5.0, 5.0, [2.0, 0.0, 0.0], 1, duplicate=True)
    res = profiles(tmp_path, frames, (L, 10, W), contacts=contacts)
    pxx = res.fields["contact_stress_xx"]
    assert pxx.sum() * 1.0 == pytest.approx(2.0 * 0.9 / (L * W), rel=1e-9)  # bins of 1 d
    assert np.all(pxx >= 0)


def test_contact_stress_line_integral_splits_a_vertical_branch(tmp_path):
    frames, contacts = two_particles(3.0, 3.0, 5.5, 4.5, [0.0, 3.0, 0.0], 0)
    res = profiles(tmp_path, frames, (6, 10, 4), contacts=contacts)
    pyy = res.fields["contact_stress_yy"]
    k4, k5 = np.searchsorted(res.y, [4.5, 5.5])  # the bins [4, 5] and [5, 6]
    assert pyy[k4] == pytest.approx(3.0 * 1.0 * 0.5 / 24, rel=1e-9)
    assert pyy[k5] == pytest.approx(3.0 * 1.0 * 0.5 / 24, rel=1e-9)
    assert np.count_nonzero(pyy) == 2
    for kernel, width in (("gauss", 0.4), ("lucy", 0.8)):
        res = profiles(tmp_path / kernel, frames, (6, 10, 4), kernel=kernel, width=width, contacts=contacts)
        assert np.trapezoid(res.fields["contact_stress_yy"], res.y) == pytest.approx(3.0 / 24, rel=1e-4)


def test_kinetic_energy_flux_is_the_third_moment_of_the_fluctuations(tmp_path):
    # a simple cubic lattice moving up at 2 in one frame of three and down at 1 in the others: the mean
    # velocity is 0 and the mean of ½|v|² v_y is (½·4·2 − 2·½·1)/3 = 1 per unit mass, so Q_k = ν
    pos = lattice()
    frames = [{"position": pos, "velocity": np.tile([0.0, v, 0.0], (len(pos), 1))} for v in (2.0, -1.0, -1.0) * 2]
    for kernel in ("heaviside", "lucy"):
        res = profiles(tmp_path / kernel, frames, (4, 12, 4), kernel=kernel, width=None if kernel == "heaviside" else 1.0)
        inside = (res.y > 2.0) & (res.y < 8.0)
        np.testing.assert_allclose(res.fields["velocity_y"][inside], 0.0, atol=1e-8)  # the dump's 10 digits
        # the smooth kernels weigh the centres as they weigh ν; the lattice fills 1 d bins with exactly π/6
        np.testing.assert_allclose(res.fields["kinetic_energy_flux"][inside], res.fields["volume_fraction"][inside],
                                   rtol=1e-8)
        if kernel == "heaviside":
            np.testing.assert_allclose(res.fields["kinetic_energy_flux"][inside], np.pi / 6, rtol=1e-8)
        assert "energy_flux" not in res.fields  # without contacts the collisional part is unknown


def test_contact_energy_flux_is_half_the_power_of_the_contact_force_along_its_branch(tmp_path):
    # i above j (branch r = (0, 1, 0)); the force on i from j (F, G, 0) and the velocities flip sign
    # together from frame to frame, so the mean velocity is 0 and ½ f·(v_i + v_j) r_y = ½ (F a + G b) each frame
    F, G, a, b = 2.0, 3.0, 0.4, -0.1
    pos = np.array([[3.0, 5.5, 2.0], [3.0, 4.5, 2.0]])
    frames, contacts = [], []
    for sign in (1.0, -1.0) * 2:
        frames.append({"position": pos, "velocity": sign * np.array([[a, b, 0.0], [a, b, 0.0]])})
        contacts.append({"i": [0], "j": [1], "force": np.array([[sign * F, sign * G, 0.0]]), "periodic": [0]})
    expected = 0.5 * (F * 2 * a + G * 2 * b) * 1.0 / 24  # per unit area of the 6 × 4 cross-section
    for kernel, width in (("heaviside", None), ("lucy", 0.8)):
        res = profiles(tmp_path / kernel, frames, (6, 10, 4), kernel=kernel, width=width, contacts=contacts)
        q = res.fields["contact_energy_flux"]
        integral = q.sum() * (res.y[1] - res.y[0]) if kernel == "heaviside" else np.trapezoid(q, res.y)
        assert integral == pytest.approx(expected, rel=1e-4)
        np.testing.assert_allclose(res.fields["energy_flux"], q + res.fields["kinetic_energy_flux"], rtol=1e-12)


def test_kernel_cumulative_is_the_integral_of_the_point_value():
    for name, width in (("gauss", 0.7), ("lucy", 1.3)):
        k = Kernel(name, width, 0.0, 5.0)
        r = np.linspace(-4, 4, 20001)
        phi = k.point_value(r)
        cum = np.concatenate([[0.0], np.cumsum(0.5 * (phi[1:] + phi[:-1]) * np.diff(r))])
        np.testing.assert_allclose(k.cumulative(r), cum + k.cumulative(r[:1]), atol=1e-6)


def test_autocorrelation_time_of_an_ar1_series():
    rng = np.random.default_rng(0)
    a, n = 0.8, 200_000
    x = np.empty(n)
    x[0] = 0
    noise = rng.standard_normal(n)
    for i in range(1, n):  # a test-only series generator
        x[i] = a * x[i - 1] + noise[i]
    expected = 0.5 * (1 + a) / (1 - a)  # τ_int = 1/2 + Σ a^k = (1 + a) / (2 (1 − a))
    assert integrated_autocorrelation_time(x) == pytest.approx(expected, rel=0.1)


@pytest.mark.parametrize("kernel, width", [("heaviside", 0.5), ("lucy", 1.0)])
def test_a_spanwise_shear_is_not_counted_as_temperature(tmp_path, kernel, width):
    # u = S (z - W/2) across the channel, no dependence on y, Maxwellian fluctuations of T = 0.04: T about
    # u(y) alone would be 0.04 + S² var(z)/3 = 0.04 + 0.04 (W = 8: var(z) = 64/12)
    rng = np.random.default_rng(11)
    S = math.sqrt(0.12 / (64 / 12))
    frames = []
    for _ in range(24):
        pos = rng.uniform([0.5, 1.0, 0.5], [7.5, 19.0, 7.5], (2000, 3))
        vel = 0.2 * rng.standard_normal((2000, 3))
        vel[:, 0] += S * (pos[:, 2] - 4.0)
        frames.append({"position": pos, "velocity": vel})
    res = profiles(tmp_path, frames, (8, 24, 8), kernel=kernel, width=width)
    inside = (res.y > 3.0) & (res.y < 17.0)
    T, T_err = res.fields["granular_temperature"][inside], res.stderr["granular_temperature"][inside]
    # the cells of 1 d keep a little of the shear inside them: S² (1 d)²/12 / 3 = 0.0006
    assert np.mean(T) == pytest.approx(0.04 + S ** 2 / 36, rel=0.03)
    assert np.all(np.abs(T - 0.04 - S ** 2 / 36) < 5 * T_err + 2e-3)
    nu = res.fields["volume_fraction"][inside]
    np.testing.assert_allclose(res.fields["kinetic_stress_xx"][inside], nu * (0.04 + S ** 2 / 12), rtol=0.1)
    # the y–z map shows the shear: u(z) across the cells, and T about it
    maps, z = res.maps, res.maps["z"]
    rows = (res.y > 3.0) & (res.y < 17.0)
    u_z = np.nanmean(maps["velocity_x"][rows], axis=0)
    centre = np.clip(z, 0.75, 7.25)  # the particles of the edge cells lie in [0.5, 1] and [7, 7.5]
    np.testing.assert_allclose(u_z, S * (centre - 4.0), atol=0.02)
    assert np.nanmean(maps["granular_temperature"][rows]) == pytest.approx(0.04 + S ** 2 / 36, rel=0.05)


def chains_across_the_channel(F=2.0, L=4, W=4, layers=(2.5, 3.5, 4.5)):
    """Columns of W touching particles from wall to wall (z = 0.5 .. W − 0.5), each pushed by both
    walls with F and pushing its neighbours with F: the exact z-balance of a channel at rest."""
    pos, lo, hi, pairs = [], [], [], []
    for y in layers:
        for x in np.arange(L) + 0.5:
            first = len(pos)
            for k in range(W):
                pos.append((x, y, k + 0.5))
                lo.append((0.0, 0.0, F) if k == 0 else (0.0, 0.0, 0.0))
                hi.append((0.0, 0.0, -F) if k == W - 1 else (0.0, 0.0, 0.0))
            pairs += [(first + k, first + k + 1) for k in range(W - 1)]
    pos = np.array(pos)
    i, j = np.array(pairs).T
    contacts = {"i": i, "j": j, "force": np.tile([0.0, 0.0, -F], (len(i), 1)), "periodic": np.zeros(len(i))}
    frame = {"position": pos, "velocity": np.zeros_like(pos), "wall_lo": np.array(lo), "wall_hi": np.array(hi)}
    return frame, contacts


def test_the_wall_contacts_close_the_zz_stress_on_the_wall_normal_stress(tmp_path):
    frame, contacts = chains_across_the_channel()
    res = profiles(tmp_path, [frame] * 4, (4, 8, 4), contacts=[contacts] * 4)
    f = res.fields
    rows = (res.y > 2.0) & (res.y < 5.0)
    # particle contacts alone carry F (W − 1) per column, the wall contacts the missing F (two half-diameter branches)
    np.testing.assert_allclose(f["stress_zz"][rows], 0.75 * f["stress_zz_with_walls"][rows], rtol=1e-9)
    np.testing.assert_allclose(f["stress_zz_with_walls"][rows], f["wall_normal_stress"][rows], rtol=1e-9)
    assert np.all(f["wall_normal_stress"][rows] > 0)


def test_particles_rolling_on_the_walls_do_not_slide_at_their_contact_points(tmp_path):
    # a layer touching each wall, moving at u = 1: rolling (v_x ∓ R ω_y = 0 at the contact) on z = 0,
    # sliding at the full speed (ω = 0) on z = W
    n = 16
    x = np.arange(n) * 0.25 + 0.1
    pos = np.concatenate([np.column_stack([x, np.full(n, 3.5), np.full(n, 0.5)]),
                          np.column_stack([x, np.full(n, 3.5), np.full(n, 3.5)])])
    vel = np.tile([1.0, 0.0, 0.0], (2 * n, 1))
    omega = np.zeros((2 * n, 3))
    omega[:n, 1] = 1.0 / 0.5  # ω_y = u / R on the z = 0 wall
    lo, hi = np.zeros((2 * n, 3)), np.zeros((2 * n, 3))
    lo[:n, 2], hi[n:, 2] = 1.0, -1.0
    frame = {"position": pos, "velocity": vel, "omega": omega, "wall_lo": lo, "wall_hi": hi}
    res = profiles(tmp_path, [frame] * 4, (4, 8, 4))
    row = np.argmin(np.abs(res.y - 3.5))
    assert res.fields["wall_slip_velocity"][row] == pytest.approx(1.0, rel=1e-9)  # the centres all move at 1
    assert res.fields["wall_contact_slip_velocity"][row] == pytest.approx(0.5, rel=1e-9)  # half of them roll
