"""Pseudo-arclength continuation of two-point boundary-value problems, with a Newton solver of its own.

The discretisation is that of scipy's ``solve_bvp`` (a C¹ cubic spline collocated at the interval
midpoints, the three-stage Lobatto IIIA scheme, fourth order; Kierzenka & Shampine 2001): on a mesh
x_0 < … < x_{m−1} with h_i = x_{i+1} − x_i,

    y_{i+1} − y_i − (h_i/6) (f_i + 4 f_{i+½} + f_{i+1}) = 0,
    f_{i+½} = f(x_i + h_i/2, (y_i + y_{i+1})/2 − (h_i/8)(f_{i+1} − f_i), p),                 (C1)

with n + k − 1 boundary conditions bc(y_0, y_{m−1}, p) = 0 for n states and k unknown parameters, one of
which, λ = p[index], is the continuation parameter. The last equation closes the system: either λ fixed,
or the pseudo-arclength condition of Keller (1977)

    ⟨t_j, z − z_j⟩ = Δs,                                                                  (C2)

z = (y_0, …, y_{m−1}, p) the unknowns, z_j the last point of the branch, t_j its unit tangent
(J_F t_j = 0 with J_F the Jacobian of (C1) and the boundary conditions, continued in the direction of
t_{j−1}) and ⟨·,·⟩ the scaled inner product of :func:`weights` (every state relative to its magnitude,
the mesh's nodes averaged). (C2) passes a fold, where λ turns back and J_F with λ fixed is singular,
as any other point: a fold is where the tangent's λ component changes sign (:func:`locate_fold`).

Against ``solve_bvp``: Newton is iterated to convergence on a fixed mesh (the step damped by the
natural monotonicity test of Deuflhard, ||J⁻¹F(z + αΔz)|| < (1 − α/2)||Δz||), and the mesh changes only
between solves. ``solve_bvp`` stops Newton after four Jacobians and refines the mesh wherever the
residual of the unconverged iterate is large; where the right-hand side has a kink (a switch of a
max) inside an interval its residual control asks for intervals of ~10⁻⁶ there, and a step that moves
the kink leaves that refinement behind: it refines without bound. Here the discrete problem stays well
posed with the kink inside an interval (its error is of higher order than the scheme's in integral
quantities), and accuracy is measured instead by solving again on the mesh with every interval halved
(:func:`halved`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.interpolate import PPoly
from scipy.sparse import coo_matrix, vstack
from scipy.sparse.linalg import splu

EPS = np.finfo(float).eps

#: Newton's convergence test on (C1): |residual| < NEWTON_TOLERANCE h_i (1 + |f_{i+½}|) (beyond ``ROUNDOFF``) for every interval
#: and state (the relative residual at the midpoint, which ``solve_bvp`` compares with 5 % of its tolerance,
#: here far below any collocation tolerance, so that two meshes are compared, not two Newton errors), and
#: the boundary conditions and the closing equation below ``NEWTON_TOLERANCE`` × their scale.
NEWTON_TOLERANCE = 1e-9
#: The part of a residual of (C1) that is roundoff, as a multiple of ε (|y_i| + |y_{i+1}|): a difference of
#: two values of y cannot be computed more precisely, which on the short intervals at a cutoff is more than
#: NEWTON_TOLERANCE h (1 + |f|).
ROUNDOFF = 64 * EPS
#: Newton has also converged when its full step changes no unknown by more than STEP_TOLERANCE of its scale
#: while the residuals are below SAFE_RESIDUAL: where a right-hand side is a small difference of large terms
#: (the energy balance of a dense layer) its roundoff keeps the midpoint residual above NEWTON_TOLERANCE.
STEP_TOLERANCE = 1e-10
SAFE_RESIDUAL = 1e-6


@dataclass
class Newton:
    """Result of :func:`solve_on_mesh`: ``success``, ``status`` (0 converged; 1 not converged in
    ``max_iter`` iterations; 2 singular Jacobian; 3 the right-hand side not finite), ``message``, the
    solution ``y`` (n, m) and ``p`` on the mesh ``x``, ``iterations``, ``residual``, the largest relative
    midpoint residual of (C1), and ``lu``, the last factorised Jacobian (None if no step was taken)."""

    success: bool
    status: int
    message: str
    x: np.ndarray
    y: np.ndarray
    p: np.ndarray
    iterations: int = 0
    residual: float = math.inf
    lu: object = field(default=None, repr=False)


def _fun_jac(fun, x, y, p, f0):
    """∂f/∂y (n, n, m) and ∂f/∂p (n, k, m) by forward differences (``solve_bvp``'s steps)."""
    n, m = y.shape
    dy = np.empty((n, n, m))
    for i in range(n):
        step = math.sqrt(EPS) * (1.0 + np.abs(y[i]))
        shifted = y.copy()
        shifted[i] += step
        dy[:, i, :] = (fun(x, shifted, p) - f0) / (shifted[i] - y[i])
    dp = np.empty((n, p.size, m))
    for j in range(p.size):
        shifted = p.copy()
        shifted[j] += math.sqrt(EPS) * (1.0 + abs(p[j]))
        dp[:, j, :] = (fun(x, y, shifted) - f0) / (shifted[j] - p[j])
    return dy, dp


def _bc_jac(bc, ya, yb, p, r0):
    """The boundary conditions' Jacobian in (y_0, y_{m−1}, p) by forward differences, (len(r0), 2n + k)."""
    z = np.concatenate([ya, yb, p])
    n = ya.size
    out = np.empty((r0.size, z.size))
    for j in range(z.size):
        shifted = z.copy()
        shifted[j] += math.sqrt(EPS) * (1.0 + abs(z[j]))
        out[:, j] = (bc(shifted[:n], shifted[n:2 * n], shifted[2 * n:]) - r0) / (shifted[j] - z[j])
    return out


class Discretisation:
    """(C1) and the boundary conditions on the mesh ``x`` for ``fun(x, y, p)`` (vectorised like
    ``solve_bvp``'s) and ``bc(ya, yb, p)`` (n + k − 1 conditions); unknowns z = (y node by node, p)."""

    def __init__(self, fun, bc, x, n: int, k: int):
        self.fun, self.bc, self.x = fun, bc, np.asarray(x, dtype=float)
        self.n, self.k, self.m = n, k, self.x.size
        self.h = np.diff(self.x)
        self.size = n * self.m + k

    def split(self, z):
        """(y (n, m), p) from z."""
        return z[:self.n * self.m].reshape((self.m, self.n)).T, z[self.n * self.m:]

    def join(self, y, p):
        """z from y (n, m) and p."""
        return np.concatenate([np.asarray(y, dtype=float).T.ravel(), np.asarray(p, dtype=float)])

    def evaluate(self, z):
        """(the residuals of (C1) (n, m − 1), of the boundary conditions, f at the nodes, f and y at the
        midpoints)."""
        y, p = self.split(z)
        h = self.h
        f = self.fun(self.x, y, p)
        y_mid = 0.5 * (y[:, 1:] + y[:, :-1]) - 0.125 * h * (f[:, 1:] - f[:, :-1])
        f_mid = self.fun(self.x[:-1] + 0.5 * h, y_mid, p)
        col = y[:, 1:] - y[:, :-1] - h / 6.0 * (f[:, :-1] + f[:, 1:] + 4.0 * f_mid)
        return col, np.asarray(self.bc(y[:, 0], y[:, -1], p), dtype=float), f, y_mid, f_mid

    def jacobian(self, z, evaluated):
        """The sparse Jacobian of (C1) and the boundary conditions in z, (size − 1) × size (the closing
        equation's row is added by :class:`BorderedLU`)."""
        n, m, k, h = self.n, self.m, self.k, self.h
        y, p = self.split(z)
        col, r_bc, f, y_mid, f_mid = evaluated
        dy, dp = _fun_jac(self.fun, self.x, y, p, f)
        dy_mid, dp_mid = _fun_jac(self.fun, self.x[:-1] + 0.5 * h, y_mid, p, f_mid)
        # stacked over intervals: (m − 1, n, n)
        a, b, am = (np.moveaxis(v, -1, 0) for v in (dy[:, :, :-1], dy[:, :, 1:], dy_mid))
        eye = np.eye(n)
        hh = h[:, None, None]
        left = -eye - hh / 6.0 * (a + 4.0 * am @ (0.5 * eye + hh / 8.0 * a))
        right = eye - hh / 6.0 * (b + 4.0 * am @ (0.5 * eye - hh / 8.0 * b))
        pa, pb, pm = (np.moveaxis(v, -1, 0) for v in (dp[:, :, :-1], dp[:, :, 1:], dp_mid))
        par = -hh / 6.0 * (pa + pb + 4.0 * (pm - hh / 8.0 * am @ (pb - pa)))
        interval = np.arange(m - 1)
        r_idx = np.broadcast_to(interval[:, None, None] * n + np.arange(n)[None, :, None], (m - 1, n, n))
        c_idx = np.broadcast_to(interval[:, None, None] * n + np.arange(n)[None, None, :], (m - 1, n, n))
        rows = [r_idx.ravel(), r_idx.ravel()]
        cols = [c_idx.ravel(), (c_idx + n).ravel()]
        vals = [left.ravel(), right.ravel()]
        if k:
            rows.append(np.broadcast_to(interval[:, None, None] * n + np.arange(n)[None, :, None],
                                        (m - 1, n, k)).ravel())
            cols.append(np.broadcast_to(n * m + np.arange(k)[None, None, :], (m - 1, n, k)).ravel())
            vals.append(par.ravel())
        jb = _bc_jac(self.bc, y[:, 0], y[:, -1], p, r_bc)
        nb = r_bc.size
        bc_cols = np.concatenate([np.arange(n), (m - 1) * n + np.arange(n), n * m + np.arange(k)])
        rows.append(np.repeat(n * (m - 1) + np.arange(nb), bc_cols.size))
        cols.append(np.tile(bc_cols, nb))
        vals.append(jb.ravel())
        return coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                          shape=(self.size - 1, self.size)).tocsr()


