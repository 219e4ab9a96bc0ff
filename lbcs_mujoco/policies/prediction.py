"""Delay compensation for the LbCS law (`controller.params.delay`).

    predictor = Predictor(controller, dt, delay=0.05)
    car_ahead = predictor.predict(car_state)          # where the cars are when a command acts
    predictor.issued(sigma)                           # the command joins those in flight

docs/math.md, "Delay compensation": a command issued at t acts over [t + D, t + D + dt], held
(D the actuation delay, dt the control period). The state at t + D follows from the measured
state under the commands already in flight (those issued over (t - D, t), zero before the
first, as the delayed actuators give); the law is evaluated there, so `speed_guard` (part of
the law, options.guard_sigma) limits the command at the state at which it acts. The boids are
held where they are seen over the prediction.
"""

from __future__ import annotations

import itertools
from collections import deque

import numpy as np

SUBSTEPS = 2  # RK4 steps per piece of constant command in the prediction


class Predictor:
    """The commands in flight of one policy, and the state they lead to."""

    def __init__(self, controller, dt: float, delay: float) -> None:
        self.controller, self.dt, self.delay = controller, dt, delay
        self.periods = int(np.ceil(delay / dt - 1e-9))  # commands that can still be in flight
        self.reset()

    def reset(self) -> None:
        self._flight: deque = deque(maxlen=max(self.periods, 1))  # newest last
        self._zero = np.zeros((self.controller.m, 2))

    def issued(self, sigma: np.ndarray) -> None:
        """Record the command issued now (call once per control period, after `predict`)."""
        if self.periods:
            self._flight.append(np.array(sigma, dtype=float))

    def _acting(self, lag: float) -> np.ndarray:
        """The command acting `lag` s after now: the one issued (delay - lag) s ago, i.e.
        `ceil((delay - lag) / dt)` periods back (zero when none was issued yet)."""
        back = int(np.ceil((self.delay - lag) / self.dt - 1e-9))
        if back <= 0 or back > len(self._flight):
            return self._zero
        return self._flight[-back]

    def predict(self, car_state: np.ndarray) -> np.ndarray:
        """(m, 5) the cars at now + delay under the commands in flight (eq. (1), RK4 over each
        piece of constant command)."""
        state = np.array(car_state, dtype=float)
        if self.delay <= 0:
            return state
        # pieces [a, b) of the delay window over which one command acts
        edges = sorted({0.0, self.delay, *(self.delay - j * self.dt
                                           for j in range(1, self.periods + 1)
                                           if 0 < self.delay - j * self.dt < self.delay)})
        motion = self.controller.car_motion
        for a, b in itertools.pairwise(edges):
            sigma = self._acting(a)
            h = (b - a) / SUBSTEPS
            for _ in range(SUBSTEPS):
                k1 = motion(state, sigma)
                k2 = motion(state + 0.5 * h * k1, sigma)
                k3 = motion(state + 0.5 * h * k2, sigma)
                k4 = motion(state + h * k3, sigma)
                state = state + (h / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
        return state
