"""The MuJoCo backend's per-step readout and contact test, compiled (glue.read_cars,
glue.any_collision).

    readout = CompiledReadout(car_readout, half_length, max_slip, max_residual, accel)
    measured = readout.read(data, previous, sigma, dt)   # (car_state, slip), None: not finite
    contacts = ContactLog(scene, any_collision)          # mujoco_backend's, with this test

`read` is, in one call, what the reference does in several: the qpos finiteness check,
CarReadout.read (yaw unwrapped into the reference readout's own `theta`), and the folding of
the state into MujocoPhysics' checks that the reference does in `observe` and `advance`
(max |slip|, max position-law residual, the acceleration tracker's sums). This module never
imports mujoco: `data` is used only through its qpos and qvel arrays.
"""

from __future__ import annotations

import numpy as np

from .engine import compile_kernels
from .glue import any_collision, read_cars

__all__ = ["CompiledReadout", "any_collision"]


class CompiledReadout:
    """One compiled call per control step for the readout and its checks (module docstring).

    `car_readout` is the reference's mujoco_backend.CarReadout (its addresses, rear axle
    offsets and unwrapped theta, which this one updates); the accumulators are MujocoPhysics'
    arrays (max_slip, max_residual (m,)) and its _AccelerationTracker (error_sq, command_sq
    (m, 2)), updated in place."""

    def __init__(self, car_readout: object, half_length: np.ndarray, max_slip: np.ndarray,
                 max_residual: np.ndarray, accel: object) -> None:
        compile_kernels("core")
        self.theta = car_readout.theta
        self._adr = np.ascontiguousarray(
            np.stack([car_readout.qpos_adr, car_readout.dof_adr], axis=1), dtype=np.int64)
        self._geometry = np.ascontiguousarray(
            np.stack([car_readout.rear_offset, half_length], axis=1), dtype=np.float64)
        self._max_slip, self._max_residual = max_slip, max_residual
        self._error_sq, self._command_sq = accel.error_sq, accel.command_sq
        self._none = np.zeros((len(self.theta), 5))

    def read(self, data: object, previous: np.ndarray | None, sigma: np.ndarray | None,
             dt: float) -> tuple[np.ndarray, np.ndarray] | None:
        """(car_state (m, 5), rear-axle lateral slip (m,)), both new arrays, with max |slip|
        and the residual folded in and, when `previous` (the state a period ago) and `sigma`
        are given, the acceleration tracker's sums; None when qpos is not finite (nothing is
        read or folded then)."""
        m = len(self.theta)
        state, slip = np.empty((m, 5)), np.empty(m)
        track = previous is not None
        ok = read_cars(data.qpos, data.qvel, self._adr, self._geometry, self.theta, state, slip,
                       self._max_slip, self._max_residual,
                       previous if track else self._none, sigma if track else self._none,
                       float(dt), track, self._error_sq, self._command_sq)
        return (state, slip) if ok else None
