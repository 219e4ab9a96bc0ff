"""The three ODEs of a run under `integration.method: dopri5` (integration/stepper.py's interface).

    stepper = AdaptiveIdealStepper(controller, integration, dt)    # cars and boids, eq. (1)+(3)
    car_state, boid_pos, ev = stepper.step(t, car_state, boid_pos, ev, h)
    boids = AdaptiveBoidStepper(controller, integration, dt)       # boids only, cars held
    boid_pos = boids.step(t, car_state, boid_pos, h, velocity)
    held = AdaptiveHeldSigmaStepper(controller, integration, dt)   # sigma held over the step
    car_state, boid_pos, ev = held.step(t, car_state, boid_pos, sigma, h)

Each `step` integrates one interval h (a control period, or part of one under an actuation
delay) with `dopri5.advance`; the state is the flat vector (cars (m, 5) then boids (n, 2)).
What each system is (docs/numerics.md):
- ideal: the LbCS law re-evaluated at every stage (the paper's closed loop); in exact mode
  with a smooth L a result that raises L by more than round-off is rejected, as under RK4.
- held: the cars under a sigma held over the step, the boids under their law at every stage;
  a stage or result outside the domain of L is rejected (no L check: L may rise).
- under `controller.steering_limit: clip` (both of the above) the cars are the switched system
  of `switched.py`: each car's mode (free, or sliding on a limit) is decided at the period's
  start and wherever a switching function crosses zero, each step integrates the smooth field
  of the modes in force and ends at the first switch (`dopri5.advance`'s `switching`), and
  every result is projected onto |w| <= kappa_max |v| (no L check). With `switched=False`
  the slope is the kinked motion `Controller.car_motion` instead (the error control then
  finds each kink by rejecting steps: the comparison the tests and benchmarks/bench_clip.py
  make).
- boids: the boids alone, the cars held at their measured state (the MuJoCo backend between
  physics steps); only the boids' own barriers (WB, Q, S) bound the step.
The floor of the step is the control period times 2^-20 (dopri5.FLOOR_FRACTION).
`ErrorControlled` is the method's step control as the interface (integration/stepper.py)
sees it: the counts of `control`, shared with the compiled dopri5 steppers
(kernels/adaptive_steppers.py).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..errors import DivergenceError
from ..lbcs.field import Controller, Evaluation
from ..scenario.spec import Integration
from .dopri5 import FLOOR_FRACTION, StepControl, advance
from .rk4 import L_ROUNDOFF, lyapunov_checked
from .runge_kutta import Dopri5
from .stepper import BoidSystemStepper, HeldSigmaSystemStepper, IdealSystemStepper, Stepper
from .switched import SteeringModes, crossing


class _Flat:
    """Packing of (cars (m, 5), boids (n, 2)) into one flat state vector and back."""

    def __init__(self, m: int, n: int) -> None:
        self.m, self.n, self.cut = m, n, 5 * m

    def pack(self, cars: np.ndarray, boids: np.ndarray) -> np.ndarray:
        return np.concatenate([np.asarray(cars, dtype=float).ravel(),
                               np.asarray(boids, dtype=float).ravel()])

    def split(self, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return y[:self.cut].reshape(self.m, 5), y[self.cut:].reshape(self.n, 2)


class ErrorControlled(Stepper):
    """dopri5's step control, shared by the numpy and the compiled dopri5 steppers: the
    embedded error estimate with its rejections, counted in `control` (a dopri5.StepControl
    or its compiled twin, with `rejected`, `floor`, `reset` and `summary`)."""

    method = Dopri5
    name = "dopri5"
    control: StepControl

    @property
    def splits(self) -> int:
        """Rejected steps (the RK4 steppers' halvings, for the same report field)."""
        return sum(self.control.rejected.values())

    def reset(self) -> None:
        self.control.reset()

    def counts(self) -> dict:
        return {**self.control.summary(), "step_floor": self.control.floor}

    @classmethod
    def combine(cls, counts: Sequence[dict]) -> dict:
        """Accepted, rejected (by reason) and floor-accepted steps summed, the smallest step
        over all."""
        steps = [part["min_step"] for part in counts if part["min_step"] is not None]
        # every reason any part counts: a switched stepper also counts event retries
        reasons = dict.fromkeys(reason for part in counts for reason in part["rejected_by"])
        rejected_by = {reason: sum(part["rejected_by"].get(reason, 0) for part in counts)
                       for reason in reasons}
        combined = {"accepted_steps": sum(part["accepted_steps"] for part in counts),
                    "rejected_steps": sum(rejected_by.values()), "rejected_by": rejected_by,
                    "accepted_at_floor": sum(part["accepted_at_floor"] for part in counts),
                    "min_step": min(steps) if steps else None,
                    "step_floor": counts[0]["step_floor"]}
        switches = [part["mode_switches"] for part in counts if "mode_switches" in part]
        if switches:  # the steering limit's mode changes (switched.py)
            combined["mode_switches"] = sum(switches)
        return combined


class _FlatDopri5(ErrorControlled):
    """What the three numpy steppers share: the controller, the step control, the packing,
    and under the steering limit the cars' modes."""

    def __init__(self, controller: Controller, integration: Integration, dt: float,
                 switched: bool = True) -> None:
        self.controller = controller
        # The steering limit as a switched system (module docstring), or its kinked motion.
        self.modes = SteeringModes(controller.max_curvature) \
            if switched and controller.max_curvature is not None else None
        self.control = StepControl(rtol=integration.rtol, atol=integration.atol,
                                   floor=dt * FLOOR_FRACTION, switched=self.modes is not None)
        self.flat = _Flat(controller.m, controller.n)

    def reset(self) -> None:
        """No carried step proposal, no counts, every car free."""
        super().reset()
        if self.modes is not None:
            self.modes = SteeringModes(self.controller.max_curvature)

    def system(self, sigma: np.ndarray | None, check_lyapunov: bool, cars: np.ndarray,
               ev: Evaluation | None) -> tuple[_IdealSystem, _SwitchedSystem | None]:
        """The cars and boids under the law (sigma None) or a held sigma, and what switches
        it: under the steering limit the switched system itself, its modes decided at the
        period's start (`cars`, whose evaluation is `ev`; module docstring), else None."""
        if self.modes is None:
            return _IdealSystem(self, sigma, check_lyapunov), None
        system = _SwitchedSystem(self, sigma, check_lyapunov)
        system.start(cars, ev)
        return system, system


class _IdealSystem:
    """Eq. (1)+(3) under the LbCS law at every stage (or a held sigma, `sigma`)."""

    def __init__(self, stepper: _FlatDopri5, sigma: np.ndarray | None, check_lyapunov: bool
                 ) -> None:
        self.ctrl, self.flat, self.sigma = stepper.controller, stepper.flat, sigma
        self.check_lyapunov = check_lyapunov

    def rate(self, y: np.ndarray) -> tuple[np.ndarray | None, Evaluation]:
        x, b = self.flat.split(y)
        ev = self.ctrl.evaluate(x, b)
        if not ev.in_domain:
            return None, ev
        return self.slope(x, ev), ev

    def slope(self, x: np.ndarray, ev: Evaluation) -> np.ndarray:
        sigma = ev.sigma if self.sigma is None else self.sigma
        return self.flat.pack(self.ctrl.car_motion(x, sigma), ev.boid_vel)

    def accept(self, old: Evaluation, new: Evaluation) -> bool:
        return not self.check_lyapunov or old.L + L_ROUNDOFF * max(1.0, abs(old.L)) >= new.L

    def project(self, y: np.ndarray) -> np.ndarray:
        x, b = self.flat.split(y)
        projected = self.ctrl.project_steering(x)
        return y if projected is x else self.flat.pack(projected, b)

    def violation(self, y: np.ndarray) -> str:
        return self.ctrl.domain_violation(*self.flat.split(y)) or \
            "the state left the domain of L"


class _SwitchedSystem(_IdealSystem):
    """`_IdealSystem` with the cars' steering modes (switched.py): the slope is the smooth
    field of the modes in force, and the system is its own `dopri5.Switching`."""

    def __init__(self, stepper: _FlatDopri5, sigma: np.ndarray | None, check_lyapunov: bool
                 ) -> None:
        super().__init__(stepper, sigma, check_lyapunov)
        self.modes, self.control = stepper.modes, stepper.control

    def law(self, ev: Evaluation) -> np.ndarray:
        return ev.sigma if self.sigma is None else self.sigma

    def start(self, x: np.ndarray, ev: Evaluation) -> None:
        """The modes at a period's start (a control sample)."""
        self.control.switches += self.modes.decide(x, self.law(ev), self.control.atol,
                                                   self.control.rtol)

    def slope(self, x: np.ndarray, ev: Evaluation) -> np.ndarray:
        motion = self.modes.motion(x, self.law(ev), self.ctrl.half_length)
        return self.flat.pack(motion, ev.boid_vel)

    def _margins(self, y: np.ndarray, ev: Evaluation) -> tuple[np.ndarray, np.ndarray]:
        x, _ = self.flat.split(y)
        return self.modes.margins(x, self.law(ev), self.control.atol, self.control.rtol)

    def reach(self, y: np.ndarray, payload: Evaluation, y_new: np.ndarray,
              new: Evaluation) -> float:
        return crossing(self._margins(y, payload), self._margins(y_new, new))

    def switch(self, y: np.ndarray, payload: Evaluation, k: np.ndarray) -> np.ndarray:
        x, _ = self.flat.split(y)
        changed = self.modes.decide(x, self.law(payload), self.control.atol,
                                   self.control.rtol)
        if not changed:
            return k
        self.control.switches += changed
        return self.slope(x, payload)


class _BoidSystem:
    """Eq. (3) alone, the cars held at `cars`."""

    def __init__(self, controller: Controller, cars: np.ndarray) -> None:
        self.ctrl, self.cars, self.n = controller, cars, controller.n

    def rate(self, y: np.ndarray) -> tuple[np.ndarray | None, None]:
        vel, ok = self.ctrl.boid_velocity(self.cars, y.reshape(self.n, 2))
        return (vel.ravel() if ok else None), None

    @staticmethod
    def accept(_old: None, _new: None) -> bool:
        return True

    @staticmethod
    def project(y: np.ndarray) -> np.ndarray:
        return y

    def violation(self, y: np.ndarray) -> str:
        return self.ctrl.domain_violation(self.cars, y.reshape(self.n, 2), boids_only=True) \
            or "boid integration left the domain of L"


class AdaptiveIdealStepper(_FlatDopri5, IdealSystemStepper):
    """Dormand-Prince 5(4) on the ideal closed loop (module docstring)."""

    def __init__(self, controller: Controller, integration: Integration, dt: float,
                 switched: bool = True) -> None:
        super().__init__(controller, integration, dt, switched)
        self.check_lyapunov = lyapunov_checked(controller)

    def step(self, t: float, car_state: np.ndarray, boid_pos: np.ndarray, ev: Evaluation,
             h: float) -> tuple[np.ndarray, np.ndarray, Evaluation]:
        """One interval h from the state whose evaluation is `ev` (the first stage)."""
        system, switching = self.system(None, self.check_lyapunov, car_state, ev)
        y, _, ev = advance(system, self.flat.pack(car_state, boid_pos),
                           system.slope(car_state, ev), ev, h, self.control, t, switching)
        cars, boids = self.flat.split(y)
        return cars, boids, ev


class AdaptiveHeldSigmaStepper(_FlatDopri5, HeldSigmaSystemStepper):
    """Dormand-Prince 5(4) on eq. (1) under a held sigma and eq. (3) (module docstring)."""

    def step(self, t: float, car_state: np.ndarray, boid_pos: np.ndarray, sigma: np.ndarray,
             h: float) -> tuple[np.ndarray, np.ndarray, Evaluation]:
        """Advance by h under the held sigma (m, 2); returns the state and its evaluation."""
        system, switching = self.system(np.asarray(sigma, dtype=float), False, car_state, None)
        y0 = self.flat.pack(car_state, boid_pos)
        k0, ev = system.rate(y0)
        if k0 is None:
            raise DivergenceError(t, system.violation(y0))
        y, _, ev = advance(system, y0, k0, ev, h, self.control, t, switching)
        cars, boids = self.flat.split(y)
        return cars, boids, ev


class AdaptiveBoidStepper(_FlatDopri5, BoidSystemStepper):
    """Dormand-Prince 5(4) on the boids alone, the cars held (module docstring)."""

    def __init__(self, controller: Controller, integration: Integration, dt: float) -> None:
        super().__init__(controller, integration, dt, switched=False)

    def _step_impl(self, t: float, car_state: np.ndarray, boid_pos: np.ndarray, h: float,
                   velocity: np.ndarray | None) -> np.ndarray:
        """Advance the boids by h; `velocity`, when known, is the first stage."""
        system = _BoidSystem(self.controller, car_state)
        y0 = np.asarray(boid_pos, dtype=float).ravel().copy()
        if velocity is None:
            k0, _ = system.rate(y0)
            if k0 is None:
                raise DivergenceError(t, system.violation(y0))
        else:
            k0 = np.asarray(velocity, dtype=float).ravel()
        y, _, _ = advance(system, y0, k0, None, h, self.control, t)
        return y.reshape(self.controller.n, 2)
