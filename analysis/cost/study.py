"""`surfaceflow cost`: what accuracy costs in time, measured on one scene.

Four families of settings, each measured against its own most accurate member:

* ``stiffness`` — Young's modulus E × ``youngs_factors`` at the scene's timestep fraction; reference:
  the stiffest. ``timestep`` — the timestep fraction at the scene's E; reference: the smallest. Each
  setting is a real LIGGGHTS run (prepare and flow, :func:`analysis.pipeline.verify.verify` into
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

A setting is acceptable when every headline change is within ``tolerance`` (default ``COST_TOLERANCE``
of :mod:`analysis.criteria`, 3 %) and resolved to it (σ ≤ tolerance: a comparison noisier than
the tolerance cannot vouch for a setting), and every profile's rms difference in excess of its noise,
√(rms² − noise²), is within the tolerance. The recommended setting of a family is its cheapest
acceptable one, the reference when none is (coarse-graining: the acceptable one with the smallest
profile error √(excess² + noise²), noise being the profile's own standard error — CPU time is seconds
either way; averaging: the shortest t whose predicted 2σ (2τ/t)^½ σ₁ is within the tolerance for every headline number).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dem_cases.scene import Scene, scene_from_mapping
from liggghts_inputs.records import RunRecord
from liggghts_inputs.run import RUN_FILE
from surfaceflow.analytical import check_dense_layer_exists, solve_analytical, stopping_angle
from surfaceflow.infra.errors import InputError, InvalidParameter, check_real
from surfaceflow.infra.files import directory_lock, refuse_links
from surfaceflow.infra.records import plain_json
from surfaceflow.infra.timeseries import averaging_time_errors
from surfaceflow.parameters import TheoryParameters

from ..criteria import COST_TOLERANCE, SIGMAS
from ..judging.measured import dem_numbers, per_block_numbers
from ..judging.origins import not_applicable
from ..judging.theory_numbers import analytical_numbers, full_numbers
from ..particles.store import ParticleStore
from ..pipeline.verify import verify
from ..profiles.coarse_grain import CoarseGrainer
from ..profiles.profile_file import read_profiles
from ..records import ComparisonReport
from .errors import HEADLINE, PROFILES, acceptable, number_errors, setting_errors
from .output import OUTPUTS, write_cost

YOUNGS_FACTORS = (0.1, 1.0, 10.0)
TIMESTEP_FRACTIONS = (0.05, 0.15, 0.25)
KERNEL_SETTINGS = (("heaviside", 0.25), ("heaviside", 0.5), ("heaviside", 1.0), ("heaviside", 2.0),
                   ("gauss", 0.25), ("gauss", 0.5), ("gauss", 1.0), ("lucy", 1.0), ("lucy", 2.0), ("lucy", 4.0))
FULL_TOLERANCES = (1e-2, 1e-3, 1e-4)
AVERAGING_RUN_FACTOR = 4.0


@dataclass(frozen=True)
class CostSettings:
    """What a study measures (validated on construction)."""

    youngs_factors: tuple = YOUNGS_FACTORS
    timestep_fractions: tuple = TIMESTEP_FRACTIONS
    kernels: tuple = KERNEL_SETTINGS
    tolerance: float = COST_TOLERANCE
    full_tolerances: tuple = FULL_TOLERANCES
    #: the averaging-time run flows this many times the scene's flow time (enough windows past 5τ)
    averaging_run_factor: float = AVERAGING_RUN_FACTOR

    def __post_init__(self):
        check_real("tolerance", self.tolerance, 0.0, 1.0)
        check_real("averaging_run_factor", self.averaging_run_factor, 1.0, 100.0, low_open=False)
        if len(self.youngs_factors) < 3 or len(self.timestep_fractions) < 3:
            raise InputError("a cost study needs at least 3 Young's moduli and 3 timestep fractions")


class CostStudy:
    """The cost study of one scene into ``out_dir`` (configure, ``run()``, then ``results``)."""

    def __init__(self, scene: Scene, out_dir, np_ranks: int = 1, settings: CostSettings = CostSettings(),
                 progress=None):
        self.scene, self.out, self.np_ranks, self.settings = scene, Path(out_dir), np_ranks, settings
        self.progress = progress or (lambda text: None)
        self.results: dict | None = None

    # -- DEM numerics ---------------------------------------------------------------------------
    def _fixed_length(self) -> dict:
        """The scene as data, its flow one stage of flow_time: a cost is priced on runs of known length,
        never on chunks that stop when the flow happens to be steady (numerics.max_flow_time and the chunks'
        stopping rules dropped)."""
        data = self.scene.as_dict()
        for key in ("max_flow_time", "target_stderr", "min_steady_window"):
            data["numerics"].pop(key, None)
        return data

    def _variant(self, youngs: float, fraction: float) -> Scene:
        data = self._fixed_length()
        data["material"]["youngs_modulus"] = youngs
        data["numerics"]["timestep_fraction"] = fraction
        return scene_from_mapping(data)

    def _wanted(self) -> list[tuple[float, float]]:
        """(Young's modulus, timestep fraction) of every run of the stiffness and timestep families, in order."""
        E0, f0 = self.scene["material.youngs_modulus"], self.scene["numerics.timestep_fraction"]
        s = self.settings
        wanted = [(E0 * k, f0) for k in s.youngs_factors] + [(E0, f) for f in s.timestep_fractions]
        return list(dict.fromkeys(wanted))

    @staticmethod
    def _label(youngs: float, fraction: float) -> str:
        return f"E{youngs:.3g}-dt{fraction:g}"

    def _averaging_scene(self) -> Scene:
        data = self._fixed_length()
        data["numerics"]["flow_time"] = self.scene["numerics.flow_time"] * self.settings.averaging_run_factor
        return scene_from_mapping(data)

    def dem_scenes(self) -> dict[str, Scene]:
        """Every DEM run of the study, by its directory under ``DIR/dem``: the variants of the stiffness and
        timestep families (``E<modulus>-dt<fraction>``) and ``averaging``. They depend on the scene and the
        settings only, so a second study of the same ones finds their runs done (verify's run stage is keyed
        by the scene's hash).

        Returns
        -------
        dict of str to Scene
        """
        return {**{self._label(E, f): self._variant(E, f) for E, f in self._wanted()},
                "averaging": self._averaging_scene()}

    def _run_variant(self, youngs: float, fraction: float) -> dict:
        label = self._label(youngs, fraction)
        directory = self.out / "dem" / label
        self.progress(f"cost: DEM run {label} (E = {youngs:.3g} Pa, timestep fraction {fraction:g})")
        verify(self._variant(youngs, fraction), directory, np_ranks=self.np_ranks,
               progress=lambda text: self.progress(f"  {label} {text}"))
        run = RunRecord.read(directory / "run" / RUN_FILE)
        profiles = read_profiles(directory / "profiles.h5")
        numbers, errs = dem_numbers(profiles, self.scene.tan_theta, self.scene["sidewalls.gap"])
        return {"label": label, "youngs_modulus": youngs, "timestep_fraction": fraction,
                "directory": str(directory.relative_to(self.out)), "wall_time_s": run.wall_time_s,
                "prepare_s": run.stages["prepare"].wall_time_s, "flow_s": run.stages["flow"].wall_time_s,
                "numbers": numbers, "stderr": errs, "_profiles": profiles}

    def _dem_family(self, family: str, runs: list[dict], reference: dict) -> dict:
        rows = []
        for r in runs:
            errors = setting_errors(r["_profiles"], reference["_profiles"], self.scene.tan_theta, self.scene["sidewalls.gap"],
                             paired=False)
            rows.append({"setting": r["label"], "youngs_modulus": r["youngs_modulus"],
                         "timestep_fraction": r["timestep_fraction"], "wall_time_s": r["wall_time_s"],
                         "reference": r is reference, "errors": errors,
                         "acceptable": acceptable(errors, self.settings.tolerance)})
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
        directory = self.out / "dem" / "averaging"
        verify(self._averaging_scene(), directory, np_ranks=self.np_ranks,
               progress=lambda text: self.progress(f"  averaging {text}"))
        return directory / "particles.h5"

    def _frame_series(self, store_path: Path, t_start: float | None) -> tuple[float, float, dict]:
        """(snapshot interval, first time, {headline name: (n,) per-frame values, or why there are none})."""
        tan, W = self.scene.tan_theta, self.scene["sidewalls.gap"]
        with ParticleStore(store_path) as store:
            frames = CoarseGrainer(store, t_start=t_start, block_snapshots=1, order=False).run().results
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
        return frames.meta.snapshot_interval, frames.meta.t_start, series

    def _blocking(self, series: dict, dt: float) -> tuple[list, dict]:
        """Window lengths (1 .. n/3 frames, geometric) and the blocking analysis of each series."""
        n = max([x.size for x in series.values() if not isinstance(x, str)], default=6)
        windows = sorted({int(w) for w in np.geomspace(1, max(1, n // 3), 12).astype(int)})
        return windows, {name: ({"available": False, "reason": x} if isinstance(x, str) else
                                {"available": True, **averaging_time_errors(x, dt, windows, self.settings.tolerance, SIGMAS)})
                         for name, x in series.items()}

    def _averaging(self, base: dict, long_store: Path) -> dict:
        """Blocking on the scene's own run (its averaging window: the table and the recommendation),
        and on the same run continued ``averaging_run_factor`` times longer: whether the 1/√t law
        goes on holding, and the drift between the first and the last fifth of the long run."""
        base_dir = self.out / base["directory"]
        since = RunRecord.read(base_dir / "run" / RUN_FILE).steady_since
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
            CoarseGrainer(store, *finest, order=False).run()  # compiles the numba sums before anything is timed
            for kernel, width in settings:
                start = time.process_time()
                res = CoarseGrainer(store, kernel, width, order=False).run().results
                results[(kernel, width)] = (res, time.process_time() - start)
        ref, _ = results[finest]
        rows = []
        for (kernel, width), (res, cpu) in results.items():
            errors = setting_errors(res, ref, tan, W, paired=True)
            noise = {name: errors[name]["noise"] for name, _ in PROFILES}
            rows.append({"setting": f"{kernel} {width:g}", "kernel": kernel, "width": width, "wall_time_s": cpu,
                         "points": int(res.y.size), "errors": errors, "noise": noise,
                         "reference": (kernel, width) == finest,
                         "acceptable": acceptable(errors, self.settings.tolerance)})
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
    def _theory(self, base_report: ComparisonReport, base: dict) -> dict:
        from surfaceflow.branch import sweep_full
        from surfaceflow.full import solve_full

        par = {k: v.value for k, v in base_report.parameters.items()}
        tan = self.scene.tan_theta
        if par.get("alpha") is None or not par.get("mu_w"):
            return {"family": "theory", "rows": [], "error": base_report.theory.error}
        try:
            params = TheoryParameters(e=par["e"], alpha=par["alpha"], c=par["c"], mu_w=par["mu_w"],
                                      W=self.scene["sidewalls.gap"])
            check_dense_layer_exists(params)
        except InvalidParameter as exc:  # e.g. a measured α ≥ k(e): the theory does not apply
            return {"family": "theory", "rows": [], "error": not_applicable(base_report.parameters, exc)}
        analytical, seconds = _timed(lambda: solve_analytical(params, [tan]), repeat=20)
        a_numbers = analytical_numbers(analytical)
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
        r_numbers = full_numbers(ref)
        none = {k: None for k in HEADLINE}
        rows.append({"setting": "analytical (paper)", "wall_time_s": seconds, "against": f"full, tol {finest:g}",
                     "errors": number_errors(a_numbers, none, r_numbers, none)})
        for tol, (sol, sec) in fulls.items():
            numbers = full_numbers(sol) if sol.success else none
            rows.append({"setting": f"full, tol {tol:g}", "wall_time_s": sec, "against": f"full, tol {finest:g}",
                         "reference": tol == finest, "errors": number_errors(numbers, none, r_numbers, none)})
        rows.append({"setting": "model error: full vs DEM", "wall_time_s": fulls[finest][1] + base["wall_time_s"],
                     "against": f"DEM {base['label']}",
                     "errors": number_errors(r_numbers, none, base["numbers"], base["stderr"])})
        for r in rows:
            r["recommended"] = False
        return {"family": "theory", "parameters": params.as_dict(), "tan_theta": tan, "rows": rows}

    # -- the study ------------------------------------------------------------------------------
    def run(self) -> "CostStudy":
        """Run the study in its directory, locked.

        Returns
        -------
        CostStudy
            ``self``, with ``self.results``.

        Raises
        ------
        InputError
            Where the directory is in use by another process or holds a symbolic link where an output goes.
        """
        with directory_lock(self.out):
            refuse_links(self.out, list(OUTPUTS))
            self.results = self._run_locked()
        return self

    def _run_locked(self) -> dict:
        E0, f0 = self.scene["material.youngs_modulus"], self.scene["numerics.timestep_fraction"]
        s = self.settings
        runs = {(E, f): self._run_variant(E, f) for E, f in self._wanted()}
        stiffness = [runs[(E0 * k, f0)] for k in sorted(s.youngs_factors)]
        timestep = [runs[(E0, f)] for f in sorted(s.timestep_fractions)]
        base = runs.get((E0, f0)) or stiffness[0]
        base_dir = self.out / base["directory"]
        base_report = ComparisonReport.read(base_dir / "report.json")
        self.progress("cost: averaging time (a longer run of the scene, frame by frame)")
        averaging = self._averaging(base, self._averaging_run())
        self.progress("cost: coarse-graining kernels and widths")
        cg = self._coarse_graining(base_dir / "particles.h5")
        self.progress("cost: theory (analytical and full)")
        theory = self._theory(base_report, base)
        families = [self._dem_family("stiffness", stiffness, stiffness[-1]),
                    self._dem_family("timestep", timestep, timestep[0]), averaging, cg, theory]
        results = plain_json({"scene": self.scene.name, "scene_hash": self.scene.scene_hash(), "np": self.np_ranks,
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
