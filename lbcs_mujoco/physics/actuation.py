"""From sigma to MuJoCo actuators: how the cars' accelerations become forces (`mapping`).

    actuation = make_actuation(scene, "inverse-dynamics", wheelbase)
    actuation.apply(data, car_state, sigma)     # writes data.ctrl for one control period
    actuation.describe()                        # the terms and counters, for the report

`plain` is the design card's F = m sigma1, Gamma = I_c sigma2 (m and I_c from the compiled
model). `inverse-dynamics` is the complete form of the car's equations of motion with the
drive force at the rear axle and the torque about the centre (docs/model.md):
F = m_eff sigma1 - c w^2, Gamma = I_eff sigma2 + c v w, c = m L/2 + mu_f P, which reduces to
F = m (sigma1 - (L/2) w^2), Gamma = (I_c + m L^2/4) sigma2 + (m L/2) v w when the wheels' spin
inertia is zero. Both drive the chassis' `drive` (site force along the heading at the rear
axle) and `steer` (site torque about the vertical through the centre) actuators; steered front
wheels (`physics.front_wheels: steered`) also get phi = atan(P w / v) on their servos.

`ackermann` (`AckermannMapping`) drives a car that has nothing on its chassis: torque motors on
the rear wheels and position servos on Ackermann-steered front wheels. Its yaw rate comes
from the steering angle, w = v tan(phi) / P, so sigma2 becomes an angle, not a torque:

    phi = clip(atan(P (w + sigma2 h) / (v + sigma1 h)), +-phi_max)   h = dt + kv/kp + dt/2
    F   = m_eff sigma1 + I_R k sigma2      k: the curvature of the measured hinge angles
    each rear wheel: r F / 2, |F| <= TRACTION_FRACTION mu N_rear

with the angle held while |v + sigma1 h| < HOLD_SPEED. F is the power balance of the kinematic
car, F v = d/dt (m_eff v^2 / 2 + I_R w^2 / 2) with w = k v (docs/model.md). Every clip (angle,
traction) is counted and reported, and so is the rear wheels' spin. The held angle and the
counters start afresh at a period that begins at `data.time` 0 (after `mj_resetData`).

`physics.barrier_guard` g > 0 wraps any mapping in `BarrierGuard`: sigma is held over a whole
control period, so a car riding the v_max barrier can cross it before the next evaluation;
the guard limits sigma so that the speed and yaw rate predicted at the end of the period,
v + sigma1 dt and w + sigma2 dt, stay within (1 - g) v_max and (1 - g) w_max.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any

import numpy as np

from ..lbcs.kinematics import steering_angle
from ._mujoco import mujoco
from .scene import SceneModel, ackermann_wheel_angles, mapping_terms

STEER_SERVO_LIMIT = 1.5  # rad, the steering hinges' range in models/car.xml
# m/s: below this predicted |v| the ackermann steering angle is held. 0.01 held it through the
# paper scenario's 250 s creep to the target: 0.062 from the steering-limited ideal run
# instead of 0.008.
HOLD_SPEED = 1e-3
TRACTION_FRACTION = 0.8  # of mu N_rear: the drive force the ackermann mapping asks of the tyres


class Actuation(ABC):
    """Writes one control period's actuator commands for every car."""

    name: str = ""

    @abstractmethod
    def apply(self, data: mujoco.MjData, car_state: np.ndarray, sigma: np.ndarray) -> None:
        """Set `data.ctrl` so that the cars (m, 5) accelerate as sigma (m, 2) asks."""

    def compiled_terms(self) -> tuple[np.ndarray, np.ndarray] | None:
        """The compiled chassis mapping's arrays (ChassisForceMapping); None otherwise."""
        return None

    def describe(self) -> dict[str, Any]:
        return {"mapping": self.name}