class BorderedLU:
    """The factorised Jacobian [J_F; rowᵀ] of (C1), the boundary conditions and a closing equation whose
    gradient ``row`` is dense (the arclength condition (C2)): a dense row would fill the sparse LU
    (300 ms against 2 ms for 600 nodes), so J₀ = [J_F; e_jᵀ] is factorised instead, j the largest component of
    ``row`` in the scale ``scale`` (J₀ is regular where the branch's tangent has a component j), and the
    rank-one difference of the last row is applied by the Sherman–Morrison formula."""

    def __init__(self, jac, row, scale):
        size = jac.shape[1]
        j = int(np.argmax(np.abs(row) * scale))
        unit = np.zeros(size)
        unit[j] = 1.0
        last = coo_matrix((np.ones(1), (np.zeros(1, dtype=int), np.array([j]))), shape=(1, size))
        self.lu = splu(vstack([jac, last]).tocsc())
        self.v = np.asarray(row, dtype=float) / row[j] - unit
        self.scale_row = float(row[j])
        e_last = np.zeros(size)
        e_last[-1] = 1.0
        self.g = self.lu.solve(e_last)
        self.den = 1.0 + float(self.v @ self.g)
        if not math.isfinite(self.den) or abs(self.den) < 1e-12:
            raise RuntimeError("singular bordered Jacobian")

    def solve(self, r):
        """J⁻¹ r."""
        r = np.array(r, dtype=float)
        r[-1] /= self.scale_row
        y = self.lu.solve(r)
        return y - self.g * (float(self.v @ y) / self.den)


