"""Table I tested height by height: synthetic profiles built from Table I itself must recover its
coefficients (1), the singularity of G and the c of L they were built with; a perturbed copy must be caught;
real LIGGGHTS profiles of `default` give finite, sourced numbers."""
import functools
import json
import math
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest
from scipy.ndimage import gaussian_filter1d
from synthetic import profiles_meta

from analysis.criteria import SURFACE_NU
from analysis.profiles.coarse_grain import CoarseGrainResults
from analysis.profiles.profile_file import read_profiles
from analysis.records import Parameter
from analysis.studies.closures import RELATIONS, closure_tests, energy_balance_shear_rate, write_closures
from analysis.study_records import ClosuresRecord
from dem_cases import builtin_scene_text, scene_from_mapping
from liggghts_inputs.collisions import CollisionRecord
from surfaceflow.constitutive import (
    NU_SINGULAR,
    conductivity,
    correlation_length,
    density_gradient_conductivity,
    dissipation_rate,
    radial_distribution,
    shear_viscosity,
)

DATA = Path(__file__).parent / "data"
E, C, BED, SPACING = 0.7, 0.5, 5.0, 0.05


def table_one(y, e=E, c=C, singular=NU_SINGULAR, c_balance=None, viscosity_factor=1.0, pressure_factor=1.0,
              flux_factor=1.0, garzo_dufty=0.0):
    """Steady profiles that obey Table I exactly above a bed at y = BED: ν falls linearly from 0.585 to
    0 over 40 d, u' = 0.2 + 0.05 (y − BED) (so u is quadratic and its central differences exact), T from the
    energy balance at each ν (with ``c_balance`` for c there), p = ν T f₁ (with G diverging at
    ``singular``), s = η u' and the energy flux Q = −κ dT/dy (times ``flux_factor``; dT/dy by the central
    differences the closures take) − ``garzo_dufty`` λ dν/dy. Below the bed nothing moves."""
    above = np.clip(y - BED, 0.0, None)
    nu = np.clip(0.585 * (1 - above / 40.0), 0.0, None)
    du = np.where(y > BED, 0.2 + 0.05 * above, 0.0)
    u = 0.2 * above + 0.025 * above ** 2
    G = radial_distribution(nu)
    ratio = energy_balance_shear_rate(G, e, c if c_balance is None else c_balance)
    T = np.where(y > BED, (du / ratio) ** 2, 1e-6)
    G_p = np.where(nu > 0.49, 0.63 * nu / (singular - nu), G)
    p = pressure_factor * nu * T * (1 + 2 * (1 + e) * G_p) + 0.6 * np.clip(BED - y, 0.0, None)
    s = viscosity_factor * shear_viscosity(nu, G, e, T) * du
    Q = np.where(y > BED, -flux_factor * conductivity(nu, G, e, T) * np.gradient(T, y)
                 - garzo_dufty * density_gradient_conductivity(nu, G, e, T) * np.gradient(nu, y), 0.0)
    return {"volume_fraction": nu, "velocity_x": u, "granular_temperature": T, "pressure": p, "stress_yy": p,
            "shear_stress": s, "stress_ratio": np.where(p > 0, s / np.where(p > 0, p, 1), 0.0), "energy_flux": Q}


def results(noise=0.005, blocks=24, seed=1, **law):
    """Per-block copies of :func:`table_one` with relative Gaussian noise ``noise``."""
    data = tomllib.loads(builtin_scene_text("frictional"))
    data["numerics"].pop("initial_state")
    scene = scene_from_mapping(data)
    y = np.arange(0.025, 44.0, SPACING)
    fields = table_one(y, **law)
    rng = np.random.default_rng(seed)
    flux = fields.pop("energy_flux")
    per_block = {k: v[None, :] * (1 + noise * rng.standard_normal((blocks, y.size))) for k, v in fields.items()}
    # noise on u as a smooth factor per block, so that each block's u' stays a derivative of its u
    per_block["velocity_x"] = fields["velocity_x"][None, :] * (1 + noise * rng.standard_normal((blocks, 1)))
    # the energy flux needs T': the T of each block gets, instead of an independent error per point, one
    # correlated over the kernel's support (0.25 d), as coarse-grained profiles have
    per_block["energy_flux"] = flux[None, :] * (1 + noise * rng.standard_normal((blocks, y.size)))
    smooth = gaussian_filter1d(rng.standard_normal((blocks, y.size)), 0.25 / SPACING, axis=1)
    per_block["granular_temperature"] = fields["granular_temperature"][None, :] * (1 + noise * smooth / smooth.std())
    mean = {k: v.mean(axis=0) for k, v in per_block.items()}
    stderr = {k: v.std(axis=0, ddof=1) / math.sqrt(blocks) for k, v in per_block.items()}
    meta = profiles_meta(scene, blocks=blocks, kernel="heaviside", width=0.25, grid_spacing=SPACING)
    # a flat, noisy kinetic energy over 48 (d/g)^1/2: a window the steady-state test accepts
    series = {"time": 2.0 * np.arange(blocks), "kinetic_energy": 100 * (1 + noise * rng.standard_normal(blocks))}
    return CoarseGrainResults(y, mean, stderr, per_block, meta, series, {})


