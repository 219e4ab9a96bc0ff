"""The compiled dopri5 steppers behind `integration/dopri5_steppers.py`'s interface.

    stepper = CompiledAdaptiveIdealStepper(controller, integration, dt)
    car_state, boid_pos, ev = stepper.step(t, car_state, boid_pos, ev, h)
    held = CompiledAdaptiveHeldSigmaStepper(controller, integration, dt)
    boids = CompiledAdaptiveBoidStepper(controller, integration, dt)

Each period is one compiled call (integration/dopri5_steppers.py in numpy); the counts live
in a float array the kernels update (`CompiledStepControl`, with `dopri5.StepControl`'s
`summary`). Under `controller.steering_limit: clip` the ideal and held steppers integrate the
switched system (integration/switched.py; `switched=False`: the kinked motion, as the numpy
steppers' option), the cars' modes kept in an array across periods (`modes`, steering.py's
MODE and SIGN columns) and counted as the numpy steppers count them (`mode_switches`, event
retries). The error path names the broken term with the numpy reference's
`domain_violation`, as the RK4 steppers do.
"""

from __future__ import annotations

import numpy as np

from ..errors import DivergenceError, IntegratorError
from ..integration.dopri5 import DOMAIN, ERROR, EVENT, FLOOR_FRACTION, LYAPUNOV, step_summary
from ..integration.dopri5_steppers import ErrorControlled
from ..integration.rk4 import L_ROUNDOFF, lyapunov_checked
from ..integration.stepper import BoidSystemStepper, HeldSigmaSystemStepper, IdealSystemStepper
from ..lbcs.field import Evaluation
from ..scenario.spec import Integration
from . import adaptive
from .engine import CompiledController, compile_kernels
from .evaluation import BAD_SHAPE
from .steering import SIGN


class CompiledStepControl:
    """The tolerances and counts of one compiled stepper (`stats` is the kernels' array);
    `switched`: a switched system, whose event retries and mode switches are counted."""

    def __init__(self, integration: Integration, dt: float, check_lyapunov: bool,
                 switched: bool = False) -> None:
        self.floor, self.switched = dt * FLOOR_FRACTION, switched
        self.tol = np.array([integration.rtol, integration.atol, self.floor,
                             1.0 if check_lyapunov else 0.0, L_ROUNDOFF])
        self.stats = np.zeros(adaptive.STATS)
        self.reset()

    def reset(self) -> None:
        self.stats[:] = 0.0
        self.stats[adaptive.H_NEXT] = np.inf
        self.stats[adaptive.MIN_STEP] = np.inf

    @property
    def rejected(self) -> dict[str, int]:
        s = self.stats
        rejected = {DOMAIN: int(s[adaptive.REJ_DOMAIN]), ERROR: int(s[adaptive.REJ_ERROR]),
                    LYAPUNOV: int(s[adaptive.REJ_LYAPUNOV])}
        if self.switched:
            rejected[EVENT] = int(s[adaptive.REJ_EVENT])
        return rejected

    def summary(self) -> dict:
        """As dopri5.StepControl.summary."""
        summary = step_summary(int(self.stats[adaptive.ACCEPTED]), self.rejected,
                               int(self.stats[adaptive.AT_FLOOR]),
                               float(self.stats[adaptive.MIN_STEP]))
        if self.switched:
            summary["mode_switches"] = int(self.stats[adaptive.SWITCHES])
        return summary


class _CompiledAdaptive(ErrorControlled):
    """What the three compiled steppers share: the controller, the kernels' step control,
    and under the steering limit (unless `switched` is False) the cars' modes."""

    control: CompiledStepControl

    def __init__(self, controller: CompiledController, integration: Integration, dt: float,
                 check_lyapunov: bool = False, switched: bool = True) -> None:
        compile_kernels("dopri5")
        self.controller = controller
        self.switched = switched and controller.max_curvature is not None
        self.control = CompiledStepControl(integration, dt, check_lyapunov, self.switched)
        self.modes = np.zeros((controller.m, 2))  # steering.MODE, SIGN: free, s = 1
        self.modes[:, SIGN] = 1.0

    def reset(self) -> None:
        """No carried step proposal, no counts, every car free."""
        super().reset()
        self.modes[:] = 0.0
        self.modes[:, SIGN] = 1.0

    def fail(self, status: int, t: float, cars: np.ndarray, boids: np.ndarray,
             boids_only: bool = False) -> None:
        """Raise the error of a period whose kernel returned `status` (not OK) at time t:
        IntegratorError at the step floor, else DivergenceError naming the broken term."""
        at = t + float(self.control.stats[adaptive.FAIL_AT])
        if status == adaptive.UNDERFLOW:
            raise IntegratorError(at, self.control.floor)
        term = self.controller.domain_violation(cars, boids, boids_only=boids_only)
        raise DivergenceError(at, term or ("boid integration left the domain of L"
                                           if boids_only else "the state left the domain of L"))


