"""A measured input outside the theory's range is a finding, not a refused flag (issue 34): verify and compare
write the whole report, say what the measured input means, give no verdict and exit as for any flow, without
LIGGGHTS. The profiles are the real ones of the `default` scene (frictionless spheres between frictional walls),
with the walls' shear, the particles' restitution or the window's drift planted."""
import json
import re
import tomllib
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from synthetic import write_run

import analysis.pipeline.verify as pipeline
from analysis.judging.compare import compare
from analysis.particles.store import ParticleStore, ingest_run
from analysis.profiles.coarse_grain import CoarseGrainResults
from analysis.profiles.kernels import DEFAULT_KERNEL
from analysis.profiles.profile_file import read_profiles, write_profiles
from analysis.records import ComparisonReport, ProfilesMeta
from analysis.study_records import WallLawRecord
from dem_cases import scene_from_mapping
from liggghts_inputs.collisions import COLLIDE_DIR, COLLISIONS_FILE, CollisionRecord
from liggghts_inputs.run import RUN_FILE, sha256_text
from surfaceflow.cli import main
from surfaceflow.cli.parser import in_flags
from surfaceflow.infra.errors import INTERNAL, MEASURED, SCENE, InvalidParameter
from surfaceflow.parameters import TheoryParameters, internal_parameters

DATA = Path(__file__).parent / "data"
COLLISIONS = CollisionRecord.read(DATA / "default_collisions.json")
#: a value named as the user's field or flag (``mu_w=``, ``--mu-w=``)
AS_A_FIELD = re.compile(r"(?<![\w-])(--)?(e|alpha|c|mu[_-]w|W)=")
NO_SHEAR = ("the measured μ_w = {:.3g} is outside the theory's range [1e-06, 1e+06]: the walls carry no shear where "
            "they slide, so the theory's wall term does not apply")
#: the verdicts a report may hold where the theory does not apply: none judges the theory
NO_VERDICT = {"not comparable", "not steady"}


def planted(wall_shear: float = 1.0, restitution: float | None = None, drift: float = 0.0) -> CoarseGrainResults:
    """The default scene's profiles with the wall shear stress (and the wall friction τ_w/σ_w, and their series)
    times ``wall_shear``, the scene's e_n replaced by ``restitution``, and the kinetic energy's series ramped by
    ± ``drift``/2 across the window."""
    res = read_profiles(DATA / "default_profiles.h5")
    sheared = ("wall_shear_stress", "wall_friction")

    def scaled(fields):
        return {k: v * wall_shear if k in sheared else v for k, v in fields.items()}

    series = {k: v * wall_shear if k in ("wall_friction_on_p", "effective_wall_friction") else v
              for k, v in res.series.items()}
    ramp = 1.0 + drift * (np.linspace(0.0, 1.0, series["kinetic_energy"].size) - 0.5)
    series["kinetic_energy"] = series["kinetic_energy"] * ramp
    meta = res.meta
    if restitution is not None:
        scene = tomllib.loads(meta.scene_toml)
        scene["material"]["restitution"] = restitution
        changed = scene_from_mapping(scene)
        meta = meta.replace(scene_toml=changed.to_toml(), scene_hash=changed.scene_hash())
    return replace(res, fields=scaled(res.fields), stderr=scaled(res.stderr), blocks=scaled(res.blocks),
                   series=series, meta=meta)


def verify_directory(root: Path, results: CoarseGrainResults) -> tuple[Path, Path]:
    """(a scene file, a verify directory for it whose collide, run, ingest and coarse-grain stages are done:
    a small synthetic run ingested, ``results`` as its profiles), so that verify runs its compare stage only."""
    rng = np.random.default_rng(0)
    frames = [{"position": rng.uniform(0.5, 3.5, (20, 3)), "velocity": rng.normal(size=(20, 3))} for _ in range(2)]
    out = root / "verify"
    run = write_run(out / "run", frames, (4, 6, 4))
    scene_file = run / "scene.toml"
    scene_hash = json.loads((run / RUN_FILE).read_text())["scene_hash"]
    (out / COLLIDE_DIR).mkdir()
    COLLISIONS.write(out / COLLIDE_DIR / COLLISIONS_FILE)
    store_path = out / "particles.h5"
    ingest_run(run, store_path)
    with ParticleStore(store_path) as store:
        write_profiles(results, store, out / "profiles.h5")
    st = store_path.stat()
    stages = {"collide": scene_hash, "run": scene_hash, "ingest": sha256_text((run / RUN_FILE).read_text())[:16],
              "coarse-grain": f"{st.st_size}:{st.st_mtime_ns}:{DEFAULT_KERNEL}:None:None:"
                              f"profiles-v{ProfilesMeta.LAYOUT_VERSION}"}
    (out / "stages.json").write_text(json.dumps({k: {"key": v} for k, v in stages.items()}))
    return scene_file, out


