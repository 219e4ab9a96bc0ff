"""The ackermann mapping's control period, compiled: the twin of
`actuation.AckermannMapping.apply` (its module docstring gives the mapping).

    ackermann_apply(params, front_y, rear_y, servo, hinge_qpos, motor, roll_dof, car_state,
                    sigma, qpos, qvel, ctrl, angle, ratio_max, spin_max, counts)

In one call, per car k and in the reference's order: the rear wheels' spin
|r omega_i - (v - y_i w)| folded into spin_max; the bicycle angle
phi = clip(atan(P w_ahead / v_ahead), +-phi_max) with w_ahead = w + sigma2 h,
v_ahead = v + sigma1 h, held (and counted) while |v_ahead| < hold, its demand ratio folded
into ratio_max and counted beyond 1; the front wheels' Ackermann angles
atan2(P k, 1 - y k), k = tan(phi) / P, written to their servos; the drive force
F = m_eff sigma1 + I_R k_measured sigma2 from the measured hinge angles, clipped to
+-max_drive_force (counted), r F / 2 written to each rear motor. `params` (m, PARAMS) holds
the per-car terms in the columns below; `counts` (m, 3) the clipped-angle, held-angle and
clipped-traction counters. MuJoCo's arrays come in as plain arrays: no mujoco import here.
"""

from __future__ import annotations

import numpy as np
from numba import njit, types

from .jit import JIT

WHEELBASE, PHI_MAX, M_EFF, I_R, LOOKAHEAD, TRACK, MAX_FORCE, RADIUS, HOLD = range(9)
PARAMS = 9
STEER_CLIPPED, STEER_HELD, TRACTION_CLIPPED = 0, 1, 2


def ackermann_params(mapping: object, hold_speed: float) -> np.ndarray:
    """(m, PARAMS) the per-car terms of an actuation.AckermannMapping."""
    params = np.empty((len(mapping.wheelbase), PARAMS))
    for column, value in ((WHEELBASE, mapping.wheelbase), (PHI_MAX, mapping.phi_max),
                          (M_EFF, mapping.m_eff), (I_R, mapping.I_R),
                          (LOOKAHEAD, mapping.lookahead), (TRACK, mapping.track),
                          (MAX_FORCE, mapping.max_drive_force), (RADIUS, mapping.radius),
                          (HOLD, hold_speed)):
        params[:, column] = value
    return params


@njit(**JIT)
def ackermann_apply(params, front_y, rear_y, servo, hinge_qpos, motor, roll_dof, car_state,
                    sigma, qpos, qvel, ctrl, angle, ratio_max, spin_max, counts) -> None:
    """One control period of the ackermann mapping (module docstring), in place."""
    for k in range(car_state.shape[0]):
        P, v, w = params[k, WHEELBASE], car_state[k, 3], car_state[k, 4]
        spin = -np.inf
        for j in range(2):
            ground = v - rear_y[k, j] * w
            spin = np.maximum(spin, abs(params[k, RADIUS] * qvel[roll_dof[k, j]] - ground))
        spin_max[k] = np.maximum(spin_max[k], spin)
        h = params[k, LOOKAHEAD]
        v_ahead = v + sigma[k, 0] * h
        w_ahead = w + sigma[k, 1] * h
        phi_max = params[k, PHI_MAX]
        if abs(v_ahead) >= params[k, HOLD]:
            demand = np.arctan(P * w_ahead / v_ahead)
            ratio = abs(demand) / phi_max
            if ratio > 1:
                counts[k, STEER_CLIPPED] += 1
            angle[k] = np.minimum(np.maximum(demand, -phi_max), phi_max)
        else:
            ratio = 0.0
            counts[k, STEER_HELD] += 1
        ratio_max[k] = np.maximum(ratio_max[k], ratio)
        curvature = np.tan(angle[k]) / P
        half_track = params[k, TRACK] / 2
        ctrl[servo[k, 0]] = np.arctan2(P * curvature, 1.0 - half_track * curvature)
        ctrl[servo[k, 1]] = np.arctan2(P * curvature, 1.0 - (-half_track) * curvature)
        measured = 0.0
        for j in range(2):
            tan = np.tan(qpos[hinge_qpos[k, j]])
            measured += tan / (P + front_y[k, j] * tan)
        measured /= 2
        force = params[k, M_EFF] * sigma[k, 0] + params[k, I_R] * measured * sigma[k, 1]
        limit = params[k, MAX_FORCE]
        if abs(force) > limit:
            counts[k, TRACTION_CLIPPED] += 1
        force = np.minimum(np.maximum(force, -limit), limit)
        torque = params[k, RADIUS] * force / 2
        ctrl[motor[k, 0]] = torque
        ctrl[motor[k, 1]] = torque


_IN2 = types.Array(types.float64, 2, "A", readonly=True)
_F1, _F2 = types.float64[::1], types.float64[:, ::1]
_I2 = types.int64[:, ::1]
ENTRY_POINTS = (
    (ackermann_apply, (_F2, _F2, _F2, _I2, _I2, _I2, _I2, _IN2, _IN2, _F1, _F1, _F1, _F1, _F1,
                       _F1, _I2)),
)
