"""The command line: JSON shape, table, figures, and bad input (one line, exit 2, no traceback)."""
import json
import os
import subprocess
import sys

import pytest


def run(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "surfaceflow", *args], capture_output=True, text=True, cwd=cwd)


def test_predict_json_is_one_object_with_the_documented_keys():
    out = run("predict", "--tan-theta", "0.3", "0.5", "0.7", "--json")
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout)  # exactly one JSON document
    assert set(result) == {"parameters", "k", "h_stop", "tan_theta_stop", "solutions"}
    assert result["parameters"] == {"e": 0.6, "alpha": 0.4, "c": 0.5, "mu_w": 0.25, "W": 57.0, "delta": 0.0}
    assert round(result["k"], 3) == 0.580
    assert [s["regime"] for s in result["solutions"]] == ["no_flow", "dense", "dense+diffuse"]
    for s in result["solutions"]:
        assert {"tan_theta", "regime", "H", "h", "p_0", "p_H", "u_H", "q_H", "q"} <= set(s)
    assert result["solutions"][0]["h"] == 0.0 and result["solutions"][0]["q"] == 0.0


def test_predict_parameters_are_passed_through():
    out = run("predict", "--tan-theta", "0.6", "--json", "--e", "0.7", "--alpha", "0.35", "--c", "1",
              "--mu-w", "0.3", "--W", "20")
    result = json.loads(out.stdout)
    assert result["parameters"] == {"e": 0.7, "alpha": 0.35, "c": 1.0, "mu_w": 0.3, "W": 20.0, "delta": 0.0}


def test_predict_table_is_readable():
    out = run("predict", "--tan-theta", "0.5", "0.65")
    assert out.returncode == 0
    assert "k = 0.5801" in out.stdout and "dense+diffuse" in out.stdout


@pytest.mark.parametrize("args, field", [
    (["--e", "1.0"], "--e="), (["--e", "-0.2"], "--e="), (["--c", "0"], "--c="), (["--mu-w", "0"], "--mu-w="),
    (["--W", "-3"], "--W="), (["--W", "nan"], "--W="), (["--alpha", "inf"], "--alpha="), (["--e", "0.95"], "--e="),
    (["--tan-theta", "-1"], "--tan-theta="), (["--tan-theta", "nan"], "--tan-theta="), (["--e", "x"], "--e"),
    (["--tan-theta", "inf"], "--tan-theta="), (["--tan-theta", "1e300"], "--tan-theta=1e+300 is out of range: allowed [0, 100]"),
    (["--W", "1e300"], "--W=1e+300 is out of range: allowed [1, 1e+06]"), (["--W", "0.5"], "--W=0.5"),
    (["--mu-w", "1e-300"], "--mu-w=1e-300 is out of range: allowed [1e-06, 1e+06]"), (["--mu-w", "1e300"], "--mu-w=1e+300"),
])
def test_bad_input_is_one_line_exit_2_no_traceback(args, field):
    base = ["predict", "--tan-theta", "0.5"] if "--tan-theta" not in args else ["predict"]
    out = run(*base, *args)
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("surfaceflow: error:"), out.stderr
    assert field in lines[0] and "Traceback" not in out.stderr
    assert out.stdout == ""


def test_k_below_alpha_names_the_range():
    out = run("predict", "--tan-theta", "0.5", "--e", "0.9")
    assert out.returncode == 2
    assert "allowed (0, 0.824" in out.stderr and "dense layer" in out.stderr


@pytest.mark.parametrize("name", ["fig2", "fig3", "fig4"])
def test_figures_are_written_as_png(tmp_path, name):
    target = tmp_path / f"{name}.png"
    out = run("figure", name, "-o", str(target))
    assert out.returncode == 0, out.stderr
    assert target.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert [p.name for p in tmp_path.iterdir()] == [target.name]  # no temporary left behind


def test_failed_figure_does_not_damage_an_existing_file(tmp_path):
    target = tmp_path / "fig.png"
    target.write_bytes(b"previous good file")
    out = run("figure", "fig2", "-o", str(target), "--e", "2")
    assert out.returncode == 2
    assert target.read_bytes() == b"previous good file"
    bad_suffix = run("figure", "fig4", "-o", str(tmp_path / "fig.gif"))
    assert bad_suffix.returncode == 2 and "-o=" in bad_suffix.stderr
    assert not (tmp_path / "fig.gif").exists()


def test_scene_list_and_show():
    out = run("scene", "list")
    assert out.returncode == 0 and "smoke" in out.stdout and "default" in out.stdout
    shown = run("scene", "show", "default")
    import tomllib
    assert tomllib.loads(shown.stdout)["name"] == "default"


