"""The paper's controller as a policy: sigma = the LbCS laws at the measured state.

    policy = LbcsPolicy(Controller(scenario))
    sigma = policy.act(t, car_state, boid_pos)     # == controller.evaluate(...).sigma

The evaluation behind sigma (L, dL/dt, the boid law, the pair terms) is kept, so the
simulation evaluates each state once.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..controller import Controller, Evaluation
from .base import Policy
from .clock import ActClock


class LbcsPolicy(Policy):
    kind = "lbcs"

    def __init__(self, controller: Controller) -> None:
        self.controller = controller
        self._evaluation: Evaluation | None = None
        self.clock = ActClock()

    def reset(self) -> None:
        self._evaluation = None
        self.clock.reset()

    def act(self, t: float, car_state: np.ndarray, boid_pos: np.ndarray) -> np.ndarray:
        with self.clock:
            self._evaluation = self.controller.evaluate(car_state, boid_pos)
        return self._evaluation.sigma

    @property
    def evaluation(self) -> Evaluation | None:
        return self._evaluation

    @property
    def continuous_law(self) -> Controller:
        return self.controller

    def describe(self) -> dict[str, Any]:
        return {"kind": self.kind, "mode": self.controller.mode,
                "interaction_radius": self.controller.interaction_radius,
                "interaction_width": self.controller.interaction_width,
                "steering_limit": self.controller.steering_limit,
                "act": self.clock.describe()}
