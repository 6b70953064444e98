"""Typed hand-off records: they round-trip through JSON, and a reader refuses a foreign, newer,
incomplete or mistyped document at load, with one line naming the source and the field."""
import json
import math
import subprocess
import sys

import numpy as np
import pytest
from synthetic import profiles_meta
from test_store_readers import small_run

from analysis.particles.store import ingest_run
from analysis.records import ProfilesMeta
from dem_cases import get_scene
from liggghts_inputs.records import DriftRecord, RunRecord, StageRecord, SteadyState
from surfaceflow.infra.errors import InputError


def a_run_record() -> RunRecord:
    scene = get_scene("smoke")
    stage = StageRecord(command="liggghts -in flow.in", returncode=0, wall_time_s=1.5, atoms=150, steps=1000,
                        atom_steps_per_s=1e5, status="completed")
    return RunRecord(status="completed", reason=None, scene_name=scene.name, scene_hash=scene.scene_hash(),
                     scene=scene.as_dict(), plan={"pile": {"particles": 150}}, np=2, liggghts_version="3.8",
                     started="now", stages={"flow": stage},
                     steady=SteadyState(steady=True, since=12.5, verdict="steady",
                                        drift={"kinetic_energy": DriftRecord(0.01, 0.005, 20)},
                                        criterion={"window": 10.0}, message="steady"),
                     wall_time_s=1.5, atom_steps_per_s=1e5)


def test_the_run_record_round_trips(tmp_path):
    record = a_run_record()
    record.write(tmp_path / "run.json")
    back = RunRecord.read(tmp_path / "run.json")
    assert back == record
    assert back.stages["flow"].atoms == 150 and back.steady_since == 12.5 and back.particles == 150
    assert json.loads((tmp_path / "run.json").read_text())["layout"] == "surfaceflow.run"


def test_the_profiles_metadata_round_trips():
    meta = profiles_meta(get_scene("smoke"))
    back = ProfilesMeta.from_json(meta.to_json())
    assert back == meta and back.scene.name == "smoke" and back.run.scene_name == "smoke"


def test_non_finite_numbers_are_written_as_null():
    record = a_run_record().replace(wall_time_s=math.nan)
    assert json.loads(record.to_json())["wall_time_s"] is None
    assert RunRecord.from_json(record.to_json()).wall_time_s is None
    meta = profiles_meta(get_scene("smoke"))
    assert json.loads(meta.replace(width=np.float64(0.5)).to_json())["width"] == 0.5


@pytest.mark.parametrize("change, message", [
    (lambda d: d.update(layout="surfaceflow.report"), "layout 'surfaceflow.report', expected 'surfaceflow.run'"),
    (lambda d: d.update(layout_version=4), "layout_version 4"),
    (lambda d: d.pop("scene_hash"), "missing field 'scene_hash'"),
    (lambda d: d.update(colour="red"), "unknown field 'colour'"),
    (lambda d: d.update(np="two"), "np: expected int"),
    (lambda d: d.update(np=True), "np: expected int"),
    (lambda d: d["stages"]["flow"].update(atoms=1.5), "stages.flow: atoms: expected int"),
    (lambda d: d["steady"].pop("since"), "steady: missing field 'since'"),
    (lambda d: d["steady"]["drift"]["kinetic_energy"].update(dof="many"), "steady: drift.kinetic_energy: dof: expected int"),
    (lambda d: d.update(stages=[]), "stages: expected an object"),
])
def test_a_damaged_run_record_is_refused_at_load(change, message):
    data = a_run_record().to_dict()
    change(data)
    with pytest.raises(InputError) as err:
        RunRecord.from_dict(data, "run.json")
    assert message in str(err.value) and str(err.value).startswith("run.json") and "\n" not in str(err.value)


def test_not_json_and_not_a_file_are_one_line(tmp_path):
    (tmp_path / "run.json").write_text("{not json")
    with pytest.raises(InputError, match="not JSON"):
        RunRecord.read(tmp_path / "run.json")
    with pytest.raises(InputError, match="cannot read"):
        RunRecord.read(tmp_path / "missing.json")


def test_ingest_of_a_run_with_a_damaged_record_is_one_line_and_exit_2(tmp_path):
    run, _ = small_run(tmp_path)
    data = json.loads((run / "run.json").read_text())
    del data["scene_hash"]
    (run / "run.json").write_text(json.dumps(data))
    with pytest.raises(InputError, match="missing field 'scene_hash'"):
        ingest_run(run, tmp_path / "p.h5")
    out = subprocess.run([sys.executable, "-m", "surfaceflow", "ingest", str(run), "-o", str(tmp_path / "p.h5")],
                         capture_output=True, text=True)
    assert out.returncode == 2 and out.stderr.count("\n") == 1 and "missing field 'scene_hash'" in out.stderr
    assert not (tmp_path / "p.h5").exists()
