"""`surfaceflow verify SCENE --replicas N`: N independent realisations of a scene, each verified, and what
they say together.

The replicas are the campaign :func:`dem_cases.campaign.replica_campaign` (the scene with N consecutive
seeds, the first its own), run by the campaign runner (:func:`analysis.campaigns.campaign.run_campaign`: resumable,
one verify per case) into ``DIR/<seed-k>-<hash>/``. The combined record ``DIR/replicas.json`` (and
``replicas.md``) holds, over the replicas done:

* per verdict, how many replicas said what (a reproducible verdict says the same in every one);
* per DEM number, its values, the replica standard deviation s and the mean blocked standard error σ̄,
  and the consistency statistic χ² = Σ (x_k − x̄)²/σ_k² on N − 1 degrees of freedom with its p-value: the
  blocked errors describe the replica scatter when p is not small (s/σ̄ ≈ 1);
* per measured theory input (α, μ_w), the same against the input's stated uncertainty, so that a
  stated uncertainty that does not cover the replica spread shows.

:func:`rejudge` judges the replicas' stored profiles again with this version's comparison (no DEM run).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.stats import chi2

from dem_cases.campaign import replica_campaign
from dem_cases.scene import Scene
from liggghts_inputs.collisions import collision_record
from surfaceflow.infra.files import write_text_atomic

from ..campaigns.campaign import case_state, run_campaign
from ..judging.compare import compare
from ..markdown import fmt
from ..profiles.profile_file import read_profiles
from ..records import ComparisonReport
from ..study_records import ReplicaNumber, ReplicaSummary
from .closures import closure_tests
from .compensation import COMPENSATION_FILE, compensation_study

REPLICAS_FILE = "replicas.json"
NUMBERS = ("holdup", "flow_rate", "surface_velocity", "depth_nu=0.5", "depth_nu=0.1", "depth_paper")
INPUTS = ("alpha", "mu_w")


def replica_number(name: str, values, errors) -> ReplicaNumber:
    """The replica statistics of one number.

    Parameters
    ----------
    name : str
    values : sequence of float or None
        The replicas' values, None where missing.
    errors : sequence of float or None
        Their standard errors, None where missing.

    Returns
    -------
    ReplicaNumber
        Without statistics (and a note) for fewer than two replicas with a value and an error.
    """
    pairs = [(float(v), float(s)) for v, s in zip(values, errors) if v is not None and s is not None and s > 0]
    base = ReplicaNumber(name=name, values=list(values), stderrs=list(errors), mean=None, replica_sd=None,
                         mean_stderr=None, ratio=None, chi2=None, dof=max(0, len(pairs) - 1), p_value=None)
    if len(pairs) < 2:
        return base.replace(note="fewer than two replicas with a value and an error")
    x, s = (np.array(a) for a in zip(*pairs))
    mean, sd, mean_err = float(x.mean()), float(x.std(ddof=1)), float(s.mean())
    statistic = float(np.sum((x - mean) ** 2 / s ** 2))
    return base.replace(mean=mean, replica_sd=sd, mean_stderr=mean_err, ratio=sd / mean_err, chi2=statistic,
                        p_value=float(chi2.sf(statistic, len(pairs) - 1)))


def _verdicts(report: ComparisonReport) -> dict[str, str]:
    out = {c.name: c.verdict for c in report.comparisons}
    out.update({q.name: q.verdict for q in report.profiles})
    if report.walls is not None:
        out["effective_wall_friction"] = report.walls.effective_friction.verdict
    if report.joint is not None:
        out["joint"] = report.joint.verdict
    out["steady state"] = report.steady_state.verdict
    return out


def summarise(scene: Scene, replicas: int, root) -> ReplicaSummary:
    """The combined record of the replicas of ``scene`` done under ``root``.

    Parameters
    ----------
    scene : Scene
    replicas : int
    root : str or path-like

    Returns
    -------
    ReplicaSummary
    """
    root = Path(root)
    campaign = replica_campaign(scene, replicas)
    reports = [ComparisonReport.read(root / case.directory / "report.json") for case in campaign.cases
               if case_state(case, root)["state"] == "done"]
    verdicts: dict[str, dict[str, int]] = {}
    for report in reports:
        for name, verdict in _verdicts(report).items():
            counts = verdicts.setdefault(name, {})
            counts[verdict] = counts.get(verdict, 0) + 1
    numbers = []
    for name in NUMBERS:
        found = [next((c for c in r.comparisons if c.name == name), None) for r in reports]
        numbers.append(replica_number(name, [c.dem if c else None for c in found],
                                      [c.dem_stderr if c else None for c in found]))
    inputs = [replica_number(name, [r.parameters[name].value for r in reports],
                             [r.parameters[name].uncertainty for r in reports]) for name in INPUTS]
    statistical = [replica_number(f"{name} (statistical part)", [r.parameters[name].value for r in reports],
                                  [r.parameters[name].components.get("statistical") for r in reports])
                   for name in INPUTS]
    unstable = sorted(name for name, counts in verdicts.items() if len(counts) > 1)
    summary = (f"{len(reports)} of {replicas} replicas done; "
               + (f"verdicts that differ between replicas: {', '.join(unstable)}" if unstable
                  else "every verdict the same in every replica"))
    return ReplicaSummary(scene=scene.name, scene_hash=scene.scene_hash(), replicas=replicas, done=len(reports),
                          directories=[c.directory for c in campaign.cases], verdicts=verdicts, numbers=numbers,
                          inputs=inputs + statistical, summary=summary)


def markdown(summary: ReplicaSummary) -> str:
    """replicas.md: the verdict counts, then the numbers' and inputs' replica statistics.

    Parameters
    ----------
    summary : ReplicaSummary

    Returns
    -------
    str
    """
    lines = [f"# Replicas of scene `{summary.scene}`", "", summary.summary + ".", "",
             "| verdict | counts across replicas |", "|---|---|"]
    lines += [f"| {name} | " + ", ".join(f"{v}: {n}" for v, n in sorted(counts.items())) + " |"
              for name, counts in summary.verdicts.items()]
    lines += ["", "Replica spread against the errors each replica states: s the replicas' standard deviation, σ̄ the "
                  "mean stated error, χ² = Σ (x − x̄)²/σ² on N − 1.", "",
              "| number | mean | s | σ̄ | s/σ̄ | χ² | dof | p |", "|---|---|---|---|---|---|---|---|"]
    lines += [f"| {n.name} | {fmt(n.mean)} | {fmt(n.replica_sd, 2)} | {fmt(n.mean_stderr, 2)} | {fmt(n.ratio, 3)} | "
              f"{fmt(n.chi2, 3)} | {n.dof} | {fmt(n.p_value, 2)} |" for n in [*summary.numbers, *summary.inputs]]
    return "\n".join(lines) + "\n"


def verify_replicas(scene: Scene, out_dir, replicas: int, np_ranks: int | None = None, jobs: int | None = None,
                    progress=None) -> ReplicaSummary:
    """Run (or resume) the replicas of ``scene`` under ``out_dir``.

    Writes ``replicas.json`` and ``replicas.md`` beside them.

    Parameters
    ----------
    scene : Scene
    out_dir : str or path-like
    replicas : int
    np_ranks : int, optional
    jobs : int, optional
    progress : callable, optional
        Passed to :func:`run_campaign`.

    Returns
    -------
    ReplicaSummary
        The combined record.
    """
    campaign = replica_campaign(scene, replicas)
    text = f"# {replicas} replicas of scene {scene.name!r}: numerics.seed = " + ", ".join(
        str(c.scene["numerics.seed"]) for c in campaign.cases) + "\n" + scene.to_toml()
    run_campaign(campaign, text, out_dir, jobs=jobs, np_ranks=np_ranks, progress=progress)
    summary = summarise(scene, replicas, out_dir)
    summary.write(Path(out_dir) / REPLICAS_FILE)
    write_text_atomic(Path(out_dir) / "replicas.md", markdown(summary))
    return summary


def summary_lines(summary: ReplicaSummary) -> list[str]:
    """A few lines for the terminal.

    Parameters
    ----------
    summary : ReplicaSummary

    Returns
    -------
    list of str
    """
    lines = [summary.summary]
    for n in summary.numbers[:3] + summary.inputs[:2]:
        if n.mean is not None:
            lines.append(f"{n.name:>18}: {n.mean:.4g}, replica sd {n.replica_sd:.2g} against stated "
                         f"{n.mean_stderr:.2g} (chi2 p = {n.p_value:.2g})")
    return lines



def rejudge(scene: Scene, replicas: int, root) -> ReplicaSummary:
    """Judge the stored ``profiles.h5`` of each replica of ``scene`` done under ``root`` again.

    With this version's comparison (no DEM run; the collisions beside it where stored): rewrite its ``report.json``
    (keeping the run's stages, run and versions) and ``compensation.json``, then ``replicas.{json,md}``.

    Parameters
    ----------
    scene : Scene
    replicas : int
    root : str or path-like

    Returns
    -------
    ReplicaSummary
    """
    root = Path(root)
    for case in replica_campaign(scene, replicas).cases:
        directory = root / case.directory
        if case_state(case, root)["state"] != "done":
            continue
        results = read_profiles(directory / "profiles.h5")
        old = ComparisonReport.read(directory / "report.json")
        report = compare(results, collisions=collision_record(directory / "profiles.h5"))
        report = report.replace(stages=old.stages, run=old.run, versions=old.versions)
        report.write(directory / "report.json")
        table_one = closure_tests(results, report.parameters["e"], report.parameters["c"].value)
        compensation = compensation_study(results, report, table_one)
        if compensation is not None:
            compensation.write(directory / COMPENSATION_FILE)
    summary = summarise(scene, replicas, root)
    summary.write(root / REPLICAS_FILE)
    write_text_atomic(root / "replicas.md", markdown(summary))
    return summary