def weights(y, p, p_scale=None):
    """The weights w of the scaled inner product ⟨a, b⟩ = Σ w a b over z = (y node by node, p) (C2): a state
    relative to its root-mean-square magnitude over the mesh (plus one), averaged over the n m values, and
    a parameter relative to ``p_scale`` (default |p| + 1), so that a relative change of every state counts
    as much as the same relative change of one parameter."""
    y = np.asarray(y, dtype=float)
    n, m = y.shape
    sy = np.sqrt(np.mean(y * y, axis=1)) + 1.0
    sp = np.abs(p) + 1.0 if p_scale is None else np.asarray(p_scale, dtype=float)
    return np.concatenate([np.tile(1.0 / (n * m * sy * sy), m), 1.0 / (sp * sp)])


def solve_on_mesh(fun, bc, x, y, p, row, value, scale=None, max_iter: int = 40,
                  tol: float = NEWTON_TOLERANCE) -> Newton:
    """Newton's method on (C1), the boundary conditions and the closing equation ⟨``row``, z⟩ = ``value``
    (``row`` a dense vector over z; λ fixed is the row e_λ), from the guess (``y``, ``p``) on the mesh
    ``x``, damped by the natural monotonicity test in the norm of ``scale`` (a vector over z, default the
    guess's magnitudes). Converged when every relative midpoint residual of (C1) is below ``tol`` and the
    boundary and closing residuals below ``tol`` times their scale (:data:`NEWTON_TOLERANCE`), or when a full
    step is below :data:`STEP_TOLERANCE` with the residuals below :data:`SAFE_RESIDUAL`.

    Parameters
    ----------
    fun, bc : callable
        ``fun(x, y, p)`` → dy/dx, shape (n, m), vectorised like solve_bvp's; ``bc(ya, yb, p)`` → the n + k − 1
        boundary residuals.
    x : ndarray, shape (m,)
        The mesh.
    y : ndarray, shape (n, m)
        The guess.
    p : ndarray, shape (k,)
        The parameters' guess.
    row : ndarray, shape (n m + k,)
        The closing equation's gradient over z = (y node by node, p).
    value : float
        Its right-hand side.
    scale : ndarray, optional
        The norm of the damping test, over z.
    max_iter : int
        Newton iterations at most.
    tol : float
        The residual tolerance.

    Returns
    -------
    Newton
        ``success``, ``status``, ``message``, the solution and the last factorisation."""
    y = np.asarray(y, dtype=float)
    p = np.asarray(p, dtype=float)
    d = Discretisation(fun, bc, x, y.shape[0], p.size)
    z = d.join(y, p)
    row = np.asarray(row, dtype=float)
    if scale is None:
        scale = np.abs(z) + 1.0
    row_scale = float(np.sum(np.abs(row) * scale))

    def residual(zz):
        ev = d.evaluate(zz)
        return ev, np.concatenate([ev[0].T.ravel(), ev[1], [row @ zz - value]])

    def measure(zz, ev, r):
        col, r_bc, _, _, f_mid = ev
        yy = np.abs(d.split(zz)[0])
        excess = np.maximum(np.abs(col) - ROUNDOFF * (yy[:, 1:] + yy[:, :-1]), 0.0)
        rel = float(np.max(excess / (d.h * (1.0 + np.abs(f_mid))))) if col.size else 0.0
        return rel, max(float(np.max(np.abs(r_bc), initial=0.0)), abs(r[-1]) / row_scale)

    lu = None
    with np.errstate(all="ignore"):
        ev, r = residual(z)
        for it in range(max_iter + 1):
            if not np.all(np.isfinite(r)):
                return Newton(False, 3, "the right-hand side is not finite at the iterate", x, *d.split(z), it)
            rel, other = measure(z, ev, r)
            if rel < tol and other < tol:
                yy, pp = d.split(z)
                return Newton(True, 0, f"converged in {it} Newton iterations", d.x, yy.copy(), pp.copy(), it, rel, lu)
            if it == max_iter:
                break
            try:
                lu = BorderedLU(d.jacobian(z, ev), row, scale)
            except RuntimeError:
                return Newton(False, 2, "singular Jacobian", x, *d.split(z), it, rel)
            step = lu.solve(-r)
            if not np.all(np.isfinite(step)):
                return Newton(False, 2, "singular Jacobian", x, *d.split(z), it, rel)
            size = np.linalg.norm(step / scale)
            if np.max(np.abs(step) / scale) < STEP_TOLERANCE and rel < SAFE_RESIDUAL and other < SAFE_RESIDUAL:
                z = z + step
                yy, pp = d.split(z)
                return Newton(True, 0, f"converged in {it + 1} Newton iterations (step below {STEP_TOLERANCE:g})",
                              d.x, yy.copy(), pp.copy(), it + 1, rel, lu)
            alpha = 1.0
            while True:
                trial = z + alpha * step
                ev_t, r_t = residual(trial)
                if np.all(np.isfinite(r_t)):
                    simplified = np.linalg.norm(lu.solve(-r_t) / scale)
                    if simplified < (1.0 - 0.5 * alpha) * size or size < tol:
                        break
                if alpha < 2.0 ** -10:
                    return Newton(False, 1, f"Newton's damped step found no decrease after {it} iterations "
                                            f"(relative residual {rel:.2g})", x, *d.split(z), it, rel)
                alpha *= 0.5
            z, ev, r = trial, ev_t, r_t
    return Newton(False, 1, f"Newton did not converge in {max_iter} iterations (relative residual {rel:.2g})",
                  x, *d.split(z), max_iter, rel)


