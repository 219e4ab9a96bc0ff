"""What each car of the multi-agent environment observes (docs/python-and-rl.md, "Many cars:
PettingZoo"): one float32 row per car, every entry scaled into [-1, 1] (or [0, 1]).

    observe = CarObservations(scenario, boids_observed=8)
    rows = observe(sim)           # (m, observe.size): row k is car k's observation
    observe.low, observe.high     # the bounds of a row (the Box of every agent)

Row k, in car k's frame (x ahead, y to its left), D = hypot(width, height) the workspace's
diagonal, so that a vector between two points of the workspace is within [-1, 1] once divided
by it:

- own (6): the target's position relative to the car / D (2); sin and cos of the heading
  error p_k3 - theta_k (2); v / v_max and w / w_max (2);
- the k nearest boids, by clearance (their disks' gap to the car's), nearest first (5 each):
  relative position / D (2), velocity relative to the car's disk centre / v_max, clipped to
  +-BOID_SPEED_CLIP (2), and 1; a row of 0 pads the list where fewer than k boids exist;
- each other car in scenario order (7 each): relative position / D (2), sin and cos of its
  heading relative to the car's (2), its v / v_max and w / w_max (2), and 1 while it is an
  agent, 0 once it left the game (arrived or collided, still driven by the controller);
- the time t / duration (1).

Every entry is clipped to its bound, so a row is always inside the Box (bounds i and ii keep
|v| < v_max and |w| < w_max on every state inside the domain of L, and the walls keep every
disk inside the workspace).
"""

from __future__ import annotations

import numpy as np

from ..scenario import Scenario
from ..simulation import Simulation

BOID_SPEED_CLIP = 5.0  # boid velocities relative to the car, in units of the car's v_max
OWN, PER_BOID, PER_CAR, CLOCK = 6, 5, 7, 1


class CarObservations:
    """The observation rows of a scenario's cars (module docstring)."""

    def __init__(self, scenario: Scenario, boids_observed: int) -> None:
        cars = scenario.cars
        m = cars.count
        self.k = boids_observed
        self.size = OWN + PER_BOID * boids_observed + PER_CAR * (m - 1) + CLOCK
        self._diagonal = float(np.hypot(scenario.width, scenario.height))
        self._duration = scenario.duration
        self._v_max, self._w_max = cars.v_max, cars.w_max
        self._half = cars.length / 2
        self._target = cars.target
        self._rv = cars.radius
        self._others = np.array([[l for l in range(m) if l != k] for k in range(m)],
                                dtype=int).reshape(m, m - 1)
        low = np.full(self.size, -1.0, dtype=np.float32)
        high = np.ones(self.size, dtype=np.float32)
        boids = slice(OWN, OWN + PER_BOID * boids_observed)
        low[boids].reshape(boids_observed, PER_BOID)[:, 2:4] = -BOID_SPEED_CLIP
        high[boids].reshape(boids_observed, PER_BOID)[:, 2:4] = BOID_SPEED_CLIP
        low[boids].reshape(boids_observed, PER_BOID)[:, 4] = 0.0
        low[OWN + PER_BOID * boids_observed + PER_CAR - 1::PER_CAR][:m - 1] = 0.0  # flags
        low[-1] = 0.0  # the time
        self.low, self.high = low, high

    def __call__(self, sim: Simulation, active: np.ndarray) -> np.ndarray:
        """(m, size) float32 at the simulation's current state; `active` (m,) bool says
        which cars are still agents."""
        state, D = sim.car_state, self._diagonal
        m = len(state)
        p, theta, v, w = state[:, :2], state[:, 2], state[:, 3], state[:, 4]
        cos, sin = np.cos(theta), np.sin(theta)
        rows = np.empty((m, self.size))
        rows[:, 0:2] = _to_frames(self._target[:, :2] - p, cos, sin) / D
        heading_error = self._target[:, 2] - theta
        rows[:, 2], rows[:, 3] = np.sin(heading_error), np.cos(heading_error)
        rows[:, 4], rows[:, 5] = v / self._v_max, w / self._w_max
        end = OWN + PER_BOID * self.k
        boids = rows[:, OWN:end].reshape(m, self.k, PER_BOID)
        n = len(sim.boid_pos)
        seen = min(self.k, n)
        boids[:, seen:] = 0.0
        if seen:
            # S_ik = (|b_i - p_k|^2 - (rb_i + rv_k)^2) / 2 orders the boids by clearance
            S = sim.evaluation.S_raw.T  # (m, n)
            order = np.argsort(S, axis=1, kind="stable")[:, :seen]
            offset = sim.boid_pos[order] - p[:, None, :]  # (m, seen, 2)
            centre_vel = np.column_stack([v * cos - self._half * w * sin,
                                          v * sin + self._half * w * cos])
            relative = sim.evaluation.boid_vel[order] - centre_vel[:, None, :]
            boids[:, :seen, 0:2] = _to_frames(offset, cos[:, None], sin[:, None]) / D
            boids[:, :seen, 2:4] = _to_frames(relative, cos[:, None], sin[:, None]) \
                / self._v_max[:, None, None]
            boids[:, :seen, 4] = 1.0
        if m > 1:
            others = self._others
            cars = rows[:, end:end + PER_CAR * (m - 1)].reshape(m, m - 1, PER_CAR)
            cars[:, :, 0:2] = _to_frames(p[others] - p[:, None, :], cos[:, None],
                                         sin[:, None]) / D
            heading = theta[others] - theta[:, None]
            cars[:, :, 2], cars[:, :, 3] = np.sin(heading), np.cos(heading)
            cars[:, :, 4] = (v / self._v_max)[others]
            cars[:, :, 5] = (w / self._w_max)[others]
            cars[:, :, 6] = active[others]
        rows[:, -1] = sim.t / self._duration
        return np.clip(rows, self.low, self.high).astype(np.float32)


def _to_frames(vectors: np.ndarray, cos: np.ndarray, sin: np.ndarray) -> np.ndarray:
    """World vectors (..., 2) into the car frames whose headings have these cos and sin
    (broadcast against vectors[..., 0]): x ahead, y to the left."""
    x, y = vectors[..., 0], vectors[..., 1]
    return np.stack([cos * x + sin * y, cos * y - sin * x], axis=-1)