class ChassisForceMapping(Actuation):
    """sigma -> (drive force, steer torque) per car: `plain` or `inverse-dynamics`."""

    def __init__(self, scene: SceneModel, mapping: str, wheelbase: np.ndarray,
                 engine: str = "numpy") -> None:
        terms = mapping_terms(scene)  # holds car_mass_properties' m and I_c too
        self.name = mapping
        self.mass, self.inertia = terms.mass, terms.inertia_centre
        if mapping == "plain":
            self.effective_mass, self.effective_inertia = self.mass, self.inertia
            self.coriolis = np.zeros_like(self.mass)
        elif mapping == "inverse-dynamics":
            self.effective_mass, self.effective_inertia = terms.m_eff, terms.I_eff
            self.coriolis = terms.coriolis
        else:
            raise ValueError(f"unknown mapping {mapping!r}")
        self.drive_actuator = scene.drive_actuator
        self.steer_actuator = scene.steer_actuator
        self.steered = scene.front_wheels == "steered"
        self.steer_servo = scene.steer_servo
        self.wheelbase = wheelbase
        # Under controller.engine: compiled, `apply` of caster-wheeled cars is one compiled
        # call (kernels.chassis) of the same arithmetic; `forces` is the readable reference.
        self._kernel = None
        if engine == "compiled" and not self.steered:
            from ..kernels import chassis_apply, compile_kernels

            compile_kernels("core")
            self._kernel = chassis_apply
            self._terms = tuple(np.ascontiguousarray(a, dtype=np.float64) for a in (
                self.effective_mass, self.effective_inertia, self.coriolis))
            self._actuators = tuple(np.ascontiguousarray(a, dtype=np.int64) for a in (
                self.drive_actuator, self.steer_actuator))

    def compiled_terms(self) -> tuple[np.ndarray, np.ndarray] | None:
        """(effective mass, effective inertia, coriolis) as rows (3, m) and (drive, steer
        actuators) as rows (2, m), chassis_apply's arrays; None unless it is compiled."""
        if self._kernel is None:
            return None
        return np.ascontiguousarray(np.stack(self._terms)), \
            np.ascontiguousarray(np.stack(self._actuators))

    def forces(self, car_state: np.ndarray, sigma: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(drive force (m,), steer torque (m,)) for cars (m, 5) and sigma (m, 2)."""
        v, w = car_state[:, 3], car_state[:, 4]
        force = self.effective_mass * sigma[:, 0] - self.coriolis * w * w
        torque = self.effective_inertia * sigma[:, 1] + self.coriolis * v * w
        return force, torque

    def apply(self, data: mujoco.MjData, car_state: np.ndarray, sigma: np.ndarray) -> None:
        if self._kernel is not None:
            self._kernel(*self._terms, *self._actuators, car_state, sigma, data.ctrl)
            return
        force, torque = self.forces(car_state, sigma)
        data.ctrl[self.drive_actuator] = force
        data.ctrl[self.steer_actuator] = torque
        if self.steered:
            angle = np.clip(steering_angle(car_state, self.wheelbase), -STEER_SERVO_LIMIT,
                            STEER_SERVO_LIMIT)
            data.ctrl[self.steer_servo[:, 0]] = angle
            data.ctrl[self.steer_servo[:, 1]] = angle

    def describe(self) -> dict[str, Any]:
        return {"mapping": self.name, "mass": self.mass.tolist(),
                "inertia_centre": self.inertia.tolist(),
                "effective_mass": self.effective_mass.tolist(),
                "effective_inertia": self.effective_inertia.tolist(),
                "coriolis": self.coriolis.tolist()}


class AckermannMapping(Actuation):
    """sigma -> (rear wheel torques, front wheel angles) per car (module docstring).

    Terms from the compiled model (`mapping_terms`): m_eff, I_R (the yaw inertia about the
    rear axle with the rear wheels' rolling terms; adding the front wheels' too, `I_eff`,
    tracked crossing's steering-limited run to 0.038 instead of 0.031), the rear wheels'
    rolling radius r and lateral offsets, the track of the front wheels, the servo lag kv / kp,
    and the static rear load N_rear = m g (P - a) / P (a: rear axle to the centre of mass).
    mu is the tyre-ground friction MuJoCo uses (the larger of the two geoms').
    """

    name = "ackermann"

    def __init__(self, scene: SceneModel, wheelbase: np.ndarray, engine: str = "numpy") -> None:
        if scene.drive != "wheels":
            raise ValueError("the ackermann mapping needs the wheel-driven car "
                             "(build_scene of a scenario with mapping: ackermann)")
        model, scenario = scene.model, scene.scenario
        terms = mapping_terms(scene)
        self.wheelbase = np.asarray(wheelbase, dtype=float)
        self.phi_max = scenario.cars.phi_max
        self.m_eff, self.I_R = terms.m_eff, terms.I_R
        self.steer_servo = scene.steer_servo
        self.steer_qpos = scene.steer_joint_qpos_adr
        self.wheel_motor = scene.wheel_motor
        self.roll_dof = scene.rear_roll_dof_adr
        front = model.geom_bodyid[scene.wheel_geoms[:, 2:4]]
        rear = model.geom_bodyid[scene.wheel_geoms[:, 0:2]]
        self.front_y = model.body_pos[front][:, :, 1]  # (m, 2) left, right in the car frame
        self.rear_y = model.body_pos[rear][:, :, 1]
        self.track = self.front_y[:, 0] - self.front_y[:, 1]
        self.radius = model.geom_size[scene.wheel_geoms[:, 0], 2]  # ellipsoid: rolling radius
        kp = -model.actuator_biasprm[self.steer_servo[:, 0], 1]
        kv = -model.actuator_biasprm[self.steer_servo[:, 0], 2]
        self.servo_lag = kv / kp
        self.lookahead = scenario.dt + self.servo_lag + scenario.dt / 2
        ground = model.geom_friction[scene.ground_geom, 0]
        mu = np.maximum(model.geom_friction[scene.wheel_geoms[:, 0], 0], ground)
        gravity = float(np.linalg.norm(model.opt.gravity))
        a = terms.rear_to_centre
        rear_load = terms.mass * gravity * (self.wheelbase - a) / self.wheelbase
        motor_force = 2 * model.actuator_ctrlrange[self.wheel_motor[:, 0], 1] / self.radius
        self.max_drive_force = np.minimum(TRACTION_FRACTION * mu * rear_load, motor_force)
        # Under controller.engine: compiled, `apply` is one compiled call (kernels.ackermann)
        # of the same steps; the methods below are the readable reference.
        self._kernel = None
        if engine == "compiled":
            from ..kernels import ackermann_apply, ackermann_params, compile_kernels

            compile_kernels("ackermann")
            self._kernel = ackermann_apply
            self._params = ackermann_params(self, HOLD_SPEED)
            self._index = tuple(np.array(a, dtype=np.int64) for a in (
                self.steer_servo, self.steer_qpos, self.wheel_motor, self.roll_dof))
            self._geometry = (np.array(self.front_y, dtype=float),
                              np.array(self.rear_y, dtype=float))
        self._start(scene.car_count)

    def _start(self, m: int) -> None:
        """The held angle and the counters of a fresh run."""
        self.angle = np.zeros(m)  # the bicycle angle phi last commanded (held near standstill)
        self.steps = 0
        # Clipped angle, held angle, clipped traction: one array (the compiled call's).
        self._counts = np.zeros((m, 3), dtype=np.int64)
        self.steer_clipped, self.steer_held, self.traction_clipped = self._counts.T
        self.max_steer_demand_ratio = np.zeros(m)
        self.max_wheel_spin = np.zeros(m)

    def steering(self, car_state: np.ndarray, sigma: np.ndarray) -> np.ndarray:
        """(m,) bicycle angle phi = atan(P (w + sigma2 h) / (v + sigma1 h)), clipped to
        +-phi_max, the last angle where |v + sigma1 h| < HOLD_SPEED; updates the counters."""
        h = self.lookahead
        v_ahead = car_state[:, 3] + sigma[:, 0] * h
        w_ahead = car_state[:, 4] + sigma[:, 1] * h
        moving = np.abs(v_ahead) >= HOLD_SPEED
        demand = np.arctan(self.wheelbase * w_ahead / np.where(moving, v_ahead, 1.0))
        ratio = np.where(moving, np.abs(demand) / self.phi_max, 0.0)
        np.maximum(self.max_steer_demand_ratio, ratio, out=self.max_steer_demand_ratio)
        self.steer_clipped += ratio > 1
        self.steer_held += ~moving
        self.angle[:] = np.where(moving, np.clip(demand, -self.phi_max, self.phi_max),
                                 self.angle)
        return self.angle

    def drive_force(self, sigma: np.ndarray, hinge_angles: np.ndarray) -> np.ndarray:
        """(m,) F = m_eff sigma1 + I_R k sigma2 with k the mean curvature of the measured left
        and right hinge angles a_i (k_i = tan a_i / (P + y_i tan a_i), the inverse of
        `ackermann_wheel_angles`), clipped to +-max_drive_force; updates the counter."""
        tan = np.tan(hinge_angles)
        curvature = np.mean(tan / (self.wheelbase[:, None] + self.front_y * tan), axis=1)
        force = self.m_eff * sigma[:, 0] + self.I_R * curvature * sigma[:, 1]
        clipped = np.abs(force) > self.max_drive_force
        self.traction_clipped += clipped
        return np.clip(force, -self.max_drive_force, self.max_drive_force)

    def apply(self, data: mujoco.MjData, car_state: np.ndarray, sigma: np.ndarray) -> None:
        if data.time == 0.0:
            self._start(len(car_state))
        self.steps += 1
        if self._kernel is not None:
            self._kernel(self._params, *self._geometry, *self._index, car_state, sigma,
                         data.qpos, data.qvel, data.ctrl, self.angle,
                         self.max_steer_demand_ratio, self.max_wheel_spin, self._counts)
            return
        self._measure_spin(data, car_state)
        phi = self.steering(car_state, sigma)
        wheels = ackermann_wheel_angles(np.tan(phi) / self.wheelbase, self.wheelbase,
                                        self.track)
        data.ctrl[self.steer_servo] = wheels
        force = self.drive_force(sigma, data.qpos[self.steer_qpos])
        torque = self.radius * force / 2
        data.ctrl[self.wheel_motor[:, 0]] = torque
        data.ctrl[self.wheel_motor[:, 1]] = torque

    def _measure_spin(self, data: mujoco.MjData, car_state: np.ndarray) -> None:
        """Rear wheel spin r omega_i - (v - y_i w): tyre surface speed against the ground
        speed of the wheel centre along the heading (0 for a rolling wheel)."""
        omega = data.qvel[self.roll_dof]
        ground = car_state[:, 3:4] - self.rear_y * car_state[:, 4:5]
        spin = np.abs(self.radius[:, None] * omega - ground).max(axis=1)
        np.maximum(self.max_wheel_spin, spin, out=self.max_wheel_spin)

    def describe(self) -> dict[str, Any]:
        steps = max(self.steps, 1)
        return {"mapping": self.name, "effective_mass": self.m_eff.tolist(),
                "yaw_inertia_rear_axle": self.I_R.tolist(),
                "lookahead": self.lookahead.tolist(), "servo_lag": self.servo_lag.tolist(),
                "max_drive_force": self.max_drive_force.tolist(),
                "steer_clipped_fraction": (self.steer_clipped / steps).tolist(),
                "steer_held_fraction": (self.steer_held / steps).tolist(),
                "traction_clipped_fraction": (self.traction_clipped / steps).tolist(),
                "traction_clipped_steps": self.traction_clipped.tolist(),
                "max_steer_demand_ratio": self.max_steer_demand_ratio.tolist(),
                "max_wheel_spin": self.max_wheel_spin.tolist()}


class BarrierGuard(Actuation):
    """Another actuation under `physics.barrier_guard` g (module docstring): sigma1 limited to
    [(-c_v - v) / dt, (c_v - v) / dt] and sigma2 to [(-c_w - w) / dt, (c_w - w) / dt] with
    c_v = (1 - g) v_max, c_w = (1 - g) w_max, so v + sigma1 dt and w + sigma2 dt stay inside
    the caps; a car already past a cap is braked back to it. Counts the limited periods."""

    def __init__(self, inner: Actuation, guard: float, v_max: np.ndarray, w_max: np.ndarray,
                 dt: float) -> None:
        self.inner, self.guard, self.dt = inner, guard, dt
        self.name = inner.name
        self.cap = np.stack([(1 - guard) * v_max, (1 - guard) * w_max], axis=1)  # (m, 2)
        self.steps = 0
        self.limited = np.zeros(self.cap.shape, dtype=int)

    def limit(self, car_state: np.ndarray, sigma: np.ndarray) -> np.ndarray:
        """(m, 2) sigma within the caps at the end of the period (counted where it changed)."""
        now = car_state[:, 3:5]
        guarded = np.clip(sigma, (-self.cap - now) / self.dt, (self.cap - now) / self.dt)
        self.limited += guarded != sigma
        return guarded

    def apply(self, data: mujoco.MjData, car_state: np.ndarray, sigma: np.ndarray) -> None:
        if data.time == 0.0:  # a fresh run (after mj_resetData): fresh counters
            self.steps = 0
            self.limited[:] = 0
        self.steps += 1
        self.inner.apply(data, car_state, self.limit(car_state, sigma))

    def describe(self) -> dict[str, Any]:
        steps = max(self.steps, 1)
        return {**self.inner.describe(), "barrier_guard": self.guard,
                "guard_limited_fraction": (self.limited / steps).tolist()}


def make_actuation(scene: SceneModel, mapping: str, wheelbase: np.ndarray,
                   engine: str = "numpy") -> Actuation:
    """The actuation named by the scenario's `mapping` for the cars of `scene`, inside a
    `BarrierGuard` when the scene's scenario sets `physics.barrier_guard`; under the
    "compiled" engine the ackermann mapping, and the chassis mappings of caster-wheeled
    cars, are one compiled call per period."""
    if mapping in ("plain", "inverse-dynamics"):
        actuation: Actuation = ChassisForceMapping(scene, mapping, wheelbase, engine)
    elif mapping == "ackermann":
        actuation = AckermannMapping(scene, wheelbase, engine)
    else:
        raise ValueError(f"unknown mapping {mapping!r}")
    scenario = scene.scenario
    if scenario.physics.barrier_guard > 0:
        actuation = BarrierGuard(actuation, scenario.physics.barrier_guard,
                                 scenario.cars.v_max, scenario.cars.w_max, scenario.dt)
    return actuation