def spline(x, y, f) -> PPoly:
    """The C¹ cubic through (x, y) with slopes f (the collocation solution of (C1), as ``solve_bvp``'s)."""
    h = np.diff(x)
    slope = (y[:, 1:] - y[:, :-1]) / h
    t = (f[:, :-1] + f[:, 1:] - 2.0 * slope) / h
    c = np.empty((4, y.shape[0], x.size - 1))
    c[0] = t / h
    c[1] = (slope - f[:, :-1]) / h - t
    c[2] = f[:, :-1]
    c[3] = y[:, :-1]
    return PPoly(np.moveaxis(c, 1, 0), x, extrapolate=True, axis=1)


def halved(x):
    """The mesh ``x`` with every interval halved."""
    mid = 0.5 * (x[1:] + x[:-1])
    return np.insert(x, np.arange(1, x.size), mid)


@dataclass
class BranchPoint:
    """A converged point of a branch: the mesh ``x``, ``y`` (n, m), ``p``, its unit ``tangent`` over z (C2)
    in the ``weights`` of :func:`weights` on that mesh, ``step`` the arclength Δs that reached it (0 for the
    start), the Newton ``iterations`` and ``corner`` (reached past a corner of the branch,
    :func:`follow_branch`)."""

    x: np.ndarray
    y: np.ndarray
    p: np.ndarray
    tangent: np.ndarray | None = None
    weights: np.ndarray | None = None
    step: float = 0.0
    iterations: int = 0
    corner: bool = False

    def parameter(self, index: int) -> float:
        """p[index]."""
        return float(self.p[index])

    def slope(self, index: int) -> float:
        """The tangent's component along p[index]."""
        return float(self.tangent[self.tangent.size - self.p.size + index])


