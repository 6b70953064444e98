"""Coarse-grained profiles against y from a particle store, with block-averaged standard errors.

All fields are dimensionless in the theory's units (d, ρ_p, g); the SI scale of each is stored as an
attribute. With the particle density ρ_p = 1, a particle's mass is its volume V_i.

Definitions (A = L·W is the area of the x–z cross-section, w_ik the kernel weights of
:mod:`analysis.kernels`, φ_ik their point form, ℓ_ck the line weight of contact c at point k):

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
* sidewalls (when the run wrote wall forces): ``wall_normal_stress`` σ_w = Σ_i |F^w_z| φ_ik / (2L) and
  ``wall_shear_stress`` τ_w = −Σ_i F^w_x φ_ik / (2L), both walls averaged, the force on the particles;
  ``wall_friction`` = τ_w/σ_w; ``wall_slip_velocity`` = the mass-weighted u of the particles touching a
  wall.

Time averages are ratios of averaged sums. Standard errors come from block averaging: the frames from
``t_start`` are cut into blocks of b consecutive frames, b = ⌈2 τ/Δt⌉ with τ the integrated
autocorrelation time of the total downslope momentum and of the total fluctuation energy (the larger),
and each field is computed per block; stderr = std(blocks)/√(blocks). Undefined ratios (no particle
at a point) are NaN.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from dem_cases.units import DemUnits
from surfaceflow.parameters import InputError, check_positive_int, check_real

from . import binning
from .kernels import DEFAULT_KERNEL, DEFAULT_WIDTH, Kernel, accumulate, interpolate
from .store import ParticleStore

#: Per-frame sums accumulated on the grid (the primitives every field is derived from).
PASS1 = ("mass", "momentum_x", "momentum_y", "momentum_z")
PASS2 = ("kinetic_xx", "kinetic_yy", "kinetic_zz", "kinetic_xy",
         "contact_xx", "contact_yy", "contact_zz", "contact_xy")
WALL = ("wall_normal", "wall_shear", "slip_mass", "slip_momentum")
#: Frames coarse-grained together: the per-call overhead of numpy is shared by a batch, whose
#: arrays (BATCH × N particles) stay small.
BATCH = 4

FIELD_UNITS = {  # field → quantity of its SI scale (DemUnits)
    "volume_fraction": None, "velocity_x": "velocity", "velocity_y": "velocity", "velocity_z": "velocity",
    "granular_temperature": "temperature", "kinetic_stress_xx": "stress", "kinetic_stress_yy": "stress",
    "kinetic_stress_zz": "stress", "kinetic_stress_xy": "stress", "contact_stress_xx": "stress",
    "contact_stress_yy": "stress", "contact_stress_zz": "stress", "contact_stress_xy": "stress",
    "stress_xx": "stress", "stress_yy": "stress", "stress_zz": "stress", "stress_xy": "stress",
    "pressure": "stress", "shear_stress": "stress", "stress_ratio": None,
    "wall_normal_stress": "stress", "wall_shear_stress": "stress", "wall_friction": None,
    "wall_slip_velocity": "velocity",
}


def integrated_autocorrelation_time(series: np.ndarray) -> float:
    """τ_int/Δt = 1/2 + Σ_{k≥1} ρ(k), summed up to the smallest window M ≥ 5 τ(M) (Sokal)."""
    x = np.asarray(series, dtype=float)
    x = x - x.mean()
    n = x.size
    var = float(np.dot(x, x)) / n
    if n < 4 or var == 0.0:
        return 0.5
    f = np.fft.rfft(x, 2 * n)
    acf = np.fft.irfft(f * np.conj(f))[:n] / (var * n * np.ones(n))
    tau = 0.5 + np.cumsum(acf[1:])
    for M in range(1, n - 1):
        if M >= 5.0 * tau[M - 1]:
            return float(max(tau[M - 1], 0.5))
    return float(max(tau[-1], 0.5))


def derive_fields(s: dict, area: float, length: float) -> dict:
    """Fields from (time- or block-) averaged primitive sums, arrays over the grid."""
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
    return out


@dataclass
class CoarseGrainResults:
    """y (n,); fields and stderr: name → (n,); blocks: name → (n_blocks, n), the field of each
    block (for the errors of anything derived from the profiles); attrs: the averaging metadata."""

    y: np.ndarray
    fields: dict
    stderr: dict
    blocks: dict
    attrs: dict = field(default_factory=dict)


class CoarseGrainer:
    """Profiles against y from a :class:`ParticleStore` (MDAnalysis style: configure, ``run()``,
    then ``results``).

    kernel : 'heaviside' | 'gauss' | 'lucy' (default ``DEFAULT_KERNEL``, lucy); width : the kernel's width in d (see
    :mod:`analysis.kernels`), default 0.5 (heaviside: bins of 1 d; gauss: σ), 1.0 (lucy: half-support);
    t_start : first time averaged, in (d/g)^½ of the flow stage (default: when the run became steady,
    or 0 if it never did); block_snapshots : frames per block (default ⌈2τ/Δt⌉; 1 gives each
    snapshot's own fields in ``results.blocks``, the time series the averaging-time study needs —
    their std/√blocks then underestimates the error of correlated frames).
    """

    def __init__(self, store: ParticleStore, kernel: str = DEFAULT_KERNEL, width: float | None = None,
                 t_start: float | None = None, block_snapshots: int | None = None):
        self.store = store
        self.units = DemUnits(store.diameter, store.density, store.gravity)
        self.kernel_name = kernel
        self.width = DEFAULT_WIDTH.get(kernel, 0.5) if width is None else width
        if t_start is None:
            steady = store.run.get("steady") or {}
            t_start = steady.get("since") or 0.0
        self.t_start = check_real("--t-start", t_start, 0.0, None, low_open=False)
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
        return frames

    @staticmethod
    def accumulate_first_pass(kernel: Kernel, position, radius, velocity) -> dict:
        """Mass and momentum sums on the grid, (F, n_points) each, for F frames of N particles:
        position and velocity (F, N, 3), radius (F, N)."""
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
    def accumulate_second_pass(kernel: Kernel, position, radius, velocity, mean_velocity,
                               contacts=None, walls=None) -> dict:
        """Kinetic, contact (and wall) sums, (F, n_points) each, for F frames.

        mean_velocity (n_points, 3): the time-averaged u on the grid; contacts: dict of rows of all
        F frames, 'frame' (M,), 'y_i', 'y_j' (M,), 'branch' and 'force' (M, 3); walls: the forces
        (F, N, 3) of the z = 0 and z = W walls on the particles."""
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
        v = velocity - interpolate(kernel, mean_velocity, y)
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
    def _contact_sums(kernel: Kernel, contacts, n_frames: int) -> dict:
        """Σ_c f_a r_b ℓ_ck for ab = xx, yy, zz, xy, (F, n_points) each (zeros without contacts)."""
        n = kernel.y.size
        if contacts is None or not len(contacts["frame"]):
            return {name: np.zeros((n_frames, n)) for name in PASS2[4:]}
        cindex, cweight = kernel.line_weights(contacts["y_i"], contacts["y_j"])
        f, r = contacts["force"], contacts["branch"]
        values = np.stack([f[:, 0] * r[:, 0], f[:, 1] * r[:, 1], f[:, 2] * r[:, 2], f[:, 0] * r[:, 1]])
        return dict(zip(PASS2[4:], accumulate(cindex, cweight, values, n, contacts["frame"], n_frames)))

    def _contacts(self, start: int, stop: int, length: float, width: float, z_periodic: bool):
        """The contacts of frames start..stop−1 as rows with their frame (0-based in the batch)."""
        if self.store.contacts(start) is None:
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
                "y_i": pi[:, 1], "y_j": pj[:, 1]}

    # -- the run ----------------------------------------------------------------------------------
    def _batches(self, frames: np.ndarray):
        """Consecutive runs of at most BATCH frames (the selected frames are consecutive)."""
        for start in range(int(frames[0]), int(frames[-1]) + 1, BATCH):
            yield start, min(start + BATCH, int(frames[-1]) + 1)

    def run(self) -> "CoarseGrainer":
        store = self.store
        time = self.units.from_si("time", store.time)
        frames = np.flatnonzero(time >= self.t_start - 1e-9)
        if frames.size < 2:
            raise InputError(f"--t-start={self.t_start:g}: {frames.size} snapshot(s) from there on; "
                             f"need >= 2 (snapshots span t = {time[0]:g} .. {time[-1]:g} (d/g)^1/2)")
        edges = self.units.from_si("length", store.particles["box/edges/value"][()])
        length, width = float(edges[0, 0]), float(edges[0, 2])
        area = length * width
        kernel = Kernel(self.kernel_name, self.width, 0.0, float(edges[:, 1].max()) + 1.0)
        has_walls = "wall_force_lo" in store.elements
        z_periodic = store.run["scene"]["sidewalls"]["kind"] == "none"
        base = ["position", "radius", "velocity"]

        first = {name: [] for name in PASS1}
        for start, stop in self._batches(frames):
            fr = self._frames(start, stop, base)
            for name, v in self.accumulate_first_pass(kernel, fr["position"], fr["radius"], fr["velocity"]).items():
                first[name].append(v)
        first = {name: np.concatenate(v) for name, v in first.items()}
        # the box is at least as tall as the insertion region: cut the grid above the highest particle
        occupied = np.flatnonzero(first["mass"].max(axis=0) > 0)
        trimmed = Kernel(self.kernel_name, self.width, 0.0, float(kernel.y[occupied[-1]]) + kernel.support + 0.5)
        if trimmed.y.size < kernel.y.size:  # the same points, fewer of them
            kernel = trimmed
            first = {name: v[:, :kernel.y.size] for name, v in first.items()}
        mean_mass = first["mass"].mean(axis=0)
        with np.errstate(divide="ignore", invalid="ignore"):
            mean_velocity = np.stack([np.where(mean_mass > 0, first[f"momentum_{c}"].mean(axis=0) / mean_mass, 0.0)
                                      for c in "xyz"], axis=1)

        names2 = PASS2 + (WALL if has_walls else ())
        second = {name: [] for name in names2}
        for start, stop in self._batches(frames):
            fr = self._frames(start, stop, base + (["wall_force_lo", "wall_force_hi"] if has_walls else []))
            sums = self.accumulate_second_pass(
                kernel, fr["position"], fr["radius"], fr["velocity"], mean_velocity,
                contacts=self._contacts(start, stop, length, width, z_periodic),
                walls=(fr["wall_force_lo"], fr["wall_force_hi"]) if has_walls else None)
            for name in names2:
                second[name].append(sums[name])
        series = {**first, **{name: np.concatenate(v) for name, v in second.items()}}

        dt = float(np.median(np.diff(time[frames])))
        tau_frames = max(integrated_autocorrelation_time(series["momentum_x"].sum(axis=1)),
                         integrated_autocorrelation_time((series["kinetic_xx"] + series["kinetic_yy"]
                                                          + series["kinetic_zz"]).sum(axis=1)))
        block = self.block_snapshots or max(1, math.ceil(2.0 * tau_frames))
        n_blocks = frames.size // block
        if n_blocks < 2:
            raise InputError(f"--t-start={self.t_start:g}: {frames.size} snapshots make {n_blocks} block(s) of "
                             f"{block} (twice the correlation time {tau_frames * dt:.3g} (d/g)^1/2); need >= 2 "
                             "blocks: start earlier or run longer")
        mean = {name: v.mean(axis=0) for name, v in series.items()}
        fields = derive_fields(mean, area, length)
        used = n_blocks * block
        blocks = [derive_fields({name: v[i * block:(i + 1) * block].mean(axis=0) for name, v in series.items()},
                                area, length) for i in range(n_blocks)]
        with np.errstate(invalid="ignore"):
            stderr = {name: np.std([b[name] for b in blocks], axis=0, ddof=1) / math.sqrt(n_blocks)
                      for name in fields}
        per_block = {name: np.array([b[name] for b in blocks]) for name in fields}
        self.results = CoarseGrainResults(kernel.y.copy(), fields, stderr, per_block, {
            "kernel": self.kernel_name, "width": self.width, "grid_spacing": kernel.spacing,
            "t_start": float(time[frames[0]]), "t_end": float(time[frames[-1]]), "snapshots": int(frames.size),
            "snapshots_in_blocks": int(used), "block_snapshots": int(block), "blocks": int(n_blocks),
            "correlation_time": float(tau_frames * dt), "snapshot_interval": dt,
            "area": area, "length": length, "width_z": width})
        return self


def write_profiles(results: CoarseGrainResults, store: ParticleStore, path) -> None:
    """Write ``results`` to an HDF5 profile file atomically.

    Layout: ``/profiles`` (attributes: layout_version, kernel, width, grid_spacing, t_start, t_end,
    snapshots, blocks, block_snapshots, correlation_time, snapshot_interval, area, source, scene_hash,
    scene_toml, run_json), ``/profiles/y`` (n,) in d, an HDF5 dimension scale, and per field
    ``/profiles/<field>`` and ``/profiles/<field>_stderr`` (n,), dimensionless, with attributes
    ``si_scale`` (multiply to get SI) and ``si_unit``.
    """
    import h5py
    from surfaceflow.atomic import atomic_path

    units = DemUnits(store.diameter, store.density, store.gravity)
    with atomic_path(path) as tmp, h5py.File(tmp, "w") as h5:
        g = h5.create_group("profiles")
        g.attrs.update({"layout_version": PROFILE_LAYOUT_VERSION, **results.attrs, "source": str(store.path),
                        "scene_hash": store.file["parameters/surfaceflow"].attrs["scene_hash"],
                        "scene_toml": store.file["parameters/surfaceflow"].attrs["scene_toml"],
                        "run_json": store.file["parameters/surfaceflow"].attrs["run_json"],
                        "units": "dimensionless: lengths in d, stresses in rho_p g d, velocities in (g d)^1/2"})
        y = g.create_dataset("y", data=results.y)
        y.attrs.update({"si_scale": units.scale("length"), "si_unit": "m"})
        y.make_scale("y")
        for name, values in results.fields.items():
            quantity = FIELD_UNITS[name]
            scale = units.scale(quantity) if quantity else 1.0
            unit = SI_UNITS[quantity] if quantity else ""
            for suffix, data in (("", values), ("_stderr", results.stderr[name])):
                ds = g.create_dataset(name + suffix, data=data)
                ds.attrs.update({"si_scale": scale, "si_unit": unit})
                ds.dims[0].attach_scale(y)
            g.create_dataset(f"blocks/{name}", data=results.blocks[name]).dims[1].attach_scale(y)


PROFILE_LAYOUT_VERSION = 1


def read_profiles(path) -> CoarseGrainResults:
    """Read a profile file written by :func:`write_profiles` (refuses other files and newer layouts)."""
    import h5py

    try:
        h5 = h5py.File(path, "r")
    except OSError as exc:
        raise InputError(f"{path}: not an HDF5 file ({' '.join(str(exc).split())[:80]})") from None
    with h5:
        if "profiles/y" not in h5:
            raise InputError(f"{path}: not a surfaceflow profile file (no /profiles/y)")
        g = h5["profiles"]
        version = int(g.attrs.get("layout_version", -1))
        if not 1 <= version <= PROFILE_LAYOUT_VERSION:
            raise InputError(f"{path}: layout_version={version}: this surfaceflow reads 1..{PROFILE_LAYOUT_VERSION}")
        names = [k for k in g if k in FIELD_UNITS]
        return CoarseGrainResults(g["y"][()], {k: g[k][()] for k in names}, {k: g[k + "_stderr"][()] for k in names},
                                  {k: g["blocks"][k][()] for k in names}, dict(g.attrs))
SI_UNITS = {"velocity": "m s-1", "stress": "Pa", "temperature": "m2 s-2"}
