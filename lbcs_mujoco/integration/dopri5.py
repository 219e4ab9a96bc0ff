"""The Dormand-Prince 5(4) pair with its own step-size control, over one control period.

    control = StepControl(rtol=1e-6, atol=1e-8, floor=dt * 2.0 ** -20)
    y, k, payload = advance(system, y, k, payload, dt, control, t)   # y (N,), k = y'(y)

The reference implementation of `integration.method: dopri5` (docs/numerics.md), written for
one `system` whose state is a flat vector: the cars and boids (`dopri5_steppers._IdealSystem`),
or the boids alone (`dopri5_steppers._BoidSystem`). The tableau is `runge_kutta.Dopri5`; the
step-size rule is `end_clamped`, `growth` and `shrunk`, which the compiled steppers compile as
they are (kernels/adaptive.py), with the tableau as the arrays A_MATRIX, B_ARRAY, E_ARRAY.
`system.rate(y)` gives the slope there and a payload (the LbCS evaluation), or a None slope
when y is outside the domain of L.

Inside the period the pair takes as many steps as its error estimate needs. A step is
rejected and retried smaller when (in this order of checks) a stage or the result leaves the
domain of L (the step is halved: an event is approached, never jumped over), the error norm
exceeds 1, or `system.accept` refuses the result (the exact mode's "L must not rise").
Error norm: the largest over components of |h sum_i E_i k_i| / (atol + rtol max(|y|, |y_new|))
(a max norm, not scipy's RMS, so one boid cannot hide its error among a thousand). Step-size
update after Hairer, Norsett and Wanner, Solving ODEs I, II.4: h_new = h min(FAC_MAX,
max(FAC_MIN, SAFETY err^(-1/5))), FAC_MAX = 1 right after a rejection. The proposal carries
over to the next period (`control.h`). FSAL: the slope at an accepted result is the next
step's first stage, and its payload is what the period returns.

A switched system (the steering-limited cars, `switched.py`) passes itself as `switching`:
a step that ran past the first switch of a mode is retried shorter to end there (counted as
rejected by EVENT), and the modes are re-decided at the end of every accepted step.

Below `control.floor` a rejected step ends the integration: a domain exit there is a real
event (`DivergenceError` naming the broken term, from `system.violation`), an error that will
not shrink is `IntegratorError` ("step size underflow"), and a rise of L is accepted (the
state is valid; the report's L check sees the rise). With `control.fixed` the pair takes
exactly that many equal steps per period and never rejects on the error (for order tests).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from ..errors import DivergenceError, IntegratorError
from .runge_kutta import Dopri5

# The tableau (runge_kutta.Dopri5) as arrays, in the shape the compiled steppers index
# (kernels/adaptive.py): row i of A_MATRIX holds stage i's weights, zero-padded to five.
A_MATRIX = np.array([row + (0.0,) * (5 - len(row)) for row in Dopri5.A])
B_ARRAY, E_ARRAY = np.array(Dopri5.B), np.array(Dopri5.E)
SAFETY, FAC_MIN, FAC_MAX = 0.9, 0.2, 10.0
ERROR_EXPONENT = -1 / 5  # the embedded solution's local error is O(h^5)
STRETCH = 1e-3  # a last step within this fraction of the remainder is stretched to end it
FLOOR_FRACTION = 2.0 ** -20  # the smallest step, as a fraction of the control period
DOMAIN, ERROR, LYAPUNOV = "domain", "error", "lyapunov"
EVENT = "event"  # a step that ran past a switch of a switched system, retried to end there
EVENT_WINDOW = 0.02  # a switch within this last fraction of a step ends the step there


def end_clamped(h: float, remaining: float) -> tuple[float, bool]:
    """The step to try with `remaining` of the period left, and whether it is the last: a
    step within STRETCH of the remainder is stretched to end the period."""
    last = h * (1 + STRETCH) >= remaining
    return (remaining if last else h), last


def growth(err: float, facmax: float) -> float:
    """The next step over this one after an accepted step of error norm `err`:
    min(facmax, max(FAC_MIN, SAFETY err^(-1/5))), FAC_MAX for a zero error."""
    if err == 0.0:
        return FAC_MAX
    return min(facmax, max(FAC_MIN, SAFETY * err ** ERROR_EXPONENT))


def shrunk(h: float, err: float, by_error: bool) -> float:
    """The step to retry after a rejection: h max(FAC_MIN, SAFETY err^(-1/5)) when the error
    norm rejected it, h / 2 when the domain or a rise of L did."""
    return h * max(FAC_MIN, SAFETY * err ** ERROR_EXPONENT) if by_error else h / 2


class System(Protocol):
    """What `advance` integrates (module docstring)."""

    def rate(self, y: np.ndarray) -> tuple[np.ndarray | None, Any]: ...

    def accept(self, old: Any, new: Any) -> bool: ...

    def project(self, y: np.ndarray) -> np.ndarray: ...

    def violation(self, y: np.ndarray) -> str: ...


class Switching(Protocol):
    """A system whose field changes with a mode (`advance`'s `switching`): `reach` is the
    fraction of a step before its first switch (1.0: none), `switch` re-decides the modes at
    a state (the end of every accepted step) and gives the slope there under the new modes,
    the slope `k` given itself when no mode changed."""

    def reach(self, y: np.ndarray, payload: Any, y_new: np.ndarray, new: Any) -> float: ...

    def switch(self, y: np.ndarray, payload: Any, k: np.ndarray) -> np.ndarray: ...


@dataclass
class StepControl:
    """The tolerances, the floor, the carried step proposal and the counts of one run."""

    rtol: float
    atol: float
    floor: float
    fixed: int = 0  # > 0: that many equal steps per period, no error control
    h: float = float("inf")  # the next step's proposal (inf: start with the whole period)
    accepted: int = 0
    rejected: dict[str, int] = field(default_factory=lambda: {DOMAIN: 0, ERROR: 0,
                                                              LYAPUNOV: 0})
    accepted_at_floor: int = 0  # steps at the floor accepted though L rose
    min_step: float = float("inf")
    switched: bool = False  # a switched system: event retries and mode switches counted
    switches: int = 0  # cars' mode changes at the ends of steps (switched systems)

    def __post_init__(self) -> None:
        if self.switched:
            self.rejected[EVENT] = 0

    def reset(self) -> None:
        """Back to the start of a run: no proposal, no counts."""
        self.h, self.accepted, self.accepted_at_floor = float("inf"), 0, 0
        self.rejected = {DOMAIN: 0, ERROR: 0, LYAPUNOV: 0}
        self.min_step = float("inf")
        self.switches = 0
        self.__post_init__()

    def summary(self) -> dict:
        """The counts for the report's numerics section (with `mode_switches` for a switched
        system)."""
        summary = step_summary(self.accepted, self.rejected, self.accepted_at_floor,
                               self.min_step)
        if self.switched:
            summary["mode_switches"] = self.switches
        return summary


def step_summary(accepted: int, rejected: dict[str, int], accepted_at_floor: int,
                 min_step: float) -> dict:
    """One stepper's counts as the report's numerics section gives them (both engines)."""
    return {"accepted_steps": accepted, "rejected_steps": sum(rejected.values()),
            "rejected_by": dict(rejected), "accepted_at_floor": accepted_at_floor,
            "min_step": None if accepted == 0 else min_step}


def advance(system: System, y: np.ndarray, k: np.ndarray, payload: Any, dt: float,
            control: StepControl, t: float, switching: Switching | None = None
            ) -> tuple[np.ndarray, np.ndarray, Any]:
    """Integrate `system` from y (slope k, payload) over one control period dt starting at
    time t; returns (y, k, payload) at t + dt (module docstring). With `switching` (a
    switched system, docs/numerics.md) a step that would carry a mode past its switch is
    retried shorter, to end within the last EVENT_WINDOW of it; the modes are re-decided at
    the end of every accepted step and the slope recomputed where one changed, so no step
    straddles a switch. A mode found at its switch at a step's start is re-decided there."""
    done, facmax = 0.0, FAC_MAX
    h = dt / control.fixed if control.fixed else min(control.h, dt)
    redecided = False  # the modes at this step's start re-decided once already
    while True:
        proposal = h
        h, last = end_clamped(h, dt - done)
        y_new, k_new, new, err, reason = _try_step(system, y, k, payload, h, control)
        if reason is None and switching is not None:
            reach = switching.reach(y, payload, y_new, new)
            if reach == 0.0 and not redecided:  # a mode at its switch: re-decided, retried
                redecided, started = True, switching.switch(y, payload, k)
                if started is not k:
                    control.rejected[EVENT] += 1
                    k = started
                    continue
            elif 0.0 < reach < 1.0 - EVENT_WINDOW and h > control.floor:
                control.rejected[EVENT] += 1
                h, facmax = max(control.floor, h * reach * (1 + EVENT_WINDOW / 4)), 1.0
                continue
            k_new, redecided = switching.switch(y_new, new, k_new), False
        if reason is None:
            control.accepted += 1
            control.min_step = min(control.min_step, h)
            factor = growth(err, facmax)
            y, k, payload = y_new, k_new, new
            if last:
                if not control.fixed:
                    control.h = max(h * factor, proposal)
                return y, k, payload
            done += h
            if not control.fixed:
                h *= factor
            facmax = FAC_MAX
            continue
        control.rejected[reason] += 1
        retry = shrunk(h, err, reason == ERROR)
        if retry < control.floor:
            if reason == LYAPUNOV:  # valid state, L rose: accept it and let the check see it
                control.accepted += 1
                control.accepted_at_floor += 1
                control.min_step = min(control.min_step, h)
                y, k, payload = y_new, k_new, new
                if last:
                    return y, k, payload
                done += h
                continue
            if reason == DOMAIN:
                raise DivergenceError(t + done, system.violation(y_new))
            raise IntegratorError(t + done, h)
        h, facmax = retry, 1.0


