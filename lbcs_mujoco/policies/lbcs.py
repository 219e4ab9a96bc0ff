"""The paper's controller as a policy: sigma = the LbCS laws at the measured state.

    policy = LbcsPolicy(Controller(scenario), scenario.dt)
    sigma = policy.act(t, car_state, boid_pos)     # == controller.evaluate(...).sigma

The evaluation behind sigma (L, dL/dt, the boid law, the pair terms) is kept, so the
simulation evaluates each state once. With the options `delay` or `speed_guard`
(`controller.params`, docs/math.md "Delay compensation") the law is a sampled controller: it
is evaluated at the car state predicted at the time its command acts and guarded there
(prediction.Predictor); it is then no continuous law of the measured state, so the ideal
backend holds its sigma over each control period and the simulation evaluates L itself.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..controller import Controller, Evaluation
from .base import Policy
from .clock import ActClock
from .prediction import Predictor


class LbcsPolicy(Policy):
    kind = "lbcs"

    def __init__(self, controller: Controller, dt: float | None = None) -> None:
        self.controller = controller
        self._evaluation: Evaluation | None = None
        self.clock = ActClock()
        options = controller.options
        self.predictor = None
        if options.sampled:
            if dt is None:
                raise ValueError("controller.params delay and speed_guard need the control "
                                 "period: LbcsPolicy(controller, dt)")
            self.predictor = Predictor(controller, dt, options.delay, options.speed_guard)

    def reset(self) -> None:
        self._evaluation = None
        self.clock.reset()
        if self.predictor is not None:
            self.predictor.reset()

    def act(self, t: float, car_state: np.ndarray, boid_pos: np.ndarray) -> np.ndarray:
        with self.clock:
            if self.predictor is None:
                self._evaluation = self.controller.evaluate(car_state, boid_pos)
                return self._evaluation.sigma
            ahead = self.predictor.predict(car_state)
            ev = self.controller.evaluate(ahead, boid_pos)
            if not ev.in_domain:  # the prediction left the domain: the measured state's law
                ahead, ev = car_state, self.controller.evaluate(car_state, boid_pos)
            sigma = self.predictor.guard(ahead, ev.sigma)
            self.predictor.issued(sigma)
        return sigma

    @property
    def evaluation(self) -> Evaluation | None:
        """The evaluation at the measured state behind the last sigma (None for the sampled
        law, whose sigma is the law at a predicted state)."""
        return self._evaluation

    @property
    def continuous_law(self) -> Controller | None:
        return self.controller if self.predictor is None else None

    def describe(self) -> dict[str, Any]:
        described = {"kind": self.kind, "mode": self.controller.mode,
                     "interaction_radius": self.controller.interaction_radius,
                     "act": self.clock.describe()}
        options = {name: value for name, value in vars(self.controller.options).items()
                   if value}
        if options:
            described["params"] = options
        return described
