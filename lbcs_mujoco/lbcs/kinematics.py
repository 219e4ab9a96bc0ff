"""The car's kinematics the controller's figures are read through (docs/model.md, "The steering
angle a real car needs")."""

from __future__ import annotations

import numpy as np

STEER_HOLD_SPEED = 1e-3  # |v| below which the recorded steering angle is 0 (docs/math.md)


def steering_angle(car_state: np.ndarray, wheelbase: np.ndarray) -> np.ndarray:
    """phi = atan(P w / v), the angle a real car's front wheels need (docs/model.md, "The
    steering angle a real car needs"); held at 0 where |v| < STEER_HOLD_SPEED, since it flips by
    90 degrees as v changes sign."""
    v, w = car_state[:, 3], car_state[:, 4]
    moving = np.abs(v) >= STEER_HOLD_SPEED
    safe_v = np.where(moving, v, 1.0)
    return np.where(moving, np.arctan(wheelbase * w / safe_v), 0.0)
