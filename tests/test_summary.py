"""A campaign's ``summary.h5`` opens in xarray (h5netcdf) with the numbers and strings that were written."""
import tomllib

import numpy as np
import xarray as xr
from synthetic import campaign_directory

from analysis.campaigns.summary import summary_rows, write_summary
from dem_cases.campaign import campaign_from_mapping

CAMPAIGN = """
name = "synthetic"
base = "frictional"
combine = "grid"
drop = ["numerics.initial_state"]
[[axes]]
field = "sidewalls.gap"
values = [6.0, 10.0]
"""


def test_xarray_opens_the_summary_with_the_written_values(tmp_path):
    root = campaign_directory(tmp_path / "c", CAMPAIGN)
    campaign = campaign_from_mapping(tomllib.loads(CAMPAIGN))
    assert write_summary(campaign, root)[0] == "summary.h5"
    rows = summary_rows(campaign, root)
    # the datasets have no dimension scales: one phony dimension, the cases, shared by every column
    with xr.open_dataset(root / "summary.h5", engine="h5netcdf", group="cases", phony_dims="sort") as ds:
        assert dict(ds.sizes) == {"phony_dim_0": 2}
        assert set(ds.data_vars) == {k for r in rows for k in r}
        assert ds.attrs["campaign"] == "synthetic" and ds.attrs["units"] == "dimensionless: d, rho_p, g"
        assert list(ds["label"].values) == [c.label for c in campaign.cases]
        assert list(ds["directory"].values) == [c.directory for c in campaign.cases]
        np.testing.assert_array_equal(ds["W"].values, [6.0, 10.0])
        np.testing.assert_array_equal(ds["tan_theta"].values, [c.scene.tan_theta for c in campaign.cases])
        for name in ds.data_vars:
            written = [r.get(name) for r in rows]
            got = ds[name].values
            if all(isinstance(v, str) for v in written):
                assert got.dtype.kind in "UO" and list(got) == written, name
            else:
                assert got.dtype == np.float64, name
                np.testing.assert_array_equal(got, [np.nan if v is None else v for v in written], err_msg=name)
        assert np.isfinite(ds["holdup"].values).all() and np.isfinite(ds["flow_rate_stderr"].values).all()
