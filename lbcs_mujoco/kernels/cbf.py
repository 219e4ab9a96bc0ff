"""cbf's QP, compiled: the twins of `policies.cbf.CbfPolicy.rows` and of the problem
`CbfPolicy._filtered` hands daqp (the policy's module docstring gives both), and a whole
control period of the policy in one call.

    count = cbf_rows(params, reach, car_state, boid_pos, boid_vel, avoid_boids, G, h)
    count = cbf_problem(params, reach, car_state, boid_pos, boid_vel, avoid_boids,
                        G, q, upper, lower)
    status = cbf_act(params, reach, cost, car_state, boid_pos, t, avoid_boids, memory,
                     counts, G, q, upper, lower, x, sigma)

`params` (m, PARAMS): L/2, the wall bounds low (x, y >= low) and high_x, high_y (x, y <= high),
the decay lam, and for the problem the tracking law's target (x, y), attraction gain, v_cap,
w_cap, gain_v, gain_w and the speed rows' decay, per car; `reach` (4, m, max(n, m)): the
squared sensing reach and the squared kept distance D^2 of the car-boid pairs (planes 0, 1)
and of the car-car pairs (planes 2, 3). G (4m + mn + m(m-1)/2, 2m + 1) and h receive the rows
in the reference's order, each row written whole: 4 wall rows per car, the boid rows of car
k = 0.. and boid i = 0.. within sensing range, the car-car rows of the pairs (k, l > k) within
sensing range; the rows past the count are left as they were. Returns the row count. The
operations are the reference's, in its order, so the rows agree to round-off.

`cbf_problem` adds what `_filtered` builds around the rows, with `tracking.TrackingLaw`'s
operations in its order: the nominal sigma (attraction to the target capped at v_cap, mapped to
(v_d, w_d), clipped, times the gains), the cost's linear term q (2m + 1,), and daqp's bounds
`upper`, `lower` (2m + 1 + rows,): the box of the speed rows and the slack, then the rows' h
above NO_LOWER. daqp takes the first `2m + 1 + count` entries and the first `count` rows of G.

`cbf_act` is `CbfPolicy.act` under the compiled engine (solver "compiled"): the boid velocity
estimate (`tracking.BoidVelocityEstimate`'s rule and operations), the problem as
`cbf_problem`, the QP solved by `qp.qp_solve` with the cost's diagonal `cost` (2m + 1,), and
`CbfPolicy._solved`'s bookkeeping. `memory` (memory_size(n),) holds the largest slack
(MAX_SLACK), whether and when boids were seen (SEEN, SEEN_T), then from VELOCITY_STATE on the
last positions and the velocities, (n, 2) each; `counts` (4,) the solves, failures,
slack-active solves and most rows (SOLVES, FAILED, SLACKED, MAX_ROWS). sigma (m, 2) receives
the solution's, or braking, gain (0 - (v, w)), when the solver did not solve or its x is not
finite. Returns the solver's status (qp.py), or BAD_SHAPE for cars other than (m, 5) or boids
other than (n, 2).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, types

from .jit import INLINE, JIT
from .qp import ENTRY_POINTS as QP_ENTRY_POINTS
from .qp import qp_solve
from .tracking import boid_velocity_update

HALF, LOW, HIGH_X, HIGH_Y, LAM, TARGET_X, TARGET_Y, ATTRACTION, V_CAP, W_CAP, GAIN_V, GAIN_W, \
    SPEED_DECAY = range(13)
PARAMS = 13
SLACK_LINEAR = 1e3  # the slack's linear cost (policies.cbf.SLACK_LINEAR)
NO_LOWER = -1e30  # daqp's "no lower bound" (policies.cbf.NO_LOWER)
BOID_REACH, BOID_KEEP, CAR_REACH, CAR_KEEP = range(4)
SLACK_ACTIVE = 1e-6  # the slack above this counts (policies.cbf.SLACK_ACTIVE)
MAX_SLACK, SEEN, SEEN_T, VELOCITY_STATE = range(4)  # memory: head, positions, velocities
SOLVES, FAILED, SLACKED, MAX_ROWS = range(4)  # counts
BAD_SHAPE = -100


def memory_size(n: int) -> int:
    """cbf_act's memory for n boids."""
    return VELOCITY_STATE + 4 * n