@functools.cache
def exact():
    return closure_tests(results(), Parameter(E, "given"), c=C)


def test_relations_built_from_table_one_agree_with_coefficient_one():
    record = exact()
    assert set(record.relations) == set(RELATIONS)
    for name, test in record.relations.items():
        assert test.verdict == "agree", (name, test)
        assert test.points >= 10
        assert test.coefficient == pytest.approx(1.0, abs=4 * test.coefficient_stderr + 1e-3), name
    low, high = record.relations["equation_of_state"].nu_range
    assert low < SURFACE_NU + 0.05 and high > 0.55  # from the free surface to the bed (u = 1 % of u_s)
    assert record.relations["shear_rate"].nu_range[0] > 0.49
    assert record.untested == {}


def test_the_fits_recover_the_singularity_and_c_they_were_built_with():
    record = closure_tests(results(singular=0.63, c_balance=0.8), Parameter(E, "given"), c=C)
    eos = record.relations["equation_of_state"]
    assert eos.fit["singular_nu"] == pytest.approx(0.63, abs=3 * eos.fit["singular_nu_stderr"] + 1e-3)
    assert eos.verdict == "disagree"  # Table I's G diverges at 0.60, these data at 0.63
    assert exact().relations["equation_of_state"].fit["singular_nu"] == pytest.approx(NU_SINGULAR, abs=2e-3)
    gamma = record.relations["dissipation"]
    assert gamma.fit["c"] == pytest.approx(0.8, abs=3 * gamma.fit["c_stderr"] + 1e-3)
    assert record.relations["viscosity"].verdict == "agree"


def test_a_perturbed_viscosity_and_pressure_are_caught_with_their_factors():
    record = closure_tests(results(viscosity_factor=1.3, pressure_factor=0.8), Parameter(E, "given"), c=C)
    visc, eos = record.relations["viscosity"], record.relations["equation_of_state"]
    assert visc.verdict == "disagree" and visc.coefficient == pytest.approx(1.3, rel=0.01)
    assert eos.verdict == "disagree" and eos.coefficient == pytest.approx(0.8, rel=0.01)
    assert record.relations["shear_rate"].verdict == "agree"  # u' and T still obey the energy balance


def test_a_perturbed_conductivity_is_caught_and_the_flux_divergence_measured():
    record = closure_tests(results(flux_factor=1.5), Parameter(E, "given"), c=C)
    flux = record.relations["energy_flux"]
    assert flux.verdict == "disagree" and flux.coefficient == pytest.approx(1.5, rel=0.02)
    assert record.relations["viscosity"].verdict == "agree"
    # the divergence of Q against the production s u' in the dense layer, from the same profiles by hand
    res = results()
    y, f = res.y, res.fields
    with np.errstate(invalid="ignore", divide="ignore"):
        share = np.gradient(f["energy_flux"], y) / (f["shear_stress"] * np.gradient(f["velocity_x"], y))
    dense = (y > BED + 0.5) & (f["volume_fraction"] > 0.49)
    fit = exact().relations["energy_flux"].fit
    # a weighted mean of the points' shares lies within their range
    slack = 3 * fit["divergence_share_stderr"]
    assert share[dense].min() - slack <= fit["divergence_share"] <= share[dense].max() + slack


def test_the_garzo_dufty_coefficient_is_zero_for_table_one_and_one_with_the_density_gradient_flux():
    plain = exact().relations["energy_flux"].fit
    assert plain["garzo_dufty"] == pytest.approx(0.0, abs=3 * plain["garzo_dufty_stderr"] + 0.02)
    record = closure_tests(results(garzo_dufty=1.0), Parameter(E, "given"), c=C)
    fit = record.relations["energy_flux"].fit
    assert fit["garzo_dufty"] == pytest.approx(1.0, abs=3 * fit["garzo_dufty_stderr"] + 0.02)
    assert fit["garzo_dufty_stderr"] < 0.2


