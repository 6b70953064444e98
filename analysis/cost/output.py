"""The cost study as files: cost.json, cost.md (the table) and cost.png (error against wall time, and
the standard error against averaging time), written atomically."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from surfaceflow.infra.files import write_text_atomic
from surfaceflow.infra.plotting import new_figure, save_figure

from .errors import worst_error

OUTPUTS = ("cost.json", "cost.md", "cost.png")


def _cell(e: dict) -> str:
    if e is None or e["error"] is None:
        return "–"
    if "excess" in e:  # a profile: rms difference and its noise floor
        return f"{100 * e['error']:.2f} % (noise {100 * e['stderr']:.2f})"
    if e.get("stderr") is None:
        return f"{100 * e['error']:+.2f} %"
    return f"{100 * e['error']:+.2f} ± {100 * e['stderr']:.2f} %"


COLUMNS = (("holdup", "holdup"), ("flow_rate", "q"), ("surface_velocity", "u_surface"),
           ("velocity", "u(y) rms"), ("volume_fraction", "ν(y) rms"))
MEANING = {"stiffness": "change from the stiffest run", "timestep": "change from the smallest timestep",
           "averaging": "relative standard error of an average over t (measured by blocking)",
           "coarse-graining": "change from the finest heaviside bins (wall time: CPU of the coarse-graining)",
           "theory": "analytical and coarse-tolerance full against the finest full solution; full against the DEM"}


def markdown(results: dict) -> str:
    """cost.md: the measured machine, the criteria, the recommendation and one row per setting.

    Parameters
    ----------
    results : dict

    Returns
    -------
    str
    """
    rec = results["recommended"]
    lines = [f"# What accuracy costs: scene `{results['scene']}` ({results['scene_hash']})", "",
             f"Measured on {results['machine']['platform']}, {results['machine']['cpus']} CPUs, LIGGGHTS on "
             f"{results['np']} rank(s). Errors are relative (profiles: rms over the flowing layer of Δu/u_surface and "
             f"Δν/max ν, with the rms of their noise) ± one standard error. A setting is acceptable when every "
             f"headline change is within {100 * results['tolerance']:g} % and resolved to it (standard error ≤ "
             f"{100 * results['tolerance']:g} %) and every profile's rms difference in excess of its "
             f"noise is within {100 * results['tolerance']:g} %. Recommended: " + ", ".join(f"{k} = {v:.4g}" if isinstance(v, float)
                                                                                  else f"{k} = {v}" for k, v in rec.items())
             + ".", "",
             "| family | setting | wall time (s) | " + " | ".join(c for _, c in COLUMNS) + " | |",
             "|---|---|---|" + "---|" * len(COLUMNS) + "---|"]
    for fam in results["families"]:
        if fam.get("error"):
            lines.append(f"| {fam['family']} | not measured: {fam['error']} | | | | | | | |")
        for r in fam["rows"]:
            mark = ", ".join(m for m, on in (("reference", r.get("reference")), ("acceptable", r.get("acceptable")),
                                             ("**recommended**", r.get("recommended"))) if on)
            lines.append(f"| {fam['family']} | {r['setting']} | {r['wall_time_s']:.3g} | "
                         + " | ".join(_cell(r["errors"].get(k)) for k, _ in COLUMNS) + f" | {mark} |")
    lines += ["", "Families: " + "; ".join(f"**{k}** — {v}" for k, v in MEANING.items()) + "."]
    av = next(f for f in results["families"] if f["family"] == "averaging")
    for name, q in av["quantities"].items():
        if q["available"]:
            slope = "–" if q["slope_past_5tau"] is None else f"{q['slope_past_5tau']:.2f}"
            past = [w for w in q["windows"] if w["t"] >= q["holds_from_t"]]
            ratios = ", ".join(f"{w['stderr'] / w['predicted']:.2f} at t = {w['t']:.3g} ({w['windows']} windows)"
                               for w in past)
            below = [w for w in q["windows"] if w["t"] < q["correlation_time"]]
            fails = (f"below τ it fails (measured/predicted {below[0]['stderr'] / below[0]['predicted']:.2f} at "
                     f"t = {below[0]['t']:.3g})" if below else "no window below τ")
            lines.append(f"- {name}: correlation time τ = {q['correlation_time']:.3g} (d/g)^1/2; measured/predicted "
                         f"standard error for t ≥ 5τ: {ratios or 'no window'}; slope {slope} (−1/2 expected); "
                         f"{sum(w['consistent'] for w in past)} of {len(past)} windows past 5τ agree with σ₁(2τ/t)^½ "
                         f"within sampling; {fails}; {100 * results['tolerance']:g} % at 2σ needs "
                         f"t ≈ {q['t_for_tolerance']:.3g}.")
        else:
            lines.append(f"- {name}: no averaging-time analysis ({q['reason']}).")
    long = av["long_run"]
    for name, q in long["quantities"].items():
        if q["available"]:
            d = q["drift"]
            ratios = ", ".join(f"{w['stderr'] / w['predicted']:.2f} at t = {w['t']:.3g}" for w in q["windows"]
                               if w["t"] >= q["holds_from_t"])
            lines.append(f"- long run ({long['flow_time']:g} (d/g)^1/2), {name}: mean {d['first_fifth']:.4g} over the first "
                         f"fifth, {d['last_fifth']:.4g} over the last ({100 * d['relative']:+.1f} %); τ = "
                         f"{q['correlation_time']:.3g}; measured/predicted standard error past 5τ: {ratios or 'no window'}.")
    return "\n".join(lines) + "\n"


STYLES = {"stiffness": "o", "timestep": "s", "averaging": "^", "coarse-graining": "D", "theory": "v"}


def write_cost(directory, results: dict) -> list[str]:
    """cost.json, cost.md and cost.png (error against wall time, log–log), each written atomically.

    Parameters
    ----------
    directory : str or path-like
    results : dict

    Returns
    -------
    list of str
        The names written.
    """

    directory = Path(directory)
    write_text_atomic(directory / "cost.json", json.dumps(results, indent=1, allow_nan=False) + "\n")
    write_text_atomic(directory / "cost.md", markdown(results))
    fig, (ax, av) = new_figure(1, 2, figsize=(11, 4.6))
    for fam in results["families"]:
        points = [(r["wall_time_s"], worst_error(r["errors"]), r.get("recommended")) for r in fam["rows"]]
        points = sorted(p for p in points if p[1] and p[0] > 0)  # a reference (error 0) has no place on a log axis
        if not points:
            continue
        ax.plot([p[0] for p in points], [p[1] for p in points], STYLES[fam["family"]], label=fam["family"],
                ls="-" if fam["family"] in ("stiffness", "timestep", "averaging") else "none", lw=0.8)
        for x, y, rec in points:
            if rec:
                ax.plot([x], [y], "*", ms=16, mfc="none", mec="k")
    ax.axhline(results["tolerance"], color="0.5", ls="--", lw=0.8, label=f"tolerance {100 * results['tolerance']:g} %")
    ax.plot([], [], "*", ms=12, mfc="none", mec="k", label="recommended")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("wall time (s)")
    ax.set_ylabel("largest relative error")
    ax.set_title(f"what accuracy costs: {results['scene']}", fontsize=9)
    ax.legend(fontsize=7)
    averaging = next(f for f in results["families"] if f["family"] == "averaging")
    for (name, q), color in zip(averaging["quantities"].items(), ("C0", "C1", "C2")):
        if not q["available"]:
            continue
        t = np.array([w["t"] for w in q["windows"]])
        scale = abs(q["mean"])
        av.errorbar(t, [w["stderr"] / scale for w in q["windows"]],
                    yerr=[w["stderr_uncertainty"] / scale for w in q["windows"]], fmt="o", color=color, ms=4, label=name)
        av.plot(t, [w["predicted"] / scale for w in q["windows"]], "-", color=color, lw=0.8)
        av.axvline(q["holds_from_t"], color=color, ls=":", lw=0.8)
        lq = averaging["long_run"]["quantities"][name]
        if lq["available"]:
            av.plot([w["t"] for w in lq["windows"]], [w["stderr"] / abs(lq["mean"]) for w in lq["windows"]], "o",
                    mfc="none", color=color, ms=4)
    av.plot([], [], "k-", lw=0.8, label=r"$\sigma_1\sqrt{2\tau/t}$")
    av.plot([], [], "k:", lw=0.8, label=r"$t = 5\tau$")
    av.plot([], [], "ko", mfc="none", ms=4, label=f"run continued to {averaging['long_run']['flow_time']:g}")
    av.set_xscale("log")
    av.set_yscale("log")
    av.set_xlabel(r"averaging time t ($(d/g)^{1/2}$)")
    av.set_ylabel("relative standard error of the average")
    av.set_title("averaging time (blocking of the frame series)", fontsize=9)
    av.legend(fontsize=7)
    return ["cost.json", "cost.md", save_figure(fig, directory / "cost.png")]