@njit(**JIT)
def cbf_rows(params, reach, car_state, boid_pos, boid_vel, avoid_boids, G, h) -> int:
    """The QP rows G x <= h of one state (module docstring)."""
    m, n = car_state.shape[0], boid_pos.shape[0]
    lam = params[0, LAM]
    terms = np.empty((m, 3, 2))  # d0, e, f per car: p'' = e sigma1 + f sigma2 + d0
    pd = np.empty((m, 2))
    for k in range(m):
        half, v, w = params[k, HALF], car_state[k, 3], car_state[k, 4]
        c, s = np.cos(car_state[k, 2]), np.sin(car_state[k, 2])
        terms[k, 1, 0], terms[k, 1, 1] = c, s
        terms[k, 2, 0], terms[k, 2, 1] = half * -s, half * c
        vw, hw2 = v * w, half * w * w
        terms[k, 0, 0], terms[k, 0, 1] = vw * -s - hw2 * c, vw * c - hw2 * s
        for a in range(2):
            pd[k, a] = v * terms[k, 1, a] + w * terms[k, 2, a]
    for k in range(m):
        px, py = car_state[k, 0], car_state[k, 1]
        clear = (px - params[k, LOW], py - params[k, LOW], params[k, HIGH_X] - px,
                 params[k, HIGH_Y] - py)
        for wall in range(4):
            axis, sign = wall % 2, -1.0 if wall < 2 else 1.0
            row = 4 * k + wall
            _clear(G, row)
            G[row, 2 * k] = terms[k, 1, axis] * sign
            G[row, 2 * k + 1] = terms[k, 2, axis] * sign
            acc = terms[k, 0, axis] + 2 * lam * pd[k, axis]
            h[row] = -acc * sign + lam * lam * clear[wall]
    count = 4 * m
    if avoid_boids:
        for k in range(m):
            for i in range(n):
                dx, dy = car_state[k, 0] - boid_pos[i, 0], car_state[k, 1] - boid_pos[i, 1]
                dist_sq = dx * dx + dy * dy
                if not dist_sq < reach[BOID_REACH, k, i]:
                    continue
                dots0 = dx * terms[k, 0, 0] + dy * terms[k, 0, 1]
                rx, ry = pd[k, 0] - boid_vel[i, 0], pd[k, 1] - boid_vel[i, 1]
                dist = math.sqrt(dist_sq)
                _clear(G, count)
                h[count] = _bound(lam, dx, dy, rx, ry, dist_sq, reach[BOID_KEEP, k, i], dots0,
                                  dist)
                G[count, 2 * k] = -((dx * terms[k, 1, 0] + dy * terms[k, 1, 1]) / dist)
                G[count, 2 * k + 1] = -((dx * terms[k, 2, 0] + dy * terms[k, 2, 1]) / dist)
                count += 1
    for a in range(m):
        for b in range(a + 1, m):
            dx, dy = car_state[a, 0] - car_state[b, 0], car_state[a, 1] - car_state[b, 1]
            dist_sq = dx * dx + dy * dy
            if not dist_sq < reach[CAR_REACH, a, b]:
                continue
            dots0 = (dx * terms[a, 0, 0] + dy * terms[a, 0, 1]) \
                - (dx * terms[b, 0, 0] + dy * terms[b, 0, 1])
            rx, ry = pd[a, 0] - pd[b, 0], pd[a, 1] - pd[b, 1]
            dist = math.sqrt(dist_sq)
            _clear(G, count)
            h[count] = _bound(lam, dx, dy, rx, ry, dist_sq, reach[CAR_KEEP, a, b], dots0, dist)
            G[count, 2 * a] = -((dx * terms[a, 1, 0] + dy * terms[a, 1, 1]) / dist)
            G[count, 2 * a + 1] = -((dx * terms[a, 2, 0] + dy * terms[a, 2, 1]) / dist)
            G[count, 2 * b] = (dx * terms[b, 1, 0] + dy * terms[b, 1, 1]) / dist
            G[count, 2 * b + 1] = (dx * terms[b, 2, 0] + dy * terms[b, 2, 1]) / dist
            count += 1
    return count


@njit(**JIT)
def cbf_problem(params, reach, car_state, boid_pos, boid_vel, avoid_boids, G, q, upper,
                lower) -> int:
    """The QP of one state as daqp takes it (module docstring); returns the row count."""
    m = car_state.shape[0]
    size = 2 * m + 1
    for k in range(m):
        half, theta = params[k, HALF], car_state[k, 2]
        gain = params[k, ATTRACTION]
        ux = gain * (params[k, TARGET_X] - car_state[k, 0])
        uy = gain * (params[k, TARGET_Y] - car_state[k, 1])
        v_cap, w_cap = params[k, V_CAP], params[k, W_CAP]
        scale = np.minimum(1.0, v_cap / np.maximum(math.hypot(ux, uy), 1e-300))
        ux, uy = ux * scale, uy * scale
        c, s = np.cos(theta), np.sin(theta)
        v_d = np.minimum(np.maximum(c * ux + s * uy, -v_cap), v_cap)
        w_d = np.minimum(np.maximum((c * uy - s * ux) / half, -w_cap), w_cap)
        v, w = car_state[k, 3], car_state[k, 4]
        nominal_1 = params[k, GAIN_V] * (v_d - v)
        nominal_2 = params[k, GAIN_W] * (w_d - w)
        q[2 * k] = -2.0 * nominal_1  # weight 1
        q[2 * k + 1] = (-2.0 * (half * half)) * nominal_2  # weight (L/2)^2
        decay = params[k, SPEED_DECAY]
        lower[2 * k], lower[2 * k + 1] = -decay * (v_cap + v), -decay * (w_cap + w)
        upper[2 * k], upper[2 * k + 1] = decay * (v_cap - v), decay * (w_cap - w)
    q[size - 1] = SLACK_LINEAR
    lower[size - 1], upper[size - 1] = 0.0, np.inf
    count = cbf_rows(params, reach, car_state, boid_pos, boid_vel, avoid_boids, G,
                     upper[size:])
    lower[size:size + count] = NO_LOWER
    return count


