"""The multi-agent environment's per-step work as one numba kernel, under the compiled engine:
the observation rows (observation.CarObservations) and the cost table of the state's kinds
(cost.cost_table of cost.state_kinds) in one call, equal to those numpy references
(tests/test_envs_multi.py checks). The numpy engine never imports this module.

    judge = CompiledJudge(scenario, CarObservations(scenario, boids_observed))
    rows, table = judge(sim, active)
    # (m, size) float32, new each call; (m, 7) float: cost.COST_KEYS in order (contact 0),
    # then the distance to the target (DISTANCE), overwritten by the next call
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..kernels.jit import JIT, cache_location
from ..lbcs.kinematics import STEER_HOLD_SPEED
from ..record.monitor import STANDSTILL_SPEED, STEER_TOLERANCE
from ..scenario import Scenario
from ..simulation import Simulation
from .cost import BOUND_I, BOUND_II, CONTACT, DISTANCE, OVERLAP, WALL
from .observation import CLOCK, OWN, PER_BOID, PER_CAR, CarObservations

with cache_location(Path(__file__).resolve().parent):
    from numba import njit

    @njit(**JIT)
    def _judge(state, boid_pos, boid_vel, S_raw, M_raw, t, active, cars, bounds, rows, table):
        """Fill rows (m, size) float32 and the table (m, 7): the cost of the state's kinds
        (cost, contact = 0, overlap, wall, bound_i, bound_ii: 1.0 or 0.0) and each car's
        distance to its target position. `cars` (m, 12): target x y theta, v_max, w_max,
        L / 2, rv, P, phi_max, and the workspace's width, height and the duration; `t`: the
        time; `bounds` (2, size): low, high. The boids observed, k, follow from the size."""
        target, v_max, w_max, half = cars[:, 0:3], cars[:, 3], cars[:, 4], cars[:, 5]
        radius, wheelbase, phi_max = cars[:, 6], cars[:, 7], cars[:, 8]
        width, height, duration = cars[0, 9], cars[0, 10], cars[0, 11]
        low, high = bounds[0], bounds[1]
        m, n = state.shape[0], boid_pos.shape[0]
        size = rows.shape[1]
        k = (size - OWN - PER_CAR * (m - 1) - CLOCK) // PER_BOID
        D = math.hypot(width, height)
        seen = min(k, n)
        chosen = np.zeros(n, dtype=np.bool_)
        row = np.empty(size)
        for c in range(m):
            x, y, th, v, w = state[c, 0], state[c, 1], state[c, 2], state[c, 3], state[c, 4]
            co, si = math.cos(th), math.sin(th)
            dx, dy = target[c, 0] - x, target[c, 1] - y
            table[c, DISTANCE] = math.hypot(dx, dy)
            row[0], row[1] = (co * dx + si * dy) / D, (co * dy - si * dx) / D
            he = target[c, 2] - th
            row[2], row[3] = math.sin(he), math.cos(he)
            row[4], row[5] = v / v_max[c], w / w_max[c]
            for j in range(OWN, OWN + PER_BOID * k):
                row[j] = 0.0
            cvx, cvy = v * co - half[c] * w * si, v * si + half[c] * w * co
            for j in range(n):
                chosen[j] = False
            for slot in range(seen):  # the stable argsort's first `seen` of S[:, c]
                best = -1
                for i in range(n):
                    if not chosen[i] and (best < 0 or S_raw[i, c] < S_raw[best, c]):
                        best = i
                chosen[best] = True
                base = OWN + PER_BOID * slot
                ox, oy = boid_pos[best, 0] - x, boid_pos[best, 1] - y
                rx, ry = boid_vel[best, 0] - cvx, boid_vel[best, 1] - cvy
                row[base], row[base + 1] = (co * ox + si * oy) / D, (co * oy - si * ox) / D
                row[base + 2] = (co * rx + si * ry) / v_max[c]
                row[base + 3] = (co * ry - si * rx) / v_max[c]
                row[base + 4] = 1.0
            j = OWN + PER_BOID * k
            for l in range(m):
                if l == c:
                    continue
                ox, oy = state[l, 0] - x, state[l, 1] - y
                row[j], row[j + 1] = (co * ox + si * oy) / D, (co * oy - si * ox) / D
                rel = state[l, 2] - th
                row[j + 2], row[j + 3] = math.sin(rel), math.cos(rel)
                row[j + 4], row[j + 5] = state[l, 3] / v_max[l], state[l, 4] / w_max[l]
                row[j + 6] = 1.0 if active[l] else 0.0
                j += PER_CAR
            row[size - CLOCK] = t / duration
            for j in range(size):
                rows[c, j] = min(max(row[j], low[j]), high[j])
            overlap = False
            for i in range(n):
                if S_raw[i, c] <= 0:
                    overlap = True
            for l in range(m):
                if M_raw[c, l] <= 0:
                    overlap = True
            r = radius[c]
            wall = min(min(x - r, y - r), min(width - x - r, height - y - r)) <= 0
            bound_i = abs(v) >= v_max[c]
            ratio = abs(math.atan(wheelbase[c] * w / v)) / phi_max[c] \
                if abs(v) >= STEER_HOLD_SPEED else 0.0
            bound_ii = (abs(v) >= STANDSTILL_SPEED and ratio > 1 + STEER_TOLERANCE) \
                or abs(w) >= w_max[c]
            table[c, 1 + CONTACT] = 0.0
            table[c, 1 + OVERLAP] = 1.0 if overlap else 0.0
            table[c, 1 + WALL] = 1.0 if wall else 0.0
            table[c, 1 + BOUND_I] = 1.0 if bound_i else 0.0
            table[c, 1 + BOUND_II] = 1.0 if bound_ii else 0.0
            table[c, 0] = 1.0 if overlap or wall or bound_i or bound_ii else 0.0


class CompiledJudge:
    """`_judge` with a scenario's constants bound (module docstring)."""

    def __init__(self, scenario: Scenario, observe: CarObservations) -> None:
        cars = scenario.cars
        self._bounds = np.vstack([observe.low, observe.high]).astype(float)
        clock = np.tile([scenario.width, scenario.height, scenario.duration], (cars.count, 1))
        self._cars = np.column_stack([cars.target, cars.v_max, cars.w_max, cars.length / 2,
                                      cars.radius, cars.wheelbase, cars.phi_max, clock])
        self._shape = (cars.count, observe.size)
        self._table = np.zeros((cars.count, DISTANCE + 1))
        self._no_boids = np.zeros((0, 2))

    def __call__(self, sim: Simulation, active: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        t, car, boid, ev = sim.current()
        boid_vel = ev.boid_vel if boid.shape[0] else self._no_boids
        rows = np.empty(self._shape, dtype=np.float32)
        _judge(car, boid, boid_vel, ev.S_raw, ev.M_raw, t, active, self._cars, self._bounds,
               rows, self._table)
        return rows, self._table
