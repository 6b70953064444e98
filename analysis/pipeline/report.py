"""The comparison report as files: report.json, report.md and the figures (PNG), written atomically."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from surfaceflow.infra.plotting import new_figure, save_figure

from ..judging.resolution import averaging_for
from ..markdown import fmt, write_with_markdown
from ..records import ComparisonReport
from ..studies.closures import markdown_lines as closure_lines
from ..studies.compensation import markdown_lines as compensation_lines
from ..studies.wall_law import markdown_lines as wall_law_lines
from ..study_records import ClosuresRecord, CompensationRecord, WallLawRecord


def _steady_lines(steady) -> list[str]:
    """The report's first lines: is the averaging window steady, and how much did each observable drift."""
    head = ("**Steady**: " if steady.steady else "**Not steady: no verdict.** ") + steady.message + "."
    drifts = ", ".join(f"{name} {100 * d.relative:+.2f} ± {fmt(None if d.stderr is None else 100 * d.stderr, 2)} %"
                       + ("" if d.detectable is None else f" (detectable {fmt(100 * d.detectable, 2)} %)")
                       for name, d in steady.drift.items())
    return [head, "", f"Drift across the window (tolerance {100 * steady.criterion['tolerance']:g} %; a drift is "
                      f"called real beyond the tolerance and t·σ at {100 * steady.criterion['confidence']:g} % "
                      f"family-wise, or beyond {steady.criterion['gross_drift']:g}× the tolerance; detectable: the smallest drift this "
                      f"window would have caught): {drifts}."]


def _headlines(report: ComparisonReport) -> list[str]:
    """One sentence per headline verdict, for the report's first lines."""
    out = []
    for c in report.comparisons:
        if c.name not in ("holdup", "flow_rate", "depth_paper"):
            continue
        if c.theory is None:
            out.append(f"- {c.name}: DEM {fmt(c.dem)}; no theory ({report.theory.error or 'not comparable'}).")
            continue
        rel = f"{100 * (c.dem / c.theory - 1):+.0f} %" if c.dem is not None and c.theory else "—"
        window = c.resolution.window if c.resolution is not None else None
        out.append(f"- {c.name}: DEM {fmt(c.dem)} ± {fmt(c.dem_stderr, 2)} against {fmt(c.theory)} ± "
                   f"{fmt(c.theory_band, 2)} ({c.theory_solution} solution, measured inputs; DEM {rel}; window "
                   f"±{fmt(None if window is None else 100 * window, 3)} %): **{c.verdict}**"
                   + (f"; with the scene's μ_w {fmt(c.theory_scene)}: {c.verdict_scene}" if c.theory_scene is not None
                      else "") + ".")
    return out


def _resolution_words(res) -> str:
    """What a verdict could and could not have detected, in words."""
    if res is None:
        return "—"
    if res.window is None:
        return f"no window: {res.reason}"
    words = f"detects a theory off by more than ±{100 * res.window:.3g} %, not less"
    if res.dominant is not None:
        words += f"; window set by {res.dominant} ({100 * res.budget[res.dominant]:.0f} % of its variance)"
    return words + ("" if res.conclusive else f"; {res.reason}")


def _cost_words(res, averaged, target) -> str:
    """The averaging a verdict's window at ``target`` would need (:func:`analysis.judging.resolution.averaging_for`)."""
    if res is None or res.window is None or averaged is None or target is None:
        return "—"
    if res.window <= target:
        return "reached"
    needed = averaging_for(res, averaged, target)
    if needed is None:
        return f"none: its lasting terms alone exceed ±{100 * target:.3g} %"
    return f"≥ {needed:.3g} (d/g)^½ ({needed / averaged:.2g}×)"