@dataclass
class Branch:
    """Result of :func:`follow_branch`: ``success`` (the ``stop`` test was met), ``status`` (0 stopped as
    asked; 1 the branch could not be continued, neither smoothly nor past a corner, nor on a new mesh;
    2 ``max_steps`` spent), ``message``, the converged ``points`` in order along the branch, ``folds`` (the
    indices j for which λ turns between points j and j + 1: the tangent's λ component changes sign),
    ``corners`` (the indices of the points reached past a corner), ``remeshed`` (the indices of the points
    moved to a new mesh) and ``index`` (λ = p[index])."""

    success: bool
    status: int
    message: str
    points: list = field(default_factory=list)
    folds: list = field(default_factory=list)
    corners: list = field(default_factory=list)
    remeshed: list = field(default_factory=list)
    index: int = 0

    @property
    def parameter(self) -> np.ndarray:
        """λ at every point."""
        return np.array([pt.p[self.index] for pt in self.points])


def _unit(t, w):
    return t / math.sqrt(float(np.sum(w * t * t)))


def tangent(fun, bc, x, y, p, w, previous, lu=None) -> np.ndarray:
    """The unit tangent t (⟨t, t⟩ = 1 in the weights ``w``) of the branch at the solution (x, y, p): J_F t = 0
    with ⟨``previous``, t⟩ = 1, so that t continues the direction of ``previous`` (a vector over z; e_λ
    for the first point: λ increasing).

    Parameters
    ----------
    fun, bc, x, y, p
        The problem and its solution, as for :func:`solve_on_mesh`.
    w : ndarray
        The weights of (C2), :func:`weights`.
    previous : ndarray
        The direction to continue, over z.
    lu : BorderedLU, optional
        The factorised Jacobian with the last row w ∘ ``previous``, if at hand (Newton's last, :attr:`Newton.lu`).

    Returns
    -------
    ndarray
        The unit tangent over z."""
    d = Discretisation(fun, bc, x, y.shape[0], p.size)
    if lu is None:
        z = d.join(y, p)
        with np.errstate(all="ignore"):
            lu = BorderedLU(d.jacobian(z, d.evaluate(z)), w * previous, 1.0 / np.sqrt(w))
    rhs = np.zeros(d.size)
    rhs[-1] = 1.0
    return _unit(lu.solve(rhs), w)


