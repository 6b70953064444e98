"""Local order (analysis.profiles.order) on synthetic packings with exact answers."""
import numpy as np
import pytest

from analysis.profiles import order
from analysis.profiles.kernels import Kernel

#: q₆ of the perfect crystals with their 12 nearest neighbours (Steinhardt et al. 1983; freud's tests)
Q6_FCC, Q6_HCP = 0.574524, 0.484762


def fcc(cells: int, spacing: float = 1.0) -> tuple[np.ndarray, float]:
    """An FCC crystal of cells³ cubic cells, nearest neighbours ``spacing`` apart; its period."""
    a = spacing * np.sqrt(2.0)
    basis = np.array([[0, 0, 0], [0.5, 0.5, 0], [0.5, 0, 0.5], [0, 0.5, 0.5]])
    grid = np.array([(i, j, k) for i in range(cells) for j in range(cells) for k in range(cells)], dtype=float)
    return ((grid[:, None, :] + basis[None]) * a).reshape(-1, 3), cells * a


def hcp(nx: int, ny: int, nz: int) -> tuple[np.ndarray, float]:
    """An HCP crystal (ABAB stacking along y) of unit nearest-neighbour distance; its period in x."""
    points = []
    for layer in range(ny):
        shift = (0.5, np.sqrt(3.0) / 6.0) if layer % 2 else (0.0, 0.0)
        for i in range(nx):
            for k in range(nz):
                x = i + 0.5 * (k % 2) + shift[0]
                z = k * np.sqrt(3.0) / 2.0 + shift[1]
                points.append((x, layer * np.sqrt(2.0 / 3.0), z))
    return np.array(points), float(nx)


def interior(points, margin):
    """Particles at least ``margin`` from the open faces in y and z (x is periodic)."""
    lo, hi = points.min(axis=0), points.max(axis=0)
    keep = np.ones(len(points), bool)
    for axis in (1, 2):
        keep &= (points[:, axis] > lo[axis] + margin) & (points[:, axis] < hi[axis] - margin)
    return keep


def test_fcc_and_hcp_crystals_have_their_exact_q6():
    points, period = fcc(6)
    q6, neighbours = order.steinhardt_q6(points, period, cutoff=1.2)
    inside = interior(points, 1.3)
    assert inside.sum() > 100
    np.testing.assert_allclose(q6[inside], Q6_FCC, atol=2e-5)
    assert np.all(neighbours[inside] == 12)
    points, period = hcp(8, 10, 10)
    q6, neighbours = order.steinhardt_q6(points, period, cutoff=1.2)
    inside = interior(points, 1.3)
    np.testing.assert_allclose(q6[inside], Q6_HCP, atol=2e-5)
    assert np.all(neighbours[inside] == 12)


def test_q6_of_independent_bond_directions_has_expectation_one_over_the_neighbour_count():
    # an ideal gas: each bond direction independent and uniform, so E[q6²] = 1/N_b exactly
    rng = np.random.default_rng(7)
    points = rng.uniform(0.0, 20.0, (9000, 3))
    q6, neighbours = order.steinhardt_q6(points, 20.0, cutoff=1.4)
    inside = interior(points, 1.5) & (neighbours > 0)
    product = q6[inside] ** 2 * neighbours[inside]
    assert abs(product.mean() - 1.0) < 4.0 * product.std() / np.sqrt(product.size)


def column(rng, frames: int, heights, width: float = 10.0, length: float = 16.0, z=None):
    """Frames of particles at the given heights (each frame the same heights), x uniform, z uniform or given."""
    n = np.shape(heights)[-1]
    position = np.empty((frames, n, 3))
    position[..., 0] = rng.uniform(0.0, length, (frames, n))
    position[..., 1] = heights
    position[..., 2] = rng.uniform(0.5, width - 0.5, (frames, n)) if z is None else z
    return position, np.full((frames, n), 0.5)


def fields_of(kernel, position, radius, width=10.0, length=16.0):
    sums = order.accumulate_order(kernel, position, radius, length, width)
    return order.order_fields({k: v.mean(axis=0) for k, v in sums.items()})


