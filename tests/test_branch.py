"""Pseudo-arclength continuation (surfaceflow.continuation) and the deep, steep branch of the full solution
(surfaceflow.branch): a fold with an exact answer (Bratu), a corner, the turning points' filter, agreement
with collocation where both converge, and mesh independence. The deep, steep cases collocation cannot reach
(μ_w = 0.05 at tan θ 0.79–0.90, W = 1000 at 0.8 and 0.9) take minutes each: ``python bench/deep_branch.py``
checks them against the independent probe (docs/theory.md)."""
import math

import numpy as np
import pytest

from surfaceflow.branch import (
    ANGLE,
    _passed,
    _unreached,
    follow_in_angle,
    follow_in_depth,
    smoothed_correlation_length,
    sweep_full,
    turning_points,
)
from surfaceflow.continuation import BranchPoint, follow_branch, locate_fold
from surfaceflow.parameters import TheoryParameters

#: The fold of the Bratu problem u'' + λ eᵘ = 0, u(0) = u(1) = 0: λ* = 8 x²/cosh²(x) at the root of
#: x tanh x = 1 (x = 1.19967864…), 3.513830719125161.
BRATU_FOLD = 3.513830719125161


class Bratu:
    """u'' + λ eᵘ = 0 on [0, 1], u(0) = u(1) = 0, as y = (u, u'), p = (λ,)."""

    parameter, smoothing = ANGLE, 0.0  # as surfaceflow.branch.Free, for its messages

    @staticmethod
    def name(value):
        return f"lambda = {value:.4g}"

    @staticmethod
    def fun(x, y, p):
        return np.vstack([y[1], -p[0] * np.exp(y[0])])

    @staticmethod
    def bc(ya, yb, p):
        return np.array([ya[0], yb[0]])


def bratu_branch(m):
    x = np.linspace(0.0, 1.0, m)
    return follow_branch(Bratu.fun, Bratu.bc, BranchPoint(x, np.zeros((2, m)), np.array([0.0])), 0,
                         lambda b: bool(b.folds) and b.points[-1].p[0] < 2.0, 0.2, 1e-6, 1.0, 200)


def test_the_bratu_fold_is_found_at_its_exact_value_and_converges_at_fourth_order():
    errors = []
    for m in (21, 41):
        branch = bratu_branch(m)
        assert branch.success and len(branch.folds) == 1, branch.message
        fold = locate_fold(Bratu.fun, Bratu.bc, branch, branch.folds[0])
        assert fold.success and abs(fold.residual) < 1e-6 * abs(branch.points[0].slope(0)), fold.message
        errors.append(fold.value - BRATU_FOLD)
        # past the fold the branch is the upper one: λ falls while u(½) grows
        assert branch.points[-1].p[0] < 2.0 and branch.points[-1].y[0].max() > 2.0
    assert abs(errors[1]) < 1e-6 and 12 < errors[0] / errors[1] < 20  # 4th order: 16× per halving


def test_a_branch_that_turns_back_for_good_states_its_largest_parameter():
    # what predict says above a fold: "no steady solution above tan θ_max = …", the fold located
    branch = bratu_branch(41)
    sol = _unreached(Bratu, None, branch, 0.0, turning_points(branch.parameter), 0.0, 4.0)
    assert not sol.success and sol.status == 8 and math.isnan(sol.holdup)
    assert "no steady solution above tan θ_max = 3.51383 " in sol.message and "a fold" in sol.message


class Tent:
    """y' = 0, λ = min(c, 1.5 − c/2) for the constant c = y: the branch rises to a corner at λ = 1 (c = 1),
    where λ turns back without a smooth fold."""

    @staticmethod
    def fun(x, y, p):
        return np.zeros_like(y)

    @staticmethod
    def bc(ya, yb, p):
        return np.array([p[0] - np.minimum(ya[0], 1.5 - 0.5 * ya[0])])