def _correct(fun, bc, point: BranchPoint, direction, ds, w, tol):
    """The corrector of (C2) from ``point`` along ``direction`` at arclength ``ds``: (Newton result, tangent
    or None)."""
    d = Discretisation(fun, bc, point.x, point.y.shape[0], point.p.size)
    z0 = d.join(point.y, point.p)
    row = w * direction
    yg, pg = d.split(z0 + ds * direction)
    res = solve_on_mesh(fun, bc, point.x, yg, pg, row, float(row @ z0) + ds, tol=tol)
    if not res.success:
        return res, None
    with np.errstate(all="ignore"):
        t = tangent(fun, bc, res.x, res.y, res.p, w, direction, res.lu)
    return res, t if np.all(np.isfinite(t)) else None


def _cosine(a, b, w):
    return float(np.sum(w * a * b) / math.sqrt(float(np.sum(w * a * a)) * float(np.sum(w * b * b))))


def _past_corner(fun, bc, branch: Branch, ds_try, tol):
    """The branch past a corner at its last point: where the right-hand side switches (a max), the
    branch is only piecewise smooth and may leave a corner at an angle, or back (a non-smooth fold), along
    the tangent of the piece beyond it. That tangent t₂ is the null vector of J_F just beyond the last point
    along its tangent; both ±t₂ are tried at the arclengths ``ds_try``, and a converged point is taken unless
    it lies back along the branch (within 8° of the direction to the point before). None if none is found."""
    point = branch.points[-1]
    w = point.weights
    d = Discretisation(fun, bc, point.x, point.y.shape[0], point.p.size)
    z0 = d.join(point.y, point.p)
    before = branch.points[-2] if len(branch.points) > 1 else None
    back = (d.join(before.y, before.p) - z0 if before is not None and before.x.size == point.x.size
            else -point.tangent)
    for beyond in ds_try:
        yb, pb = d.split(z0 + beyond * point.tangent)
        try:
            t2 = tangent(fun, bc, point.x, yb, pb, w, point.tangent)
        except RuntimeError:
            continue
        if not np.all(np.isfinite(t2)):
            continue
        for direction in (t2, -t2):
            for ds in ds_try:
                res, t = _correct(fun, bc, point, direction, ds, w, tol)
                if t is None:
                    continue
                ahead = d.join(res.y, res.p) - z0
                if _cosine(ahead, back, w) > math.cos(math.radians(8.0)):
                    continue
                return BranchPoint(res.x, res.y, res.p, t, w, ds, res.iterations, True)
    return None


def _moved(fun, bc, point: BranchPoint, x_new, interpolate, p_scale, tol):
    """``point`` on the mesh ``x_new``: y by ``interpolate(x, y, p, x_new)``, the tangent's states linearly,
    corrected on the hyperplane of (C2) through the interpolated point (Δs = 0); None if Newton fails."""
    n, k = point.y.shape[0], point.p.size
    y = interpolate(point.x, point.y, point.p, x_new)
    d = Discretisation(fun, bc, x_new, n, k)
    t_states = point.tangent[:-k].reshape((point.x.size, n)).T
    t = d.join(np.vstack([np.interp(x_new, point.x, row) for row in t_states]), point.tangent[-k:])
    w = weights(y, point.p, p_scale)
    t = _unit(t, w)
    row = w * t
    res = solve_on_mesh(fun, bc, x_new, y, point.p, row, float(row @ d.join(y, point.p)), tol=tol)
    if not res.success:
        return None
    with np.errstate(all="ignore"):
        t_new = tangent(fun, bc, res.x, res.y, res.p, w, t, res.lu)
    return BranchPoint(res.x, res.y, res.p, t_new, w, point.step, res.iterations, point.corner)