def test_render_writes_the_inputs(tmp_path):
    out = run("render", "smoke", "-o", str(tmp_path / "r"))
    assert out.returncode == 0, out.stderr
    assert {p.name for p in (tmp_path / "r").iterdir()} == {"scene.toml", "prepare.in", "flow.in"}


@pytest.mark.parametrize("text, message", [
    ("name = 'x'\n[material\n", "malformed TOML"),
    ("name = 'x'\n[material]\ndiamter = 1\n", "unknown key material.diamter (did you mean material.diameter?)"),
    ("name = 'x'\n[sidewalls]\ngap = 1.0\n", "sidewalls.gap=1.0 is out of range"),
])
def test_bad_scene_files_are_one_line_exit_2(tmp_path, text, message):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    target = tmp_path / "r"
    target.mkdir()
    (target / "flow.in").write_text("previous")
    for args in (["scene", "show", str(path)], ["render", str(path), "-o", str(target)]):
        out = run(*args)
        assert out.returncode == 2
        lines = out.stderr.strip().splitlines()
        assert len(lines) == 1 and message in lines[0] and "Traceback" not in out.stderr
    assert (target / "flow.in").read_text() == "previous"  # nothing already written is damaged


def test_predict_full_switches_the_garzo_dufty_flux_explicitly():
    args = ("predict", "--tan-theta", "0.25", "0.38", "--e", "0.9", "--alpha", "0.2", "--method", "full", "--json")
    plain, flux = (json.loads(run(*args, *extra).stdout) for extra in ((), ("--density-gradient-flux",)))
    assert plain["effects"] == {"density_gradient_flux": False, "wall_friction_law": None}
    assert flux["effects"] == {"density_gradient_flux": True, "wall_friction_law": None}
    for a, b in zip(plain["solutions"], flux["solutions"]):
        assert b["status"] == 0 and "Cutoff check" in b["message"] and b["q"] != a["q"]
    out = run("predict", "--tan-theta", "0.5", "--density-gradient-flux")
    assert out.returncode == 2 and out.stderr.count("\n") == 1 and "--method full" in out.stderr


def test_predict_full_switches_the_wall_friction_law_explicitly():
    args = ("predict", "--tan-theta", "0.65", "--e", "0.744", "--alpha", "0.229", "--mu-w", "0.215", "--W", "10",
            "--method", "full", "--json")
    plain, law = (json.loads(run(*args, *extra).stdout) for extra in ((), ("--wall-law", "0.3", "3.7", "0.94", "0.94")))
    assert law["effects"]["wall_friction_law"] == {"mu_max": 0.3, "xi_0": 3.7, "n": 0.94, "janssen": 0.94}
    assert law["solutions"][0]["status"] == 0 and law["solutions"][0]["holdup"] > plain["solutions"][0]["holdup"]
    for bad, text in ((("--wall-law", "0.3", "0", "1", "1"), "xi_0=0"), (("--wall-law", "0.3", "1", "1", "1"), "")):
        out = run("predict", "--tan-theta", "0.65", *bad, *(("--method", "full") if text else ()))
        assert out.returncode == 2 and out.stderr.count("\n") == 1, out.stderr
        assert (text or "--method full") in out.stderr


def test_unknown_builtin_scene():
    out = run("scene", "show", "nosuch")
    assert out.returncode == 2 and "not a built-in scene" in out.stderr


def test_predict_full_gives_the_same_keys_plus_profiles():
    out = run("predict", "--tan-theta", "0.3", "0.55", "0.65", "--method", "full", "--json")
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout)
    assert result["method"] == "full" and [s["regime"] for s in result["solutions"]] == ["no_flow", "dense", "dense+diffuse"]
    for s in result["solutions"][1:]:
        assert s["status"] == 0 and {"H", "h", "p_0", "p_H", "u_H", "q_H", "q"} <= set(s)
        assert len(s["profiles"]["y"]) == len(s["profiles"]["u"]) > 10
    assert result["solutions"][2]["q"] > result["solutions"][1]["q"] > 0


def test_the_campaign_help_names_every_built_in_campaign():
    from dem_cases.campaign import builtin_campaign_names
    from surfaceflow.cli.campaign import BUILTIN_HELP

    assert BUILTIN_HELP == f"a built-in campaign name ({', '.join(sorted(builtin_campaign_names()))}) or a campaign TOML file"


def test_a_reader_that_leaves_the_pipe_ends_the_command_quietly():
    """`surfaceflow ... | head`: the reader is gone before the first write; no traceback, exit status 1."""
    read, write = os.pipe()
    os.close(read)
    run = subprocess.run([sys.executable, "-m", "surfaceflow", "scene", "show", "default"], stdout=write,
                         stderr=subprocess.PIPE, text=True)
    os.close(write)
    assert run.returncode == 1 and run.stderr == ""

