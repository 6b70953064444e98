"""Coarse-grained profiles against y from a particle store, with block-averaged standard errors.

All fields are dimensionless in the theory's units (d, ρ_p, g); the SI scale of each is stored as an
attribute. With the particle density ρ_p = 1, a particle's mass is its volume V_i.

Definitions (A = L·W is the area of the x–z cross-section, w_ik the kernel weights of
:mod:`analysis.profiles.kernels`, φ_ik their point form, ℓ_ck the line weight of contact c at point k):

* volume fraction ν_k = Σ_i w_ik / A (also the mass density);
* velocity u_k = Σ_i w_ik v_i / Σ_i w_ik (mass-weighted);
* fluctuations v'_i = v_i − u(y_i), about the time-averaged profile u(y) linearly interpolated to the
  particle (so a linear shear adds nothing to T); T_k = Σ_i w_ik |v'_i|² / (3 Σ_i w_ik);
* kinetic stress P^k_ab = Σ_i w_ik v'_a v'_b / A; contact stress P^c_ab = Σ_c f_a r_b ℓ_ck / A with
  r = x_i − x_j (minimum image across periodic boundaries) and f the force on i from j; stresses
  are compressive-positive: P = P^k + P^c, ``stress_xx``, ``stress_yy``, ``stress_zz``, ``stress_xy``
  are its components, ``pressure`` = trace/3, ``shear_stress`` s = −P_xy (the theory's s, positive for
  a downslope flow: ds/dy = −ν sin θ + wall term), ``stress_ratio`` = s / P_yy (the theory's s/p, whose p
  obeys dp/dy = −ν cos θ, Eq. 2);
* the y-flux of fluctuation energy (the theory's Q, positive upward): kinetic Q^k_k = Σ_i V_i φ_ik ½|v'_i|² v'_y,i / A
  (by the particle centre, ``kinetic_energy_flux``) and, when the run wrote contacts, collisional
  Q^c_k = Σ_c ½ f·(v'_i + v'_j) r_y ℓ_ck / A (the power of the contact force shared along its branch,
  ``contact_energy_flux``), ``energy_flux`` = Q^k + Q^c; the fluctuations about u(y), as for the contact stress;
* sidewalls (when the run wrote wall forces): ``wall_normal_stress`` σ_w = Σ_i |F^w_z| φ_ik / (2L) and
  ``wall_shear_stress`` τ_w = −Σ_i F^w_x φ_ik / (2L), both walls averaged, the force on the particles;
  ``wall_friction`` = τ_w/σ_w; ``wall_slip_velocity`` = the mass-weighted u of the particles touching a
  wall.
* local order (:mod:`analysis.profiles.order`): ``steinhardt_q6``, the bed-normal ``layering_y`` and,
  with sidewalls, the wall-normal ``layering_z``.

Time averages are ratios of averaged sums. Standard errors come from block averaging: the frames from
``t_start`` are cut into blocks of b consecutive frames, b = ⌈2 τ/Δt⌉ with τ the integrated
autocorrelation time of the total downslope momentum and of the total fluctuation energy (the larger),
and each field is computed per block; stderr = std(blocks)/√(blocks). Undefined ratios (no particle
at a point) are NaN.
"""
from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass

import numpy as np

from dem_cases.scene import scene_from_mapping
from surfaceflow.infra.errors import InputError, check_positive_int, check_real
from surfaceflow.infra.timeseries import integrated_autocorrelation_time

from ..particles.store import ParticleStore
from ..records import ProfilesMeta
from . import binning, order
from .kernels import DEFAULT_KERNEL, DEFAULT_WIDTH, Kernel, accumulate, centre_weights, interpolate
from .observables import measure

#: Per-frame sums accumulated on the grid (the primitives every field is derived from).
PASS1 = ("mass", "momentum_x", "momentum_y", "momentum_z")
PASS2 = ("kinetic_xx", "kinetic_yy", "kinetic_zz", "kinetic_xy",
         "contact_xx", "contact_yy", "contact_zz", "contact_xy")
#: Per-frame sums of the y-flux of fluctuation energy: kinetic (every run) and collisional (runs with contacts).
FLUX = ("kinetic_flux", "contact_flux")
WALL = ("wall_normal", "wall_shear", "slip_mass", "slip_momentum")
#: Per-frame sums of the particles touching a sidewall, by the kernel's point weights: the wall contacts'
#: zz stress Σ F_z (z_i − z_wall), the walls' y-force, and the mass and momentum of the contact points.
WALL_CONTACT = ("wall_contact_zz", "wall_force_y", "contact_slip_mass", "contact_slip_momentum")
#: Per-frame sums on the y–z grid (kernel points in y × cells of ``MAP_CELL`` d in z), by particle centre.
MAP = ("map_mass", "map_momentum_x", "map_momentum_y", "map_momentum_z", "map_kinetic")
#: width of the cross-channel cells of the y–z maps, d (the channel is cut into round(W / MAP_CELL) cells)
MAP_CELL = 1.0
#: Frames coarse-grained together: the per-call overhead of numpy is shared by a batch, whose
#: arrays (BATCH × N particles) stay small.
BATCH = 4
#: Particle elements every pass reads.
BASE_ELEMENTS = ["position", "radius", "velocity"]




