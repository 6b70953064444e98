"""Stored initial states with the real LIGGGHTS: a run saves its flowing pile, a second run of the same
scene starts from it exactly where the first stopped, and a scene the state does not fit is refused."""
import shutil
import tomllib

import pytest

from dem_cases import builtin_scene_text, scene_from_mapping, states
from liggghts_inputs.records import RunRecord
from liggghts_inputs.run import run_scene, save_final_state
from liggghts_inputs.thermo import thermo_table
from surfaceflow.infra.errors import InputError

pytestmark = pytest.mark.skipif(shutil.which("liggghts") is None,
                                reason="LIGGGHTS is not installed (scripts/setup.sh installs it)")


def smoke(**changes):
    data = tomllib.loads(builtin_scene_text("smoke"))
    for key, value in changes.items():
        section, name = key.split("__")
        data[section][name] = value
    return scene_from_mapping(data)


def thermo(run_dir):
    return thermo_table((run_dir / "log.flow").read_text())


def test_a_stored_state_continues_the_flow_where_it_stopped(tmp_path, monkeypatch):
    monkeypatch.setattr(states, "STATES_DIR", tmp_path / "states")
    (tmp_path / "states").mkdir()
    first = run_scene(smoke(outputs__final_state=True), tmp_path / "first", progress=False)
    assert first.completed, first.reason
    written = save_final_state(tmp_path / "first", "smoke-flowing", tmp_path / "states")
    assert written == ["smoke-flowing.restart.gz", "smoke-flowing.json"]
    state = states.load_state("smoke-flowing")
    assert state.particles == 150 and state.flow_time == 8.0 and state.history[0]["youngs_modulus"] == 5e6

    # the second run: no preparation, stiffer contacts allowed, its first snapshot is the first run's last
    second = run_scene(smoke(numerics__initial_state="smoke-flowing", material__youngs_modulus=1e7),
                       tmp_path / "second", progress=False)
    assert second.completed, second.reason
    assert second.stages["prepare"].reused and second.stages["prepare"].command.startswith("stored state")
    assert not (tmp_path / "second" / "prepare.in").exists() and not (tmp_path / "second" / "log.prepare").exists()
    end, start = thermo(tmp_path / "first"), thermo(tmp_path / "second")
    assert start["Step"][0] == 0 and end["vx"][-1] > 0.1 * end["vx"].max()  # it was flowing when saved
    # the kinetic energy and the mean velocity at step 0 are the first run's at its last step
    assert start["KinEng"][0] == pytest.approx(end["KinEng"][-1], rel=1e-6)
    assert start["vx"][0] == pytest.approx(end["vx"][-1], rel=1e-6)
    assert RunRecord.read(tmp_path / "second" / "run.json").plan["initial_state"] == "smoke-flowing"

    # chained: a state saved from the second run remembers both stiffnesses
    third = run_scene(smoke(numerics__initial_state="smoke-flowing", outputs__final_state=True), tmp_path / "third",
                      progress=False)
    save_final_state(tmp_path / "third", "smoke-longer", tmp_path / "states")
    longer = states.load_state("smoke-longer")
    assert [h["flow_time"] for h in longer.history] == [8.0, 8.0] and longer.flow_time == 16.0
    assert third.completed


def test_a_scene_the_state_does_not_fit_is_one_line(tmp_path, monkeypatch):
    monkeypatch.setattr(states, "STATES_DIR", tmp_path)
    first = run_scene(smoke(outputs__final_state=True), tmp_path / "run", progress=False)
    save_final_state(tmp_path / "run", "s", tmp_path)
    with pytest.raises(InputError, match=r"sidewalls.gap=5.0, but the stored state was made with sidewalls.gap=4.0"):
        smoke(numerics__initial_state="s", sidewalls__gap=5.0)
    with pytest.raises(InputError, match="no stored state of that name"):
        smoke(numerics__initial_state="nothing")
    with pytest.raises(InputError, match="did not save its final state"):
        run_scene(smoke(), tmp_path / "plain", progress=False)
        save_final_state(tmp_path / "plain", "t", tmp_path)
    (tmp_path / "s.restart.gz").write_bytes((tmp_path / "s.restart.gz").read_bytes()[:-8] + b"\0" * 8)
    with pytest.raises(InputError, match="stored state 's'"):
        run_scene(smoke(numerics__initial_state="s"), tmp_path / "damaged", progress=False)
    assert first.completed
