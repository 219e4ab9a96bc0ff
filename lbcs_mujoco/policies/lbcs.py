"""The paper's controller as a policy: sigma = the LbCS laws at the measured state.

    policy = LbcsPolicy(Controller(scenario), scenario)
    sigma = policy.act(t, car_state, boid_pos)     # == controller.evaluate(...).sigma

The evaluation behind sigma (L, dL/dt, the boid law, the pair terms) is kept, so the
simulation evaluates each state once. With `escape` (`controller.params`, docs/math.md) the
law is that of the cars' current modes (escape.Escape), a state feedback within each mode:
`continuous_law` is that mode's controller, which the ideal backend integrates continuously,
the modes switching only at sample instants (`act`), and the L of the mode in force is
tracked per mode (mode_lyapunov.ModeLyapunov). With `delay` the law is evaluated at the car
state predicted at the time its command acts (prediction.Predictor): it needs the commands it
issued, so it is a sampled law (`continuous_law` None) whose sigma is held over each period.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from ..lbcs.field import Controller, Evaluation
from .base import Policy
from .clock import ActClock
from .escape import Escape
from .mode_lyapunov import ModeLyapunov
from .prediction import Predictor

if TYPE_CHECKING:
    from ..scenario.spec import Scenario


class LbcsPolicy(Policy):
    kind = "lbcs"

    def __init__(self, controller: Controller, scenario: Scenario | None = None,
                 rise_tolerance: float | None = None) -> None:
        """`rise_tolerance`: what a rise of the modes' L is judged at under escape
        (monitor.rise_tolerance); None: the ideal run's, integration.rtol."""
        self.controller = controller
        self._evaluation: Evaluation | None = None
        self.clock = ActClock()
        options = controller.options
        self.predictor: Predictor | None = None
        self.escape: Escape | None = None
        self.modes: ModeLyapunov | None = None
        self._ending_L: float | None = None  # the ending period's mode L at a switch
        if (options.delay > 0 or options.escape > 0) and scenario is None:
            raise ValueError("controller.params delay and escape need the scenario: "
                             "LbcsPolicy(controller, scenario)")
        if options.delay > 0:
            self.predictor = Predictor(controller, scenario.dt, options.delay)
        if options.escape > 0:
            self.escape = Escape(controller, scenario.dt, options.escape,
                                 scenario.cars.target_tolerance,
                                 (scenario.width, scenario.height), scenario.boids.radius,
                                 options.escape_around, scenario.boids.swarm_index)
            self.modes = ModeLyapunov(scenario.integration.rtol if rise_tolerance is None
                                      else rise_tolerance)

    @property
    def switches_modes(self) -> bool:
        return self.escape is not None

    def reset(self) -> None:
        self._evaluation = None
        self.clock.reset()
        for part in (self.predictor, self.escape, self.modes):
            if part is not None:
                part.reset()

    def act(self, t: float, car_state: np.ndarray, boid_pos: np.ndarray,
            known: tuple[Any, Evaluation] | None = None) -> np.ndarray:
        """sigma at this sample instant. `known`: (a controller, its evaluation at this very
        state), reused where that controller is the law in force (the ideal backend's step
        ends with the evaluation of the law it integrated)."""
        with self.clock:
            if self.predictor is None and self.escape is None:
                self._evaluation = self.controller.evaluate(car_state, boid_pos)
                return self._evaluation.sigma
            law = self.controller if self.escape is None else \
                self._switch(t, car_state, boid_pos, known)
            if self.predictor is None:
                ev = known[1] if known is not None and known[0] is law else \
                    law.evaluate(car_state, boid_pos)
                self._evaluation = ev
                self._mode_L(t, ev.L)
                return ev.sigma
            ahead = self.predictor.predict(car_state)
            ev = law.evaluate(ahead, boid_pos)
            if not ev.in_domain:  # the prediction left the domain: the measured state's law
                ev = law.evaluate(car_state, boid_pos)
            if self.modes is not None:
                self._mode_L(t, law.lyapunov(car_state, boid_pos))
            self.predictor.issued(ev.sigma)
        return ev.sigma

    def _switch(self, t: float, car_state: np.ndarray, boid_pos: np.ndarray,
                known: tuple[Any, Evaluation] | None):
        """Escape's rule at this instant; the L of the ending period's modes at this state is
        kept for the per-mode check (`_mode_L`)."""
        before = self.escape.law
        law = self.escape.update(t, car_state, boid_pos,
                                 lambda: self.controller.lyapunov(car_state, boid_pos))
        self._ending_L = None
        if law is not before:
            self._ending_L = known[1].L if known is not None and known[0] is before else \
                before.lyapunov(car_state, boid_pos)
        return law

    def _mode_L(self, t: float, L_now: float) -> None:
        """Feed the per-mode check: L of the modes in force, at the measured state."""
        if self.modes is None:
            return
        if self._ending_L is None:
            self.modes.update(t, L_now)
        else:
            self.modes.update(t, self._ending_L, L_now)

    @property
    def evaluation(self) -> Evaluation | None:
        """The evaluation at the measured state behind the last sigma: the law in force's
        (escape's modes; None under `delay`, whose sigma is that at a predicted state)."""
        return self._evaluation if self.predictor is None else None

    @property
    def continuous_law(self) -> Controller | None:
        """The controller the ideal backend may integrate over the next period: the scenario's
        or that of escape's modes; None under `delay` (a sampled law)."""
        if self.predictor is not None:
            return None
        return self.controller if self.escape is None else self.escape.law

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
            described["escape"] = {**self.escape.describe(),
                                   "mode_lyapunov": self.modes.summary()}
        return described
