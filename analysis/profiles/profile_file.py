"""The profile file ``profiles.h5``: coarse-grained profiles written for other tools and read back.

Layout (:func:`write_profiles`): every field dimensionless in the theory's units with CF attributes
(``units`` "1", a ``long_name`` naming the theory's unit) and its SI scale beside (``si_scale``,
``si_unit``), so that xarray (h5netcdf) opens every group with its dimension scales.
"""
from __future__ import annotations

import h5py
import numpy as np

from dem_cases.units import DemUnits
from surfaceflow.infra.errors import InputError
from surfaceflow.infra.files import atomic_path

from ..particles.store import ParticleStore
from ..records import ProfilesMeta
from . import order
from .coarse_grain import CoarseGrainResults

FIELD_UNITS = {  # field → quantity of its SI scale (DemUnits)
    "volume_fraction": None, "velocity_x": "velocity", "velocity_y": "velocity", "velocity_z": "velocity",
    "granular_temperature": "temperature", "kinetic_stress_xx": "stress", "kinetic_stress_yy": "stress",
    "kinetic_stress_zz": "stress", "kinetic_stress_xy": "stress", "contact_stress_xx": "stress",
    "contact_stress_yy": "stress", "contact_stress_zz": "stress", "contact_stress_xy": "stress",
    "stress_xx": "stress", "stress_yy": "stress", "stress_zz": "stress", "stress_xy": "stress",
    "pressure": "stress", "shear_stress": "stress", "stress_ratio": None,
    "wall_normal_stress": "stress", "wall_shear_stress": "stress", "wall_friction": None,
    "wall_slip_velocity": "velocity", "wall_contact_slip_velocity": "velocity", "wall_shear_stress_y": "stress",
    "wall_contact_stress_zz": "stress", "stress_zz_with_walls": "stress",
    "kinetic_energy_flux": "energy_flux", "contact_energy_flux": "energy_flux", "energy_flux": "energy_flux",
    **{name: None for name in order.FIELDS},
}

#: quantity of an SI scale → its unit in the theory's units (d, ρ_p, g)
THEORY_UNITS = {None: "1", "length": "d", "velocity": "(g d)^1/2", "temperature": "g d", "stress": "rho_p g d",
                "time": "(d/g)^1/2", "energy_flux": "rho_p (g d)^3/2"}
#: field → what it is (the long_name of its variable)
LONG_NAMES = {
    "volume_fraction": "solid volume fraction", "velocity_x": "downslope velocity", "velocity_y": "bed-normal velocity",
    "velocity_z": "cross-channel velocity", "granular_temperature": "granular temperature",
    **{f"{kind}stress_{ab}": f"{label}stress {ab} (compressive positive)" for kind, label in
       (("kinetic_", "kinetic "), ("contact_", "contact "), ("", "")) for ab in ("xx", "yy", "zz", "xy")},
    "pressure": "pressure (trace of the stress / 3)", "shear_stress": "shear stress s = -stress_xy",
    "stress_ratio": "stress ratio s / stress_yy", "wall_normal_stress": "sidewall normal stress",
    "wall_shear_stress": "sidewall shear stress", "wall_friction": "mobilised wall friction",
    "wall_slip_velocity": "mass-weighted centre velocity of the particles touching a wall",
    "wall_contact_slip_velocity": "sliding velocity of the wall contact points, v_x -+ R omega_y",
    "wall_shear_stress_y": "sidewall y-force on the particles per wall area (both walls averaged)",
    "wall_contact_stress_zz": "zz stress of the particle-wall contacts (branch from the centre to the wall)",
    "stress_zz_with_walls": "stress zz with the particle-wall contacts",
    "kinetic_energy_flux": "kinetic y-flux of fluctuation energy", "contact_energy_flux":
        "collisional y-flux of fluctuation energy", "energy_flux": "y-flux of fluctuation energy Q (positive upward)",
    **order.LONG_NAMES}


def _cf(quantity, long_name: str, units: DemUnits) -> dict:
    """CF attributes of a dimensionless variable (``units`` "1", what it is and in which unit of the
    theory) with the factor to SI beside (``si_scale``, ``si_unit``)."""
    return {"units": "1", "long_name": f"{long_name}, in {THEORY_UNITS[quantity]}",
            "si_scale": units.scale(quantity) if quantity else 1.0, "si_unit": SI_UNITS.get(quantity, "")}