def follow_branch(fun, bc, start: BranchPoint, index: int, stop, first_step: float, min_step: float,
                  max_step: float, max_steps: int, p_scale=None, max_turn: float = 1.0,
                  tol: float = NEWTON_TOLERANCE, direction: float = 1.0, remesh=None, interpolate=None) -> Branch:
    """Pseudo-arclength continuation (C2) of the problem (``fun``, ``bc``; λ = p[``index``] free) from the
    converged ``start`` (its tangent is computed if None, λ increasing for ``direction`` > 0) on its mesh.

    Each step predicts z_j + Δs t_j and corrects by :func:`solve_on_mesh` on (C2); the step is accepted if
    Newton converges and the tangent turns by less than ``max_turn`` radians, and then grows by half (up to
    ``max_step``) when Newton took at most four iterations; a rejected step is halved. Below ``min_step``
    the branch is taken past a corner (:func:`_past_corner`: the right-hand side's switches make it only
    piecewise smooth), and the continuation ends (status 1) if that fails too. After each accepted point,
    ``remesh(point)`` may return a new mesh, to which the point is moved (:func:`_moved`, with
    ``interpolate(x, y, p, x_new)``), and ``stop(branch)`` ends the continuation with success. The weights of
    (C2) are those of :func:`weights` (``p_scale``) at the start and at every new mesh. A fold is recorded
    where the tangent's λ component changes sign (:attr:`Branch.folds`), smooth or at a corner.

    Parameters
    ----------
    fun, bc : callable
        The problem, as for :func:`solve_on_mesh`, with one parameter free.
    start : BranchPoint
        A converged solution (its ``tangent`` None: computed).
    index : int
        λ = p[index].
    stop : callable
        ``stop(branch)`` → True to end with success.
    first_step, min_step, max_step : float
        Arclength steps of (C2) in the weighted norm.
    max_steps : int
        Accepted and rejected steps at most.
    p_scale : ndarray, optional
        The parameters' scales in :func:`weights`.
    max_turn : float
        The largest angle between successive tangents, radians.
    tol : float
        Newton's tolerance.
    direction : float
        The sign of λ's first change.
    remesh, interpolate : callable, optional
        ``remesh(point)`` → a new mesh or None; ``interpolate(x, y, p, x_new)`` → y on it.

    Returns
    -------
    Branch
        The points, folds, corners and how the continuation ended."""
    w = weights(start.y, start.p, p_scale)
    if start.tangent is None:
        e = np.zeros(start.y.size + start.p.size)
        e[start.y.size + index] = math.copysign(1.0, direction) / w[start.y.size + index]
        start = BranchPoint(start.x, start.y, start.p, tangent(fun, bc, start.x, start.y, start.p, w, e), w)
    else:
        start = BranchPoint(start.x, start.y, start.p, start.tangent, w, start.step, start.iterations, start.corner)
    branch = Branch(False, 2, "", [start], [], [], [], index)
    ds, point = first_step, start
    for _ in range(max_steps):
        w = point.weights
        res, t = _correct(fun, bc, point, point.tangent, ds, w, tol)
        new = None
        if t is not None and math.acos(min(1.0, max(-1.0, float(np.sum(w * t * point.tangent))))) < max_turn:
            new = BranchPoint(res.x, res.y, res.p, t, w, ds, res.iterations)
        elif ds * 0.5 < min_step:
            new = _past_corner(fun, bc, branch, (min_step, 10.0 * min_step, 100.0 * min_step), tol)
            if new is None:
                branch.status = 1
                branch.message = (f"no continuation at lambda = {point.parameter(index):.6g}: the corrector failed "
                                  f"below the step {min_step:g} ({res.message if not res.success else 'the tangent turned'}"
                                  f") and past a corner along either tangent beyond it")
                return branch
            branch.corners.append(len(branch.points))
            ds = max(ds, 100.0 * min_step)
        else:
            ds *= 0.5
            continue
        if math.copysign(1.0, new.slope(index)) != math.copysign(1.0, point.slope(index)):
            branch.folds.append(len(branch.points) - 1)
        x_new = remesh(new) if remesh is not None else None
        if x_new is not None:
            moved = _moved(fun, bc, new, x_new, interpolate, p_scale, tol)
            if moved is None:
                branch.status = 1
                branch.message = f"no continuation at lambda = {new.parameter(index):.6g}: Newton failed on the new mesh"
                return branch
            branch.remeshed.append(len(branch.points))
            new = moved
        branch.points.append(new)
        point = new
        if new.iterations <= 4:
            ds = min(1.5 * ds, max_step)
        if stop(branch):
            branch.success, branch.status = True, 0
            branch.message = f"stopped after {len(branch.points) - 1} steps"
            return branch
    branch.message = f"{max_steps} steps spent at lambda = {point.parameter(index):.6g}"
    return branch