def _try_step(system: System, y: np.ndarray, k1: np.ndarray, payload: Any, h: float,
              control: StepControl) -> tuple[np.ndarray, np.ndarray | None, Any, float,
                                             str | None]:
    """One Dormand-Prince step of size h: (y_new, its slope, its payload, error norm, None),
    or with the reason it is rejected (y_new then the state that broke, for naming it)."""
    ks = [k1]
    for stage in range(1, Dopri5.n_stages):
        y_stage = Dopri5.stage(y, h, ks, stage)
        slope, _ = system.rate(y_stage)
        if slope is None:
            return y_stage, None, None, 0.0, DOMAIN
        ks.append(slope)
    y_new = system.project(Dopri5.result(y, h, ks))
    k_new, new = system.rate(y_new)
    if k_new is None:
        return y_new, None, None, 0.0, DOMAIN
    ks.append(k_new)
    scale = control.atol + control.rtol * np.maximum(np.abs(y), np.abs(y_new))
    err = float(np.max(np.abs(Dopri5.error(h, ks)) / scale)) if len(y) else 0.0
    if not control.fixed and not err <= 1.0:  # NaN counts as too large
        return y_new, k_new, new, err if err == err else np.inf, ERROR
    if not system.accept(payload, new):
        return y_new, k_new, new, err, LYAPUNOV
    return y_new, k_new, new, err, None

