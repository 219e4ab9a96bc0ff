"""Contact gating's per-period decision, compiled: the twin of `contact_gate.ContactGate.update`
(its module docstring gives the rule).

    count = gate_update(car_reach, half_length, rb, dt, safety, cars, boids, sigma, vel, on,
                        geom_conaffinity, body_conaffinity, geoms, bodies, affinity)

Boid i is on for the coming period when |b_i - p_k|^2 <= (R_k + rb_i + margin)^2 for some car
k, margin = safety dt (max_k hypot(|v_k| + |sigma1_k| dt, L_k/2 (|w_k| + |sigma2_k| dt))
+ max_i |vb_i|), with the reference's operations in its order, so both decide alike. The
conaffinity of each boid whose switch changed is written in place (`affinity` on, 0 off) into
MuJoCo's geom and body arrays, given as plain int32 arrays: this module never imports mujoco.
Returns how many boids are on.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, types

from .jit import JIT


@njit(**JIT)
def gate_update(car_reach, half_length, rb, dt, safety, cars, boids, sigma, vel, on,
                geom_conaffinity, body_conaffinity, geoms, bodies, affinity) -> int:
    """One period's switches (module docstring); `on` (n,) is updated in place."""
    m, n = cars.shape[0], boids.shape[0]
    car_speed = -np.inf
    for k in range(m):
        v = abs(cars[k, 3]) + abs(sigma[k, 0]) * dt
        w = abs(cars[k, 4]) + abs(sigma[k, 1]) * dt
        car_speed = max(car_speed, math.hypot(v, half_length[k] * w))
    boid_speed_sq = -np.inf
    for i in range(n):
        boid_speed_sq = max(boid_speed_sq, vel[i, 0] * vel[i, 0] + vel[i, 1] * vel[i, 1])
    boid_speed = math.sqrt(boid_speed_sq) if n else 0.0
    margin = safety * dt * (car_speed + boid_speed)
    count = 0
    for i in range(n):
        near = False
        for k in range(m):
            dx, dy = boids[i, 0] - cars[k, 0], boids[i, 1] - cars[k, 1]
            reach = (car_reach[k] + rb[i]) + margin
            if dx * dx + dy * dy <= reach * reach:
                near = True
                break
        if near != on[i]:
            value = affinity if near else 0
            geom_conaffinity[geoms[i]] = value
            body_conaffinity[bodies[i]] = value
            on[i] = near
        if near:
            count += 1
    return count


_IN1 = types.Array(types.float64, 1, "A", readonly=True)
_IN2 = types.Array(types.float64, 2, "A", readonly=True)
_I4 = types.int32[::1]
_I8 = types.int64[::1]
ENTRY_POINTS = (
    (gate_update, (_IN1, _IN1, _IN1, types.float64, types.float64, _IN2, _IN2, _IN2, _IN2,
                   types.boolean[::1], _I4, _I4, _I8, _I8, types.int64)),
)