@dataclass
class Fold:
    """Result of :func:`locate_fold`: ``success``, ``message``, ``value`` (λ at the fold, where the tangent's λ
    component vanishes), the ``point`` there and the remaining λ component of its tangent (``residual``)."""

    success: bool
    message: str
    value: float = math.nan
    point: BranchPoint | None = None
    residual: float = math.nan


def locate_fold(fun, bc, branch: Branch, j: int, xtol: float = 1e-10, max_iter: int = 40) -> Fold:
    """The fold between points j and j + 1 of ``branch`` (one of :attr:`Branch.folds`): the root of
    g(s) = t_λ(s), the λ component of the tangent at the point of (C2) at arclength s from point j along its
    tangent, by the Illinois variant of regula falsi on [0, s_{j+1}] (g changes sign there; s_{j+1} from
    point j + 1 interpolated to point j's mesh if it has another), until |g| is below 10⁻⁶ of its values at
    the two points or the bracket below ``xtol`` of its length. λ is stationary at the fold, so its error is
    of the order of the bracket squared. A smooth fold is one where g also passes near zero on either side of
    the root (|g| < 10 % of its values at the two points a hundredth of the bracket away); where g jumps
    across zero instead, it is a corner (:func:`follow_branch`; a tangent from a Jacobian that straddles the
    kink can be anything in between) and the result fails, with λ there.

    Parameters
    ----------
    fun, bc : callable
        The problem of ``branch``.
    branch : Branch
        A continuation's result.
    j : int
        One of its :attr:`Branch.folds`.
    xtol : float
        The bracket's relative width at which the search ends.
    max_iter : int
        Correctors at most.

    Returns
    -------
    Fold
        ``success`` (a smooth fold), ``value`` (λ there), the point and the remaining tangent component."""
    a, b = branch.points[j], branch.points[j + 1]
    w, index = a.weights, branch.index
    n = a.y.shape[0]
    d = Discretisation(fun, bc, a.x, n, a.p.size)
    z0 = d.join(a.y, a.p)
    row = w * a.tangent
    yb = b.y if np.array_equal(a.x, b.x) else np.vstack([np.interp(a.x, b.x, v) for v in b.y])
    s_lo, s_hi = 0.0, float(row @ (d.join(yb, b.p) - z0))
    g_lo, g_hi = a.slope(index), b.slope(index)
    scale, width = max(abs(g_lo), abs(g_hi)), s_hi

    def at(s):
        yg, pg = d.split(z0 + s * a.tangent)
        res = solve_on_mesh(fun, bc, a.x, yg, pg, row, float(row @ z0) + s)
        if not res.success:
            return None
        t = tangent(fun, bc, res.x, res.y, res.p, w, a.tangent, res.lu)
        return BranchPoint(res.x, res.y, res.p, t, w, s, res.iterations)

    best, side = None, 0
    for _ in range(max_iter):
        s = (s_lo * g_hi - s_hi * g_lo) / (g_hi - g_lo)
        best = at(s)
        if best is None:
            return Fold(False, "the corrector failed inside the fold's bracket")
        g = best.slope(index)
        if abs(g) < 1e-6 * scale or abs(s_hi - s_lo) < xtol * abs(width):
            break
        if math.copysign(1.0, g) == math.copysign(1.0, g_lo):
            s_lo, g_lo = s, g
            if side == -1:
                g_hi *= 0.5
            side = -1
        else:
            s_hi, g_hi = s, g
            if side == 1:
                g_lo *= 0.5
            side = 1
    value = float(best.p[index])
    sides = [at(best.step + sign * 0.01 * width) for sign in (-1.0, 1.0)]
    if any(pt is None for pt in sides) or max(abs(pt.slope(index)) for pt in sides) > 0.1 * scale:
        return Fold(False, f"no smooth fold: the tangent's lambda component jumps across zero at lambda = "
                           f"{value:.10g} (a corner)", value, best, best.slope(index))
    return Fold(True, f"fold at lambda = {value:.10g} (t_lambda = {best.slope(index):.2g})", value, best,
                best.slope(index))
