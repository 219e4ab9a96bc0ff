"""The steppers of a run, chosen by `integration.method` and `controller.engine`.

    steppers = make_steppers(controller, scenario, engine)
    steppers.ideal.step(t, cars, boids, ev, h)         # the LbCS closed loop (ode backend)
    steppers.held.step(t, cars, boids, sigma, h)       # a held sigma (ode backend)
    steppers.boids.step(t, cars, boids, h, velocity)   # the boids alone (MuJoCo backend)
    steppers.summary(("ideal", "held"))                # the report's integrator counts

`rk4` is the fixed-step scheme with halving (integration/rk4.py), `dopri5` the
error-controlled pair (integration/dopri5_steppers.py); under `controller.engine: compiled`
each has its compiled twin where one exists (kernels/), and the numpy one otherwise (RK4's
held-sigma stepper). Under `controller.steering_limit: clip` dopri5's ideal and held steppers
integrate the switched system (integration/switched.py), compiled on the compiled engine
(kernels/adaptive.py), numpy on the numpy engine.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from ..integration.dopri5_steppers import (
    AdaptiveBoidStepper,
    AdaptiveHeldSigmaStepper,
    AdaptiveIdealStepper,
)
from ..integration.rk4 import BoidStepper, HeldSigmaStepper, IdealStepper
from ..integration.stepper import BoidSystemStepper, HeldSigmaSystemStepper, IdealSystemStepper
from ..scenario.spec import Scenario


@dataclass
class Steppers:
    """The three steppers of one run, of one method (module docstring)."""

    ideal: IdealSystemStepper
    held: HeldSigmaSystemStepper
    boids: BoidSystemStepper

    @property
    def method(self) -> str:
        """`integration.method` of the three: "rk4" or "dopri5"."""
        return self.ideal.name

    def reset(self) -> None:
        """Back to the start of a run: no carried step proposal, no counts."""
        for stepper in (self.ideal, self.held, self.boids):
            stepper.reset()

    def summary(self, used: tuple[str, ...]) -> dict:
        """The counts of the steppers in `used` ("ideal", "held", "boids") as one, by their
        method's rule (`Stepper.combine`): for rk4 the halvings, for dopri5 accepted and
        rejected steps and the smallest step."""
        parts = [getattr(self, name) for name in used]
        return type(parts[0]).combine([part.counts() for part in parts])


def make_steppers(controller: Any, scenario: Scenario, engine: str) -> Steppers:
    """The steppers for `controller` (the run's LbCS field, numpy or compiled)."""
    integration, dt = scenario.integration, scenario.dt
    if integration.method == "rk4":
        if engine == "compiled":
            from ..kernels import CompiledBoidStepper, CompiledIdealStepper

            return Steppers(CompiledIdealStepper(controller), HeldSigmaStepper(controller),
                            CompiledBoidStepper(controller))
        return Steppers(IdealStepper(controller), HeldSigmaStepper(controller),
                        BoidStepper(controller))
    if engine == "compiled":
        from ..kernels import (
            CompiledAdaptiveBoidStepper,
            CompiledAdaptiveHeldSigmaStepper,
            CompiledAdaptiveIdealStepper,
        )
        return Steppers(CompiledAdaptiveIdealStepper(controller, integration, dt),
                        CompiledAdaptiveHeldSigmaStepper(controller, integration, dt),
                        CompiledAdaptiveBoidStepper(controller, integration, dt))
    return Steppers(AdaptiveIdealStepper(controller, integration, dt),
                    AdaptiveHeldSigmaStepper(controller, integration, dt),
                    AdaptiveBoidStepper(controller, integration, dt))
