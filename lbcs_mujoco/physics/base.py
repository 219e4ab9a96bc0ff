"""What a backend's physics is to `Simulation`: the one interface both backends implement
(docs/model.md; the ideal model is physics/ode.py, MuJoCo physics/mujoco_physics.py).

    physics: Physics = OdePhysics(scenario, steppers)        # or MujocoPhysics(...)
    car_state, boid_pos = physics.reset()
    car_state, boid_pos, ev = physics.advance(t, car_state, boid_pos, ev, sigma, continuous)

`Simulation` drives a `Physics` without asking which backend it is: what only one backend has
(MuJoCo's contacts, its model and data, the tracking reference it is compared with) is a
capability of the object, not a branch on its name.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from ..lbcs.field import Evaluation
from ..scenario.spec import Scenario


def initial_state(scenario: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """Cars at their start pose at rest (m, 5), boids at their start positions (n, 2)."""
    cars = np.zeros((scenario.cars.count, 5))
    cars[:, :3] = scenario.cars.start
    return cars, scenario.boids.start.astype(float).copy()


@runtime_checkable
class Physics(Protocol):
    """One scenario's physics, stepped one control period at a time."""

    backend: str  # "ode" or "mujoco", as report.json names it
    # Whether a finished run is compared with the ideal run of the same scenario (tracking).
    tracks_reference: bool

    def reset(self) -> tuple[np.ndarray, np.ndarray]:
        """Back to t = 0: (cars (m, 5), boids (n, 2))."""

    def advance(self, t: float, car_state: np.ndarray, boid_pos: np.ndarray, ev: Evaluation,
                sigma: np.ndarray, continuous: bool
                ) -> tuple[np.ndarray, np.ndarray, Evaluation | None]:
        """One control period under `sigma` (or the law at every stage when `continuous`):
        the new state and the LbCS evaluation there (None when the caller must evaluate)."""

    def observe(self, car_state: np.ndarray) -> None:
        """The physics' own checks of the state reached (contacts, slip)."""

    def on_record(self, row: int) -> None:
        """Extra series at a record time."""

    def domain_exit(self, term: str) -> str:
        """The stop reason for a state that left the domain of L through `term`."""

    def integration(self) -> dict:
        """The integrator's figures for report.json's numerics section."""

    def details(self, trajectory: object, reference: object) -> tuple[dict | None, dict]:
        """(the report's physics section or None, extra trajectory arrays)."""

    @property
    def collisions(self) -> list[dict] | None:
        """Collisions so far, one per contact episode of two bodies; None without contacts."""