def assert_no_theory_verdict(report: ComparisonReport) -> None:
    """Every verdict on the theory (with the measured inputs) is none; the profiles are not judged."""
    assert {c.verdict for c in report.comparisons} <= NO_VERDICT
    assert report.profiles == [] and report.ladder is None
    assert report.joint is None or report.joint.verdict in NO_VERDICT


def test_verify_of_walls_that_carry_no_shear_writes_its_report_and_exits_as_a_drifting_flow(tmp_path, monkeypatch,
                                                                                            capsys):
    # the issue's case: the walls' measured mu_w just below 0, the kinetic energy drifting by 26 %
    scene_file, out = verify_directory(tmp_path, planted(wall_shear=-5e-4, drift=0.26))

    def no_liggghts(*args, **kwargs):
        raise AssertionError("a done stage was run again: LIGGGHTS would run")
    monkeypatch.setattr(pipeline, "run_collisions", no_liggghts)
    monkeypatch.setattr(pipeline, "run_scene", no_liggghts)
    assert main(["verify", str(scene_file), "-o", str(out)]) == 0  # as any drifting flow: the report, exit 0
    captured = capsys.readouterr()
    for stage in ("collide", "run", "ingest", "coarse-grain"):
        assert f"{stage}: reused" in captured.err
    assert "Traceback" not in captured.err and not AS_A_FIELD.search(captured.err + captured.out)
    report = ComparisonReport.read(out / "report.json")
    mu_w = report.parameters["mu_w"]
    assert mu_w.value < 0 and mu_w.source.startswith("measured")
    assert not report.steady_state.steady and "kinetic_energy" in report.steady_state.message
    assert report.theory.solution == "none" and report.theory.error == NO_SHEAR.format(mu_w.value)
    assert_no_theory_verdict(report)
    # drifting: no verdict at all, the scene's wall friction's theory and the walls' check included
    assert {c.verdict_scene for c in report.comparisons} <= NO_VERDICT | {None}
    assert report.walls.effective_friction.verdict in NO_VERDICT
    md = (out / "report.md").read_text()
    assert "**Not steady: no verdict.**" in md and "**the theory does not apply**: " + NO_SHEAR.format(mu_w.value) in md
    law = WallLawRecord.read(out / "wall_law.json")  # no shear on the walls: no law to fit, and no theory
    assert not law.fit.success and "usable heights" in law.constant_message and not law.constant
    for name in ("report.json", "report.md", "wall_law.json", "flow_snapshot.png", "yz_maps.png"):
        assert (out / name).stat().st_size > 0, name
    assert "theory: not solved: " + NO_SHEAR.format(mu_w.value) in " ".join(captured.out.split())


