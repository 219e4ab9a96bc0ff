"""A small strictly convex QP with a diagonal cost, solved exactly by the dual active-set
method of Goldfarb and Idnani (1983), the algorithm of `quadprog`:

    status = qp_solve(cost, q, G, count, upper, lower, x)

    minimise  1/2 x^T diag(cost) x + q^T x          x (nv,), every cost > 0
    subject to  lower_j <= x_j <= upper_j            j < nv (the box)
                lower_nv+i <= G_i x <= upper_nv+i    i < count (the first `count` rows of G)

`upper` and `lower` (at least nv + count) are daqp's bounds: the box first, then the rows'; an
upper bound >= ABSENT (inf included) or a lower bound <= -ABSENT (daqp's -1e30) is no bound.
`x` receives the solution, where an active bound of x holds exactly. Returns OPTIMAL (1,
daqp's exitflag for solved), INFEASIBLE (-1), ITERATION_LIMIT (-4), or NOT_FINITE (-8: a cost
or q entry not finite, a NaN bound, or a row that is not finite, refused at the first pass over
the rows, before any step).

With u = diag(sqrt(cost)) x + diag(1/sqrt(cost)) q the problem is the least-distance one,
min 1/2 |u|^2 subject to rows n_c^T u <= d_c (each bound of x or G x one such row). The
method starts from the unconstrained minimum u = 0, adds the most violated row p, and keeps
the active rows A satisfied with equality and their multipliers lam_A >= 0: raising lam_p by
t moves u by -t z and lam_A by -t r, where, with the QR factors J^T N_A = [R; 0] of the active
normals (J orthogonal),

    z = J_2 J_2^T n_p    (n_p's part off the span of N_A),   r = R^{-1} J_1^T n_p.

The step is the smaller of the full step t2 = violation_p / (z . n_p), which makes p active,
and the partial step t1 = min over r_a > 0 of lam_a / r_a, which drops that row and tries p
again. No violated row left: optimal; neither step finite (z = 0 and no r_a > 0): the rows
are inconsistent, INFEASIBLE. Adding and dropping a row update J and R by Givens rotations.
A row counts as violated above 1e-12 (1 + |its bound|), and z as zero where
z . n_p <= 1e-24 |n_p|^2. The solution of such a QP is unique, so this and any other exact
method (daqp, at a primal tolerance below the rows' round-off) agree to round-off.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, types

from .jit import INLINE, JIT

OPTIMAL, INFEASIBLE, ITERATION_LIMIT, NOT_FINITE = 1, -1, -4, -8
ABSENT = 1e30  # a bound at or beyond this is none (daqp's infinity)
VIOLATED = 1e-12  # relative to 1 + |bound|
DEPENDENT = 1e-24  # z . n_p <= this |n_p|^2: n_p lies in the active normals' span


@njit(**JIT)
def qp_solve(cost, q, G, count, upper, lower, x) -> int:
    """The QP's solution into x; the status (module docstring)."""
    nv = q.shape[0]
    rows = 2 * nv + 2 * count  # upper then lower bound of each x_j, then of each G_i x
    for j in range(nv):
        if not (math.isfinite(cost[j]) and cost[j] > 0.0 and math.isfinite(q[j])):
            return NOT_FINITE
    scale = np.empty(nv)  # x_j = scale_j u_j - q_j / cost_j
    for j in range(nv):
        scale[j] = 1.0 / math.sqrt(cost[j])
        x[j] = -q[j] / cost[j]
    J = np.eye(nv)
    R = np.zeros((nv, nv))
    lam = np.zeros(nv)
    u, d, z, r, normal = np.zeros(nv), np.empty(nv), np.empty(nv), np.empty(nv), np.empty(nv)
    active = np.empty(nv, dtype=np.int64)  # the active rows in R's column order
    is_active = np.zeros(rows, dtype=np.bool_)
    nact, iterations, limit = 0, 0, 10 * (rows + nv) + 100
    while True:
        p, violation = -1, 0.0
        for j in range(nv):  # the box: x_j <= upper_j (row j), -x_j <= -lower_j (nv + j)
            if upper[j] != upper[j] or lower[j] != lower[j]:
                return NOT_FINITE
            if upper[j] < ABSENT:
                excess = x[j] - upper[j]
                if excess > violation and not is_active[j] \
                        and excess > VIOLATED * (1.0 + abs(upper[j])):
                    p, violation = j, excess
            if lower[j] > -ABSENT:
                excess = lower[j] - x[j]
                if excess > violation and not is_active[nv + j] \
                        and excess > VIOLATED * (1.0 + abs(lower[j])):
                    p, violation = nv + j, excess
        for i in range(count):  # G_i x <= upper (row 2nv + i), -G_i x <= -lower (2nv + count + i)
            acc = 0.0
            for j in range(nv):
                acc += G[i, j] * x[j]
            if not math.isfinite(acc) or upper[nv + i] != upper[nv + i] \
                    or lower[nv + i] != lower[nv + i]:
                return NOT_FINITE
            bound = upper[nv + i]
            if bound < ABSENT:
                excess = acc - bound
                if excess > violation and not is_active[2 * nv + i] \
                        and excess > VIOLATED * (1.0 + abs(bound)):
                    p, violation = 2 * nv + i, excess
            bound = lower[nv + i]
            if bound > -ABSENT:
                excess = bound - acc
                if excess > violation and not is_active[2 * nv + count + i] \
                        and excess > VIOLATED * (1.0 + abs(bound)):
                    p, violation = 2 * nv + count + i, excess
        if p < 0:
            for a in range(nact):  # an active bound of x holds exactly, not to round-off
                if active[a] < nv:
                    x[active[a]] = upper[active[a]]
                elif active[a] < 2 * nv:
                    x[active[a] - nv] = lower[active[a] - nv]
            return OPTIMAL
        lam_p = 0.0
        while True:
            iterations += 1
            if iterations > limit:
                return ITERATION_LIMIT
            _normal(p, nv, count, G, scale, normal)
            norm_sq = 0.0
            for j in range(nv):
                norm_sq += normal[j] * normal[j]
                acc = 0.0
                for i in range(nv):
                    acc += J[i, j] * normal[i]
                d[j] = acc  # J^T n_p
            z_dot_n = 0.0
            for i in range(nv):
                acc = 0.0
                for j in range(nact, nv):
                    acc += J[i, j] * d[j]
                z[i] = acc
                z_dot_n += acc * normal[i]
            for a in range(nact - 1, -1, -1):  # R r = d_1
                acc = d[a]
                for b in range(a + 1, nact):
                    acc -= R[a, b] * r[b]
                r[a] = acc / R[a, a]
            t1, drop = np.inf, -1
            for a in range(nact):
                if r[a] > 0.0 and lam[a] / r[a] < t1:
                    t1, drop = lam[a] / r[a], a
            t2 = violation / z_dot_n if z_dot_n > DEPENDENT * norm_sq else np.inf
            t = min(t1, t2)
            if t == np.inf:
                return INFEASIBLE
            for a in range(nact):
                lam[a] -= t * r[a]
            lam_p += t
            if t2 < np.inf:
                for j in range(nv):
                    u[j] -= t * z[j]
                    x[j] = scale[j] * u[j] - q[j] / cost[j]
            if t == t2:
                _add(J, R, d, nact, nv)
                active[nact], lam[nact], is_active[p] = p, lam_p, True
                nact += 1
                break
            is_active[active[drop]] = False
            _drop(J, R, active, lam, drop, nact, nv)
            nact -= 1
            violation = _excess(p, nv, count, G, upper, lower, x)[0]


