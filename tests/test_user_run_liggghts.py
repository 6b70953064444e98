"""A LIGGGHTS run the suite did not write (tests/data/user_run/in.heap, hand-written: flow along z, walls normal to
x, its own dump columns and interval), run for real, ingested with its description file, coarse-grained,
compared and exported. It checks that the pipeline runs and what the report measured, not physics verdicts."""
import json
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from analysis.particles.store import ParticleStore
from surfaceflow.cli import main

pytestmark = pytest.mark.skipif(shutil.which("liggghts") is None,
                                reason="LIGGGHTS is not installed (scripts/setup.sh installs it)")

DATA = Path(__file__).parent / "data" / "user_run"


def test_a_hand_written_liggghts_run_is_ingested_coarse_grained_and_compared(tmp_path, capsys):
    shutil.copy(DATA / "in.heap", tmp_path / "in.heap")
    proc = subprocess.run(["liggghts", "-in", "in.heap"], cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0 and "ERROR" not in proc.stdout, proc.stdout[-3000:]
    atoms = [int(m) for m in re.findall(r"^\s*42500\s+(\d+)\s", proc.stdout, re.M)]  # thermo: step atoms ke
    assert atoms and atoms[-1] > 200
    dumps = sorted(tmp_path.glob("dump*.heap"))
    assert len(dumps) == 51 and (tmp_path / "contacts.heap").stat().st_size > 0

    store_path, profiles, report_dir = tmp_path / "particles.h5", tmp_path / "profiles.h5", tmp_path / "report"
    assert main(["ingest", str(tmp_path), "--description", str(DATA / "user_run.toml"), "-o", str(store_path)]) == 0
    assert "51 snapshots of" in capsys.readouterr().out
    with ParticleStore(store_path) as store:
        assert {"angular_velocity", "wall_force_lo", "wall_force_hi"} <= set(store.elements) and store.has_contacts
        assert store.particles["position/value"].shape == (51, atoms[-1], 3)
        assert store.run.scene["inclination"]["tan_theta"] == pytest.approx(0.5, rel=1e-12)
        assert store.run.scene["sidewalls"]["gap"] == pytest.approx(5e-3 / store.diameter, rel=1e-12)
        assert 0.9e-3 < store.diameter < 1.1e-3  # the mean of the four sizes' radii, doubled
        np.testing.assert_allclose(store.time[[0, -1]], [0.0, 25000 * 8e-6], rtol=1e-12)
        last = store.frames(50, 51, ["position", "radius", "wall_force_lo", "wall_force_hi"])
        z, r = last["position"][0, :, 2], last["radius"][0]
        assert np.all((z > 0) & (z < 5e-3)) and np.all(last["position"][0, :, 1] > 0)
        lo, hi = (np.abs(last[w][0]).sum(axis=1) > 0 for w in ("wall_force_lo", "wall_force_hi"))
        assert lo.any() and hi.any() and np.all(z[lo] < 2 * r[lo]) and np.all(z[hi] > 5e-3 - 2 * r[hi])

    assert main(["coarse-grain", str(store_path), "-o", str(profiles)]) == 0
    assert main(["compare", str(profiles), "-o", str(report_dir)]) == 0
    out = capsys.readouterr().out
    report = json.loads((report_dir / "report.json").read_text())
    assert report["scene"] == "user_heap" and report["tan_theta"] == pytest.approx(0.5)
    assert (report_dir / "report.md").exists()
    inputs = report["parameters"]
    assert inputs["e"]["value"] == pytest.approx(0.9)  # frictionless spheres: every mapping gives e = e_n
    for name in ("alpha", "mu_w"):  # measured at the bed and on the walls (the smoke scene's kind of flow has both)
        assert inputs[name]["source"].startswith("measured") and isinstance(inputs[name]["value"], float), out
    assert {"flow_rate", "surface_velocity", "holdup"} <= set(report["measured"]), out
    assert main(["wall-law", str(profiles), "-o", str(tmp_path / "wall_law")]) == 0
    assert main(["export", str(store_path), "-o", str(tmp_path / "ovito")]) == 0
    assert (tmp_path / "ovito" / "snapshots.dump").stat().st_size > 0
