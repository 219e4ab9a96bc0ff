"""The MuJoCo backend's per-step readout and contact test, compiled (glue.read_cars,
glue.any_collision).

    readout = CompiledReadout(car_readout, half_length, max_slip, max_residual, accel)
    measured = readout.read(data, previous, sigma, dt)   # (car_state, slip), None: not finite
    period = CompiledPeriod(readout, layout, collides, substeps, mocap_pos, rows, boid_z,
                            data.qpos, data.qvel)
    steps, collided, measured = period.run(boid_pos, previous, sigma, dt)
    contacts = ContactLog(scene, any_collision)          # mujoco_backend's, with this test

`read` is, in one call, what the reference does in several: the qpos finiteness check,
CarReadout.read (yaw unwrapped into the reference readout's own `theta`), and the folding of
the state into MujocoPhysics' checks that the reference does in `observe` and `advance`
(max |slip|, max position-law residual, the acceleration tracker's sums). This module never
imports mujoco: `data` is used only through its qpos and qvel arrays. `CompiledPeriod` is
a period's physics steps (kernels/substeps.py) and this read in one call.
"""

from __future__ import annotations

import numpy as np

from .engine import compile_kernels
from .glue import any_collision, read_cars
from .substeps import COLLIDED, READ, steps_then_read

__all__ = ["CompiledPeriod", "CompiledReadout", "any_collision"]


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

    @property
    def accumulators(self) -> tuple:
        """(adr, geometry, theta, max_slip, max_residual, error_sq, command_sq): read_cars'
        arrays after the state and slip, in its order."""
        return (self._adr, self._geometry, self.theta, self._max_slip, self._max_residual,
                self._error_sq, self._command_sq)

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


class CompiledPeriod:
    """A MuJoCo period's physics steps and the readout after them, one compiled call
    (substeps.steps_then_read): the step arguments of substeps.step_until_collision (the
    layout, which geoms collide, the step count, MuJoCo's mocap_pos, the boids' rows of it,
    their height) and `readout`'s arrays, held for the run; qpos and qvel are MjData's views."""

    def __init__(self, readout: CompiledReadout, layout: np.ndarray, collides: np.ndarray,
                 substeps: int, mocap_pos: np.ndarray, mocap_rows: np.ndarray, boid_z: float,
                 qpos: np.ndarray, qvel: np.ndarray) -> None:
        self.readout = readout
        self._steps = (layout, collides, int(substeps), mocap_pos, mocap_rows)
        self._boid_z, self._qpos, self._qvel = float(boid_z), qpos, qvel

    @property
    def steps(self) -> tuple:
        """(layout, collides, substeps, mocap_pos, mocap rows): the steps' arguments."""
        return self._steps

    @property
    def memory(self) -> tuple:
        """(boid height, qpos, qvel): the boids' mocap height and MjData's views."""
        return self._boid_z, self._qpos, self._qvel

    def run(self, boid_pos: np.ndarray, previous: np.ndarray, sigma: np.ndarray, dt: float
            ) -> tuple[int, bool, tuple[np.ndarray, np.ndarray] | None]:
        """mocap_pos = boid_pos, then the steps until one has a collision and, when none had,
        `readout.read(data, previous, sigma, dt)`. Returns (steps taken, whether the last of
        them has a collision (nothing is read then), the measured (car_state, slip): new
        arrays; None when collided or when qpos is not finite)."""
        r = self.readout
        state, slip = np.empty((len(r.theta), 5)), np.empty(len(r.theta))
        layout, collides, substeps, mocap_pos, rows = self._steps
        taken, outcome = steps_then_read(layout, collides, substeps, mocap_pos, rows, boid_pos,
                                         self._boid_z, self._qpos, self._qvel, r._adr,
                                         r._geometry, r.theta, state, slip, r._max_slip,
                                         r._max_residual, previous, sigma, dt, r._error_sq,
                                         r._command_sq)
        if outcome == COLLIDED:
            return taken, True, None
        return taken, False, (state, slip) if outcome == READ else None