def test_profiles_without_the_energy_flux_leave_it_untested():
    res = results()
    res.fields.pop("energy_flux"), res.blocks.pop("energy_flux"), res.stderr.pop("energy_flux")
    record = closure_tests(res, Parameter(E, "given"), c=C)
    assert "energy_flux" not in record.relations and "energy_flux" in record.untested


def test_a_wrong_restitution_is_caught_by_the_energy_balance():
    record = closure_tests(results(), Parameter(0.9, "given"), c=C)
    assert record.relations["shear_rate"].verdict == "disagree"
    assert record.relations["dissipation"].verdict == "disagree"


def test_the_energy_balance_shear_rate_closes_the_balance_with_its_correlation_length():
    G = radial_distribution(np.array([0.2, 0.45, 0.55, 0.59]))
    T = np.array([0.3, 0.2, 0.1, 0.05])
    du = energy_balance_shear_rate(G, E, C) * np.sqrt(T)
    nu = np.array([0.2, 0.45, 0.55, 0.59])
    L = correlation_length(G, du, T, C)
    assert L[-1] > 1.0  # both branches of L are exercised
    production = shear_viscosity(nu, G, E, T) * du * du
    np.testing.assert_allclose(production, dissipation_rate(nu, G, E, T, L), rtol=1e-12)


@functools.cache
def real():
    res = read_profiles(DATA / "frictional_profiles.h5")
    collisions = CollisionRecord.read(DATA / "frictional_collisions.json")
    from analysis.judging.measured import mapped_restitution
    return closure_tests(res, mapped_restitution(res.meta.scene, "seed", collisions))


def test_real_profiles_give_finite_sourced_closures_and_count_what_table_one_cannot_describe(tmp_path):
    record = real()
    assert record.e.source.startswith("mapping 'seed'")
    for test in record.relations.values():
        assert test.verdict in ("agree", "disagree")
        assert math.isfinite(test.coefficient) and test.coefficient_stderr > 0
    assert "energy_flux" in record.relations and record.untested == {}  # the profiles hold the collisional flux
    # frictional spheres flow denser than Table I's G allows (it diverges at 0.60)
    assert record.relations["equation_of_state"].outside_range > 0
    written = write_closures(record, tmp_path)
    assert (tmp_path / "closures.json").exists() and len(written) == 1 + len(record.relations)
    assert ClosuresRecord.read(tmp_path / "closures.json") == record
    for name in written[1:]:
        assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "surfaceflow", *args], capture_output=True, text=True)


def test_the_command_writes_the_closures_of_real_profiles_and_refuses_bad_input_in_one_line(tmp_path):
    profiles, collisions = str(DATA / "frictional_profiles.h5"), str(DATA / "frictional_collisions.json")
    out = run_cli("closures", profiles, "-o", str(tmp_path / "c"), "--collisions", collisions, "--json")
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout)["relations"]["viscosity"]["points"] == real().relations["viscosity"].points
    assert (tmp_path / "c" / "closure_viscosity.png").exists()
    for bad, flag in ((["--e", "1.5"], "--e="), (["--e-mapping", "none"], "--e-mapping="), (["--c", "-1"], "--c=")):
        out = run_cli("closures", profiles, "-o", str(tmp_path / "bad"), *bad)
        assert out.returncode == 2 and out.stderr.count("\n") == 1 and flag in out.stderr, out.stderr
        assert not (tmp_path / "bad").exists()


def test_the_ratio_range_shows_a_trend_that_the_mean_hides():
    # viscosity off by +30 % at one end and -30 % at the other: a mean near 1, a range of 0.7-1.3
    res = results(noise=0.002)
    nu = res.fields["volume_fraction"]
    tilt = 1.3 - 0.6 * (nu - nu.min()) / (nu.max() - nu.min())
    fields = {**res.fields, "shear_stress": res.fields["shear_stress"] * tilt}
    blocks = {**res.blocks, "shear_stress": res.blocks["shear_stress"] * tilt[None, :]}
    from dataclasses import replace
    visc = closure_tests(replace(res, fields=fields, blocks=blocks), Parameter(E, "given"), c=C).relations["viscosity"]
    assert visc.verdict == "disagree" and visc.ratio_range[0] < 0.8 and visc.ratio_range[1] > 1.2
