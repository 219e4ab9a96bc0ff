"""The ideal-ODE backend: eq. (1)+(3) under the shared controller, RK4 at the scenario's dt.

    result = run_ode(scenario)              # a RunResult
    result.trajectory.cars[-1]              # final (m, 5) state

This is the reference the MuJoCo backend is compared with. Steps split near the barriers
(`integrate.IdealStepper`); a run that leaves the domain of L stops cleanly, keeping what it
has, with `result.stop = {"time", "reason"}` naming the broken term.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from .controller import Controller
from .errors import DivergenceError
from .integrate import MAX_SPLIT_DEPTH, IdealStepper
from .monitor import Monitor, steering_angle
from .run_result import RunResult
from .scenario import Scenario
from .trajectory import Recorder

Progress = Callable[[int], None]
StopCheck = Callable[[], str | None]


def initial_state(scenario: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """Cars at their start pose at rest, boids at their start positions."""
    cars = np.zeros((scenario.cars.count, 5))
    cars[:, :3] = scenario.cars.start
    return cars, scenario.boids.start.astype(float).copy()


def run_ode(scenario: Scenario, progress: Progress | None = None,
            should_stop: StopCheck | None = None) -> RunResult:
    """Integrate the whole scenario; never raises on divergence or interrupt (see `stop`)."""
    started = time.perf_counter()
    controller = Controller(scenario)
    stepper = IdealStepper(controller)
    monitor, recorder = Monitor(scenario), Recorder(scenario)
    wheelbase, dt = scenario.cars.wheelbase, scenario.dt
    car_state, boid_pos = initial_state(scenario)
    ev = controller.evaluate(car_state, boid_pos)
    stop, interrupted_by, step, recorded_step = None, None, 0, -1
    if not ev.in_domain:
        stop = {"time": 0.0, "reason": controller.domain_violation(car_state, boid_pos)}
    steps = scenario.steps
    while stop is None:
        t = step * dt
        steer = steering_angle(car_state, wheelbase)
        monitor.update(t, car_state, boid_pos, steer, ev)
        monitor.lyapunov.update(t, ev.L, ev.dLdt)
        if recorder.due(step) or step == steps:
            recorder.record(t, car_state, boid_pos, ev.L, ev.dLdt, ev.sigma, steer)
            monitor.sample(boid_pos)
            recorded_step = step
        if step == steps:
            break
        interrupted_by = should_stop() if should_stop else None
        if interrupted_by:
            stop = {"time": t, "reason": f"interrupted by {interrupted_by}"}
            break
        try:
            car_state, boid_pos, ev = stepper.step(t, car_state, boid_pos, ev, dt)
        except DivergenceError as err:
            stop = {"time": err.t, "reason": err.term}
            break
        step += 1
        if progress:
            progress(step)
    if stop is not None and recorded_step < step:  # keep the last valid state
        recorder.record(step * dt, car_state, boid_pos, ev.L, ev.dLdt, ev.sigma,
                        steering_angle(car_state, wheelbase))
    return RunResult(scenario=scenario, backend="ode", trajectory=recorder.finish(),
                     monitor=monitor, final_car_state=car_state, steps=step,
                     wall_s=time.perf_counter() - started, stop=stop,
                     integration={"method": "rk4", "dt": dt, "splits": stepper.splits,
                                  "max_split_depth": MAX_SPLIT_DEPTH})