def _resolution_lines(report: ComparisonReport) -> list[str]:
    """The section on what each verdict could detect, the joint test and the ladder of wrong theories."""
    target = report.criteria.get("resolution_target")
    averaged = report.criteria.get("averaging_time")
    lines = ["## What each verdict could detect", "",
             f"Window: the largest |DEM − theory| a verdict accepts, relative to the theory; above the resolution "
             f"target ({fmt(None if target is None else 100 * target, 3)} %) a verdict cannot say agree, and where "
             "the steady-state test could miss a drift of more than half the window it says neither (inconclusive).",
             f"The last column is the averaging a window at the target would need (from the "
             f"{fmt(averaged, 3)} (d/g)^½ averaged: the statistical share of its variance falls as 1/T, the rest "
             "stays; a lower bound, since the spread between realisations does not average away).",
             "", "| verdict | window | resolution | averaging for the target |", "|---|---|---|---|"]
    items = [(c.name, c.resolution) for c in report.comparisons] + [(q.name, q.resolution) for q in report.profiles]
    if report.walls:
        items.append(("effective_wall_friction", report.walls.effective_friction.resolution))
    lines += [f"| {name} | {fmt(None if r is None or r.window is None else 100 * r.window, 3)} % | "
              f"{_resolution_words(r)} | {_cost_words(r, averaged, target)} |" for name, r in items]
    j = report.joint
    if j is not None:
        lines += ["", f"**Joint test** of {len(j.members)} members ({j.note}): χ² = {fmt(j.statistic)} on {j.dof}, "
                      f"p = {fmt(j.p_value, 3)}: **{j.verdict}**; their own verdicts one by one: "
                      + ", ".join(f"{v} {n}" for v, n in sorted(j.marginal.items())) + "."]
    ladder = report.ladder
    if ladder is not None:
        lines += ["", "**Ladder of wrong theories**, judged with the right theory's windows: " + ladder.summary + ". "
                  "This case tells " + "; ".join(f"{k} to {v}" for k, v in ladder.tells.items()) + ".", "",
                  "| wrong theory | change | q shift | u_s shift | holdup / q / u_s | χ² | caught | should be |",
                  "|---|---|---|---|---|---|---|---|"]
        for r in ladder.rungs:
            shift = {k: fmt(None if v is None else 100 * v, 3) for k, v in r.shift.items()}
            caught = ("joint" if r.caught_joint else "") + (" marginal" if r.caught_marginal else "")
            lines.append(f"| {r.name} | {r.change} | {shift.get('flow_rate', '—')} % | "
                         f"{shift.get('surface_velocity', '—')} % | "
                         + " / ".join(r.verdicts.get(k, "—") for k in ("holdup", "flow_rate", "surface_velocity"))
                         + f" | {fmt(r.joint_statistic)} | {caught.strip() or 'no'} | {'yes' if r.expected else 'no'} |")
    return lines + [""]


def _prediction_lines(title: str, th) -> list[str]:
    if th.error:
        return [f"- {title}: **the theory does not apply**: {th.error}"]
    mark = "" if th.solution == "full" else f" — **analytical stands in**: {th.message}"
    return [f"- {title}: {th.solution} solution, regime `{th.regime}`, k = {fmt(th.k)}"
            f" (μ_w = {fmt(th.inputs['mu_w'].value)}){mark}"
            + (f"; band incomplete for {', '.join(th.band_incomplete)}" if th.band_incomplete else "")]


