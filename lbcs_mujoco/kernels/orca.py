"""orca's control step, compiled: RVO2's inputs and the tracking law, the twins of
`policies.orca.OrcaPolicy`'s numpy steps with `policies.tracking`'s operations in their order
(both module docstrings give them), and between them RVO2 itself, ported (kernels.rvo2).

    count = orca_step(cars_p, near_sq, car_state, boid_pos, elapsed, seen, boid_vel,
                      geometry, links, tree, agents, dt, passes, near, out)
    count = orca_inputs(cars_p, near_sq, car_state, boid_pos, velocity, preferred, near)
    tracking_sigma(cars_p, car_state, u, out)

`cars_p` (m, CAR_PARAMS): L/2, v_cap, w_cap, the target (x, y), the attraction gain, gain_v and
gain_w per car. `orca_inputs` writes each car's centre velocity p' = R(theta) (v, (L/2) w)
(`tracking.centre_velocity`) into `velocity` (m, 2), its preferred velocity, the attraction
(target - p) capped at v_cap (`TrackingLaw.attraction`), into `preferred` (m, 2), and the
indices, ascending, of the boids whose squared centre distance to some car is below `near_sq`
into `near` (n,); it returns their count. `tracking_sigma` is `TrackingLaw.sigma`: the desired
centre velocities u (m, 2) -> (v_d, w_d) clipped to the caps -> sigma = gain (desired - (v, w))
into `out` (m, 2). numpy's minimum and maximum (NaN propagating), so the numbers are the
reference's.

`orca_step` is the whole step of `OrcaPolicy` under the compiled engine: the boids' velocity
estimate into `boid_vel` (n, 2), the positions kept in `seen` (kernels/tracking.py's
`boid_velocity_update`, whose case `elapsed` names: > 0 a later instant, < 0 a restart, 0 the
same instant), `orca_inputs`, then the RVO2 simulator of the policy's docstring in
float32 (kernels.rvo2: the world of the four walls `geometry, links, tree`; `agents`
(m + n, rvo2.AGENT_COLUMNS) the RVO2 rows of the cars, then of the boids; agents 0..m-1 the
cars with their centre and preferred velocities, agents m.. the near boids in `near`'s order
with their estimated velocity as velocity and preferred velocity), `passes` doSteps from the
same positions, each from the velocities the last chose; then `tracking_sigma` of the cars'
chosen velocities into `out`. Returns the count of near boids.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, types

from .jit import JIT
from .rvo2 import AGENT_COLUMNS, rvo_passes
from .tracking import boid_velocity_update

HALF, V_CAP, W_CAP, TARGET_X, TARGET_Y, ATTRACTION, GAIN_V, GAIN_W = range(8)
CAR_PARAMS = 8


@njit(**JIT)
def orca_inputs(cars_p, near_sq, car_state, boid_pos, velocity, preferred, near) -> int:
    """Centre and preferred velocities of the cars, the boids near them (module docstring)."""
    m, n = car_state.shape[0], boid_pos.shape[0]
    for k in range(m):
        c, s = np.cos(car_state[k, 2]), np.sin(car_state[k, 2])
        v, lateral = car_state[k, 3], cars_p[k, HALF] * car_state[k, 4]
        velocity[k, 0], velocity[k, 1] = c * v - s * lateral, s * v + c * lateral
        gain = cars_p[k, ATTRACTION]
        ux = gain * (cars_p[k, TARGET_X] - car_state[k, 0])
        uy = gain * (cars_p[k, TARGET_Y] - car_state[k, 1])
        scale = np.minimum(1.0, cars_p[k, V_CAP] / np.maximum(math.hypot(ux, uy), 1e-300))
        preferred[k, 0], preferred[k, 1] = ux * scale, uy * scale
    count = 0
    for i in range(n):
        closest = np.inf
        for k in range(m):
            dx, dy = boid_pos[i, 0] - car_state[k, 0], boid_pos[i, 1] - car_state[k, 1]
            closest = np.minimum(closest, dx * dx + dy * dy)
        if closest < near_sq:
            near[count] = i
            count += 1
    return count


@njit(**JIT)
def tracking_sigma(cars_p, car_state, u, out) -> None:
    """sigma (m, 2) for desired centre velocities u (m, 2) (module docstring)."""
    for k in range(car_state.shape[0]):
        c, s = np.cos(car_state[k, 2]), np.sin(car_state[k, 2])
        v_cap, w_cap = cars_p[k, V_CAP], cars_p[k, W_CAP]
        v_d = np.minimum(np.maximum(c * u[k, 0] + s * u[k, 1], -v_cap), v_cap)
        w_d = np.minimum(np.maximum((c * u[k, 1] - s * u[k, 0]) / cars_p[k, HALF], -w_cap),
                         w_cap)
        out[k, 0] = cars_p[k, GAIN_V] * (v_d - car_state[k, 3])
        out[k, 1] = cars_p[k, GAIN_W] * (w_d - car_state[k, 4])


@njit(**JIT)
def orca_step(cars_p, near_sq, car_state, boid_pos, elapsed, seen, boid_vel, geometry, links,
              tree, agents, dt, passes, near, out) -> int:
    """sigma (m, 2) of the orca baseline at one state into `out` (module docstring)."""
    m = car_state.shape[0]
    boid_velocity_update(boid_pos, seen, boid_vel, elapsed)
    velocity, preferred = np.empty((m, 2)), np.empty((m, 2))
    count = orca_inputs(cars_p, near_sq, car_state, boid_pos, velocity, preferred, near)
    total = m + count
    rows = np.empty((total, AGENT_COLUMNS), dtype=np.float32)
    pos = np.empty((total, 2), dtype=np.float32)
    vel, pref = np.empty((total, 2), dtype=np.float32), np.empty((total, 2), dtype=np.float32)
    for k in range(m):
        rows[k] = agents[k]
        for c in range(2):
            pos[k, c] = np.float32(car_state[k, c])
            vel[k, c], pref[k, c] = np.float32(velocity[k, c]), np.float32(preferred[k, c])
    for j in range(count):
        i = near[j]
        rows[m + j] = agents[m + i]
        for c in range(2):
            pos[m + j, c] = np.float32(boid_pos[i, c])
            vel[m + j, c] = pref[m + j, c] = np.float32(boid_vel[i, c])
    rvo_passes(geometry, links, tree, rows, pos, vel, pref, total, np.float32(dt), passes)
    for k in range(m):
        velocity[k, 0], velocity[k, 1] = np.float64(vel[k, 0]), np.float64(vel[k, 1])
    tracking_sigma(cars_p, car_state, velocity, out)
    return count


_IN2 = types.Array(types.float64, 2, "A", readonly=True)
_OUT2 = types.float64[:, ::1]
ENTRY_POINTS = (
    (orca_inputs, (_OUT2, types.float64, _IN2, _IN2, _OUT2, _OUT2, types.int64[::1])),
    (tracking_sigma, (_OUT2, _IN2, _IN2, _OUT2)),
    (orca_step, (_OUT2, types.float64, _IN2, _IN2, types.float64, _OUT2, _OUT2,
                 types.float32[:, ::1], types.int64[:, ::1], types.int64[:, ::1],
                 types.float32[:, ::1], types.float64, types.int64, types.int64[::1], _OUT2)),
)
