"""The ideal-ODE backend: eq. (1)+(3) integrated over each control period.

    physics = OdePhysics(scenario, steppers)      # what `Simulation(scenario, "ode")` steps
    car_state, boid_pos = physics.reset()
    car_state, boid_pos, ev = physics.advance(t, car_state, boid_pos, ev, sigma, continuous)

This is the reference the MuJoCo backend is compared with. `steppers` (steppers.py) are the
run's integrators, `integration.method` dopri5 (error-controlled) or rk4. Under the LbCS law
(`continuous`) sigma is re-evaluated at every stage, the paper's closed loop
(`steppers.ideal`, integrating the controller last given to `integrate`); under any other
controller, or a sigma given from outside, sigma is held over the period (`steppers.held`),
late by `physics.faults.actuation_delay` if one is set.
A step that leaves the domain of L is rejected and retried smaller; one that still leaves it
at the smallest step raises `DivergenceError` naming the broken term. The cars are the ideal
model, so there are no contacts, slip or tracking here (`details()` is None).
"""

from __future__ import annotations

from collections import deque

import numpy as np

from ..lbcs.field import Evaluation
from ..scenario.spec import Scenario
from .base import initial_state
from .steppers import Steppers


class OdePhysics:
    """The ideal model of one scenario, stepped one control period at a time."""

    backend = "ode"
    tracks_reference = False
    collisions = None  # the ideal model has no contacts

    def __init__(self, scenario: Scenario, steppers: Steppers) -> None:
        self.scenario = scenario
        self.steppers = steppers
        self.stepper, self.held = steppers.ideal, steppers.held
        # physics.faults.actuation_delay = whole control periods + a remainder (a multiple of
        # physics.timestep): over [t, t + remainder) the command of (whole + 1) periods ago
        # acts, then the one of `whole` periods ago.
        delay, dt = scenario.physics.faults.actuation_delay, scenario.dt
        self.delay_periods = int((delay + 1e-9 * dt) // dt)
        self.delay_remainder = max(0.0, delay - self.delay_periods * dt)
        if self.delay_remainder < 1e-9 * dt:
            self.delay_remainder = 0.0

    def reset(self) -> tuple[np.ndarray, np.ndarray]:
        m = self.scenario.cars.count
        self.steppers.reset()
        # The commands c_{k-a-1}, ..., c_k of the last a + 2 periods (zeros before the first).
        self._commands = deque((np.zeros((m, 2)) for _ in range(self.delay_periods + 2)),
                               maxlen=self.delay_periods + 2)
        return initial_state(self.scenario)

    def advance(self, t: float, car_state: np.ndarray, boid_pos: np.ndarray, ev: Evaluation,
                sigma: np.ndarray, continuous: bool
                ) -> tuple[np.ndarray, np.ndarray, Evaluation | None]:
        """One control period from (car_state, boid_pos), whose evaluation is `ev`; returns
        the new state and the LbCS evaluation there."""
        dt = self.scenario.dt
        if continuous:
            return self.stepper.step(t, car_state, boid_pos, ev, dt)
        if self.delay_periods == 0 and self.delay_remainder == 0:
            return self.held.step(t, car_state, boid_pos, sigma, dt)
        self._commands.append(sigma.copy())
        older, acting = self._commands[0], self._commands[1]  # c_{k-a-1}, c_{k-a}
        if self.delay_remainder == 0:
            return self.held.step(t, car_state, boid_pos, acting, dt)
        car_state, boid_pos, _ = self.held.step(t, car_state, boid_pos, older,
                                                self.delay_remainder)
        return self.held.step(t + self.delay_remainder, car_state, boid_pos, acting,
                              dt - self.delay_remainder)

    def integrate(self, law: object) -> None:
        """The controller whose law the next continuous period integrates: the run's field,
        or the controller of escape's modes (changed at sample instants only)."""
        self.stepper.controller = law

    def observe(self, car_state: np.ndarray) -> None:
        """Per-state physics checks: none in the ideal model."""

    def on_record(self, row: int) -> None:
        """Extra series at a record time: none in the ideal model."""

    @staticmethod
    def domain_exit(term: str) -> str:
        return term

    def integration(self) -> dict:
        return {"method": self.steppers.method, "dt": self.scenario.dt,
                **self.steppers.summary(("ideal", "held"))}

    def details(self, trajectory: object, reference: object) -> tuple[None, dict]:
        """(physics report section, extra trajectory arrays): the ideal model has neither."""
        return None, {}