def markdown(report: ComparisonReport, closures: ClosuresRecord | None = None, wall_law: WallLawRecord | None = None,
             compensation: CompensationRecord | None = None) -> str:
    """report.md: the steady-state lines and headlines first, then the tables.

    Parameters
    ----------
    report : ComparisonReport
    closures : ClosuresRecord, optional
    wall_law : WallLawRecord, optional
    compensation : CompensationRecord, optional
        Their sections are added when given.

    Returns
    -------
    str
    """
    p = report.parameters
    steady = report.steady_state
    c = report.criteria
    lines = [f"# surfaceflow verification: scene `{report.scene}` (hash {report.scene_hash})", "",
             *_steady_lines(steady), "", *_headlines(report), "",
             "![the flow](flow_snapshot.png)", "", "![DEM profiles against the theory](profiles.png)", "",
             f"tan θ = {report.tan_theta:.4g}, W = {report.W:g} d. Units: d, ρ_p, g. Verdict: agree when the DEM's "
             f"interval and the theory's band overlap, |DEM − theory| ≤ t σ_DEM + z σ_theory (t: Student, "
             f"{c['confidence']:.0%} two-sided, the blocks' degrees of freedom; z = {c['theory_z']:.2f}; σ_theory "
             "propagated from the inputs' uncertainties through the solution); a profile agrees when ≥ "
             f"{c['profile_fraction']:.0%} of its independent flowing-layer points (one per kernel support) do.", "",
             "## Theory inputs", "", "| parameter | value | ± (1σ) | source |", "|---|---|---|---|"]
    lines += [f"| {k} | {fmt(v.value)} | {fmt(v.uncertainty, 2)}"
              + (" (" + ", ".join(f"{part} {fmt(x, 2)}" for part, x in v.components.items()) + ")"
                 if v.components else "") + f" | {v.source} |" for k, v in p.items()]
    lines += ["", *_prediction_lines("with the measured inputs", report.theory),
              *_prediction_lines("with the scene's wall friction", report.theory_scene)]
    lines += ["", "## Global quantities", "",
              "| quantity | DEM | ± | theory (measured inputs) | ± | verdict | theory (scene μ_w) | ± | verdict | "
              "analytical |", "|---|---|---|---|---|---|---|---|---|---|"]
    lines += [f"| {c.name} | {fmt(c.dem)} | {fmt(c.dem_stderr, 2)} | {fmt(c.theory)} | {fmt(c.theory_band, 2)} | "
              f"{c.verdict} | {fmt(c.theory_scene)} | {fmt(c.theory_scene_band, 2)} | {c.verdict_scene or '—'} | "
              f"{fmt(c.theory_analytical)} |" for c in report.comparisons]
    lines += ["", "## Profiles (flowing layer, y above the bed y₀)", "", "| profile | points | within bounds | verdict |",
              "|---|---|---|---|"]
    lines += [f"| {q.name} | {q.points} | {fmt(q.fraction_within, 2)} | {q.verdict} |" for q in report.profiles]
    if report.order is not None:
        o = report.order
        lines += ["", f"**Order** (Steinhardt q₆, layering Λ_y across y and Λ_z across the gap; analysis.profiles.order): "
                      f"{o.message}. Largest in the flowing layer: q₆ {fmt(o.q6_max)} ± {fmt(o.q6_max_stderr, 2)}, "
                      f"Λ_y {fmt(o.layering_y_max)} ± {fmt(o.layering_y_max_stderr, 2)}, "
                      f"Λ_z {fmt(o.layering_z_max)} ± {fmt(o.layering_z_max_stderr, 2)}."]
    lines += ["", *_resolution_lines(report)]
    walls = report.walls
    if walls:
        ef = walls.effective_friction
        lines += ["", "## Sidewalls: is the friction a single, fully mobilised Coulomb coefficient on p?", "",
                  f"- effective wall friction ∫τ_w dy / ∫σ_w dy above the bed: {fmt(ef.dem)} ± {fmt(ef.dem_stderr, 2)} "
                  f"against μ_w = {fmt(ef.theory)}: **{ef.verdict}**",
                  f"- τ_w/σ_w profile against μ_w: {walls.friction_profile.verdict} "
                  f"({fmt(walls.friction_profile.fraction_within, 2)} of points within bounds)",
                  f"- wall normal stress against σ_yy (the theory's p): {walls.normal_stress_vs_pressure.verdict}",
                  f"- σ_zz against σ_yy: {walls.stress_zz_vs_stress_yy.verdict}",
                  f"- wall slip velocity / mean velocity in the flowing layer: {fmt(walls.slip_ratio.dem)} (centres), "
                  f"{fmt(walls.numbers['contact_slip_ratio'].value)} (contact points, v_x ∓ R ω_y)",
                  f"- the friction the theory's wall term μ_w p needs, ∫τ_w dy / ∫σ_yy dy: "
                  f"{fmt(walls.numbers['wall_friction_on_p'].value)} ± {fmt(walls.numbers['wall_friction_on_p'].stderr, 2)}"
                  " (this is the measured μ_w the theory is given)",
                  f"- Janssen ratio ∫σ_w / ∫σ_yy: {fmt(walls.numbers['janssen_ratio'].value)}; share of the weight "
                  f"above the bed carried by the walls: {fmt(walls.numbers['wall_weight_share'].value)}",
                  f"- z-balance, ∫σ_zz (with the wall contacts) / ∫σ_w − 1: {fmt(walls.z_balance.residual)} ± "
                  f"{fmt(walls.z_balance.stderr, 2)}: **{walls.z_balance.verdict}**"]
    mb = report.momentum_balance
    lines += ["", f"Depth-averaged x-momentum balance (Eq. 1 with the measured wall shear): residual {fmt(mb.residual)} "
                  f"± {fmt(mb.stderr, 2)} of the weight: **{mb.verdict}** (tolerance {mb.tolerance:g}).", ""]
    bed = report.measured["bed"]
    lines += [f"Bed y₀ = {fmt(bed.value)} ± {fmt(bed.stderr, 2)} d (u = {report.criteria['creep_fraction']:g} × the "
              f"surface velocity); free surface where ν = {report.criteria['surface_nu']:g}.", ""]
    if closures is not None:
        lines += closure_lines(closures)
    if wall_law is not None:
        lines += wall_law_lines(wall_law)
    if compensation is not None:
        lines += compensation_lines(compensation)
    if report.stages:
        lines += ["## Stages", "", "| stage | status | wall time (s) |", "|---|---|---|"]
        lines += [f"| {k} | {v['status']} | {v['wall_time_s']:.1f} |" for k, v in report.stages.items()]
        lines += [""]
    if report.versions:
        lines += ["Versions: " + ", ".join(f"{k} {v}" for k, v in report.versions.items()), ""]
    return "\n".join(lines)


