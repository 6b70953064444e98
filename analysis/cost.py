"""`surfaceflow cost`: what accuracy costs in time, measured on one scene.

Four families of settings, each measured against its own most accurate member:

* ``stiffness`` — Young's modulus E × ``youngs_factors`` at the scene's timestep fraction; reference:
  the stiffest. ``timestep`` — the timestep fraction at the scene's E; reference: the smallest. Each
  setting is a real LIGGGHTS run (prepare and flow, :func:`analysis.verify.verify` into
  ``DIR/dem/<label>``, so an interrupted study resumes); its cost is the run's wall time.
* ``averaging`` — the scene as given run ``averaging_run_factor`` (4) times longer, so that many
  windows lie past 5τ, coarse-grained frame by frame; the standard error of an average over a time t is measured directly as the scatter of the means of
  non-overlapping windows of length t (blocking, Flyvbjerg & Petersen 1989) and set beside the
  prediction σ₁ (2τ/t)^½ for t ≫ τ (σ₁ the scatter of single frames, τ the integrated
  autocorrelation time). Cost: the base run's prepare time plus the flow time up to the averaging
  start plus t, at the base run's measured rate.
* ``coarse-graining`` — kernels and widths on the scene's run; bias against the finest heaviside bins,
  noise = the profiles' standard errors; cost: the CPU time of the coarse-graining (numba compiled
  once before timing).
* ``theory`` — the analytical solution against the full solution (finest tolerance), and the full
  solution at coarser tolerances, with the wall time of one case; and the full solution against the
  DEM (the model error beside the simulation error), with the theory's parameters of the scene's
  verify report.

Errors: for the headline numbers (holdup, flow rate q, surface velocity) the relative change from the
reference ± its standard error (of two runs: the errors combined; of one run coarse-grained twice: the
scatter of the blocks' differences, in which the shared noise cancels); for the profiles the root mean
square over the reference's flowing layer of Δu / u_surface and Δν / max ν, with the rms of its noise.

A setting is acceptable when every headline change is within ``tolerance`` (default 3 %, a fifth of
the 15 % model tolerance of ``compare``) and resolved to it (σ ≤ tolerance: a comparison noisier than
the tolerance cannot vouch for a setting), and every profile's rms difference in excess of its noise,
√(rms² − noise²), is within the tolerance. The recommended setting of a family is its cheapest
acceptable one, the reference when none is (coarse-graining: the acceptable one with the smallest
profile error √(excess² + noise²), noise being the profile's own standard error — CPU time is seconds
either way; averaging: the shortest t whose predicted 2σ (2τ/t)^½ σ₁ is within the tolerance for every headline number).
"""
from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dem_cases.scene import Scene, scene_from_mapping
from surfaceflow.analytical import check_dense_layer_exists, solve_analytical, stopping_angle
from surfaceflow.atomic import directory_lock, refuse_links, write_text_atomic
from surfaceflow.parameters import InputError, TheoryParameters, check_real

from .coarse_grain import CoarseGrainer, CoarseGrainResults, integrated_autocorrelation_time, read_profiles
from .compare import _json_ready, dem_numbers, per_block_numbers
from .store import ParticleStore
from .verify import verify

HEADLINE = ("holdup", "flow_rate", "surface_velocity")
PROFILES = (("velocity", "velocity_x"), ("volume_fraction", "volume_fraction"))
YOUNGS_FACTORS = (0.1, 1.0, 10.0)
TIMESTEP_FRACTIONS = (0.05, 0.15, 0.25)
KERNEL_SETTINGS = (("heaviside", 0.25), ("heaviside", 0.5), ("heaviside", 1.0), ("heaviside", 2.0),
                   ("gauss", 0.25), ("gauss", 0.5), ("gauss", 1.0), ("lucy", 1.0), ("lucy", 2.0), ("lucy", 4.0))
FULL_TOLERANCES = (1e-2, 1e-3, 1e-4)
TOLERANCE = 0.03
SIGMAS = 2.0
#: The 1/√t law of a time average is used from this many correlation times on.
HOLDS_FROM = 5.0
AVERAGING_RUN_FACTOR = 4.0
OUTPUTS = ("cost.json", "cost.md", "cost.png")