def test_a_corner_of_the_branch_is_passed_and_is_no_smooth_fold():
    x = np.linspace(0.0, 1.0, 3)
    branch = follow_branch(Tent.fun, Tent.bc, BranchPoint(x, np.full((1, 3), 0.1), np.array([0.1])), 0,
                           lambda b: b.points[-1].p[0] < 0.6 and b.points[-1].y[0, 0] > 1.0, 0.05, 1e-6, 0.2, 200)
    assert branch.success, branch.message
    lam = branch.parameter
    assert len(branch.folds) == 1 and lam.max() == pytest.approx(1.0, abs=0.05)
    assert [kind for _, kind in turning_points(lam)] == ["max"]
    corner = locate_fold(Tent.fun, Tent.bc, branch, branch.folds[0])
    assert not corner.success and "corner" in corner.message and corner.value == pytest.approx(1.0, abs=1e-6)


def test_turning_points_ignore_jitter_and_the_branch_passes_an_angle_for_good():
    lam = [0.70, 0.75, 0.78, 0.7799, 0.7801, 0.76, 0.74, 0.7401, 0.7399, 0.80, 0.85, 0.82, 0.80, 0.81, 0.86]
    assert turning_points(lam) == [(4, "max"), (8, "min"), (10, "max"), (12, "min")]
    assert not _passed(lam[:11], 0.79)  # above it, but it may come back: no lower turning point above it yet
    assert _passed(lam, 0.79) and not _passed(lam, 0.805)
    assert _passed([0.5, 0.6, 0.62], 0.6) and not _passed([0.5, 0.6, 0.605], 0.6)  # no turn: 0.01 past it


def test_the_joined_max_is_the_max_outside_its_band():
    f = np.array([0.5, 0.999, 0.9995, 1.0, 1.0005, 1.001, 1.5])
    L = smoothed_correlation_length(f, 1e-3)
    assert L[0] == 1.0 and L[1] == 1.0 and L[-2] == 1.001 and L[-1] == 1.5
    assert np.all(L >= np.maximum(1.0, f)) and L[3] - 1.0 == pytest.approx(2.5e-4)
    assert np.all(np.diff(L) >= 0)


REF = TheoryParameters()


def test_the_branch_agrees_with_collocation_where_both_converge():
    # the reference set from tan θ = 0.5 over k (0.58): the branch's answers are the collocation's to its
    # tolerance (1e-4), mesh-independent, and unique along the branch
    angles = [0.55, 0.6]
    collocation = sweep_full(REF, [0.5] + angles)
    assert all(s.success for s in collocation)
    branch = follow_in_angle(REF, collocation[0], 0.5, angles)
    for old, new in zip(collocation[1:], branch):
        assert new.success and new.status == 0, new.message
        assert new.holdup == pytest.approx(old.holdup, rel=1e-5) and new.q == pytest.approx(old.q, rel=1e-4)
        assert new.depths["nu=0.1"] == pytest.approx(old.depths["nu=0.1"], rel=1e-3)
        assert new.solutions == 1 and new.holdup_spread == 0.0 and new.branch.turning_points == ()
        assert new.branch.mesh_difference < 1e-5 and new.branch.smoothing_changes[0] < 1e-5
        assert "1 solution at this angle" in new.message
        assert old.solutions == 1 and old.branch is None


def test_the_branch_in_the_depth_scale_agrees_with_collocation():
    # the reference set at tan θ = 0.6 from W = 57 to W = 114 (W/μ_w 228 → 456) in ln(W/μ_w)
    start = sweep_full(REF, [0.5, 0.6])[1]
    wider = TheoryParameters(W=114.0)
    old = sweep_full(wider, [0.5, 0.6])[1]
    new = follow_in_depth(wider, start, 228.0, 0.6)
    assert new.success and old.success, new.message
    assert new.holdup == pytest.approx(old.holdup, rel=1e-5) and new.q == pytest.approx(old.q, rel=1e-4)
    assert new.solutions == 1 and new.branch.mesh_difference < 1e-5 and "in W/μ_w from 228" in new.branch.route
