"""The compiled engine: numba kernels with the numpy reference's interface.

    controller, ideal_stepper_cls, boid_stepper_cls = make_engine(scenario, "compiled")
    stepper = ideal_stepper_cls(controller)       # .step(t, cars, boids, ev, dt), .splits
    boids = boid_stepper_cls(controller)          # .step(t, cars, boids, dt, velocity)

`make_engine(scenario, "numpy")` gives the reference (lbcs.field.Controller,
rk4.IdealStepper, rk4.BoidStepper) behind the same three names. The first
compiled engine of a process compiles the kernels, or loads them from numba's cache (see
jit.py for where it lives); a compiling run prints one line with the time it took.

The per-step glue around them under the compiled engine (glue.py): `CompiledMonitor` (a
monitor.Monitor), and for the MuJoCo backend `CompiledReadout`, `any_collision`, contact
gating's `gate_update` and the ackermann mapping's `ackermann_apply`; for the cbf baseline
its QP rows, `cbf_rows`, its whole problem, `cbf_problem`, and its whole control period (the
problem solved by `qp.qp_solve`), `cbf_act`; for the apf baseline its sigma, `apf_sigma`; for
the orca baseline its whole step, `orca_step` (its inputs to RVO2, `orca_inputs`, RVO2's ORCA
ported, rvo2.py, and its tracking law, `tracking_sigma`).
"""

from __future__ import annotations

from pathlib import Path

from .jit import cache_location

with cache_location(Path(__file__).resolve().parent):
    from .ackermann import ackermann_apply, ackermann_params
    from .adaptive_steppers import (
        CompiledAdaptiveBoidStepper,
        CompiledAdaptiveHeldSigmaStepper,
        CompiledAdaptiveIdealStepper,
    )
    from .apf import apf_sigma
    from .cbf import cbf_act, cbf_problem, cbf_rows
    from .chassis import chassis_apply
    from .deferred import DeferredKernels
    from .engine import (
        CompiledBoidStepper,
        CompiledController,
        CompiledIdealStepper,
        compile_kernels,
        kernel_groups,
    )
    from .gate import gate_update
    from .monitor import CompiledMonitor
    from .orca import orca_inputs, orca_step, tracking_sigma
    from .period_batch import PeriodBatch
    from .readout import CompiledPeriod, CompiledReadout, any_collision

from ..scenario.spec import Scenario

__all__ = [
    "CompiledAdaptiveBoidStepper",
    "CompiledAdaptiveHeldSigmaStepper",
    "CompiledAdaptiveIdealStepper",
    "CompiledBoidStepper",
    "CompiledController",
    "CompiledIdealStepper",
    "CompiledMonitor",
    "CompiledPeriod",
    "CompiledReadout",
    "DeferredKernels",
    "PeriodBatch",
    "ackermann_apply",
    "ackermann_params",
    "any_collision",
    "apf_sigma",
    "cbf_act",
    "cbf_problem",
    "cbf_rows",
    "chassis_apply",
    "compile_kernels",
    "gate_update",
    "kernel_groups",
    "make_engine",
    "orca_inputs",
    "orca_step",
    "tracking_sigma",
]


def make_engine(scenario: Scenario, engine: str, mode: str | None = None) -> tuple:
    """(controller, ideal stepper class, boid stepper class) of `controller.engine`:
    "numpy" (the reference) or "compiled"; `mode` overrides the scenario's as in Controller."""
    if engine == "compiled":
        return CompiledController(scenario, mode), CompiledIdealStepper, CompiledBoidStepper
    if engine == "numpy":
        from ..integration.rk4 import BoidStepper, IdealStepper
        from ..lbcs.field import Controller

        return Controller(scenario, mode), IdealStepper, BoidStepper
    raise ValueError(f"unknown controller engine {engine!r}")
