"""The steppers of a run, chosen by `integration.method` and `controller.engine`.

    steppers = make_steppers(controller, scenario, engine)
    steppers.ideal.step(t, cars, boids, ev, h)         # the LbCS closed loop (ode backend)
    steppers.held.step(t, cars, boids, sigma, h)       # a held sigma (ode backend)
    steppers.boids.step(t, cars, boids, h, velocity)   # the boids alone (MuJoCo backend)
    steppers.summary()                                 # the report's integrator counts

`rk4` is the fixed-step scheme with halving (integration/rk4.py), `dopri5` the
error-controlled pair (integration/dopri5_steppers.py); under `controller.engine: compiled`
each has its compiled twin where one exists (kernels/), and the numpy one otherwise: RK4's
held-sigma stepper, and dopri5's ideal and held steppers under `controller.steering_limit:
clip`, whose switched integration (integration/switched.py) is numpy stepping around the
compiled field's evaluations.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from ..integration.dopri5_steppers import (
    AdaptiveBoidStepper,
    AdaptiveHeldSigmaStepper,
    AdaptiveIdealStepper,
)
from ..integration.rk4 import MAX_SPLIT_DEPTH, BoidStepper, HeldSigmaStepper, IdealStepper
from ..scenario.spec import Scenario


@dataclass
class Steppers:
    """The three steppers of one run (module docstring)."""

    method: str
    ideal: Any
    held: Any
    boids: Any

    def reset(self) -> None:
        """Back to the start of a run: no carried step proposal, no counts."""
        for stepper in (self.ideal, self.held, self.boids):
            reset = getattr(stepper, "reset", None)
            if reset is not None:
                reset()

    def summary(self, used: tuple[str, ...]) -> dict:
        """Counts of the steppers in `used` ("ideal", "held", "boids"): for rk4 the halvings,
        for dopri5 accepted and rejected steps and the smallest step."""
        parts = [getattr(self, name) for name in used]
        if self.method == "rk4":
            return {"splits": sum(part.splits for part in parts),
                    "max_split_depth": MAX_SPLIT_DEPTH}
        summaries = [part.control.summary() for part in parts]
        steps = [s["min_step"] for s in summaries if s["min_step"] is not None]
        reasons = dict.fromkeys(reason for s in summaries for reason in s["rejected_by"])
        rejected_by = {reason: sum(s["rejected_by"].get(reason, 0) for s in summaries)
                       for reason in reasons}
        summary = {"accepted_steps": sum(s["accepted_steps"] for s in summaries),
                   "rejected_steps": sum(rejected_by.values()), "rejected_by": rejected_by,
                   "accepted_at_floor": sum(s["accepted_at_floor"] for s in summaries),
                   "min_step": min(steps) if steps else None,
                   "step_floor": parts[0].control.floor}
        switches = [s["mode_switches"] for s in summaries if "mode_switches" in s]
        if switches:
            summary["mode_switches"] = sum(switches)
        return summary


def make_steppers(controller: Any, scenario: Scenario, engine: str) -> Steppers:
    """The steppers for `controller` (the run's LbCS field, numpy or compiled)."""
    integration, dt = scenario.integration, scenario.dt
    if integration.method == "rk4":
        if engine == "compiled":
            from ..kernels import CompiledBoidStepper, CompiledIdealStepper

            return Steppers("rk4", CompiledIdealStepper(controller),
                            HeldSigmaStepper(controller), CompiledBoidStepper(controller))
        return Steppers("rk4", IdealStepper(controller), HeldSigmaStepper(controller),
                        BoidStepper(controller))
    if engine == "compiled":
        from ..kernels import (
            CompiledAdaptiveBoidStepper,
            CompiledAdaptiveHeldSigmaStepper,
            CompiledAdaptiveIdealStepper,
        )

        if controller.max_curvature is not None:  # the switched steering limit (docstring)
            return Steppers("dopri5", AdaptiveIdealStepper(controller, integration, dt),
                            AdaptiveHeldSigmaStepper(controller, integration, dt),
                            CompiledAdaptiveBoidStepper(controller, integration, dt))
        return Steppers("dopri5", CompiledAdaptiveIdealStepper(controller, integration, dt),
                        CompiledAdaptiveHeldSigmaStepper(controller, integration, dt),
                        CompiledAdaptiveBoidStepper(controller, integration, dt))
    return Steppers("dopri5", AdaptiveIdealStepper(controller, integration, dt),
                    AdaptiveHeldSigmaStepper(controller, integration, dt),
                    AdaptiveBoidStepper(controller, integration, dt))
