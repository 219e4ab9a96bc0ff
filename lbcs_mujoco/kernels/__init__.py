"""The compiled engine (issue 11): numba kernels with the numpy reference's interface.

    controller, ideal_stepper_cls, boid_stepper_cls = make_engine(scenario, "compiled")
    stepper = ideal_stepper_cls(controller)       # .step(t, cars, boids, ev, dt), .splits
    boids = boid_stepper_cls(controller)          # .step(t, cars, boids, dt, velocity)

`make_engine(scenario, "numpy")` gives the reference (controller.Controller,
integrate.IdealStepper, integrate.BoidStepper) behind the same three names. The first
compiled engine of a process compiles the kernels, or loads them from numba's cache (see
jit.py for where it lives); a compiling run prints one line with the time it took.

The per-step glue around them under the compiled engine (glue.py): `CompiledMonitor` (a
monitor.Monitor), and for the MuJoCo backend `CompiledReadout` and `any_collision`.
"""

from __future__ import annotations

from pathlib import Path

from .jit import cache_location

with cache_location(Path(__file__).resolve().parent):
    from .adaptive_steppers import (
        CompiledAdaptiveBoidStepper,
        CompiledAdaptiveHeldSigmaStepper,
        CompiledAdaptiveIdealStepper,
    )
    from .engine import (
        CompiledBoidStepper,
        CompiledController,
        CompiledIdealStepper,
        compile_kernels,
    )
    from .monitor import CompiledMonitor
    from .readout import CompiledReadout, any_collision

from ..scenario import Scenario

__all__ = ["CompiledAdaptiveBoidStepper", "CompiledAdaptiveHeldSigmaStepper",
           "CompiledAdaptiveIdealStepper", "CompiledBoidStepper", "CompiledController",
           "CompiledIdealStepper", "CompiledMonitor", "CompiledReadout", "any_collision",
           "compile_kernels", "make_engine"]


def make_engine(scenario: Scenario, engine: str, mode: str | None = None) -> tuple:
    """(controller, ideal stepper class, boid stepper class) of `controller.engine`:
    "numpy" (the reference) or "compiled"; `mode` overrides the scenario's as in Controller."""
    if engine == "compiled":
        return CompiledController(scenario, mode), CompiledIdealStepper, CompiledBoidStepper
    if engine == "numpy":
        from ..controller import Controller
        from ..integrate import BoidStepper, IdealStepper

        return Controller(scenario, mode), IdealStepper, BoidStepper
    raise ValueError(f"unknown controller engine {engine!r}")
