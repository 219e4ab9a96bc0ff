"""The chassis-force mappings' control period, compiled: the twin of
`actuation.ChassisForceMapping.apply` for cars with caster front wheels (docs/model.md,
"The mappings").

    chassis_apply(effective_mass, effective_inertia, coriolis, drive, steer, car_state, sigma,
                  ctrl)

Per car k, in the reference's order of operations: F_k = m_eff,k sigma1_k - (c_k w_k) w_k
into ctrl[drive[k]], Gamma_k = I_eff,k sigma2_k + (c_k v_k) w_k into ctrl[steer[k]]
(`plain` has m_eff = m, I_eff = I_c, c = 0). MuJoCo's ctrl comes in as a plain array: no
mujoco import here.
"""

from __future__ import annotations

from numba import njit, types

from .jit import JIT


@njit(**JIT)
def chassis_apply(effective_mass, effective_inertia, coriolis, drive, steer, car_state, sigma,
                  ctrl) -> None:
    """One period's drive forces and steer torques, in place (module docstring)."""
    for k in range(car_state.shape[0]):
        v, w = car_state[k, 3], car_state[k, 4]
        ctrl[drive[k]] = effective_mass[k] * sigma[k, 0] - coriolis[k] * w * w
        ctrl[steer[k]] = effective_inertia[k] * sigma[k, 1] + coriolis[k] * v * w


_IN1 = types.Array(types.float64, 1, "A", readonly=True)
_IN2 = types.Array(types.float64, 2, "A", readonly=True)
_INDEX = types.Array(types.int64, 1, "C", readonly=True)
ENTRY_POINTS = (
    (chassis_apply, (_IN1, _IN1, _IN1, _INDEX, _INDEX, _IN2, _IN2, types.float64[::1])),
)
