"""The shared tracking law of the velocity-level baselines: a desired velocity of the disk
centre -> the accelerations sigma of eq. (1).

    law = TrackingLaw(scenario, params)               # params: the kind's controller.params
    u = law.attraction(car_state)                     # (m, 2) towards the targets, capped
    sigma = law.sigma(car_state, u)                   # (m, 2) sigma1, sigma2

The disk centre p is L/2 ahead of the rear axle, so under eq. (1)

    p' = R(theta) (v, (L/2) w)                        (R the rotation by theta)

and a desired centre velocity u maps to the speed and yaw rate

    v_d = u . (cos th, sin th),   w_d = (2/L) u . (-sin th, cos th),

each clipped to `speed_fraction` of the car's bound (v_max, and w_max = v_max tan(phi_max) / P,
the bounds every kind shares). The law then asks for

    sigma1 = gain_v (v_d - v),    sigma2 = gain_w (w_d - w)

(first-order tracking: with sigma held over dt, v moves towards v_d without overshoot while
gain dt < 1). `attraction` is the velocity towards the target both apf and the cbf nominal
use: attraction (target - p), its norm capped at the speed bound, so a car slows down within
v_cap / attraction of its target. orca and apf reach the cars only through `sigma`.
"""

from __future__ import annotations

import numpy as np

from ..scenario.spec import Scenario


class TrackingLaw:
    """Desired centre velocity -> (v_d, w_d) -> sigma for the m cars of a scenario."""

    def __init__(self, scenario: Scenario, params: dict[str, float]) -> None:
        cars = scenario.cars
        fraction = params["speed_fraction"]
        self.half_length = cars.length / 2  # (m,)
        self.v_cap = fraction * cars.v_max  # (m,)
        self.w_cap = fraction * cars.w_max  # (m,)
        self._caps = np.column_stack([self.v_cap, self.w_cap])  # (m, 2)
        self.gain = np.array([params["gain_v"], params["gain_w"]])
        self.attraction_gain = params["attraction"]
        self.target = np.asarray(cars.target[:, :2], dtype=float)  # (m, 2)

    def attraction(self, car_state: np.ndarray) -> np.ndarray:
        """(m, 2): attraction (target - p), its norm capped at v_cap."""
        u = self.attraction_gain * (self.target - car_state[:, :2])
        return cap_norm(u, self.v_cap)

    def desired(self, car_state: np.ndarray, u: np.ndarray) -> np.ndarray:
        """(m, 2) v_d, w_d for desired centre velocities u (m, 2), clipped to the bounds."""
        c, s = np.cos(car_state[:, 2]), np.sin(car_state[:, 2])
        out = np.empty((len(u), 2))
        out[:, 0] = c * u[:, 0] + s * u[:, 1]
        out[:, 1] = (c * u[:, 1] - s * u[:, 0]) / self.half_length
        return np.minimum(np.maximum(out, -self._caps, out=out), self._caps, out=out)

    def sigma(self, car_state: np.ndarray, u: np.ndarray) -> np.ndarray:
        """(m, 2) sigma = gain (desired - actual) for desired centre velocities u (m, 2)."""
        return self.gain * (self.desired(car_state, u) - car_state[:, 3:5])


def centre_velocity(car_state: np.ndarray, half_length: np.ndarray) -> np.ndarray:
    """(m, 2) p' = R(theta) (v, (L/2) w) of eq. (1) for cars (m, 5)."""
    c, s = np.cos(car_state[:, 2]), np.sin(car_state[:, 2])
    v, lateral = car_state[:, 3], half_length * car_state[:, 4]
    return np.column_stack([c * v - s * lateral, s * v + c * lateral])


def cap_norm(u: np.ndarray, cap: np.ndarray) -> np.ndarray:
    """(m, 2): each row of u scaled down to norm at most cap (m,)."""
    norm = np.hypot(u[:, 0], u[:, 1])
    return u * np.minimum(1.0, cap / np.maximum(norm, 1e-300))[:, None]


class BoidVelocityEstimate:
    """Boid velocities (n, 2) from consecutive positions, what a robot's sensors give:
    (b(t) - b(t_prev)) / (t - t_prev); zero before the second observation."""

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        self._t: float | None = None
        self._pos: np.ndarray | None = None
        self._vel: np.ndarray | None = None

    def update(self, t: float, boid_pos: np.ndarray) -> np.ndarray:
        """The estimate at time t: the last one again for a repeated t, zero after a jump
        back in time (a restart) or a change of shape."""
        restart = self._pos is None or self._pos.shape != boid_pos.shape or t < self._t
        if restart:
            self._vel = np.zeros(boid_pos.shape)
        elif t > self._t:
            self._vel = (boid_pos - self._pos) / (t - self._t)
        if restart or t > self._t:
            self._t, self._pos = t, np.array(boid_pos, dtype=float)
        return self._vel