@pytest.mark.parametrize("restitution, mapping, expected", [
    # e_n = 0.98 maps to e = 0.98, whose k(e) = 0.14 lies below the measured alpha = 0.17
    (0.98, "seed", "the measured α = 0.171 is outside the theory's range [1e-06, k(e)), k(e) = 0.138 for the mapped "
                   "e = 0.98: the bed's stress ratio reaches the top of the dense layer's, k(e): no dense layer "
                   "exists, so the theory does not apply"),
    # elastic spheres: the seed maps them to e = 1, outside (0, 1); Chialvo-Sundaresan has no e for them
    (1.0, "seed", "the mapped e = 1 is outside the theory's range (0, 1): the theory does not apply to this flow"),
    (1.0, "chialvo-sundaresan", "no e: mapping 'chialvo-sundaresan' does not apply: the mapped e = 1 is outside the "
                                "theory's range (0, 1) from the mapping 'chialvo-sundaresan': e_n = 1 and friction "
                                "= 0 give e = 1"),
])
def test_a_measured_alpha_at_k_or_an_unmappable_e_is_a_finding_of_every_study(tmp_path, restitution, mapping, expected):
    results = planted(restitution=restitution)
    report = compare(results, e_mapping=mapping, collisions=COLLISIONS)
    assert report.steady_state.steady
    for theory in (report.theory, report.theory_scene):  # the scene's wall friction does not change e or alpha
        assert theory.solution == "none" and theory.error == expected, theory.error
    assert_no_theory_verdict(report)
    assert {c.verdict_scene for c in report.comparisons} <= NO_VERDICT | {None}
    lines = []
    written = pipeline.studies_and_report(results, report, tmp_path, COLLISIONS, lines.append, e_mapping=mapping)
    assert written[:2] == ["report.json", "report.md"] and "wall_law.json" in written
    assert ComparisonReport.read(tmp_path / "report.json").theory.error == expected
    assert f"**the theory does not apply**: {expected}" in (tmp_path / "report.md").read_text()
    law = WallLawRecord.read(tmp_path / "wall_law.json")
    if report.parameters["e"].value is None:  # without e the sliding layer's k, so μ_w, is not measured either
        assert law.constant_message == f"no e, mu_w: {report.parameters['e'].source}"
    else:
        assert law.constant_message == f"the theory does not apply: {expected}"
    assert law.fit.success and not law.constant and not law.law
    for text in [*lines, (tmp_path / "report.md").read_text(), law.constant_message]:
        assert not AS_A_FIELD.search(text), text
    if restitution == 1.0:  # Table I needs an e in (0, 1): no closures, and why
        why = (f"e: no effective restitution ({report.parameters['e'].source})" if report.parameters["e"].value is None
               else "e: the mapped e = 1 is outside the theory's range (0, 1): the theory does not apply to this flow")
        assert "closures.json" not in written and f"[5/5] compare: no closures ({why}; give e explicitly)" in lines


def test_compare_on_walls_that_carry_no_shear_writes_its_report_exit_0(tmp_path, capsys):
    results = planted(wall_shear=-5e-4)
    scene_file, out = verify_directory(tmp_path, results)
    target = tmp_path / "compare"
    assert main(["compare", str(out / "profiles.h5"), "-o", str(target), "--collisions",
                 str(out / COLLIDE_DIR / COLLISIONS_FILE)]) == 0
    captured = capsys.readouterr()
    report = ComparisonReport.read(target / "report.json")
    assert report.steady_state.steady and report.theory.error == NO_SHEAR.format(report.parameters["mu_w"].value)
    assert_no_theory_verdict(report)
    assert report.theory_scene.solution == "full"  # the scene's wall friction is a theory that applies
    assert not AS_A_FIELD.search(captured.out + captured.err) and "Traceback" not in captured.err
    # the user's own flag out of range is still refused as theirs: one line, exit 2
    assert main(["compare", str(out / "profiles.h5"), "-o", str(tmp_path / "bad"), "--mu-w=-1e-4"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["surfaceflow: error: --mu-w=-0.0001 is out of range: allowed [1e-06, 1e+06]"]
    assert main(["compare", str(out / "profiles.h5"), "-o", str(tmp_path / "bad"), "--e", "0.98", "--alpha", "0.2"]) == 2
    assert capsys.readouterr().err.startswith("surfaceflow: error: --e=0.98 is out of range: allowed (0, ")
    assert not (tmp_path / "bad").exists()


def test_one_wording_by_origin_and_only_the_users_input_becomes_a_flag():
    flags = {"mu_w": "--mu-w", "W": "--W"}
    mine = InvalidParameter("mu_w", -1e-4, "[1e-06, 1e+06]")
    assert in_flags(mine, flags) == "--mu-w=-0.0001 is out of range: allowed [1e-06, 1e+06]"
    for origin, source, text in (
            (SCENE, "sidewalls.friction", "the scene's sidewalls.friction = -0.0001 (the theory's μ_w) is outside the "
                                          "theory's range [1e-06, 1e+06]"),
            (MEASURED, "", "the measured μ_w = -0.0001 is outside the theory's range [1e-06, 1e+06]"),
            (INTERNAL, "a step", "internal step 'a step': μ_w = -0.0001 is outside the theory's range [1e-06, 1e+06]")):
        other = mine.of(origin, source)
        assert str(other) == text and other.field is None and in_flags(other, flags) == text
    assert mine.in_step("a step").in_step("another step").source == "a step"  # worded once, by the first step
    with pytest.raises(InvalidParameter) as refused:
        internal_parameters(TheoryParameters(mu_w=1e-6), "shallow start", W=1.9e-4)
    assert str(refused.value) == "internal step 'shallow start': W = 0.00019 is outside the theory's range [1, 1e+06]"
    assert in_flags(refused.value, flags) == str(refused.value)
    with pytest.raises(ValueError, match="origin 'flag'"):
        mine.of("flag")
