"""The steering limit (`controller.steering_limit: clip`) as numba kernels: the compiled twins
of `controller.steering_limited_car_derivative` and `controller.project_steering`.

    w_eff, w_dot = limited_rates(kappa, v, w, sigma1, sigma2)          # one car
    steering_limited_car_derivative(kappa, half_length, cars, sigma, out)  # (m, 5)
    project_steering_into(kappa, cars)                                # w clipped, in place

docs/math.md, "The steering limit": |w| <= b = kappa_max |v|, kappa_max = tan(phi_max) / P
(`kappa` (m,), the packed parameters' column KAPPA; `half_length` (m,) is L/2). The
kinematics use w_eff = clip(w, -b, b); v' = sigma1; w' = sigma2 inside the limit, and on it
w' follows the limit whenever sigma2 would leave it: w' = min(sigma2, kappa_max d|v|/dt) at
the upper limit (w >= b), max(sigma2, -kappa_max d|v|/dt) at the lower (w <= -b),
d|v|/dt = sign(v) sigma1 (|sigma1| at v = 0). Each operation is numpy's (clip is
minimum(maximum(w, -b), b), NaN propagating), so the results equal the reference's.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .jit import HELPER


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


@njit(**HELPER)
def steering_limited_car_derivative(kappa, half_length, cars, sigma, out) -> None:
    """Eq. (1) with the yaw rate limited (module docstring): x' = v cos th - (L/2) w_eff sin th,
    y' = v sin th + (L/2) w_eff cos th, th' = w_eff, v' = sigma1, w' = the limited rate;
    cars, out (m, 5), sigma (m, 2)."""
    for k in range(cars.shape[0]):
        th, v, w = cars[k, 2], cars[k, 3], cars[k, 4]
        w_eff, w_dot = limited_rates(kappa[k], v, w, sigma[k, 0], sigma[k, 1])
        cos, sin = np.cos(th), np.sin(th)
        lever = half_length[k] * w_eff
        out[k, 0] = v * cos - lever * sin
        out[k, 1] = v * sin + lever * cos
        out[k, 2] = w_eff
        out[k, 3] = sigma[k, 0]
        out[k, 4] = w_dot


@njit(**HELPER)
def project_steering_into(kappa, cars) -> None:
    """cars[:, 4] = clip(w, -kappa_max |v|, kappa_max |v|), in place (`project_steering`)."""
    for k in range(cars.shape[0]):
        bound = kappa[k] * abs(cars[k, 3])
        cars[k, 4] = np.minimum(np.maximum(cars[k, 4], -bound), bound)