def write_profiles(results: CoarseGrainResults, store: ParticleStore, path) -> None:
    """Write ``results`` to an HDF5 profile file atomically.

    Layout: ``/profiles`` (attributes: ``layout`` = "surfaceflow.profiles", ``layout_version`` and the
    fields of :class:`ProfilesMeta`), ``/profiles/y`` (n,) in d, an HDF5 dimension scale, and per field
    ``/profiles/<field>`` and ``/profiles/<field>_stderr`` (n,), dimensionless, with attributes
    ``si_scale`` (multiply to get SI) and ``si_unit``; ``/profiles/blocks/<field>`` (blocks, n);
    ``/profiles/series/<number>`` (G,) the DEM's numbers as time series against ``/profiles/series/time``
    (a dimension scale), each point ``series_snapshots`` snapshots; ``/profiles/yz/{velocity_x,
    granular_temperature}`` (n, cells) against ``/profiles/y`` and ``/profiles/yz/z``.

    Parameters
    ----------
    results : CoarseGrainResults
    store : ParticleStore
        Gives the units (``si_scale``, ``si_unit``).
    path : str or path-like
    """
    units = store.units
    with atomic_path(path) as tmp, h5py.File(tmp, "w") as h5:
        g = h5.create_group("profiles")
        g.attrs.update(results.meta.to_dict())
        y = g.create_dataset("y", data=results.y)
        y.attrs.update({**_cf("length", "height above the base", units), "axis": "Y"})
        y.make_scale("y")
        blocks = g.create_group("blocks")
        block = blocks.create_dataset("block", data=np.arange(results.meta.blocks))
        block.attrs.update({"units": "1", "long_name": "block of consecutive snapshots (time order)"})
        block.make_scale("block")
        for name, values in results.fields.items():
            quantity = FIELD_UNITS[name]
            for suffix, data, what in (("", values, LONG_NAMES[name]),
                                       ("_stderr", results.stderr[name], f"standard error of the {LONG_NAMES[name]}")):
                ds = g.create_dataset(name + suffix, data=data)
                ds.attrs.update(_cf(quantity, what, units))
                ds.dims[0].attach_scale(y)
            g[name].attrs["ancillary_variables"] = f"{name}_stderr"
            per_block = blocks.create_dataset(name, data=results.blocks[name])
            per_block.attrs.update(_cf(quantity, f"{LONG_NAMES[name]} of one block", units))
            per_block.dims[0].attach_scale(block)
            per_block.dims[1].attach_scale(y)
        yz = g.create_group("yz")
        z = yz.create_dataset("z", data=results.maps["z"])
        z.attrs.update({**_cf("length", "distance from the z = 0 sidewall (cell centre)", units), "axis": "Z"})
        z.make_scale("z")
        for name, quantity, what in (("velocity_x", "velocity", "downslope velocity u(y, z)"),
                                     ("granular_temperature", "temperature", "granular temperature about u(y, z)")):
            ds = yz.create_dataset(name, data=results.maps[name])
            ds.attrs.update(_cf(quantity, what, units))
            ds.dims[0].attach_scale(y)
            ds.dims[1].attach_scale(z)
        t = g.create_dataset("series/time", data=results.series["time"])
        t.attrs.update({**_cf("time", "flow time", units), "axis": "T"})
        t.make_scale("time")
        for name, values in results.series.items():
            if name != "time":
                ds = g.create_dataset(f"series/{name}", data=values)
                ds.attrs.update({"units": "1", "long_name": f"{name} (analysis.profiles.observables) of "
                                                            f"{results.meta.series_snapshots} snapshot(s)"})
                ds.dims[0].attach_scale(t)


def read_profiles(path) -> CoarseGrainResults:
    """Read a profile file written by :func:`write_profiles`.

    Parameters
    ----------
    path : str or path-like

    Returns
    -------
    CoarseGrainResults

    Raises
    ------
    InputError
        With one line, for a file that is not HDF5, not a profile file, of another layout or a newer version.
    """
    try:
        h5 = h5py.File(path, "r")
    except OSError as exc:
        raise InputError(f"{path}: not an HDF5 file ({' '.join(str(exc).split())[:80]})") from None
    with h5:
        if "profiles/y" not in h5:
            raise InputError(f"{path}: not a surfaceflow profile file (no /profiles/y)")
        g = h5["profiles"]
        meta = ProfilesMeta.from_attributes(g.attrs, f"{path}: /profiles")
        names = [k for k in g if k in FIELD_UNITS]
        return CoarseGrainResults(g["y"][()], {k: g[k][()] for k in names}, {k: g[k + "_stderr"][()] for k in names},
                                  {k: g["blocks"][k][()] for k in names}, meta,
                                  {k: g["series"][k][()] for k in g["series"]}, {k: g["yz"][k][()] for k in g["yz"]})


SI_UNITS = {"length": "m", "velocity": "m s-1", "stress": "Pa", "temperature": "m2 s-2", "time": "s",
            "energy_flux": "W m-2"}
