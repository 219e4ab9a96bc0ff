"""The paper's controller as a policy: sigma = the LbCS laws at the measured state.

    policy = LbcsPolicy(Controller(scenario), scenario)
    sigma = policy.act(t, car_state, boid_pos)     # == controller.evaluate(...).sigma

The evaluation behind sigma (L, dL/dt, the boid law, the pair terms) is kept, so the
simulation evaluates each state once. With the options `delay`, `speed_guard` or `escape`
(`controller.params`, docs/math.md) the law keeps state between calls: it is evaluated at the
car state predicted at the time its command acts and guarded there (prediction.Predictor),
by the controller of the cars' current modes (escape.Escape). It is then no continuous law of
the measured state, so the ideal backend holds its sigma over each control period and the
simulation evaluates the scenario's L itself.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from ..lbcs.field import Controller, Evaluation
from .base import Policy
from .clock import ActClock
from .escape import Escape
from .prediction import Predictor

if TYPE_CHECKING:
    from ..scenario.spec import Scenario


class LbcsPolicy(Policy):
    kind = "lbcs"

    def __init__(self, controller: Controller, scenario: Scenario | None = None) -> None:
        self.controller = controller
        self._evaluation: Evaluation | None = None
        self.clock = ActClock()
        options = controller.options
        self.predictor: Predictor | None = None
        self.escape: Escape | None = None
        if options.sampled and scenario is None:
            raise ValueError("controller.params delay, speed_guard and escape need the "
                             "scenario: LbcsPolicy(controller, scenario)")
        if options.delay > 0 or options.speed_guard > 0:
            self.predictor = Predictor(controller, scenario.dt, options.delay,
                                       options.speed_guard)
        if options.escape > 0:
            self.escape = Escape(controller, scenario.dt, options.escape,
                                 scenario.cars.target_tolerance,
                                 (scenario.width, scenario.height))

    def reset(self) -> None:
        self._evaluation = None
        self.clock.reset()
        for part in (self.predictor, self.escape):
            if part is not None:
                part.reset()

    def act(self, t: float, car_state: np.ndarray, boid_pos: np.ndarray) -> np.ndarray:
        with self.clock:
            if self.predictor is None and self.escape is None:
                self._evaluation = self.controller.evaluate(car_state, boid_pos)
                return self._evaluation.sigma
            law = self.controller if self.escape is None else \
                self.escape.update(car_state, boid_pos)
            ahead = car_state if self.predictor is None else self.predictor.predict(car_state)
            ev = law.evaluate(ahead, boid_pos)
            if not ev.in_domain:  # the prediction left the domain: the measured state's law
                ahead, ev = car_state, law.evaluate(car_state, boid_pos)
            sigma = ev.sigma
            if self.predictor is not None:
                sigma = self.predictor.guard(ahead, sigma)
                self.predictor.issued(sigma)
        return sigma

    @property
    def evaluation(self) -> Evaluation | None:
        """The evaluation at the measured state behind the last sigma (None for the law that
        keeps state, whose sigma is another L's or that at a predicted state)."""
        return self._evaluation

    @property
    def continuous_law(self) -> Controller | None:
        return self.controller if self.predictor is None and self.escape is None else None

    def describe(self) -> dict[str, Any]:
        described = {"kind": self.kind, "mode": self.controller.mode,
                     "interaction_radius": self.controller.interaction_radius,
                     "interaction_width": self.controller.interaction_width,
                     "steering_limit": self.controller.steering_limit,
                     "act": self.clock.describe()}
        options = {name: value for name, value in vars(self.controller.options).items()
                   if value}
        if options:
            described["params"] = options
        if self.escape is not None:
            described["escape_switches"] = self.escape.switches
        return described
