"""The profile file opens in the field's tools: every group in xarray (h5netcdf engine) with its
coordinates, CF attributes and the standard error as an ancillary variable."""
import numpy as np
import pytest
import xarray as xr
from synthetic import write_run

from analysis.particles.store import ParticleStore, ingest_run
from analysis.profiles.coarse_grain import CoarseGrainer
from analysis.profiles.profile_file import write_profiles


@pytest.fixture(scope="module")
def profile_file(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("files")
    rng = np.random.default_rng(3)
    frames = []
    for _ in range(24):
        pos = rng.uniform([0, 0.5, 0.5], [4, 6, 3.5], (60, 3))
        wall = np.zeros((60, 3))
        frames.append({"position": pos, "velocity": np.column_stack([pos[:, 1], rng.normal(size=(60, 2))]),
                       "wall_lo": wall, "wall_hi": wall})
    run = write_run(tmp / "run", frames, (4, 8, 4))
    ingest_run(run, tmp / "p.h5")
    with ParticleStore(tmp / "p.h5") as store:
        results = CoarseGrainer(store, "heaviside", 0.5, block_snapshots=4).run().results
        write_profiles(results, store, tmp / "profiles.h5")
    return tmp / "profiles.h5", results


def test_the_averages_open_with_y_as_coordinate_and_cf_attributes(profile_file):
    path, results = profile_file
    ds = xr.open_dataset(path, engine="h5netcdf", group="profiles")
    assert "y" in ds.coords and ds["velocity_x"].dims == ("y",)
    np.testing.assert_allclose(ds["velocity_x"].values, results.fields["velocity_x"], equal_nan=True)
    v = ds["velocity_x"].attrs
    assert v["units"] == "1" and "(g d)^1/2" in v["long_name"] and v["si_unit"] == "m s-1"
    assert v["ancillary_variables"] == "velocity_x_stderr" and "velocity_x_stderr" in ds
    assert ds["y"].attrs["axis"] == "Y"


def test_the_blocks_open_with_block_and_y_as_dimensions(profile_file):
    path, results = profile_file
    ds = xr.open_dataset(path, engine="h5netcdf", group="profiles/blocks")
    assert ds["contact_stress_xx"].dims == ("block", "y") and ds.sizes["block"] == results.meta.blocks
    np.testing.assert_allclose(ds["volume_fraction"].values, results.blocks["volume_fraction"], equal_nan=True)


def test_the_time_series_open_against_time(profile_file):
    path, results = profile_file
    ds = xr.open_dataset(path, engine="h5netcdf", group="profiles/series")
    assert ds["flow_rate"].dims == ("time",) and ds["time"].attrs["axis"] == "T"
    np.testing.assert_allclose(ds["flow_rate"].values, results.series["flow_rate"], equal_nan=True)


def test_the_yz_maps_open_with_both_coordinates(profile_file):
    path, results = profile_file
    ds = xr.open_dataset(path, engine="h5netcdf", group="profiles/yz")
    assert ds["velocity_x"].dims == ("y", "z") and ds["granular_temperature"].dims == ("y", "z")
    np.testing.assert_allclose(ds["z"].values, results.maps["z"])
    assert ds["z"].attrs["axis"] == "Z" and "about u(y, z)" in ds["granular_temperature"].attrs["long_name"]