@dataclass(frozen=True)
class CostSettings:
    """What a study measures (validated on construction)."""

    youngs_factors: tuple = YOUNGS_FACTORS
    timestep_fractions: tuple = TIMESTEP_FRACTIONS
    kernels: tuple = KERNEL_SETTINGS
    tolerance: float = TOLERANCE
    full_tolerances: tuple = FULL_TOLERANCES
    #: the averaging-time run flows this many times the scene's flow time (enough windows past 5τ)
    averaging_run_factor: float = AVERAGING_RUN_FACTOR

    def __post_init__(self):
        check_real("--tolerance", self.tolerance, 0.0, 1.0)
        check_real("averaging_run_factor", self.averaging_run_factor, 1.0, 100.0, low_open=False)
        if len(self.youngs_factors) < 3 or len(self.timestep_fractions) < 3:
            raise InputError("a cost study needs at least 3 Young's moduli and 3 timestep fractions")


def _change(value, err, ref, ref_err):
    """(relative change, its standard error) of value against ref, or (None, None)."""
    if value is None or ref is None or ref == 0:
        return None, None
    sigma = math.hypot(err or 0.0, ref_err or 0.0)
    return value / ref - 1.0, sigma / abs(ref)


def _block_count(res: CoarseGrainResults) -> int:
    return next(iter(res.blocks.values())).shape[0]


def _number_errors(numbers: dict, errs: dict, ref_numbers: dict, ref_errs: dict) -> dict:
    """Relative change of each headline number from the reference and its standard error, the errors
    of the two combined (of two runs, of the theory, or of the theory against the DEM)."""
    out = {}
    for name in HEADLINE:
        change, sigma = _change(numbers.get(name), errs.get(name), ref_numbers.get(name), ref_errs.get(name))
        out[name] = {"error": change, "stderr": sigma}
    return out


def _headline_errors(res: CoarseGrainResults, ref: CoarseGrainResults, ref_numbers: dict, ref_errs: dict,
                     tan: float, W: float, paired: bool) -> dict:
    """:func:`_number_errors` of two profile sets; of one run coarse-grained twice (``paired``, same
    blocks) the standard error is the scatter of the blocks' differences (the shared noise cancels)."""
    out = _number_errors(*dem_numbers(res, tan, W), ref_numbers, ref_errs)
    if paired and _block_count(res) == _block_count(ref):
        blocks, ref_blocks = per_block_numbers(res, tan, W), per_block_numbers(ref, tan, W)
        for name, e in out.items():
            if e["error"] is None:
                continue
            diff = [None if a.get(name) is None or b.get(name) is None else a[name] - b[name]
                    for a, b in zip(blocks, ref_blocks)]
            e["stderr"] = None if None in diff else float(np.std(diff, ddof=1) / math.sqrt(len(diff))
                                                           / abs(ref_numbers[name]))
    return out


def _profile_errors(res: CoarseGrainResults, ref: CoarseGrainResults, ref_numbers: dict, paired: bool) -> dict:
    """rms over the reference's flowing layer of the profile differences (Δu/u_surface, Δν/max ν) and
    of their noise floor (standard errors combined, or of the blocks' differences when ``paired``);
    ``excess`` = √(rms² − floor²), the part of the difference that noise does not explain; ``noise``
    = the rms of ``res``'s own standard errors over that layer, on its own grid (same scale)."""
    y0, ys, us = ref_numbers.get("bed"), ref_numbers.get("surface"), ref_numbers.get("surface_velocity")
    if y0 is None or ys is None or not us:
        return {name: {"error": None, "stderr": None, "excess": None, "noise": None} for name, _ in PROFILES}
    flowing = (ref.y > y0) & (ref.y < ys)
    own_layer = (res.y > y0) & (res.y < ys)
    paired = paired and _block_count(res) == _block_count(ref)
    out = {}
    for name, field in PROFILES:
        scale = us if name == "velocity" else float(np.nanmax(ref.fields[field]))
        own = res.stderr[field][own_layer]
        own = own[np.isfinite(own)]
        noise_own = float(np.sqrt(np.mean(own ** 2)) / scale) if own.size else None
        value = np.interp(ref.y, res.y, res.fields[field], left=np.nan, right=np.nan)
        diff = (value - ref.fields[field])[flowing] / scale
        if paired:  # a loop over blocks (tens), each interpolation over the whole grid
            d = np.array([np.interp(ref.y, res.y, b, left=np.nan, right=np.nan) for b in res.blocks[field]])
            d = (d - ref.blocks[field])[:, flowing]
            noise = np.std(d, axis=0, ddof=1) / math.sqrt(d.shape[0]) / scale
        else:
            err = np.interp(ref.y, res.y, res.stderr[field], left=np.nan, right=np.nan)
            noise = np.hypot(err, ref.stderr[field])[flowing] / scale
        ok = np.isfinite(diff) & np.isfinite(noise)
        if not ok.any():
            out[name] = {"error": None, "stderr": None, "excess": None, "noise": noise_own}
            continue
        rms, floor = float(np.sqrt(np.mean(diff[ok] ** 2))), float(np.sqrt(np.mean(noise[ok] ** 2)))
        out[name] = {"error": rms, "stderr": floor, "excess": math.sqrt(max(rms * rms - floor * floor, 0.0)),
                     "noise": noise_own}
    return out


