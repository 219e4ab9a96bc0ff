"""RK4 steps that split themselves where the barrier terms make the system stiff.

    stepper = IdealStepper(controller)                  # cars and boids, eq. (1)+(3)
    car_state, boid_pos, ev = stepper.step(t, car_state, boid_pos, ev, dt)
    boids = BoidStepper(controller)                      # boids only, cars held (docs/model.md)
    boid_pos = boids.step(t, car_state, boid_pos, dt)
    held = HeldSigmaStepper(controller)                  # eq. (1)+(3), sigma held over the step
    car_state, boid_pos, ev = held.step(t, car_state, boid_pos, sigma, dt)

Near a bound of L (v close to v_max, two disks close) a plain RK4 step can jump out of the
domain of L (v can go from 0.995 to -64 in one dt = 0.01 step). So a step whose stages
or result leave the domain, or (exact mode, ideal stepper, L smooth: `lyapunov_checked`)
whose result raises L by more than round-off, is split into two halves, recursively down to
`MAX_SPLIT_DEPTH` (dt / 2^12). A step that still leaves the domain at that depth raises
`DivergenceError` naming the broken term; a step that stays in the domain but raises L at
that depth is accepted (and the rise shows in the report's `lyapunov.max_increase`).
`splits` counts the halvings.

With `controller.steering_limit: clip` every stage uses the steering-limited motion
(`Controller.car_motion`) and each step's result is projected onto |w| <= kappa_max |v|
(`Controller.project_steering`); L may then rise (the limit is not part of the laws), so the
ideal stepper splits on domain exits only, like the held-sigma one.

The method is the tableau `runge_kutta.RK4`; `Halving` is its step control (the halvings'
count, `reset`, the report's counts), shared with the compiled RK4 steppers (kernels/engine.py).
Each stepper implements the interface of its system (integration/stepper.py).

`HeldSigmaStepper` is the ideal model under a sampled controller: the cars' sigma is held over
the control period (sample and hold, what any controller other than the LbCS law gets, and
what `Simulation.step(sigma=...)` asks for); the boids keep their law at every stage. It
splits on domain exits only: under a held sigma L may rise.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from ..errors import DivergenceError
from ..lbcs.field import Controller, Evaluation
from .runge_kutta import RK4
from .stepper import BoidSystemStepper, HeldSigmaSystemStepper, IdealSystemStepper, Stepper

MAX_SPLIT_DEPTH = 12
L_ROUNDOFF = 1e-12  # relative rise of L tolerated before an exact-mode step is split


def _split_step(advance: Callable[[Any, float], Any],
                accept: Callable[[Any, Any], bool], state: Any, h: float, depth: int,
                counter: list[int], fail: Callable[[Any], None]) -> Any:
    """Advance `state` by `h`; on a rejected result recurse on two halves (the shared mechanism)."""
    candidate = advance(state, h)
    if candidate is not None and accept(state, candidate):
        return candidate
    if depth >= MAX_SPLIT_DEPTH:
        fail(candidate)
        return candidate
    counter[0] += 1
    half = _split_step(advance, accept, state, h / 2, depth + 1, counter, fail)
    return _split_step(advance, accept, half, h / 2, depth + 1, counter, fail)


def lyapunov_checked(controller: Controller) -> bool:
    """Whether the ideal stepper rejects a result that raises L: in exact mode along the
    plain law, all pairs or the smooth cut-off. With the shifted truncation
    (`interaction_width: 0`) the forces jump where a pair crosses the radius, so a step
    raises L there however small it is; along the steering-limited motion L may rise (the
    limit is not part of the laws)."""
    smooth = controller.interaction_radius is None or (controller.interaction_width or 0) > 0
    return controller.mode == "exact" and smooth and controller.max_curvature is None


class Halving(Stepper):
    """RK4's step control, shared by the numpy and the compiled RK4 steppers: halving on a
    domain exit or a rise of L (module docstring), counted in `splits`."""

    method = RK4
    name = "rk4"

    def __init__(self, controller: Controller) -> None:
        self.controller = controller
        self._splits = [0]

    @property
    def splits(self) -> int:
        return self._splits[0]

    def reset(self) -> None:
        self._splits[0] = 0

    def counts(self) -> dict:
        return {"splits": self.splits, "max_split_depth": MAX_SPLIT_DEPTH}

    @classmethod
    def combine(cls, counts: Sequence[dict]) -> dict:
        return {"splits": sum(part["splits"] for part in counts),
                "max_split_depth": MAX_SPLIT_DEPTH}


class IdealStepper(Halving, IdealSystemStepper):
    """RK4 on the ideal ODE of eq. (1) for the cars and eq. (3) for the boids."""

    def __init__(self, controller: Controller) -> None:
        super().__init__(controller)
        self.check_lyapunov = lyapunov_checked(controller)

    def step(self, t: float, car_state: np.ndarray, boid_pos: np.ndarray, ev: Evaluation,
             h: float) -> tuple[np.ndarray, np.ndarray, Evaluation]:
        """One control period; `ev` is the evaluation at the current state (it is RK4's k1)."""

        def fail(candidate: tuple) -> None:
            if candidate[2].in_domain:
                return  # L rose at the deepest split, but the state is valid: accept it
            term = self.controller.domain_violation(candidate[0], candidate[1])
            raise DivergenceError(t, term or "the state left the domain of L")

        return _split_step(self._advance, self._accept, (car_state, boid_pos, ev), h, 0,
                           self._splits, fail)

    def _advance(self, state: tuple, h: float) -> tuple:
        """Classic RK4; a stage outside the domain is returned as the (rejected) candidate, so
        the failure can be named from the state that actually broke."""
        x, b, ev = state
        ctrl = self.controller
        kx, kb, x_stage = [], [], x
        for stage in range(1, RK4.n_stages):
            kx.append(ctrl.car_motion(x_stage, ev.sigma))
            kb.append(ev.boid_vel)
            x_stage, b_stage = RK4.stage(x, h, kx, stage), RK4.stage(b, h, kb, stage)
            ev = ctrl.evaluate(x_stage, b_stage)
            if not ev.in_domain:
                return x_stage, b_stage, ev
        kx.append(ctrl.car_motion(x_stage, ev.sigma))
        kb.append(ev.boid_vel)
        x_new, b_new = ctrl.project_steering(RK4.result(x, h, kx)), RK4.result(b, h, kb)
        return x_new, b_new, ctrl.evaluate(x_new, b_new)

    def _accept(self, state: tuple, candidate: tuple) -> bool:
        ev_old, ev_new = state[2], candidate[2]
        if not ev_new.in_domain:
            return False
        if self.check_lyapunov:
            return ev_old.L + L_ROUNDOFF * max(1.0, abs(ev_old.L)) >= ev_new.L
        return True


class BoidStepper(Halving, BoidSystemStepper):
    """RK4 for the boids alone over one control period, the cars held at their measured state
    (docs/model.md, the boids). Halving looks only at the boids' own barriers (WB, Q, S), never
    at the cars' terms: those are the physics' business."""

    def _step_impl(self, t: float, car_state: np.ndarray, boid_pos: np.ndarray, h: float,
                   velocity: np.ndarray | None) -> np.ndarray:
        """Advance the boids by `h`; `velocity`, when known, is RK4's first stage, reused."""
        ctrl = self.controller

        def advance(state: tuple, dt: float) -> tuple:
            """RK4 on the boids: (positions, ok, velocity there or None); when not ok, the
            positions are the stage that broke a barrier."""
            b, _, k = state
            if k is None:
                k, ok = ctrl.boid_velocity(car_state, b)
                if not ok:
                    return b, False, None
            ks = [k]
            for stage in range(1, RK4.n_stages):
                b_stage = RK4.stage(b, dt, ks, stage)
                k, ok = ctrl.boid_velocity(car_state, b_stage)
                if not ok:
                    return b_stage, False, None
                ks.append(k)
            b_new = RK4.result(b, dt, ks)
            return b_new, ctrl.boid_barriers_hold(car_state, b_new), None

        def fail(candidate: tuple) -> None:
            term = ctrl.domain_violation(car_state, candidate[0], boids_only=True)
            raise DivergenceError(t, term or "boid integration left the domain of L")

        state = _split_step(advance, lambda _old, new: new[1], (boid_pos, True, velocity), h, 0,
                            self._splits, fail)
        return state[0]


class HeldSigmaStepper(Halving, HeldSigmaSystemStepper):
    """RK4 on eq. (1) with sigma held over the step and eq. (3) for the boids at every stage."""

    def step(self, t: float, car_state: np.ndarray, boid_pos: np.ndarray, sigma: np.ndarray,
             h: float) -> tuple[np.ndarray, np.ndarray, Evaluation]:
        """Advance by `h` under the held `sigma` (m, 2); returns the new state and the LbCS
        evaluation there (the boid law and the checks need it)."""
        ctrl = self.controller

        def advance(state: tuple, dt: float) -> tuple:
            """RK4 stages; (cars, boids, evaluation at the result or None if a stage broke)."""
            x, b, _ = state
            kx, kb, x_stage, b_stage = [], [], x, b
            for stage in range(RK4.n_stages):
                if stage:
                    x_stage, b_stage = RK4.stage(x, dt, kx, stage), RK4.stage(b, dt, kb, stage)
                vel, ok = ctrl.boid_velocity(x_stage, b_stage)
                if not ok:
                    return x_stage, b_stage, None
                kx.append(ctrl.car_motion(x_stage, sigma))
                kb.append(vel)
            x_new, b_new = ctrl.project_steering(RK4.result(x, dt, kx)), RK4.result(b, dt, kb)
            return x_new, b_new, ctrl.evaluate(x_new, b_new)

        def fail(candidate: tuple) -> None:
            term = ctrl.domain_violation(candidate[0], candidate[1])
            raise DivergenceError(t, term or "the state left the domain of L")

        def accept(_old: tuple, new: tuple) -> bool:
            return new[2] is not None and new[2].in_domain

        return _split_step(advance, accept, (car_state, boid_pos, None), h, 0, self._splits,
                           fail)
