"""Faults injected into a running simulation: the noise stream, the actuation delay line and
the boids' scaled speed, drawn from a scenario's `physics.faults` (scenario/faults.py).

    injector = FaultInjector(faults, m, n)
    seen_cars, seen_boids = injector.observe(car_state, boid_pos)   # what the controller sees
    applied = injector.actuate(sigma)          # what the actuators get
    line = DelayLine(delay_slots(delay_s, timestep), zeros)   # line.push(command) -> delayed
"""

from __future__ import annotations

from collections import deque

import numpy as np

from ..scenario.faults import Faults


class FaultInjector:
    """Draws the noise of one run, control step by control step, from `faults.seed`."""

    def __init__(self, faults: Faults, m: int, n: int) -> None:
        self.faults = faults
        self.rng = np.random.default_rng(faults.seed)
        noise = faults.sensor_noise
        self._car_sigma = np.array([noise.position, noise.position, noise.heading, noise.speed,
                                    noise.yaw_rate])
        self._boid_sigma = noise.boids
        self.m, self.n = m, n

    def observe(self, car_state: np.ndarray,
                boid_pos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(cars (m, 5), boids (n, 2)) as the controller's sensors report them."""
        if not self.faults.sensor_noise.active:
            return car_state, boid_pos
        cars = car_state + self.rng.standard_normal((self.m, 5)) * self._car_sigma
        boids = boid_pos + self.rng.standard_normal((self.n, 2)) * self._boid_sigma
        return cars, boids

    def actuate(self, sigma: np.ndarray) -> np.ndarray:
        """The sigma the actuators are asked for: relative noise on each component."""
        if self.faults.actuation_noise <= 0:
            return sigma
        return sigma * (1.0 + self.faults.actuation_noise * self.rng.standard_normal(sigma.shape))


class DelayLine:
    """A first-in first-out delay of `length` slots: `push(x)` returns what was pushed
    `length` pushes ago (`initial` until then); length 0 returns x itself."""

    def __init__(self, length: int, initial: np.ndarray) -> None:
        self.length = length
        self._slots: deque[np.ndarray] = deque(initial.copy() for _ in range(length))

    def push(self, value: np.ndarray) -> np.ndarray:
        if self.length == 0:
            return value
        self._slots.append(value.copy())
        return self._slots.popleft()


def delay_slots(delay_s: float, slot_s: float) -> int:
    """How many slots of `slot_s` seconds make `delay_s` (validated to be a multiple)."""
    return round(delay_s / slot_s)