def _band(ax, y, dem, err, label, color="C0"):
    dem, err = np.asarray(dem, dtype=float), np.nan_to_num(np.asarray(err, dtype=float))
    ax.plot(dem, y, "o-", ms=3, color=color, label=label)
    ax.fill_betweenx(y, dem - 2 * err, dem + 2 * err, color=color, alpha=0.25, lw=0)


def _as_float(values):
    return np.array([np.nan if v is None else v for v in values], dtype=float)


def figures(report: ComparisonReport, directory: Path) -> list[str]:
    """The report's figures in ``directory``.

    Parameters
    ----------
    report : ComparisonReport
    directory : pathlib.Path

    Returns
    -------
    list of str
        The names written.
    """
    profiles = {q.name: q for q in report.profiles}
    written = []
    if profiles:
        fig, axes = new_figure(1, 3, figsize=(11, 4.5), sharey=True)
        for ax, name, key, label in zip(axes, ("velocity", "volume_fraction", "granular_temperature"), ("u", "nu", "T"),
                                        ("u (downslope velocity)", "ν (volume fraction)", "T (granular temperature)")):
            q = profiles[name]
            y = _as_float(q.y_above_bed)
            _band(ax, y, _as_float(q.dem), _as_float(q.dem_stderr), "DEM ± 2σ")
            theory, band = _as_float(q.theory), _as_float(q.theory_band) if len(q.theory_band) else 0.0
            ax.plot(theory, y, "k-", label=f"theory ({report.theory.solution}, measured inputs)")
            ax.fill_betweenx(y, theory - 2 * band, theory + 2 * band, color="0.5", alpha=0.3, lw=0)
            scene = report.theory_scene.profiles
            if scene:  # the theory with the scene's wall friction (fully mobilised walls), its own solution's y
                ax.plot(_as_float(scene[key]), _as_float(scene["y"]), "--", color="C3",
                        label=f"theory ({report.theory_scene.solution}, scene μ_w = "
                              f"{report.theory_scene.inputs['mu_w'].value:g})")
            ax.set_ylim(min(0.0, float(np.nanmin(y))), float(np.nanmax(y)))
            ax.set_xlabel(label)
            ax.set_title(f"{name}: {q.verdict}", fontsize=9)
        axes[0].set_ylabel("y − y₀ (d above the bed)")
        axes[0].legend(fontsize=8)
        fig.suptitle(f"scene {report.scene}: DEM profiles against Berzi & Jenkins (2011)")
        written.append(save_figure(fig, directory / "profiles.png"))

        fig, ax = new_figure(figsize=(6, 4.5))
        q = profiles["stress_ratio"]
        y = _as_float(q.y_above_bed)
        _band(ax, y, _as_float(q.dem), _as_float(q.dem_stderr), "DEM s/σ_yy ± 2σ")
        ax.plot(_as_float(q.theory), y, "k-", label=f"theory ({report.theory.solution})")
        ax.plot(_as_float(profiles["stress_ratio_vs_eq4"].theory), y, "--", color="C1", label="Eq. (4) with DEM p, ν")
        ax.plot(_as_float(profiles["stress_ratio_vs_integral_form"].theory), y, ":", color="C2",
                label="integral form with DEM p")
        ax.axhline(0, color="0.6", lw=0.8)
        ax.set_xlim(0, max(1.0, report.tan_theta * 1.3))
        ax.set_xlabel("stress ratio s/p")
        ax.set_ylabel("y − y₀ (d)")
        ax.legend(fontsize=8)
        written.append(save_figure(fig, directory / "stress_ratio.png"))
    walls = report.walls
    if walls:
        fig, ax = new_figure(figsize=(6, 4.5))
        q = walls.friction_profile
        y = _as_float(q.y_above_bed)
        _band(ax, y, _as_float(q.dem), _as_float(q.dem_stderr), "DEM τ_w/σ_w ± 2σ")
        ax.axvline(walls.effective_friction.theory, color="k", label="μ_w of the theory")
        if walls.effective_friction.dem is not None:
            ax.axvline(walls.effective_friction.dem, color="C3", ls="--", label="effective μ_w (DEM)")
        ax.axhline(0, color="0.6", lw=0.8)
        ax.set_xlim(-0.05, 1.2 * walls.effective_friction.theory + 0.05)
        ax.set_xlabel("mobilised wall friction τ_w/σ_w")
        ax.set_ylabel("y − y₀ (d)")
        ax.legend(fontsize=8)
        written.append(save_figure(fig, directory / "wall_friction.png"))
    return written