def layering_of(kernel, position, width=10.0):
    """The layering fields and 5σ of their estimators for independent centres: each frame's |S|² is
    exponential with mean and spread 1/n_eff, n_eff = (Σh)²/Σh², so the mean of F frames spreads by
    1/(n_eff √F)."""
    sums = order.accumulate_layering(kernel, position, width)
    mean = {k: v.mean(axis=0) for k, v in sums.items()}
    fields = order.order_fields(mean)
    with np.errstate(divide="ignore", invalid="ignore"):
        n_eff = np.minimum(*[(sums[f"layer_{a}_norm"] / sums[f"layer_{a}_self"] + 1.0).mean(axis=0) for a in "yz"])
    return fields, 5.0 / (n_eff * np.sqrt(position.shape[0]))


def test_centres_on_planes_are_layered_exactly_once_and_random_ones_not():
    rng = np.random.default_rng(3)
    spacing = order.WAVELENGTHS[8]
    planes = np.arange(3, 27) * spacing
    heights = np.repeat(planes, 160)
    kernel = Kernel("lucy", 1.0, 0.0, 30.0)
    position, _ = column(rng, 2, heights)
    f, _ = layering_of(kernel, position)
    middle = (kernel.y > 6) & (kernel.y < 20)
    np.testing.assert_allclose(f["layering_y"][middle], 1.0, atol=1e-9)
    # the same number of centres at independent heights: the estimator is unbiased for them, so the
    # maximum over the scanned spacings stays within the noise of (Σφ)²/Σφ² particles
    position, _ = column(rng, 30, rng.uniform(planes[0], planes[-1], (30, heights.size)))
    f, bound = layering_of(kernel, position)
    bound = bound[middle]
    assert np.all(bound < 0.01)
    assert np.all(np.abs(f["layering_y"][middle]) < bound)
    assert np.all(np.abs(f["layering_z"][middle]) < bound)


def test_layers_parallel_to_both_walls_are_wall_layering():
    rng = np.random.default_rng(5)
    spacing = order.WAVELENGTHS[12]
    width = 10.0
    # layers at 0.5 + j·spacing from each wall, mirrored about the middle of the gap
    from_wall = 0.5 + spacing * np.arange(5)
    z_layers = np.concatenate([from_wall, width - from_wall])
    z = np.tile(z_layers, 400)
    frames = 30
    position, _ = column(rng, frames, rng.uniform(2.0, 28.0, (frames, z.size)), width=width, z=z)
    kernel = Kernel("lucy", 1.0, 0.0, 30.0)
    f, bound = layering_of(kernel, position, width=width)
    middle = (kernel.y > 6) & (kernel.y < 24)
    np.testing.assert_allclose(f["layering_z"][middle], 1.0, atol=1e-9)
    assert np.all(np.abs(f["layering_y"][middle]) < bound[middle])


def test_order_is_undefined_where_too_few_particles_are():
    rng = np.random.default_rng(1)
    position, radius = column(rng, 2, rng.uniform(2.0, 4.0, 400))
    kernel = Kernel("lucy", 1.0, 0.0, 12.0)
    f = fields_of(kernel, position, radius)
    empty = kernel.y > 6
    assert np.all(np.isnan(f["steinhardt_q6"][empty]))
    assert np.all(np.isnan(f["layering_y"][empty]))
    assert np.all(np.isfinite(f["layering_y"][(kernel.y > 2.5) & (kernel.y < 3.5)]))


@pytest.mark.parametrize("kernel", ["heaviside", "gauss", "lucy"])
def test_every_kernel_weighs_q6_by_the_centres(kernel):
    points, period = fcc(4)
    k = Kernel(kernel, 0.5 if kernel != "lucy" else 1.0, 0.0, float(points[:, 1].max()) + 1.0)
    f = fields_of(k, points[None], np.full((1, len(points)), 0.5), width=float(points[:, 2].max()) + 0.5,
                  length=period)
    assert np.nanmin(f["steinhardt_q6"]) > 0.3 and np.nanmax(f["steinhardt_q6"]) < 0.62
