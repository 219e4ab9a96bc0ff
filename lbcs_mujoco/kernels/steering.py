"""The steering limit (`controller.steering_limit: clip`) as numba kernels: the compiled twins
of `controller.steering_limited_car_derivative` and `controller.project_steering`, and of the
switched system's modes (integration/switched.py).

    w_eff, w_dot = limited_rates(kappa, v, w, sigma1, sigma2)          # one car
    steering_limited_car_derivative(kappa, half_length, cars, sigma, out)  # (m, 5)
    project_steering_into(kappa, cars)                                # w clipped, in place
    changed = decide_modes(kappa, cars, sigma, atol, rtol, modes)     # modes (m, 2): mode, s
    mode_motion(kappa, half_length, modes, cars, sigma, out)          # (m, 5)
    mode_margins(kappa, modes, cars, sigma, atol, rtol, values, tols)  # (m, 2) each
    reach = crossing(start, start_tols, end, end_tols)

docs/math.md, "The steering limit": |w| <= b = kappa_max |v|, kappa_max = tan(phi_max) / P
(`kappa` (m,), the packed parameters' column KAPPA; `half_length` (m,) is L/2). The
kinematics use w_eff = clip(w, -b, b); v' = sigma1; w' = sigma2 inside the limit, and on it
w' follows the limit whenever sigma2 would leave it: w' = min(sigma2, kappa_max d|v|/dt) at
the upper limit (w >= b), max(sigma2, -kappa_max d|v|/dt) at the lower (w <= -b),
d|v|/dt = sign(v) sigma1 (|sigma1| at v = 0). Each operation is numpy's (clip is
minimum(maximum(w, -b), b), NaN propagating), so the results equal the reference's.

The switched system (docs/math.md, "The steering limit as a switched system"): each car's
mode (MODE column: FREE 0, UPPER +1, LOWER -1) and the sign s it was decided with (SIGN
column), its smooth field and its two switching functions with their tolerances are
`switched.SteeringModes.decide`, `motion` and `margins` car by car, each expression in the
same order, and `crossing` is `switched.crossing`: the same decisions to the last bit of
their inputs.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..integration.switched import FREE, LOWER, UPPER
from .jit import HELPER, INLINE

MODE, SIGN = 0, 1  # the columns of a modes array (m, 2)


@njit(**HELPER)
def limited_rates(kappa, v, w, sigma1, sigma2) -> tuple:
    """(w_eff, w') of one car under the steering limit (module docstring)."""
    bound = kappa * abs(v)
    w_eff = np.minimum(np.maximum(w, -bound), bound)
    if v > 0:
        speed_rate = sigma1
    elif v < 0:
        speed_rate = -sigma1
    else:
        speed_rate = abs(sigma1)
    limit_rate = kappa * speed_rate
    w_dot = np.minimum(sigma2, limit_rate) if w >= bound else sigma2
    if w <= -bound:
        w_dot = np.maximum(w_dot, -limit_rate)
    return w_eff, w_dot


@njit(**INLINE)
def car_rates_into(th, v, w, sigma1, w_dot, half_length, out) -> None:
    """One car's eq. (1) with the yaw rate w it turns at and w' given (`lbcs.field.car_rates`):
    out (5,) = (v cos th - (L/2) w sin th, v sin th + (L/2) w cos th, w, sigma1, w')."""
    cos, sin = np.cos(th), np.sin(th)
    lever = half_length * w
    out[0] = v * cos - lever * sin
    out[1] = v * sin + lever * cos
    out[2] = w
    out[3] = sigma1
    out[4] = w_dot


@njit(**HELPER)
def steering_limited_car_derivative(kappa, half_length, cars, sigma, out) -> None:
    """Eq. (1) with the yaw rate limited (module docstring): x' = v cos th - (L/2) w_eff sin th,
    y' = v sin th + (L/2) w_eff cos th, th' = w_eff, v' = sigma1, w' = the limited rate;
    cars, out (m, 5), sigma (m, 2)."""
    for k in range(cars.shape[0]):
        w_eff, w_dot = limited_rates(kappa[k], cars[k, 3], cars[k, 4], sigma[k, 0], sigma[k, 1])
        car_rates_into(cars[k, 2], cars[k, 3], w_eff, sigma[k, 0], w_dot, half_length[k], out[k])


@njit(**HELPER)
def project_steering_into(kappa, cars) -> None:
    """cars[:, 4] = clip(w, -kappa_max |v|, kappa_max |v|), in place (`project_steering`)."""
    for k in range(cars.shape[0]):
        bound = kappa[k] * abs(cars[k, 3])
        cars[k, 4] = np.minimum(np.maximum(cars[k, 4], -bound), bound)


@njit(**HELPER)
def decide_modes(kappa, cars, sigma, atol, rtol, modes) -> int:
    """Each car's mode at `cars` under `sigma` into `modes` (`SteeringModes.decide`: the
    Filippov choice, a car within atol + rtol (b + |w|) of a limit counting as on it, s the
    sign of v, of sigma1 where |v| <= atol); returns how many cars changed mode."""
    changed = 0
    for k in range(cars.shape[0]):
        v, w = cars[k, 3], cars[k, 4]
        moving = abs(v) > atol  # else v = 0 within the error control's scale
        sign = np.sign(v) if moving else (1.0 if sigma[k, 0] >= 0 else -1.0)
        bound = kappa[k] * abs(v)
        rate = kappa[k] * sign * sigma[k, 0]
        near = atol + rtol * (bound + abs(w))
        if w >= bound - near and sigma[k, 1] >= rate:
            mode = UPPER
        elif w <= -bound + near and sigma[k, 1] <= -rate:
            mode = LOWER
        else:
            mode = FREE
        if mode != modes[k, MODE]:
            changed += 1
        modes[k, MODE] = mode
        modes[k, SIGN] = sign
    return changed


@njit(**HELPER)
def mode_motion(kappa, half_length, modes, cars, sigma, out) -> None:
    """The state derivative under each car's mode (`SteeringModes.motion`): w' = sigma2 when
    free, +-kappa s sigma1 on the upper / lower limit; x' = v cos th - (L/2) w sin th,
    y' = v sin th + (L/2) w cos th, th' = w, v' = sigma1. cars, out (m, 5), sigma (m, 2)."""
    for k in range(cars.shape[0]):
        mode = modes[k, MODE]
        w_dot = sigma[k, 1] if mode == FREE else mode * (kappa[k] * modes[k, SIGN]
                                                         * sigma[k, 0])
        car_rates_into(cars[k, 2], cars[k, 3], cars[k, 4], sigma[k, 0], w_dot, half_length[k],
                       out[k])


@njit(**HELPER)
def mode_margins(kappa, modes, cars, sigma, atol, rtol, values, tols) -> None:
    """The two switching functions of each car's mode into `values` (m, 2), each >= 0 while
    the mode holds, and their tolerances atol + rtol |.| into `tols` (`SteeringModes.margins`):
    free: kappa s v - w, kappa s v + w; upper: sigma2 - kappa s sigma1, s v; lower:
    -(sigma2 + kappa s sigma1), s v."""
    for k in range(cars.shape[0]):
        v, w = cars[k, 3], cars[k, 4]
        mode, sign = modes[k, MODE], modes[k, SIGN]
        signed_bound = kappa[k] * sign * v
        rate = kappa[k] * sign * sigma[k, 0]
        if mode == FREE:
            values[k, 0] = signed_bound - w
            values[k, 1] = signed_bound + w
            scale = abs(signed_bound) + abs(w)
            tols[k, 0] = atol + rtol * scale
            tols[k, 1] = atol + rtol * scale
        else:
            values[k, 0] = mode * (sigma[k, 1] - mode * rate)
            values[k, 1] = sign * v
            tols[k, 0] = atol + rtol * (abs(sigma[k, 1]) + abs(rate))
            tols[k, 1] = atol + rtol * abs(v)


@njit(**HELPER)
def crossing(start, start_tols, end, end_tols) -> float:
    """`switched.crossing`: the fraction of a step at which the first switching function
    crosses zero, linear between its values at the step's ends, over those that end below
    minus their tolerance (1.0 if none); one that started within its tolerance of zero
    counts as crossing at 0.0."""
    reach, crossed = np.inf, False
    for k in range(end.shape[0]):
        for j in range(end.shape[1]):
            if end[k, j] < -end_tols[k, j]:
                head = start[k, j] if start[k, j] > start_tols[k, j] else 0.0
                fraction = head / (head - end[k, j])
                if fraction < reach or fraction != fraction:  # NaN stays, as numpy's min
                    reach = fraction
                crossed = True
    return reach if crossed else 1.0