def write_report(report: ComparisonReport, directory, closures: ClosuresRecord | None = None,
                 wall_law: WallLawRecord | None = None, compensation: CompensationRecord | None = None) -> list[str]:
    """Write report.json, report.md and the figures in ``directory``.

    Parameters
    ----------
    report : ComparisonReport
    directory : str or path-like
    closures : ClosuresRecord, optional
    wall_law : WallLawRecord, optional
    compensation : CompensationRecord, optional
        Their sections in report.md.

    Returns
    -------
    list of str
        The names written.
    """
    directory = Path(directory)
    return [*write_with_markdown(report, directory, "report", markdown(report, closures, wall_law, compensation)),
            *figures(report, directory)]


def flow_figures(results, store, directory) -> list[str]:
    """Pictures of the flow itself.

    The last snapshot of the window (``flow_snapshot.png``: the particles as discs of their radius coloured by
    downslope velocity, seen through the z = 0 sidewall (those within 2 d of it) and in a cross-section (those within
    1 d of the middle of the period)), and the y–z maps of u and T (``yz_maps.png``).

    Parameters
    ----------
    results : CoarseGrainResults
        The coarse-grained profiles.
    store : ParticleStore
        Their particle store.
    directory : str or path-like

    Returns
    -------
    list of str
        The names written.
    """
    from matplotlib.collections import EllipseCollection

    directory = Path(directory)
    k = store.time.size - 1
    units = store.units
    fr = store.frames(k, k + 1, ["position", "velocity", "radius"])
    pos, vel, rad = (units.from_si(q, fr[n][0]) for n, q in (("position", "length"), ("velocity", "velocity"),
                                                              ("radius", "length")))
    length, width = results.meta.length, results.meta.width_z
    height = float(pos[:, 1].max()) + 1
    size = (min(14.0, 2.5 + 0.3 * (length + width)), min(12.0, 1.5 + 0.3 * height))
    fig, (side, cross) = new_figure(1, 2, figsize=size, width_ratios=[length, width])
    umax = float(np.percentile(vel[:, 0], 99)) or 1.0
    for ax, sel, (a, b), title in ((side, pos[:, 2] < 2.0, (0, 1), "seen through the z = 0 wall (z < 2 d)"),
                                   (cross, np.abs(pos[:, 0] - 0.5 * length) < 1.0, (2, 1),
                                    "cross-section (|x − L/2| < 1 d)")):
        discs = EllipseCollection(2 * rad[sel], 2 * rad[sel], np.zeros(sel.sum()), units="xy",
                                  offsets=pos[sel][:, [a, b]], offset_transform=ax.transData, cmap="viridis",
                                  array=vel[sel, 0], clim=(0.0, umax), linewidths=0)
        ax.add_collection(discs)
        ax.set_xlim(0, length if a == 0 else width)
        ax.set_ylim(0, height)
        ax.set_aspect("equal")
        ax.set_xlabel("x (d)" if a == 0 else "z (d)")
        ax.set_title(title, fontsize=9)
    side.set_ylabel("y (d)")
    fig.colorbar(discs, ax=cross, label="u (downslope velocity, (g d)$^{1/2}$)")
    fig.suptitle(f"snapshot at t = {units.from_si('time', store.time[k]):.1f} (d/g)$^{{1/2}}$")
    written = [save_figure(fig, directory / "flow_snapshot.png")]
    maps = results.maps
    fig, axes = new_figure(1, 2, figsize=(10, 5), sharey=True)
    for ax, name, label in zip(axes, ("velocity_x", "granular_temperature"), ("u, (g d)$^{1/2}$", "T about u(y, z), g d")):
        mesh = ax.pcolormesh(maps["z"], results.y, maps[name], shading="nearest", cmap="viridis")
        fig.colorbar(mesh, ax=ax, label=label)
        ax.set_xlabel("z (d)")
    axes[0].set_ylabel("y (d)")
    written.append(save_figure(fig, directory / "yz_maps.png"))
    return written
