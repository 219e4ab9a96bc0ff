"""The steering-limited motion as a switched (Filippov) system: each car's mode, the smooth
field of each mode, and the switching functions that end a step where a mode no longer holds.

    modes = SteeringModes(kappa)                   # kappa (m,) = tan(phi_max) / P
    changed = modes.decide(cars, sigma, atol, rtol)  # each car free, or sliding on a limit
    xdot = modes.motion(cars, sigma, half_length)  # (m, 5): the smooth field of the modes
    margins = modes.margins(cars, sigma, atol, rtol)  # (m, 2), >= 0 while the modes hold
    reach = crossing(before, after)                # fraction of a step before the first switch

docs/math.md, "The steering limit as a switched system". With b = kappa |v| and s the sign of
v (of sigma1 where |v| <= atol, the side |v| grows to), a car is in one of three modes:

    free (0):   w' = sigma2                      while -b < w < b
    upper (+1): w' = kappa s sigma1 (= db/dt)    while w = b and sigma2 >= kappa s sigma1
    lower (-1): w' = -kappa s sigma1 (= -db/dt)  while w = -b and sigma2 <= -kappa s sigma1

and in every mode x' = v cos th - (L/2) w sin th, y' = v sin th + (L/2) w cos th, th' = w,
v' = sigma1 (eq. 1: on a limit w_eff = w). With s fixed for the mode, each field is as smooth
as the law, so a Runge-Kutta step inside one mode sees no kink; on a limit w - kappa s v is a
linear invariant of the mode's field, which every Runge-Kutta method keeps to round-off, so a
sliding car stays on its limit.

The switching functions (`margins`, two per car, each >= 0 while the mode holds):
free: kappa s v - w and kappa s v + w (the distances to the two limits); upper: sigma2 -
kappa s sigma1 (the demand beyond the limit's rate) and s v; lower: -(sigma2 + kappa s sigma1)
and s v. A function counts as crossed below minus its tolerance: the error control's scale
atol + rtol |.| of what it compares, so a crossing the integrator cannot resolve is no switch
(the projection onto |w| <= b after each step takes up what is left).

`decide` is the Filippov choice at a state: on (or within tolerance of) the upper limit the
car slides if the demand points out of the admissible set, sigma2 >= kappa s sigma1, else it
is free; the lower likewise; inside, free. It is the same choice as the kinked motion of
`lbcs.field.steering_limited_car_derivative` makes at that state (w' = min(sigma2, kappa s
sigma1) on the upper limit), so both integrate the same solution; only where the kinks are
differs: here they end steps.
"""

from __future__ import annotations

import numpy as np

from ..lbcs.field import car_rates

FREE, UPPER, LOWER = 0, 1, -1


class SteeringModes:
    """Each car's mode and the sign s it was decided with (module docstring)."""

    def __init__(self, kappa: np.ndarray) -> None:
        self.kappa = np.asarray(kappa, dtype=float)
        self.mode = np.zeros(len(self.kappa), dtype=int)
        self.sign = np.ones(len(self.kappa))

    def decide(self, cars: np.ndarray, sigma: np.ndarray, atol: float, rtol: float) -> int:
        """Each car's mode at `cars` (m, 5) under `sigma` (m, 2), the Filippov choice, a car
        within the error control's scale atol + rtol (b + |w|) of a limit counting as on it;
        returns how many cars changed mode."""
        v, w = cars[:, 3], cars[:, 4]
        moving = np.abs(v) > atol  # else v = 0 within the error control's scale
        sign = np.where(moving, np.sign(v), np.where(sigma[:, 0] >= 0, 1.0, -1.0))
        bound = self.kappa * np.abs(v)
        rate = self.kappa * sign * sigma[:, 0]
        near = atol + rtol * (bound + np.abs(w))
        upper = (w >= bound - near) & (sigma[:, 1] >= rate)
        lower = ~upper & (w <= -bound + near) & (sigma[:, 1] <= -rate)
        mode = np.where(upper, UPPER, np.where(lower, LOWER, FREE))
        changed = int(np.count_nonzero(mode != self.mode))
        self.mode, self.sign = mode, sign
        return changed

    def motion(self, cars: np.ndarray, sigma: np.ndarray, half_length: np.ndarray) -> np.ndarray:
        """(m, 5) the state derivative under each car's mode (module docstring)."""
        limit_rate = self.kappa * self.sign * sigma[:, 0]
        w_dot = np.where(self.mode == FREE, sigma[:, 1], self.mode * limit_rate)
        return car_rates(cars, cars[:, 4], sigma[:, 0], w_dot, half_length)

    def margins(self, cars: np.ndarray, sigma: np.ndarray, atol: float,
                rtol: float) -> tuple[np.ndarray, np.ndarray]:
        """((m, 2) the switching functions, (m, 2) their tolerances) at `cars` under `sigma`
        for the modes in force (module docstring)."""
        v, w = cars[:, 3], cars[:, 4]
        signed_bound = self.kappa * self.sign * v
        rate = self.kappa * self.sign * sigma[:, 0]
        free = self.mode == FREE
        values = np.empty((len(v), 2))
        demand = self.mode * (sigma[:, 1] - self.mode * rate)  # upper: sigma2 - rate, lower:
        values[:, 0] = np.where(free, signed_bound - w, demand)  # -(sigma2 + rate)
        values[:, 1] = np.where(free, signed_bound + w, self.sign * v)
        scale = np.empty_like(values)
        scale[:, 0] = np.where(free, np.abs(signed_bound) + np.abs(w),
                               np.abs(sigma[:, 1]) + np.abs(rate))
        scale[:, 1] = np.where(free, scale[:, 0], np.abs(v))
        return values, atol + rtol * scale


def crossing(before: tuple[np.ndarray, np.ndarray], after: tuple[np.ndarray, np.ndarray]
             ) -> float:
    """The fraction of a step at which the first switching function crosses zero (linear
    between its values at the step's ends, `margins` there), 1.0 if none crossed below its
    tolerance at the end; 0.0 if one that crossed started within its tolerance of zero (the
    mode was at its switch already)."""
    start, start_tol = before
    end, tol = after
    crossed = end < -tol
    if not crossed.any():
        return 1.0
    head = np.where(start[crossed] > start_tol[crossed], start[crossed], 0.0)
    return float(np.min(head / (head - end[crossed])))