@njit(**INLINE)
def _excess(c, nv, count, G, upper, lower, x) -> tuple[float, float]:
    """(n_c . x - b_c, b_c) of row c as n_c . x <= b_c; -inf for a bound that is absent."""
    if c < 2 * nv:  # the box
        j = c % nv
        bound = upper[j] if c < nv else -lower[j]
        if not bound < ABSENT:
            return -np.inf, bound
        return (x[j] if c < nv else -x[j]) - bound, bound
    i = (c - 2 * nv) % count
    bound = upper[nv + i] if c < 2 * nv + count else -lower[nv + i]
    if not bound < ABSENT:
        return -np.inf, bound
    acc = 0.0
    for j in range(nv):
        acc += G[i, j] * x[j]
    return (acc if c < 2 * nv + count else -acc) - bound, bound


@njit(**INLINE)
def _normal(c, nv, count, G, scale, out) -> None:
    """Row c's normal in u: n_c scaled by `scale` (x = scale u + const)."""
    sign = 1.0 if c < nv or 2 * nv <= c < 2 * nv + count else -1.0
    if c < 2 * nv:
        out[:] = 0.0
        out[c % nv] = sign * scale[c % nv]
        return
    i = (c - 2 * nv) % count
    for j in range(nv):
        out[j] = sign * G[i, j] * scale[j]


@njit(**INLINE)
def _add(J, R, d, nact, nv) -> None:
    """The new active row with J^T n_p = d: rotate d[nact:] onto d[nact] (columns of J alike)
    and append d[:nact + 1] to R as its last column."""
    for j in range(nv - 1, nact, -1):
        a, b = d[j - 1], d[j]
        if b == 0.0:
            continue
        h = math.hypot(a, b)
        c, s = a / h, b / h
        d[j - 1], d[j] = h, 0.0
        for i in range(nv):
            left, right = J[i, j - 1], J[i, j]
            J[i, j - 1] = c * left + s * right
            J[i, j] = c * right - s * left
    for a in range(nact + 1):
        R[a, nact] = d[a]


@njit(**INLINE)
def _drop(J, R, active, lam, drop, nact, nv) -> None:
    """Active row `drop` out: R loses that column and is made triangular again by rotations of
    its rows (columns of J alike); the later active rows and multipliers move up one."""
    for a in range(drop, nact - 1):
        active[a], lam[a] = active[a + 1], lam[a + 1]
        for b in range(a + 2):
            R[b, a] = R[b, a + 1]
    for a in range(drop, nact - 1):
        top, below = R[a, a], R[a + 1, a]
        h = math.hypot(top, below)
        c, s = top / h, below / h
        for col in range(a, nact - 1):
            upper_row, lower_row = R[a, col], R[a + 1, col]
            R[a, col] = c * upper_row + s * lower_row
            R[a + 1, col] = c * lower_row - s * upper_row
        for i in range(nv):
            left, right = J[i, a], J[i, a + 1]
            J[i, a] = c * left + s * right
            J[i, a + 1] = c * right - s * left
    for b in range(nv):
        R[nact - 1, b] = 0.0


_F1 = types.float64[::1]
ENTRY_POINTS = (
    (qp_solve, (_F1, _F1, types.float64[:, ::1], types.int64, _F1, _F1, _F1)),
)