def _errors(res, ref, tan, W, paired: bool) -> dict:
    ref_numbers, ref_errs = dem_numbers(ref, tan, W)
    return {**_headline_errors(res, ref, ref_numbers, ref_errs, tan, W, paired),
            **_profile_errors(res, ref, ref_numbers, paired)}


def _acceptable(errors: dict, tolerance: float) -> bool:
    """Every headline change within the tolerance and resolved to it (σ ≤ tolerance: a comparison
    noisier than the tolerance cannot vouch for a setting); every profile's excess over its noise
    within it."""
    for e in errors.values():
        if e["error"] is None:
            return False
        if "excess" in e:
            if e["excess"] > tolerance:
                return False
        elif abs(e["error"]) > tolerance or e["stderr"] is None or e["stderr"] > tolerance:
            return False
    return True


def _worst(errors: dict) -> float | None:
    values = [abs(e["error"]) for e in errors.values() if e["error"] is not None]
    return max(values) if values else None


def averaging_time_errors(series: np.ndarray, dt: float, windows, tolerance: float) -> dict:
    """The standard error of a time average against the averaging time, measured by blocking.

    series : (n,) one number per frame, frames ``dt`` apart; windows : window lengths in frames.
    For each window length w (t = w·dt): the means of the ⌊n/w⌋ non-overlapping windows, whose scatter
    std(ddof=1) is the standard error of an average over t (its own uncertainty: SE/√(2(m−1)) for m
    windows), beside the prediction σ₁ √(2τ/t) that holds for t ≫ τ (σ₁ the scatter of single frames,
    τ the integrated autocorrelation time). ``slope_past_5tau``: the log–log slope of the measured
    SE over the windows with t ≥ 5τ (``holds_from_t``, where the prediction is within about 10 % for an
    exponentially correlated series) and at least 3 windows (−1/2 where the prediction holds);
    ``t_for_tolerance``: the t at which the predicted 2σ equals ``tolerance`` × |mean|; each window's
    ``consistent``: the measured SE within 2 sampling standard deviations, predicted/√(2(m−1)), of
    the prediction.
    """
    n = series.size
    mean, sigma1 = float(series.mean()), float(series.std(ddof=1))
    tau = integrated_autocorrelation_time(series) * dt
    rows = []
    for w in windows:  # a loop over window lengths (about ten); each is one reshape of the series
        m = n // w
        means = series[:m * w].reshape(m, w).mean(axis=1)
        se = float(means.std(ddof=1))
        predicted = sigma1 * math.sqrt(2 * tau / (w * dt))
        rows.append({"t": w * dt, "windows": m, "stderr": se, "stderr_uncertainty": se / math.sqrt(2 * (m - 1)),
                     "predicted": predicted,
                     # the law holds here if the measured SE is within 2σ of sampling (m windows) of it
                     "consistent": abs(se - predicted) <= 2 * predicted / math.sqrt(2 * (m - 1))})
    past = [r for r in rows if r["t"] >= HOLDS_FROM * tau and r["windows"] >= 3 and r["stderr"] > 0]
    slope = (float(np.polyfit(np.log([r["t"] for r in past]), np.log([r["stderr"] for r in past]), 1)[0])
             if len(past) >= 3 else None)
    target = tolerance * abs(mean) / SIGMAS
    needed = max(HOLDS_FROM * tau, 2 * tau * (sigma1 / target) ** 2) if target > 0 else None
    return {"mean": mean, "sigma_single_frame": sigma1, "correlation_time": tau, "windows": rows,
            "slope_past_5tau": slope, "holds_from_t": HOLDS_FROM * tau, "t_for_tolerance": needed}