class CompiledAdaptiveIdealStepper(_CompiledAdaptive, IdealSystemStepper):
    """`dopri5_steppers.AdaptiveIdealStepper` with each period one compiled call."""

    def __init__(self, controller: CompiledController, integration: Integration, dt: float,
                 switched: bool = True) -> None:
        super().__init__(controller, integration, dt, lyapunov_checked(controller), switched)

    def step(self, t: float, car_state: np.ndarray, boid_pos: np.ndarray, ev: Evaluation,
             h: float) -> tuple[np.ndarray, np.ndarray, Evaluation]:
        return _ideal(self, False, t, car_state, boid_pos, ev.sigma, ev.boid_vel, float(ev.L),
                      h)


class CompiledAdaptiveHeldSigmaStepper(_CompiledAdaptive, HeldSigmaSystemStepper):
    """`dopri5_steppers.AdaptiveHeldSigmaStepper` with each period one compiled call."""

    def __init__(self, controller: CompiledController, integration: Integration, dt: float,
                 switched: bool = True) -> None:
        super().__init__(controller, integration, dt, False, switched)

    def step(self, t: float, car_state: np.ndarray, boid_pos: np.ndarray, sigma: np.ndarray,
             h: float) -> tuple[np.ndarray, np.ndarray, Evaluation]:
        ctrl = self.controller
        return _ideal(self, True, t, car_state, boid_pos, np.asarray(sigma, dtype=float),
                      np.empty((ctrl.n, 2)), 0.0, h)


def _ideal(stepper: _CompiledAdaptive, held: bool, t: float, car_state: np.ndarray,
           boid_pos: np.ndarray, sigma: np.ndarray, vel: np.ndarray, L: float, h: float
           ) -> tuple[np.ndarray, np.ndarray, Evaluation]:
    ctrl, control = stepper.controller, stepper.control
    cars, boids = np.empty((ctrl.m, 5)), np.empty((ctrl.n, 2))
    rows, f, nm = ctrl.new_evaluation()
    status = adaptive.ideal_period(*ctrl.packed, held, stepper.switched,
                                   *_inputs(car_state, boid_pos, sigma, vel), L, float(h),
                                   control.tol, control.stats, stepper.modes, cars, boids,
                                   rows, f, nm)
    if status == BAD_SHAPE:
        raise ValueError(ctrl._shape_error(car_state, boid_pos) + " (or a wrong sigma)")
    if status != adaptive.OK:
        stepper.fail(status, t, cars, boids)
    return cars, boids, ctrl.wrap(rows, f, nm)


class CompiledAdaptiveBoidStepper(_CompiledAdaptive, BoidSystemStepper):
    """`dopri5_steppers.AdaptiveBoidStepper` with each period one compiled call."""

    def __init__(self, controller: CompiledController, integration: Integration,
                 dt: float) -> None:
        super().__init__(controller, integration, dt, switched=False)

    def _step_impl(self, t: float, car_state: np.ndarray, boid_pos: np.ndarray, h: float,
                   velocity: np.ndarray | None) -> np.ndarray:
        ctrl, control = self.controller, self.control
        out = np.empty((ctrl.n, 2))
        known = velocity is not None
        vel = velocity if known else out
        floats, ints = ctrl.packed
        try:  # float64 arrays, the usual case: no conversion
            status = adaptive.boid_period(floats, ints, car_state, boid_pos, vel, known,
                                          float(h), control.tol, control.stats, out)
        except TypeError:
            status = adaptive.boid_period(floats, ints, *_inputs(car_state, boid_pos, vel),
                                          known, float(h), control.tol, control.stats, out)
        if status == BAD_SHAPE:
            raise ValueError(ctrl._shape_error(car_state, boid_pos) + " (or a wrong velocity)")
        if status != adaptive.OK:
            self.fail(status, t, car_state, out, boids_only=True)
        return out


def _inputs(*arrays: object) -> tuple:
    """The arrays as float64 (the kernels take any layout, read-only included)."""
    return tuple(a if isinstance(a, np.ndarray) and a.dtype == np.float64
                 else np.asarray(a, dtype=np.float64) for a in arrays)
