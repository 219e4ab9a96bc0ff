"""apf's sigma, compiled: the twin of `policies.apf.ApfPolicy.act` with the tracking law of
`policies.tracking.TrackingLaw` (both module docstrings give the equations).

    apf_sigma(cars_p, gains, boid_rsum, car_state, boid_pos, out)

`cars_p` (m, CAR_PARAMS): rv, L/2, v_cap, w_cap and the target (x, y) per car; `gains`
(GAINS,): gain_v, gain_w, attraction, the repulsion gain k, the influence distance d0 and the
workspace (width, height); `boid_rsum` (m, n): rv_k + rb_i. `out` (m, 2) receives sigma.

Per car: the attraction (target - p) capped at v_cap, plus (k > 0) the repulsion
((sum over boids + sum over the other cars) + (walls low - walls high)), the sums in the
reference's order; then (v_d, w_d) clipped to the caps and sigma = gain (desired - (v, w)).
The operations are the reference's (numpy's minimum and maximum, NaN propagating), so sigma
agrees to round-off.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, types

from .jit import INLINE, JIT

RV, HALF, V_CAP, W_CAP, TARGET_X, TARGET_Y = range(6)
CAR_PARAMS = 6
GAIN_V, GAIN_W, ATTRACTION, K_REP, D0, WIDTH, HEIGHT = range(7)
GAINS = 7
D_MIN = 1e-3  # policies.apf.D_MIN (a test keeps them equal)


@njit(**INLINE)
def _push(k_rep, d0, d) -> float:
    """k (1/d - 1/d0) / d^2 where d < d0, else 0 (d floored at D_MIN)."""
    d = np.maximum(d, D_MIN)
    return k_rep * (1.0 / d - 1.0 / d0) / (d * d) if d < d0 else 0.0


@njit(**JIT)
def apf_sigma(cars_p, gains, boid_rsum, car_state, boid_pos, out) -> None:
    """sigma (m, 2) of the apf baseline at one state into `out` (module docstring)."""
    m, n = car_state.shape[0], boid_pos.shape[0]
    k_rep, d0 = gains[K_REP], gains[D0]
    for k in range(m):
        px, py = car_state[k, 0], car_state[k, 1]
        ux = gains[ATTRACTION] * (cars_p[k, TARGET_X] - px)
        uy = gains[ATTRACTION] * (cars_p[k, TARGET_Y] - py)
        scale = np.minimum(1.0, cars_p[k, V_CAP] / np.maximum(math.hypot(ux, uy), 1e-300))
        ux, uy = ux * scale, uy * scale
        if k_rep > 0:
            bx = by = 0.0
            for i in range(n):
                dx, dy = px - boid_pos[i, 0], py - boid_pos[i, 1]
                dist = math.sqrt(dx * dx + dy * dy)
                push = _push(k_rep, d0, dist - boid_rsum[k, i]) / np.maximum(dist, 1e-12)
                bx += push * dx
                by += push * dy
            if m > 1:
                cx = cy = 0.0
                for j in range(m):
                    if j == k:
                        continue
                    dx, dy = px - car_state[j, 0], py - car_state[j, 1]
                    dist = math.sqrt(dx * dx + dy * dy)
                    push = _push(k_rep, d0, dist - (cars_p[k, RV] + cars_p[j, RV])) \
                        / np.maximum(dist, 1e-12)
                    cx += push * dx
                    cy += push * dy
                bx, by = bx + cx, by + cy
            rv = cars_p[k, RV]
            wx = _push(k_rep, d0, px - rv) - _push(k_rep, d0, (gains[WIDTH] - px) - rv)
            wy = _push(k_rep, d0, py - rv) - _push(k_rep, d0, (gains[HEIGHT] - py) - rv)
            ux, uy = ux + (bx + wx), uy + (by + wy)
        c, s = np.cos(car_state[k, 2]), np.sin(car_state[k, 2])
        v_cap, w_cap = cars_p[k, V_CAP], cars_p[k, W_CAP]
        v_d = np.minimum(np.maximum(c * ux + s * uy, -v_cap), v_cap)
        w_d = np.minimum(np.maximum((c * uy - s * ux) / cars_p[k, HALF], -w_cap), w_cap)
        out[k, 0] = gains[GAIN_V] * (v_d - car_state[k, 3])
        out[k, 1] = gains[GAIN_W] * (w_d - car_state[k, 4])


_IN2 = types.Array(types.float64, 2, "A", readonly=True)
ENTRY_POINTS = (
    (apf_sigma, (types.float64[:, ::1], types.float64[::1], types.float64[:, ::1], _IN2, _IN2,
                 types.float64[:, ::1])),
)
