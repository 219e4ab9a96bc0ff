"""The ideal-ODE backend: eq. (1)+(3) integrated by RK4 over each control period.

    physics = OdePhysics(scenario, controller)    # what `Simulation(scenario, "ode")` steps
    car_state, boid_pos = physics.reset()
    car_state, boid_pos, ev = physics.advance(t, car_state, boid_pos, ev, sigma, continuous)

This is the reference the MuJoCo backend is compared with. Under the LbCS law (`continuous`)
sigma is re-evaluated at every RK4 stage, the paper's closed loop (`integrate.IdealStepper`);
under any other controller, or a sigma given from outside, sigma is held over the period
(`integrate.HeldSigmaStepper`). Steps split near the barriers; a step that still leaves the
domain of L raises `DivergenceError` naming the broken term. The cars are the ideal model, so
there are no contacts, slip or tracking here (`details()` is None).
"""

from __future__ import annotations

import numpy as np

from .controller import Controller, Evaluation
from .integrate import MAX_SPLIT_DEPTH, HeldSigmaStepper, IdealStepper
from .scenario import Scenario


def initial_state(scenario: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """Cars at their start pose at rest (m, 5), boids at their start positions (n, 2)."""
    cars = np.zeros((scenario.cars.count, 5))
    cars[:, :3] = scenario.cars.start
    return cars, scenario.boids.start.astype(float).copy()


class OdePhysics:
    """The ideal model of one scenario, stepped one control period at a time."""

    backend = "ode"

    def __init__(self, scenario: Scenario, controller: Controller) -> None:
        self.scenario = scenario
        self.stepper = IdealStepper(controller)
        self.held = HeldSigmaStepper(controller)

    def reset(self) -> tuple[np.ndarray, np.ndarray]:
        return initial_state(self.scenario)

    def advance(self, t: float, car_state: np.ndarray, boid_pos: np.ndarray, ev: Evaluation,
                sigma: np.ndarray, continuous: bool
                ) -> tuple[np.ndarray, np.ndarray, Evaluation | None]:
        """One control period from (car_state, boid_pos), whose evaluation is `ev`; returns
        the new state and the LbCS evaluation there."""
        if continuous:
            return self.stepper.step(t, car_state, boid_pos, ev, self.scenario.dt)
        return self.held.step(t, car_state, boid_pos, sigma, self.scenario.dt)

    def observe(self, car_state: np.ndarray) -> None:
        """Per-state physics checks: none in the ideal model."""

    def on_record(self, row: int) -> None:
        """Extra series at a record time: none in the ideal model."""

    @staticmethod
    def domain_exit(term: str) -> str:
        return term

    def integration(self) -> dict:
        return {"method": "rk4", "dt": self.scenario.dt,
                "splits": self.stepper.splits + self.held.splits,
                "max_split_depth": MAX_SPLIT_DEPTH}

    def details(self, trajectory: object, reference: object) -> tuple[None, dict]:
        """(physics report section, extra trajectory arrays): the ideal model has neither."""
        return None, {}