@njit(**JIT)
def cbf_act(params, reach, cost, car_state, boid_pos, t, avoid_boids, memory, counts, G, q,
            upper, lower, x, sigma) -> int:
    """One control period of the policy (module docstring); the solver's status."""
    m, n = params.shape[0], (memory.shape[0] - VELOCITY_STATE) // 4
    if car_state.shape[0] != m or car_state.shape[1] != 5 or boid_pos.shape[0] != n \
            or boid_pos.shape[1] != 2:
        return BAD_SHAPE
    seen = memory[VELOCITY_STATE:VELOCITY_STATE + 2 * n].reshape((n, 2))
    velocity = memory[VELOCITY_STATE + 2 * n:VELOCITY_STATE + 4 * n].reshape((n, 2))
    # the estimate's case (tracking.boid_velocity_update): -1 a restart, 0 the same instant
    elapsed = -1.0 if memory[SEEN] == 0.0 or t < memory[SEEN_T] else t - memory[SEEN_T]
    if elapsed != 0.0:
        memory[SEEN], memory[SEEN_T] = 1.0, t
    boid_velocity_update(boid_pos, seen, velocity, elapsed)
    count = cbf_problem(params, reach, car_state, boid_pos, velocity, avoid_boids, G, q, upper,
                        lower)
    status = qp_solve(cost, q, G, count, upper, lower, x)
    counts[SOLVES] += 1
    counts[MAX_ROWS] = max(counts[MAX_ROWS], count)
    solved = status > 0
    for j in range(x.shape[0]):
        solved = solved and math.isfinite(x[j])
    if not solved:
        counts[FAILED] += 1
        for k in range(m):
            sigma[k, 0] = params[k, GAIN_V] * (0.0 - car_state[k, 3])
            sigma[k, 1] = params[k, GAIN_W] * (0.0 - car_state[k, 4])
        return status
    slack = x[2 * m]
    if slack > memory[MAX_SLACK]:
        memory[MAX_SLACK] = slack
    if slack > SLACK_ACTIVE:
        counts[SLACKED] += 1
    for k in range(m):
        sigma[k, 0], sigma[k, 1] = x[2 * k], x[2 * k + 1]
    return status


@njit(**INLINE)
def _clear(G, row) -> None:
    """Row `row` of G before its entries: zero, and -1 for the slack (the last column)."""
    G[row, :] = 0.0
    G[row, -1] = -1.0


@njit(**INLINE)
def _bound(lam, dx, dy, rx, ry, dist_sq, keep_sq, dots0, dist) -> float:
    """(2 |dp'|^2 + 2 lam h' + lam^2 h + 2 d . d0) / (2 |d|), h' = 2 d . dp'."""
    rel_sq = rx * rx + ry * ry
    h_dot = 2 * (dx * rx + dy * ry)
    return (2 * rel_sq + 2 * lam * h_dot + lam * lam * (dist_sq - keep_sq) + 2 * dots0) \
        / (2 * dist)


_IN2 = types.Array(types.float64, 2, "A", readonly=True)
_F1 = types.float64[::1]
ENTRY_POINTS = (
    (cbf_rows, (types.float64[:, ::1], types.float64[:, :, ::1], _IN2, _IN2, _IN2,
                types.boolean, types.float64[:, ::1], types.float64[::1])),
    (cbf_problem, (types.float64[:, ::1], types.float64[:, :, ::1], _IN2, _IN2, _IN2,
                   types.boolean, types.float64[:, ::1], types.float64[::1],
                   types.float64[::1], types.float64[::1])),
    *QP_ENTRY_POINTS,
    (cbf_act, (types.float64[:, ::1], types.float64[:, :, ::1], _F1, _IN2, _IN2, types.float64,
               types.boolean, _F1, types.int64[::1], types.float64[:, ::1], _F1, _F1, _F1, _F1,
               types.float64[:, ::1])),
)
