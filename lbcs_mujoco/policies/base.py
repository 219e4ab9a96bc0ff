"""What every controller of the cars answers: sigma from what it sees.

    policy = make_policy(scenario)                     # the scenario's controller.kind
    sigma = policy.act(t, car_state, boid_pos)         # (m, 2) sigma1, sigma2
    policy.evaluation                                  # LbCS evaluation at that state, or None
    policy.describe()                                  # kind, parameters, counters for the report

A policy drives the cars only; the boids always follow their own law (eq. 3 of the paper),
which the simulation evaluates. `act` gets the measured car states (m, 5: x y theta v w) and
the boid positions (n, 2) and returns the accelerations (v', w') it asks for; the backend turns
them into motion (ideal eq. 1, or MuJoCo actuators through the scenario's mapping). A policy
keeps no reference to the simulation (highway-env's rule: a controller never reaches into the
simulator).

`continuous_law` is the LbCS controller when the policy is a state-feedback law that the ideal
backend may integrate exactly (re-evaluated at every integrator stage, the paper's closed loop); for
every other policy it is None and the ideal backend holds sigma over each control period. A policy
that `switches_modes` (lbcs with `escape`) changes that controller at sample instants only, so
`act` runs at every one of them.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from ..kernels.period_batch import PeriodDecision
    from ..lbcs.field import Controller, Evaluation


class Policy(ABC):
    """A controller of the m cars."""

    kind: str = ""

    def reset(self) -> None:  # noqa: B027 (a hook: most policies keep no state)
        """Forget any state kept between calls (called by `Simulation.reset`)."""

    @abstractmethod
    def act(self, t: float, car_state: np.ndarray, boid_pos: np.ndarray) -> np.ndarray:
        """(m, 2) sigma1, sigma2 at time t for cars (m, 5) and boids (n, 2)."""

    @property
    def evaluation(self) -> Evaluation | None:
        """The LbCS evaluation at the state of the last `act`, if this policy computed one
        (the simulation then reuses it for the boid law and the monitor)."""
        return None

    @property
    def continuous_law(self) -> Controller | None:
        return None

    @property
    def switches_modes(self) -> bool:
        """Whether `continuous_law` can change from one sample instant to the next."""
        return False

    def period_decision(self) -> PeriodDecision | None:
        """Its decision as a compiled batch of MuJoCo periods takes it, None where it has
        none (the lbcs law's batch is the field's own: `Simulation._batchable`)."""
        return None

    def describe(self) -> dict[str, Any]:
        """What the report says about this controller: kind, parameters, counters."""
        return {"kind": self.kind}
