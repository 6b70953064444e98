"""Angles per second of the vectorised analytical solution against the same formulas angle by angle.

Run: .venv/bin/python bench/theory.py [--n 1000000] [--n-scalar 20000]
Prints both rates and their ratio, measured in this one run, and the full solution's time for one
case and for a sweep of angles by continuation. Both compute the same ten outputs per
angle (regime, H, h, p_H, p_0, Ḡ, A, u_H, q_H, q), and the run checks that they agree.
"""
from __future__ import annotations

import argparse
import math
import time

import numpy as np
import record

from surfaceflow.analytical import critical_stress_ratio, solve_analytical, stopping_angle
from surfaceflow.branch import sweep_full
from surfaceflow.constitutive import viscosity_function_dense
from surfaceflow.full import solve_full
from surfaceflow.parameters import TheoryParameters


def scalar_solution(p: TheoryParameters, t: float, k: float, t_stop: float, jh: float, C: float) -> tuple:
    """Eqs. (9)–(18) for one angle in plain Python (the baseline): the same outputs as the
    vectorised solution, (regime, H, h, p_H, p_0, G_bar, A, u_H, q_H, q)."""
    if t < t_stop:
        return (0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    cos = 1.0 / math.sqrt(1.0 + t * t)
    m = min(k, t)
    H = (m - p.alpha) * p.W / p.mu_w
    d = 2.0 * (max(k, t) - k) * p.W / p.mu_w
    pH = 0.3 * d * cos
    p0 = pH + 0.6 * H * cos
    G = (C / (0.5 * (m + p.alpha) + 0.5 * p.mu_w * p.delta / p.W)) ** 9
    A = math.sqrt(25.0 * math.pi * (1.0 + p.e) / (32.0 * jh * jh * 0.216 * G)) / cos
    wall = p.mu_w / (0.6 * p.W * cos)
    uH = A * (2.0 / 3.0 * t * (p0 ** 1.5 - pH ** 1.5) - 0.4 * wall * (p0 ** 2.5 - pH ** 2.5))
    r = pH / p0 if p0 > 0 else 0.0
    qH = 2.0 * A * p0 ** 2.5 / (35.0 * cos) * (7.0 / 3.0 * t * (3 - 5 * r + 2 * r ** 2.5)
                                              - wall * p0 * (5 - 7 * r + 2 * r ** 3.5))
    return (2 if t >= k else 1, H, H + d, pH, p0, G, A, uH, qH, qH + 0.3 * uH * d)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=1_000_000)
    ap.add_argument("--n-scalar", type=int, default=20_000)
    ap.add_argument("--repeat", type=int, default=5)
    record.add_arguments(ap)
    args = ap.parse_args()
    p = TheoryParameters()
    rng = np.random.default_rng(0)
    t = rng.uniform(0.0, 1.5, args.n)

    best = math.inf
    for _ in range(args.repeat):
        start = time.perf_counter()
        sol = solve_analytical(p, t)
        best = min(best, time.perf_counter() - start)
    vector_rate = args.n / best

    k, t_stop = float(critical_stress_ratio(p.e)), float(stopping_angle(p))
    jh = float(viscosity_function_dense(p.e))
    C = 4 * jh / (5 * math.sqrt(math.pi) * (1 + p.e)) * (15 * (1 - p.e ** 2) / (jh * p.c)) ** (1 / 3)
    ts = t[: args.n_scalar].tolist()
    start = time.perf_counter()
    rows = [scalar_solution(p, x, k, t_stop, jh, C) for x in ts]
    scalar_rate = len(ts) / (time.perf_counter() - start)
    columns = list(zip(*rows))
    np.testing.assert_array_equal(columns[0], sol.regime[: args.n_scalar])
    for name, column in zip(("H", "h", "p_H", "p_0", "G_bar", "A", "u_H", "q_H", "q"), columns[1:]):
        np.testing.assert_allclose(column, getattr(sol, name)[: args.n_scalar], rtol=1e-10, atol=1e-12,
                                   err_msg=name)

    start = time.perf_counter()
    one = solve_full(p, 0.5)
    single = time.perf_counter() - start
    sweep_angles = np.arange(0.44, 0.80, 0.02)
    start = time.perf_counter()
    sweep = sweep_full(p, sweep_angles)
    swept = time.perf_counter() - start
    assert one.success and all(s.success for s in sweep)

    print(f"vectorised: {vector_rate:.3e} angles/s over {args.n} angles (best of {args.repeat})")
    print(f"scalar loop: {scalar_rate:.3e} angles/s over {len(ts)} angles")
    print(f"ratio vectorised/scalar: {vector_rate / scalar_rate:.1f}x")
    print(f"full solution (tol 1e-4): one case {single:.2f} s ({1 / single:.2f} cases/s); a sweep of "
          f"{sweep_angles.size} angles by continuation {swept:.1f} s")
    if not args.no_record:
        record.write("theory", {
            "vectorised analytical solution": (vector_rate, "angles/s"),
            "scalar loop": (scalar_rate, "angles/s"),
            "vectorised / scalar": (vector_rate / scalar_rate, "×"),
            "full solution, one case": (single, "s"),
            "full solution, one case (rate)": (1 / single, "cases/s"),
            f"full solution, sweep of {sweep_angles.size} angles": (swept, "s"),
        })


if __name__ == "__main__":
    main()