class CostStudy:
    """The cost study of one scene into ``out_dir`` (configure, ``run()``, then ``results``)."""

    def __init__(self, scene: Scene, out_dir, np_ranks: int = 1, settings: CostSettings = CostSettings(),
                 progress=None):
        self.scene, self.out, self.np_ranks, self.settings = scene, Path(out_dir), np_ranks, settings
        self.progress = progress or (lambda text: None)
        self.results: dict | None = None

    # -- DEM numerics ---------------------------------------------------------------------------
    def _variant(self, youngs: float, fraction: float) -> Scene:
        data = self.scene.as_dict()
        data["material"]["youngs_modulus"] = youngs
        data["numerics"]["timestep_fraction"] = fraction
        return scene_from_mapping(data)

    def _run_variant(self, youngs: float, fraction: float) -> dict:
        label = f"E{youngs:.3g}-dt{fraction:g}"
        directory = self.out / "dem" / label
        self.progress(f"cost: DEM run {label} (E = {youngs:.3g} Pa, timestep fraction {fraction:g})")
        verify(self._variant(youngs, fraction), directory, np_ranks=self.np_ranks,
               progress=lambda text: self.progress(f"  {label} {text}"))
        run = json.loads((directory / "run" / "run.json").read_text())
        profiles = read_profiles(directory / "profiles.h5")
        numbers, errs = dem_numbers(profiles, self.scene.tan_theta, self.scene["sidewalls.gap"])
        stages = run["stages"]
        return {"label": label, "youngs_modulus": youngs, "timestep_fraction": fraction,
                "directory": str(directory.relative_to(self.out)), "wall_time_s": run["wall_time_s"],
                "prepare_s": stages["prepare"]["wall_time_s"], "flow_s": stages["flow"]["wall_time_s"],
                "numbers": numbers, "stderr": errs, "_profiles": profiles}

    def _dem_family(self, family: str, runs: list[dict], reference: dict) -> dict:
        rows = []
        for r in runs:
            errors = _errors(r["_profiles"], reference["_profiles"], self.scene.tan_theta, self.scene["sidewalls.gap"],
                             paired=False)
            rows.append({"setting": r["label"], "youngs_modulus": r["youngs_modulus"],
                         "timestep_fraction": r["timestep_fraction"], "wall_time_s": r["wall_time_s"],
                         "reference": r is reference, "errors": errors,
                         "acceptable": _acceptable(errors, self.settings.tolerance)})
        ok = [row for row in rows if row["acceptable"]]
        recommended = min(ok, key=lambda row: row["wall_time_s"])["setting"] if ok else reference["label"]
        for row in rows:
            row["recommended"] = row["setting"] == recommended
        return {"family": family, "reference": reference["label"], "rows": rows, "recommended": recommended}

    # -- averaging time -------------------------------------------------------------------------
    def _averaging_run(self) -> Path:
        """The scene as given, flowing ``averaging_run_factor`` times longer (same snapshots): the
        particle store of ``DIR/dem/averaging``. Its own wall time is not used (the cost of a t-average
        is priced at the base run's rate), so it may share the machine."""
        data = self.scene.as_dict()
        data["numerics"]["flow_time"] = self.scene["numerics.flow_time"] * self.settings.averaging_run_factor
        directory = self.out / "dem" / "averaging"
        verify(scene_from_mapping(data), directory, np_ranks=self.np_ranks,
               progress=lambda text: self.progress(f"  averaging {text}"))
        return directory / "particles.h5"

    def _frame_series(self, store_path: Path, t_start: float | None) -> tuple[float, float, dict]:
        """(snapshot interval, first time, {headline name: (n,) per-frame values, or why there are none})."""
        tan, W = self.scene.tan_theta, self.scene["sidewalls.gap"]
        with ParticleStore(store_path) as store:
            frames = CoarseGrainer(store, t_start=t_start, block_snapshots=1).run().results
        per_frame = per_block_numbers(frames, tan, W)
        series = {}
        for name in HEADLINE:
            x = np.array([np.nan if f.get(name) is None else f[name] for f in per_frame], dtype=float)
            if x.size < 6:
                series[name] = f"{x.size} frames (need >= 6)"
            elif not np.all(np.isfinite(x)):
                series[name] = f"undefined in {int(np.sum(~np.isfinite(x)))} of {x.size} frames"
            else:
                series[name] = x
        return frames.attrs["snapshot_interval"], frames.attrs["t_start"], series

    def _blocking(self, series: dict, dt: float) -> tuple[list, dict]:
        """Window lengths (1 .. n/3 frames, geometric) and the blocking analysis of each series."""
        n = max([x.size for x in series.values() if not isinstance(x, str)], default=6)
        windows = sorted({int(w) for w in np.geomspace(1, max(1, n // 3), 12).astype(int)})
        return windows, {name: ({"available": False, "reason": x} if isinstance(x, str) else
                                {"available": True, **averaging_time_errors(x, dt, windows, self.settings.tolerance)})
                         for name, x in series.items()}

    def _averaging(self, base: dict, long_store: Path) -> dict:
        """Blocking on the scene's own run (its averaging window: the table and the recommendation),
        and on the same run continued ``averaging_run_factor`` times longer: whether the 1/√t law
        goes on holding, and the drift between the first and the last fifth of the long run."""
        base_dir = self.out / base["directory"]
        base_run = json.loads((base_dir / "run" / "run.json").read_text())
        since = (base_run.get("steady") or {}).get("since")
        dt, t_transient, series = self._frame_series(base_dir / "particles.h5", since)
        windows, quantities = self._blocking(series, dt)
        # the long run is the base run continued (same pile, same inputs up to the base's flow time): it is
        # averaged from the base's steady time, since the steady-state test of a long run alone moves later
        # with every 5 % excursion of a window mean (liggghts_inputs.steady)
        dt_long, _, long_series = self._frame_series(long_store, since)
        _, long_quantities = self._blocking(long_series, dt_long)
        for name, x in long_series.items():
            if not isinstance(x, str):
                fifth = max(1, x.size // 5)
                first, last = float(x[:fifth].mean()), float(x[-fifth:].mean())
                long_quantities[name]["drift"] = {"first_fifth": first, "last_fifth": last,
                                                 "relative": last / first - 1.0 if first else None,
                                                 "span": x.size * dt_long}
        flow_rate_s = base["flow_s"] / self.scene["numerics.flow_time"]  # wall seconds per (d/g)^1/2 of the base run
        prepare_s = base["prepare_s"]
        available = [q for q in quantities.values() if q["available"]]
        rows = []
        for i, w in enumerate(windows):
            t = w * dt
            errors = {name: ({"error": q["windows"][i]["stderr"] / abs(q["mean"]),
                              "stderr": q["windows"][i]["stderr_uncertainty"] / abs(q["mean"])}
                             if q["available"] else {"error": None, "stderr": None})
                      for name, q in quantities.items()}
            rows.append({"setting": f"average over {t:.3g}", "averaging_time": t, "errors": errors,
                         "wall_time_s": prepare_s + flow_rate_s * (t_transient + t), "recommended": False})
        needed = max((q["t_for_tolerance"] for q in available), default=None)
        if needed is not None:  # predicted, from σ₁ (2τ/t)^½: it need not be one of the windows
            rows.append({"setting": f"average over {needed:.3g} (predicted)", "averaging_time": needed,
                         "errors": {name: ({"error": q["sigma_single_frame"] * math.sqrt(2 * q["correlation_time"] / needed)
                                            / abs(q["mean"]), "stderr": None} if q["available"]
                                           else {"error": None, "stderr": None}) for name, q in quantities.items()},
                         "wall_time_s": prepare_s + flow_rate_s * (t_transient + needed), "recommended": True,
                         "predicted": True})
        return {"family": "averaging", "source": base["label"], "snapshot_interval": dt,
                "averaging_start": t_transient, "quantities": quantities, "rows": rows,
                "long_run": {"flow_time": self.scene["numerics.flow_time"] * self.settings.averaging_run_factor,
                             "quantities": long_quantities},
                "recommended": None if needed is None else {"averaging_time": needed,
                                                            "flow_time": t_transient + needed}}

    # -- coarse-graining ------------------------------------------------------------------------
    def _coarse_graining(self, store_path: Path) -> dict:
        tan, W = self.scene.tan_theta, self.scene["sidewalls.gap"]
        settings = self.settings.kernels
        finest = min((s for s in settings if s[0] == "heaviside"), key=lambda s: s[1])
        results = {}
        with ParticleStore(store_path) as store:
            CoarseGrainer(store, *finest).run()  # compiles the numba sums before anything is timed
            for kernel, width in settings:
                start = time.process_time()
                res = CoarseGrainer(store, kernel, width).run().results
                results[(kernel, width)] = (res, time.process_time() - start)
        ref, _ = results[finest]
        rows = []
        for (kernel, width), (res, cpu) in results.items():
            errors = _errors(res, ref, tan, W, paired=True)
            noise = {name: errors[name]["noise"] for name, _ in PROFILES}
            rows.append({"setting": f"{kernel} {width:g}", "kernel": kernel, "width": width, "wall_time_s": cpu,
                         "points": int(res.y.size), "errors": errors, "noise": noise,
                         "reference": (kernel, width) == finest,
                         "acceptable": _acceptable(errors, self.settings.tolerance)})
        for r in rows:  # bias and noise together: what a profile at this setting is off by
            r["profile_error"] = max(math.hypot(r["errors"][name]["excess"] or 0.0, r["noise"][name] or 0.0)
                                     for name, _ in PROFILES)
        ok = [r for r in rows if r["acceptable"]]
        recommended = (min(ok, key=lambda r: (r["profile_error"], r["wall_time_s"])) if ok else rows[0])["setting"]
        for r in rows:
            r["recommended"] = r["setting"] == recommended
        return {"family": "coarse-graining", "reference": f"{finest[0]} {finest[1]:g}", "rows": rows,
                "recommended": recommended, "cpu_time": "process time of CoarseGrainer.run()"}

    # -- theory ---------------------------------------------------------------------------------
    def _theory(self, base_report: dict, base: dict) -> dict:
        from surfaceflow.full import solve_full, sweep_full

        par = {k: v["value"] for k, v in base_report["parameters"].items()}
        tan = self.scene.tan_theta
        if par.get("alpha") is None or not par.get("mu_w"):
            return {"family": "theory", "rows": [], "error": base_report["theory"]["error"]}
        try:
            params = TheoryParameters(e=par["e"], alpha=par["alpha"], c=par["c"], mu_w=par["mu_w"],
                                      W=self.scene["sidewalls.gap"])
            check_dense_layer_exists(params)
        except InputError as exc:  # e.g. a measured α ≥ k(e): the theory does not apply
            return {"family": "theory", "rows": [], "error": str(exc)}
        analytical, seconds = _timed(lambda: solve_analytical(params, [tan]), repeat=20)
        a_numbers = {"holdup": float(analytical.holdup[0]), "flow_rate": float(analytical.q[0]),
                     "surface_velocity": _analytical_surface_velocity(analytical)}
        fulls = {}
        for tol in self.settings.full_tolerances:
            sol, sec = _timed(lambda: solve_full(params, tan, tol=tol), repeat=1)
            if not sol.success:  # continuation up from just above the stopping angle (`sweep_full`)
                angles = np.linspace(min(tan, float(stopping_angle(params)) + 0.01), tan, 6)
                sols, sec = _timed(lambda: sweep_full(params, list(angles), tol=tol), repeat=1)
                sol = sols[-1]
            fulls[tol] = (sol, sec)
        finest = min(fulls)
        ref, _ = fulls[finest]
        rows = []
        if not ref.success:
            return {"family": "theory", "rows": [], "error": f"the full solution did not converge: {ref.message}"}
        r_numbers = {"holdup": ref.holdup, "flow_rate": ref.q, "surface_velocity": _full_surface_velocity(ref)}
        none = {k: None for k in HEADLINE}
        rows.append({"setting": "analytical (paper)", "wall_time_s": seconds, "against": f"full, tol {finest:g}",
                     "errors": _number_errors(a_numbers, none, r_numbers, none)})
        for tol, (sol, sec) in fulls.items():
            numbers = ({"holdup": sol.holdup, "flow_rate": sol.q, "surface_velocity": _full_surface_velocity(sol)}
                       if sol.success else none)
            rows.append({"setting": f"full, tol {tol:g}", "wall_time_s": sec, "against": f"full, tol {finest:g}",
                         "reference": tol == finest, "errors": _number_errors(numbers, none, r_numbers, none)})
        rows.append({"setting": "model error: full vs DEM", "wall_time_s": fulls[finest][1] + base["wall_time_s"],
                     "against": f"DEM {base['label']}",
                     "errors": _number_errors(r_numbers, none, base["numbers"], base["stderr"])})
        for r in rows:
            r["recommended"] = False
        return {"family": "theory", "parameters": params.as_dict(), "tan_theta": tan, "rows": rows}

    # -- the study ------------------------------------------------------------------------------
    def run(self) -> "CostStudy":
        with directory_lock(self.out):
            refuse_links(self.out, list(OUTPUTS))
            self.results = self._run_locked()
        return self

    def _run_locked(self) -> dict:
        E0, f0 = self.scene["material.youngs_modulus"], self.scene["numerics.timestep_fraction"]
        s = self.settings
        wanted = [(E0 * k, f0) for k in s.youngs_factors] + [(E0, f) for f in s.timestep_fractions]
        runs = {}
        for E, f in wanted:
            if (E, f) not in runs:
                runs[(E, f)] = self._run_variant(E, f)
        stiffness = [runs[(E0 * k, f0)] for k in sorted(s.youngs_factors)]
        timestep = [runs[(E0, f)] for f in sorted(s.timestep_fractions)]
        base = runs.get((E0, f0)) or stiffness[0]
        base_dir = self.out / base["directory"]
        base_report = json.loads((base_dir / "report.json").read_text())
        self.progress("cost: averaging time (a longer run of the scene, frame by frame)")
        averaging = self._averaging(base, self._averaging_run())
        self.progress("cost: coarse-graining kernels and widths")
        cg = self._coarse_graining(base_dir / "particles.h5")
        self.progress("cost: theory (analytical and full)")
        theory = self._theory(base_report, base)
        families = [self._dem_family("stiffness", stiffness, stiffness[-1]),
                    self._dem_family("timestep", timestep, timestep[0]), averaging, cg, theory]
        results = _json_ready({"scene": self.scene.name, "scene_hash": self.scene.scene_hash(), "np": self.np_ranks,
                               "tolerance": s.tolerance, "sigmas": SIGMAS, "base": base["label"],
                               "families": families, "recommended": _recommended(families),
                               "machine": _machine()})
        written = write_cost(self.out, results)
        self.progress("cost: wrote " + ", ".join(written))
        return results


def _timed(work, repeat: int):
    best, value = math.inf, None
    for _ in range(repeat):
        start = time.perf_counter()
        value = work()
        best = min(best, time.perf_counter() - start)
    return value, best


def _analytical_surface_velocity(sol) -> float:
    prof = sol.profiles(n_dense=400, n_diffuse=100)
    return float(np.interp(float(sol.depth_at_volume_fraction(0.1)[0]), prof.y[0], prof.u[0]))


def _full_surface_velocity(sol) -> float:
    y, u = sol.profiles["y"][::-1], sol.profiles["u"][::-1]
    return float(np.interp(sol.depths["nu=0.1"], y, u))


def _recommended(families: list[dict]) -> dict:
    by = {f["family"]: f for f in families}
    pick = {}
    for fam, key in (("stiffness", "youngs_modulus"), ("timestep", "timestep_fraction")):
        row = next(r for r in by[fam]["rows"] if r["recommended"])
        pick[key] = row[key]
    cg = next(r for r in by["coarse-graining"]["rows"] if r["recommended"])
    pick["kernel"], pick["width"] = cg["kernel"], cg["width"]
    if by["averaging"]["recommended"]:
        pick["averaging_time"] = by["averaging"]["recommended"]["averaging_time"]
    return pick


def _machine() -> dict:
    import os
    import platform

    return {"platform": platform.platform(), "cpus": os.cpu_count(), "processor": platform.processor() or None}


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
    """cost.json, cost.md and cost.png (error against wall time, log–log), each written atomically."""
    import matplotlib.pyplot as plt  # the backend is set by surfaceflow.figures (Agg)
    from surfaceflow.figures import save_figure

    directory = Path(directory)
    write_text_atomic(directory / "cost.json", json.dumps(results, indent=1, allow_nan=False) + "\n")
    write_text_atomic(directory / "cost.md", markdown(results))
    fig, (ax, av) = plt.subplots(1, 2, figsize=(11, 4.6), constrained_layout=True)
    for fam in results["families"]:
        points = [(r["wall_time_s"], _worst(r["errors"]), r.get("recommended")) for r in fam["rows"]]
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
