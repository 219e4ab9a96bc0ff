"""What every stepper of a run is: the declared interface, in the shape of scipy's `OdeSolver`.

    stepper.step(...)          # one interval h of its system (the three signatures below)
    stepper.reset()            # back to the start of a run: no carried proposal, no counts
    stepper.splits             # halvings (rk4) or rejected steps (dopri5)
    stepper.counts()           # its counts for the report's numerics section
    type(stepper).combine([stepper.counts(), ...])   # several steppers' counts as one

`Stepper` is the abstract base; a stepper integrates one of a run's three systems
(docs/numerics.md): `IdealSystemStepper` the cars and boids under the LbCS law re-evaluated at
every stage (eq. (1)+(3)), `HeldSigmaSystemStepper` the cars under a sigma held over the step
and the boids under their law, `BoidSystemStepper` the boids alone with the cars held. Each
method's step control implements `reset`, `splits`, `counts` and `combine` once for all three
systems and both engines: `rk4.Halving` and `dopri5_steppers.ErrorControlled`. Its tableau is
`method` (runge_kutta.py). A class that leaves any of these out cannot be instantiated.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from typing import Any, ClassVar

import numpy as np

from ..lbcs.field import Evaluation
from .runge_kutta import RungeKutta


class Stepper(ABC):
    """One system of a run advanced by one method (module docstring)."""

    method: ClassVar[type[RungeKutta]]
    name: ClassVar[str]  # `integration.method`: "rk4" or "dopri5"

    @abstractmethod
    def reset(self) -> None:
        """Back to the start of a run: no carried step proposal, no counts."""

    @property
    @abstractmethod
    def splits(self) -> int:
        """Halved steps (rk4) or rejected steps (dopri5) since the last reset."""

    @abstractmethod
    def counts(self) -> dict:
        """This stepper's counts, in the report's numerics section's shape."""

    @classmethod
    @abstractmethod
    def combine(cls, counts: Sequence[dict]) -> dict:
        """The counts of several steppers of this method as one (the report's)."""


class IdealSystemStepper(Stepper):
    """Eq. (1)+(3) under the LbCS law at every stage (the paper's closed loop)."""

    @abstractmethod
    def step(self, t: float, car_state: np.ndarray, boid_pos: np.ndarray, ev: Evaluation,
             h: float) -> tuple[np.ndarray, np.ndarray, Evaluation]:
        """One interval h from the state whose evaluation is `ev` (the first stage); the new
        state and its evaluation."""


class HeldSigmaSystemStepper(Stepper):
    """Eq. (1) under a sigma held over the step, eq. (3) for the boids at every stage."""

    @abstractmethod
    def step(self, t: float, car_state: np.ndarray, boid_pos: np.ndarray, sigma: np.ndarray,
             h: float) -> tuple[np.ndarray, np.ndarray, Evaluation]:
        """One interval h under the held `sigma` (m, 2); the new state and its evaluation."""


class BoidSystemStepper(Stepper):
    """Eq. (3) alone, the cars held at their measured state (the MuJoCo backend). As in
    scipy's OdeSolver, `step` is the base's and the method's part is `_step_impl`: without
    boids there is nothing to integrate."""

    controller: Any  # the run's LbCS field, numpy or compiled: its `n` boids

    def step(self, t: float, car_state: np.ndarray, boid_pos: np.ndarray, h: float,
             velocity: np.ndarray | None = None) -> np.ndarray:
        """The boids after one interval h; `velocity` is the boid law at (car_state,
        boid_pos) when already known (the first stage)."""
        if self.controller.n == 0:
            return boid_pos
        return self._step_impl(t, car_state, boid_pos, h, velocity)

    @abstractmethod
    def _step_impl(self, t: float, car_state: np.ndarray, boid_pos: np.ndarray, h: float,
                   velocity: np.ndarray | None) -> np.ndarray:
        """`step` for a swarm of at least one boid."""