def spanwise_covariance(maps: dict) -> dict:
    """The mass-weighted covariance across z of the cell velocities of the y–z maps.

    Σ_z M_z (u_a,z − ū_a)(u_b,z − ū_b) / Σ_z M_z with ū the row's mean; what the spanwise variation of the mean
    velocity (the wall slip makes u depend on z) adds to velocity fluctuations taken about u(y).

    Parameters
    ----------
    maps : dict
        The y–z map sums (``map_mass``, ``map_momentum_<c>``), (..., n, cells).

    Returns
    -------
    dict of str to numpy.ndarray
        ab (``xx``, ``yy``, ``zz``, ``xy``) → (..., n); 0 where the row has no mass.
    """
    m = maps["map_mass"]
    total = m.sum(axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        u = {c: np.where(m > 0, maps[f"map_momentum_{c}"] / m, 0.0) for c in "xyz"}
        mean = {c: np.where(total > 0, maps[f"map_momentum_{c}"].sum(axis=-1) / total, 0.0) for c in "xyz"}
        return {a + b: np.where(total > 0, np.sum(m * (u[a] - mean[a][..., None]) * (u[b] - mean[b][..., None]),
                                                  axis=-1) / total, 0.0)
                for a, b in ("xx", "yy", "zz", "xy")}


def map_fields(maps: dict) -> dict:
    """u and T on the y–z grid from (averaged) map sums.

    u = momentum / mass, T = (Σ V|v|² / M − |u|²)/3, about the time-mean u(y, z) when the sums are time averages.

    Parameters
    ----------
    maps : dict
        The map sums (``map_mass``, ``map_momentum_<c>``, ``map_kinetic``).

    Returns
    -------
    dict of str to numpy.ndarray
        ``velocity_x``, ``granular_temperature`` (NaN where no particle was) and ``mass``.
    """
    m = maps["map_mass"]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = {c: np.where(m > 0, maps[f"map_momentum_{c}"] / m, np.nan) for c in "xyz"}
        T = np.where(m > 0, (maps["map_kinetic"] / m - (u["x"] ** 2 + u["y"] ** 2 + u["z"] ** 2)) / 3.0, np.nan)
    return {"velocity_x": u["x"], "granular_temperature": T, "mass": m}


def derive_fields(s: dict, area: float, length: float) -> dict:
    """Fields from (time- or block-) averaged primitive sums, arrays over the grid.

    With the y–z map sums (``MAP``) in ``s``, the kinetic sums are taken about the local mean velocity u(y, z): the
    parallel-axis identity Σ m|v − u(y)|² = Σ m|v − u(y, z)|² + Σ_z M_z |u(y, z) − u(y)|² removes the spanwise
    variation of u from T and the kinetic stress.

    Parameters
    ----------
    s : dict
        The averaged sums.
    area : float
        The cross-section the sums are normalised by (the volume fraction is mass / area).
    length : float
        The box's length L; the wall stresses are the wall sums / (2 L).

    Returns
    -------
    dict of str to numpy.ndarray
        The fields; NaN where there is no mass.
    """
    if "map_mass" in s:
        cov = spanwise_covariance(s)
        s = {**s, **{f"kinetic_{ab}": s[f"kinetic_{ab}"] - s["mass"] * cov[ab] for ab in cov}}
    with np.errstate(divide="ignore", invalid="ignore"):
        mass = s["mass"]
        out = {"volume_fraction": mass / area}
        for c in "xyz":
            out[f"velocity_{c}"] = np.where(mass > 0, s[f"momentum_{c}"] / mass, np.nan)
        out["granular_temperature"] = np.where(
            mass > 0, (s["kinetic_xx"] + s["kinetic_yy"] + s["kinetic_zz"]) / (3.0 * mass), np.nan)
        for ab in ("xx", "yy", "zz", "xy"):
            k, c = s[f"kinetic_{ab}"] / area, s[f"contact_{ab}"] / area
            out[f"kinetic_stress_{ab}"], out[f"contact_stress_{ab}"], out[f"stress_{ab}"] = k, c, k + c
        out["pressure"] = (out["stress_xx"] + out["stress_yy"] + out["stress_zz"]) / 3.0
        out["shear_stress"] = -out["stress_xy"]
        out["stress_ratio"] = np.where(out["stress_yy"] > 0, out["shear_stress"] / out["stress_yy"], np.nan)
        if "wall_normal" in s:
            out["wall_normal_stress"] = s["wall_normal"] / (2.0 * length)
            out["wall_shear_stress"] = s["wall_shear"] / (2.0 * length)
            out["wall_friction"] = np.where(s["wall_normal"] > 0, s["wall_shear"] / s["wall_normal"], np.nan)
            out["wall_slip_velocity"] = np.where(s["slip_mass"] > 0, s["slip_momentum"] / s["slip_mass"], np.nan)
            out["wall_contact_slip_velocity"] = np.where(s["contact_slip_mass"] > 0,
                                                         s["contact_slip_momentum"] / s["contact_slip_mass"], np.nan)
            out["wall_shear_stress_y"] = s["wall_force_y"] / (2.0 * length)
            out["wall_contact_stress_zz"] = s["wall_contact_zz"] / area
            out["stress_zz_with_walls"] = out["stress_zz"] + out["wall_contact_stress_zz"]
        if "kinetic_flux" in s:
            out["kinetic_energy_flux"] = s["kinetic_flux"] / area
        if "contact_flux" in s:
            out["contact_energy_flux"] = s["contact_flux"] / area
            out["energy_flux"] = out["kinetic_energy_flux"] + out["contact_energy_flux"]
    if "layer_y_power" in s:
        out.update(order.order_fields(s))
    return out


@dataclass
class CoarseGrainResults:
    """y (n,); fields and stderr: name → (n,); blocks: name → (n_blocks, n), the field of each
    block (for the errors of anything derived from the profiles); meta: how they were averaged and
    from what (:class:`analysis.records.ProfilesMeta`); series: the DEM's numbers as time series over
    the window, name → (G,) with "time" (:func:`observable_series`); maps: the y–z maps of u and T
    (:func:`map_fields`), (n, cells) each, with "z" (cells,), the cell centres."""

    y: np.ndarray
    fields: dict
    stderr: dict
    blocks: dict
    meta: ProfilesMeta
    series: dict
    maps: dict


def total_kinetic_energy(radius, velocity) -> np.ndarray:
    """Σ_i ½ V_i |v_i|² per frame (ρ_p = 1, so the mass is the volume).

    Parameters
    ----------
    radius : numpy.ndarray, shape (F, N)
    velocity : numpy.ndarray, shape (F, N, 3)

    Returns
    -------
    numpy.ndarray, shape (F,)
    """
    return 0.5 * np.sum((4.0 * np.pi / 3.0) * radius ** 3 * np.sum(velocity * velocity, axis=-1), axis=-1)


#: A series of observables keeps at least this many points when snapshots are grouped.
MIN_SERIES_POINTS = 20


def observable_series(y, sums: dict, kinetic_energy, time, area: float, length: float, tan_theta: float,
                      W: float) -> tuple[dict, int]:
    """The DEM numbers of :func:`analysis.profiles.observables.measure` as time series.

    Each point is the number of the profiles of m consecutive snapshots (their primitive sums averaged, as the time
    average is); m is the smallest power of two for which every number defined for the whole window is defined at
    every point (the bed of a single snapshot can be undefined), with at least ``MIN_SERIES_POINTS`` points.

    Parameters
    ----------
    y : numpy.ndarray, shape (n,)
        The grid.
    sums : dict
        Primitive sums per snapshot, (F, n).
    kinetic_energy : numpy.ndarray, shape (F,)
        Σ ½ m v².
    time : numpy.ndarray, shape (F,)
    area, length : float
        As for :func:`derive_fields`.
    tan_theta : float
    W : float
        Sidewall gap.

    Returns
    -------
    series : dict of str to numpy.ndarray
        name → (G,); ``time`` and ``kinetic_energy`` are series too; undefined values are NaN.
    m : int
        Snapshots per point.
    """
    frames = time.size
    whole = measure(y, derive_fields({k: v.mean(axis=0) for k, v in sums.items()}, area, length), tan_theta, W)
    wanted = [k for k, v in whole.items() if v is not None]
    m = 1
    while True:
        g = frames // m
        grouped = derive_fields({k: v[:g * m].reshape(g, m, *v.shape[1:]).mean(axis=1) for k, v in sums.items()},
                                area, length)
        rows = [measure(y, {k: f[i] for k, f in grouped.items()}, tan_theta, W) for i in range(g)]
        complete = all(r.get(k) is not None for r in rows for k in wanted)
        if complete or frames // (2 * m) < MIN_SERIES_POINTS:
            break
        m *= 2
    out = {k: np.array([np.nan if r.get(k) is None else r[k] for r in rows], dtype=float) for k in whole}
    out["time"] = time[:g * m].reshape(g, m).mean(axis=1)
    out["kinetic_energy"] = kinetic_energy[:g * m].reshape(g, m).mean(axis=1)
    return out, m


def check_settings(kernel: str, width: float | None, t_start: float | None) -> float:
    """Refuse a kernel, width or t_start that coarse-graining would refuse, before any work is done.

    Parameters
    ----------
    kernel : str
    width : float or None
        The kernel's default when None.
    t_start : float or None

    Returns
    -------
    float
        The width.

    Raises
    ------
    InputError
        For an unknown kernel.
    InvalidParameter
        For a width outside (0, 50] or a negative or non-finite t_start.
    """
    width = DEFAULT_WIDTH.get(kernel, 0.5) if width is None else width
    Kernel(kernel, width, 0.0, 1.0)
    if t_start is not None:
        check_real("t_start", t_start, 0.0, None, low_open=False)
    return width


def _partner_velocities(ids, fluctuation, contacts) -> dict:
    """'v_i', 'v_j' (M, 3): the fluctuation velocities (F, N, 3) of each contact's particles, found by
    their ids in their frame (ids (F, N), ascending in every frame, as the store keeps them)."""
    frame = contacts["frame"]
    out = {}
    for side in ("i", "j"):
        wanted = contacts[f"id_{side}"]
        k = np.empty(wanted.size, dtype=np.int64)
        for f in np.unique(frame):
            rows = frame == f
            k[rows] = np.searchsorted(ids[f], wanted[rows])
        out[f"v_{side}"] = fluctuation[frame, k]
    return out


class CoarseGrainer:
    """Profiles against y from a :class:`ParticleStore` (MDAnalysis style: configure, ``run()``,
    then ``results``).

    kernel : 'heaviside' | 'gauss' | 'lucy' (default ``DEFAULT_KERNEL``, lucy); width : the kernel's width in d (see
    :mod:`analysis.profiles.kernels`), default 0.5 (heaviside: bins of 1 d; gauss: σ), 1.0 (lucy: half-support);
    t_start : first time averaged, in (d/g)^½ of the flow stage (default: when the run became steady,
    or 0 if it never did); block_snapshots : frames per block (default ⌈2τ/Δt⌉; 1 gives each
    snapshot's own fields in ``results.blocks``, the time series the averaging-time study needs —
    their std/√blocks then underestimates the error of correlated frames); order : measure the local order
    (:mod:`analysis.profiles.order`, default True; a study that coarse-grains one store many times for
    other fields leaves it out).
    """

    def __init__(self, store: ParticleStore, kernel: str = DEFAULT_KERNEL, width: float | None = None,
                 t_start: float | None = None, block_snapshots: int | None = None, order: bool = True):
        self.store = store
        self.order = bool(order)
        self.units = store.units
        self.kernel_name = kernel
        self.width = check_settings(kernel, width, t_start)
        self.t_start = float(store.run.steady_since or 0.0) if t_start is None else float(t_start)
        self.block_snapshots = None if block_snapshots is None else check_positive_int("block_snapshots", block_snapshots)
        self.results: CoarseGrainResults | None = None

    # -- the work on a batch of frames ----------------------------------------------------------
    def _frames(self, start: int, stop: int, elements):
        d = self.units
        raw = self.store.frames(start, stop, elements)
        frames = {"edges": d.from_si("length", raw["edges"])}
        for name, quantity in (("position", "length"), ("radius", "length"), ("velocity", "velocity"),
                               ("wall_force_lo", "force"), ("wall_force_hi", "force")):
            if name in raw:
                frames[name] = d.from_si(quantity, raw[name])
        if "angular_velocity" in raw:  # s⁻¹ → (g/d)^½
            frames["angular_velocity"] = raw["angular_velocity"] * d.scale("time")
        if "id" in raw:
            frames["id"] = raw["id"]
        return frames

    @staticmethod
    def accumulate_first_pass(kernel: Kernel, position, radius, velocity) -> dict:
        """Mass and momentum sums on the grid for F frames of N particles.

        Parameters
        ----------
        kernel : Kernel
        position : numpy.ndarray, shape (F, N, 3)
        radius : numpy.ndarray, shape (F, N)
        velocity : numpy.ndarray, shape (F, N, 3)

        Returns
        -------
        dict of str to numpy.ndarray
            ``PASS1`` sums, (F, n_points) each.
        """
        n = kernel.y.size
        if kernel.name == "heaviside":
            sums = np.zeros((4, radius.shape[0], n))
            binning.first_pass(position, radius, velocity, kernel.y[0] - 0.5 * kernel.spacing,
                               kernel.spacing, binning.weight_buffer(radius, kernel.spacing), sums)
            return dict(zip(PASS1, sums))
        index, weight = kernel.volume_weights(position[..., 1], radius)
        values = np.concatenate([np.ones((1,) + radius.shape), np.moveaxis(velocity, -1, 0)])
        sums = accumulate(index, weight, values, n)
        return dict(zip(PASS1, sums))

    @staticmethod
    def point_weights(kernel: Kernel, y):
        """The (index, weight) of point quantities at heights y: :func:`kernels.centre_weights`.

        Parameters
        ----------
        kernel : Kernel
        y : numpy.ndarray, shape (..., N)

        Returns
        -------
        index, weight : numpy.ndarray
        """
        return centre_weights(kernel, y)

    @staticmethod
    def accumulate_wall_contacts(kernel: Kernel, position, radius, velocity, angular_velocity, lo, hi,
                                 width_z: float) -> dict:
        """Sums of ``WALL_CONTACT``, (F, n_points) each.

        Σ F_z (z_i − z_wall) of the particle–wall contacts (their branch from the particle centre to the wall,
        compressive positive), Σ F_y of the walls on the particles, and the mass and x-momentum of the contact points of
        the particles touching a wall, v_x − R ω_y at z = 0 and v_x + R ω_y at z = W.

        Parameters
        ----------
        kernel : Kernel
        position, velocity, angular_velocity : numpy.ndarray, shape (F, N, 3)
        radius : numpy.ndarray, shape (F, N)
        lo, hi : numpy.ndarray, shape (F, N, 3)
            The forces of the z = 0 and z = W walls on the particles.
        width_z : float
            W.

        Returns
        -------
        dict of str to numpy.ndarray
        """
        index, weight = CoarseGrainer.point_weights(kernel, position[..., 1])
        z = position[..., 2]
        on_lo = np.abs(lo).sum(axis=-1) > 0
        on_hi = np.abs(hi).sum(axis=-1) > 0
        mass = (4.0 * np.pi / 3.0) * radius ** 3
        contact_u = np.where(on_lo, velocity[..., 0] - radius * angular_velocity[..., 1], 0.0) + np.where(
            on_hi, velocity[..., 0] + radius * angular_velocity[..., 1], 0.0)
        touching = (on_lo | on_hi).astype(float)
        values = np.stack([lo[..., 2] * z + hi[..., 2] * (z - width_z), lo[..., 1] + hi[..., 1],
                           touching * mass, mass * contact_u])
        return dict(zip(WALL_CONTACT, accumulate(index, weight, values, kernel.y.size)))

    @staticmethod
    def accumulate_map(kernel: Kernel, position, radius, velocity, width_z: float, cells: int) -> dict:
        """Mass, momentum and Σ V|v|² on the y–z grid.

        The kernel's point weights in y (the bin of the centre for heaviside), cells of width_z / cells in z.

        Parameters
        ----------
        kernel : Kernel
        position, velocity : numpy.ndarray, shape (F, N, 3)
        radius : numpy.ndarray, shape (F, N)
        width_z : float
        cells : int

        Returns
        -------
        dict of str to numpy.ndarray
            ``MAP`` sums, (F, n_points, cells) each.
        """
        n = kernel.y.size
        index, weight = CoarseGrainer.point_weights(kernel, position[..., 1])
        cell = np.clip((position[..., 2] / width_z * cells).astype(np.int64), 0, cells - 1)
        flat = index * cells + cell[..., None]
        volume = (4.0 * np.pi / 3.0) * radius ** 3
        values = np.stack([volume, volume * velocity[..., 0], volume * velocity[..., 1], volume * velocity[..., 2],
                           volume * np.sum(velocity * velocity, axis=-1)])
        sums = accumulate(flat, weight, values, n * cells)
        return dict(zip(MAP, sums.reshape(len(MAP), radius.shape[0], n, cells)))

    @staticmethod
    def accumulate_second_pass(kernel: Kernel, position, radius, velocity, mean_velocity,
                               contacts=None, walls=None, fluctuation=None) -> dict:
        """Kinetic, contact (and wall) sums, (F, n_points) each, for F frames.

        Parameters
        ----------
        kernel : Kernel
        position, velocity : numpy.ndarray, shape (F, N, 3)
        radius : numpy.ndarray, shape (F, N)
        mean_velocity : numpy.ndarray, shape (n_points, 3)
            The time-averaged u on the grid.
        contacts : dict, optional
            Rows of all F frames: 'frame' (M,), 'y_i', 'y_j' (M,), 'branch' and 'force' (M, 3).
        walls : tuple of numpy.ndarray, optional
            The forces (F, N, 3) of the z = 0 and z = W walls on the particles.
        fluctuation : numpy.ndarray, shape (F, N, 3), optional
            v − u(y_i), when the caller has it already (used by the smooth kernels; the compiled heaviside loop
            interpolates u itself).

        Returns
        -------
        dict of str to numpy.ndarray
        """
        n, F = kernel.y.size, radius.shape[0]
        y = position[..., 1]
        out = CoarseGrainer._contact_sums(kernel, contacts, F)
        if kernel.name == "heaviside":
            sums = np.zeros((8, F, n))
            lo, hi = walls if walls is not None else (binning.empty_walls(position.shape),) * 2
            binning.second_pass(position, radius, velocity, mean_velocity, kernel.y[0] - 0.5 * kernel.spacing,
                                kernel.spacing, lo, hi, walls is not None,
                                binning.weight_buffer(radius, kernel.spacing), sums)
            out.update(zip(PASS2[:4], sums[:4]))
            if walls is not None:
                out.update(zip(WALL, sums[[6, 7, 4, 5]]))
            return out
        index, weight = kernel.volume_weights(y, radius)
        v = velocity - interpolate(kernel, mean_velocity, y) if fluctuation is None else fluctuation
        volume_weighted = [v[..., 0] * v[..., 0], v[..., 1] * v[..., 1], v[..., 2] * v[..., 2], v[..., 0] * v[..., 1]]
        names = list(PASS2[:4])
        if walls is not None:
            lo, hi = walls
            touching = ((np.abs(lo).sum(axis=-1) + np.abs(hi).sum(axis=-1)) > 0).astype(float)
            volume_weighted += [touching, touching * velocity[..., 0]]
            names += list(WALL[2:])
        out.update(zip(names, accumulate(index, weight, np.stack(volume_weighted), n)))
        if walls is not None:
            pindex, pweight = kernel.point_weights(y)
            out.update(zip(WALL[:2], accumulate(pindex, pweight, np.stack(
                [np.abs(lo[..., 2]) + np.abs(hi[..., 2]), -(lo[..., 0] + hi[..., 0])]), n)))
        return out

    @staticmethod
    def accumulate_kinetic_flux(kernel: Kernel, position, radius, fluctuation) -> dict:
        """The kinetic flux Σ_i V_i φ_ik ½|v'_i|² v'_y,i by the particle centres.

        Parameters
        ----------
        kernel : Kernel
        position : numpy.ndarray, shape (F, N, 3)
        radius : numpy.ndarray, shape (F, N)
        fluctuation : numpy.ndarray, shape (F, N, 3)
            v − u(y_i).

        Returns
        -------
        dict
            ``{'kinetic_flux': (F, n_points)}``.
        """
        index, weight = CoarseGrainer.point_weights(kernel, position[..., 1])
        volume = (4.0 * np.pi / 3.0) * radius ** 3
        kinetic = 0.5 * volume * np.sum(fluctuation * fluctuation, axis=-1) * fluctuation[..., 1]
        return {"kinetic_flux": accumulate(index, weight, kinetic[None], kernel.y.size)[0]}

    @staticmethod
    def _contact_sums(kernel: Kernel, contacts, n_frames: int) -> dict:
        """Σ_c f_a r_b ℓ_ck for ab = xx, yy, zz, xy, (F, n_points) each (zeros without contacts), and when
        the rows carry their particles' fluctuation velocities 'v_i', 'v_j' (M, 3) the collisional energy
        flux 'contact_flux' Σ_c ½ f·(v'_i + v'_j) r_y ℓ_ck on the same line weights."""
        n = kernel.y.size
        names = PASS2[4:] + (("contact_flux",) if contacts is not None and "v_i" in contacts else ())
        if contacts is None or not len(contacts["frame"]):
            return {name: np.zeros((n_frames, n)) for name in names}
        cindex, cweight = kernel.line_weights(contacts["y_i"], contacts["y_j"])
        f, r = contacts["force"], contacts["branch"]
        rows = [f[:, 0] * r[:, 0], f[:, 1] * r[:, 1], f[:, 2] * r[:, 2], f[:, 0] * r[:, 1]]
        if "v_i" in contacts:
            rows.append(0.5 * np.sum(f * (contacts["v_i"] + contacts["v_j"]), axis=-1) * r[:, 1])
        return dict(zip(names, accumulate(cindex, cweight, np.stack(rows), n, contacts["frame"], n_frames)))

    def _contacts(self, start: int, stop: int, length: float, width: float, z_periodic: bool):
        """The contacts of frames start..stop−1 as rows with their frame (0-based in the batch)."""
        if not self.store.has_contacts:
            return None
        rows = [self.store.contacts(k) for k in range(start, stop)]
        raw = {name: np.concatenate([r[name] for r in rows]) for name in rows[0]}
        frame = np.repeat(np.arange(stop - start), [len(r["id_i"]) for r in rows])
        # each pair once per frame, even if a dump lists a pair from both of its processors
        key = (frame * (1 << 40) + np.minimum(raw["id_i"], raw["id_j"]) * (1 << 20)
               + np.maximum(raw["id_i"], raw["id_j"]))
        _, once = np.unique(key, return_index=True)
        if once.size != key.size:
            keep = np.sort(once)
            raw, frame = {name: v[keep] for name, v in raw.items()}, frame[keep]
        d = self.units
        pi, pj = d.from_si("length", raw["position_i"]), d.from_si("length", raw["position_j"])
        branch = pi - pj
        # minimum image along the periodic directions (x always, z without walls)
        branch[:, 0] -= length * np.round(branch[:, 0] / length)
        if z_periodic:
            branch[:, 2] -= width * np.round(branch[:, 2] / width)
        return {"frame": frame, "branch": branch, "force": d.from_si("force", raw["force"]),
                "y_i": pi[:, 1], "y_j": pj[:, 1], "id_i": raw["id_i"], "id_j": raw["id_j"]}

    # -- the run: prepare, one pass per batch (twice), conclude --------------------------------------
    def _batches(self, frames: np.ndarray):
        """Consecutive runs of at most BATCH frames (the selected frames are consecutive)."""
        for start in range(int(frames[0]), int(frames[-1]) + 1, BATCH):
            yield start, min(start + BATCH, int(frames[-1]) + 1)

    def run(self) -> "CoarseGrainer":
        """Coarse-grain: prepare, first pass, second pass, conclude.

        Prepare (frames, box, kernel), the first pass over the batches (mass and momentum), the second (fluctuations,
        contacts, walls, about the mean velocity of the first), conclude (block length, fields, standard errors).

        Returns
        -------
        CoarseGrainer
            ``self``; ``self.results`` holds the outcome.
        """
        self._prepare()
        first = self._first_pass()
        second = self._second_pass(self._mean_velocity(first))
        self.results = self._conclude({**first, **second})
        return self

    def _prepare(self) -> None:
        store = self.store
        self._time = self.units.from_si("time", store.time)
        self._selected = np.flatnonzero(self._time >= self.t_start - 1e-9)
        if self._selected.size < 2:
            raise InputError(f"t_start={self.t_start:g}: {self._selected.size} snapshot(s) from there on; need >= 2 "
                             f"(snapshots span t = {self._time[0]:g} .. {self._time[-1]:g} (d/g)^1/2)", field="t_start")
        edges = self.units.from_si("length", store.particles["box/edges/value"][()])
        self._length, self._width_z = float(edges[0, 0]), float(edges[0, 2])
        self._area = self._length * self._width_z
        self._kernel = Kernel(self.kernel_name, self.width, 0.0, float(edges[:, 1].max()) + 1.0)
        self._has_walls = "wall_force_lo" in store.elements
        self._z_periodic = store.run.sidewalls == "none"
        self._map_cells = max(1, int(round(self._width_z / MAP_CELL)))

    def _first_pass(self) -> dict:
        """Mass and momentum sums per frame, (frames, n); the grid is then cut a support above the
        highest particle (the box is at least as tall as the insertion region)."""
        first = {name: [] for name in PASS1 + MAP}
        kinetic = []
        for start, stop in self._batches(self._selected):
            fr = self._frames(start, stop, BASE_ELEMENTS)
            for name, v in self.accumulate_first_pass(self._kernel, fr["position"], fr["radius"], fr["velocity"]).items():
                first[name].append(v)
            kinetic.append(total_kinetic_energy(fr["radius"], fr["velocity"]))
            for name, v in self.accumulate_map(self._kernel, fr["position"], fr["radius"], fr["velocity"],
                                               self._width_z, self._map_cells).items():
                first[name].append(v)
        first = {name: np.concatenate(v) for name, v in first.items()}
        self._kinetic_energy = np.concatenate(kinetic)
        occupied = np.flatnonzero(first["mass"].max(axis=0) > 0)
        top = float(self._kernel.y[occupied[-1]]) + self._kernel.support + 0.5
        trimmed = Kernel(self.kernel_name, self.width, 0.0, top)
        if trimmed.y.size < self._kernel.y.size:  # the same points, fewer of them
            self._kernel = trimmed
            first = {name: v[:, :trimmed.y.size] for name, v in first.items()}
        return first

    @staticmethod
    def _mean_velocity(first: dict) -> np.ndarray:
        """The time-averaged u on the grid, (n, 3); 0 where no particle ever was."""
        mean_mass = first["mass"].mean(axis=0)
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.stack([np.where(mean_mass > 0, first[f"momentum_{c}"].mean(axis=0) / mean_mass, 0.0)
                             for c in "xyz"], axis=1)

    def _second_pass(self, mean_velocity: np.ndarray) -> dict:
        """Kinetic, contact and wall sums per frame, (frames, n), about ``mean_velocity``."""
        has_contacts = self.store.has_contacts
        names = (PASS2 + FLUX[:1 + has_contacts] + (WALL + WALL_CONTACT if self._has_walls else ())
                 + ((order.ORDER + (order.WALL_ORDER if not self._z_periodic else ())) if self.order else ()))
        walls = ["wall_force_lo", "wall_force_hi"] if self._has_walls else []
        # a user run may have wall forces without ω: the contact points' slip is then not measured (NaN)
        spin = self._has_walls and "angular_velocity" in self.store.elements
        second = {name: [] for name in names}
        for start, stop in self._batches(self._selected):
            fr = self._frames(start, stop, BASE_ELEMENTS + walls + (["angular_velocity"] if spin else [])
                              + (["id"] if has_contacts else []))
            contacts = self._contacts(start, stop, self._length, self._width_z, self._z_periodic)
            fluctuation = fr["velocity"] - interpolate(self._kernel, mean_velocity, fr["position"][..., 1])
            if contacts is not None:
                contacts.update(_partner_velocities(fr["id"], fluctuation, contacts))
            sums = self.accumulate_second_pass(
                self._kernel, fr["position"], fr["radius"], fr["velocity"], mean_velocity, contacts=contacts,
                walls=(fr["wall_force_lo"], fr["wall_force_hi"]) if self._has_walls else None, fluctuation=fluctuation)
            sums.update(self.accumulate_kinetic_flux(self._kernel, fr["position"], fr["radius"], fluctuation))
            if self.order:
                sums.update(order.accumulate_order(self._kernel, fr["position"], fr["radius"], self._length,
                                                   None if self._z_periodic else self._width_z))
            if self._has_walls:
                sums.update(self.accumulate_wall_contacts(self._kernel, fr["position"], fr["radius"], fr["velocity"],
                                                          fr["angular_velocity"] if spin else
                                                          np.full_like(fr["velocity"], np.nan), fr["wall_force_lo"],
                                                          fr["wall_force_hi"], self._width_z))
            for name in names:
                second[name].append(sums[name])
        return {name: np.concatenate(v) for name, v in second.items()}

    def _conclude(self, series: dict) -> CoarseGrainResults:
        """Block length from the correlation time, fields of the whole average and of each block."""
        frames, time = self._selected, self._time
        dt = float(np.median(np.diff(time[frames])))
        tau_frames = max(integrated_autocorrelation_time(series["momentum_x"].sum(axis=1)),
                         integrated_autocorrelation_time((series["kinetic_xx"] + series["kinetic_yy"]
                                                          + series["kinetic_zz"]).sum(axis=1)))
        block = self.block_snapshots or max(1, math.ceil(2.0 * tau_frames))
        n_blocks = frames.size // block
        if n_blocks < 2:
            raise InputError(f"t_start={self.t_start:g}: {frames.size} snapshots make {n_blocks} block(s) of "
                             f"{block} (twice the correlation time {tau_frames * dt:.3g} (d/g)^1/2); need >= 2 "
                             "blocks: start earlier or run longer", field="t_start")
        area, length = self._area, self._length
        fields = derive_fields({name: v.mean(axis=0) for name, v in series.items()}, area, length)
        blocks = [derive_fields({name: v[i * block:(i + 1) * block].mean(axis=0) for name, v in series.items()},
                                area, length) for i in range(n_blocks)]
        per_block = {name: np.array([b[name] for b in blocks]) for name in fields}
        with np.errstate(invalid="ignore"):
            stderr = {name: np.std(v, axis=0, ddof=1) / math.sqrt(n_blocks) for name, v in per_block.items()}
        provenance = self.store.file["parameters/surfaceflow"].attrs
        scene = scene_from_mapping(tomllib.loads(str(provenance["scene_toml"])))
        observables, group = observable_series(self._kernel.y, series, self._kinetic_energy, time[frames], area, length,
                                               scene.tan_theta, scene["sidewalls.gap"])
        meta = ProfilesMeta(
            kernel=self.kernel_name, width=float(self.width), grid_spacing=float(self._kernel.spacing),
            t_start=float(time[frames[0]]), t_end=float(time[frames[-1]]), snapshots=int(frames.size),
            snapshots_in_blocks=int(n_blocks * block), block_snapshots=int(block), blocks=int(n_blocks),
            correlation_time=float(tau_frames * dt), snapshot_interval=dt, area=area, length=length,
            width_z=self._width_z, source=str(self.store.path), scene_hash=str(provenance["scene_hash"]),
            scene_toml=str(provenance["scene_toml"]), run_json=self.store.run.to_json(indent=None),
            series_snapshots=group)
        maps = map_fields({k: series[k].mean(axis=0) for k in MAP})
        maps["z"] = (np.arange(self._map_cells) + 0.5) * self._width_z / self._map_cells
        return CoarseGrainResults(self._kernel.y.copy(), fields, stderr, per_block, meta, observables, maps)
