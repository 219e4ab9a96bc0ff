"""The artificial potential field baseline (Khatib 1986) for the disk centres of the cars.

    policy = ApfPolicy(scenario, params)       # controller.kind: apf
    sigma = policy.act(t, car_state, boid_pos)

The desired centre velocity of car k is the attraction of `tracking.TrackingLaw` (capped at
the speed bound) plus the repulsion of every obstacle j (a boid, another car, a wall) whose
disk clearance d_kj = |p_k - q_j| - (rv_k + r_j) (for a wall, WV_ks) is below the influence
distance d0:

    u_k = attraction (target_k - p_k)|capped + sum_j k (1/d_kj - 1/d0) / d_kj^2 n_kj

with n_kj the unit vector from q_j to p_k (for a wall, its inward normal); the gradient of
U = k/2 (1/d - 1/d0)^2. d is floored at D_MIN so a touching obstacle gives a large, finite push.
The tracking law turns u_k into sigma (clipped to the bounds). Boid velocities are not used.
Under the compiled engine one call of kernels.apf computes the same sigma (cross-checked in
tests/test_apf_kernel.py); the methods below are the readable reference.
Like every potential field it has local minima: a car can stop where attraction and
repulsion cancel (a symmetric obstacle ahead, two cars head-on), which shows as stall time.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..scenario.spec import Scenario
from .base import Policy
from .clock import ActClock
from .tracking import TrackingLaw

D_MIN = 1e-3  # floor of the clearance in the repulsion (a finite push at contact)


class ApfPolicy(Policy):
    kind = "apf"

    def __init__(self, scenario: Scenario, params: dict[str, float],
                 engine: str | None = None) -> None:
        """`engine` (default the scenario's `controller.engine`): "compiled" computes sigma
        in one compiled call (kernels.apf), "numpy" with `repulsion` and the tracking law."""
        self.params = dict(params)
        self.law = TrackingLaw(scenario, params)
        self.k_rep, self.d0 = params["repulsion"], params["influence"]
        cars = scenario.cars
        self.rv = np.asarray(cars.radius, dtype=float)  # (m,)
        self.boid_rsum = self.rv[:, None] + np.asarray(scenario.boids.radius)[None, :]  # (m, n)
        self.car_rsum = self.rv[:, None] + self.rv[None, :]  # (m, m)
        np.fill_diagonal(self.car_rsum, -np.inf)  # d = inf: a car does not repel itself
        self.size = np.array([scenario.width, scenario.height])
        self.clock = ActClock()
        self._kernel = None
        if (engine or scenario.controller.engine) == "compiled":
            self._compile()

    def _compile(self) -> None:
        """The compiled sigma's parameters (kernels.apf's layout)."""
        from ..kernels import apf_sigma, compile_kernels
        from ..kernels.apf import CAR_PARAMS, GAINS

        compile_kernels("apf")
        law = self.law
        self._kernel = apf_sigma
        self._cars_p = np.empty((len(self.rv), CAR_PARAMS))
        self._cars_p[:] = np.column_stack([self.rv, law.half_length, law.v_cap, law.w_cap,
                                           law.target])
        self._gains = np.empty(GAINS)
        self._gains[:] = [*law.gain, law.attraction_gain, self.k_rep, self.d0, *self.size]
        self._boid_rsum = np.ascontiguousarray(self.boid_rsum, dtype=float)

    def reset(self) -> None:
        self.clock.reset()

    def act(self, t: float, car_state: np.ndarray, boid_pos: np.ndarray) -> np.ndarray:
        with self.clock:
            if self._kernel is not None:
                sigma = np.empty((len(self.rv), 2))
                self._kernel(self._cars_p, self._gains, self._boid_rsum,
                             np.asarray(car_state, dtype=float),
                             np.asarray(boid_pos, dtype=float).reshape(-1, 2), sigma)
                return sigma
            u = self.law.attraction(car_state)
            if self.k_rep > 0:
                u = u + self.repulsion(car_state[:, :2], boid_pos)
            return self.law.sigma(car_state, u)

    def repulsion(self, p: np.ndarray, boid_pos: np.ndarray) -> np.ndarray:
        """(m, 2): the sum of k (1/d - 1/d0)/d^2 n over boids, other cars and walls."""
        u = self._pairs(p[:, None, :] - boid_pos[None, :, :], self.boid_rsum)
        if len(p) > 1:
            u += self._pairs(p[:, None, :] - p[None, :, :], self.car_rsum)
        # Walls: clearance WV (left, bottom, right, top) and inward normals +x, +y, -x, -y.
        low = p - self.rv[:, None]
        high = self.size - p - self.rv[:, None]
        u += self._push(low) - self._push(high)
        return u

    def _pairs(self, diff: np.ndarray, rsum: np.ndarray) -> np.ndarray:
        """(m, 2) from pair offsets p_k - q_j (m, J, 2) and radius sums (m, J)."""
        dist = np.sqrt(np.einsum("kjc,kjc->kj", diff, diff))
        push = self._push(dist - rsum) / np.maximum(dist, 1e-12)
        return np.einsum("kj,kjc->kc", push, diff)

    def _push(self, d: np.ndarray) -> np.ndarray:
        """k (1/d - 1/d0) / d^2 where d < d0, else 0 (d floored at D_MIN)."""
        d = np.maximum(d, D_MIN)
        return np.where(d < self.d0, self.k_rep * (1.0 / d - 1.0 / self.d0) / (d * d), 0.0)

    def describe(self) -> dict[str, Any]:
        return {"kind": self.kind, "params": self.params, "act": self.clock.describe()}
