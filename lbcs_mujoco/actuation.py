"""From sigma to MuJoCo actuators: how the cars' accelerations become forces (`mapping`).

    actuation = make_actuation(scene, "inverse-dynamics")
    actuation.apply(data, car_state, sigma)     # writes data.ctrl for one control period
    actuation.describe()                        # the terms, for the report

`plain` is the design card's F = m sigma1, Gamma = I_c sigma2 (m and I_c from the compiled
model). `inverse-dynamics` is the complete form of the car's equations of motion with the
drive force at the rear axle and the torque about the centre (docs/model.md):
F = m_eff sigma1 - c w^2, Gamma = I_eff sigma2 + c v w, c = m L/2 + mu_f P, which reduces to
F = m (sigma1 - (L/2) w^2), Gamma = (I_c + m L^2/4) sigma2 + (m L/2) v w when the wheels' spin
inertia is zero. Both drive the chassis' `drive` (site force along the heading at the rear
axle) and `steer` (site torque about the vertical through the centre) actuators; steered front
wheels (`physics.front_wheels: steered`) also get phi = atan(P w / v) on their servos.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any

import mujoco
import numpy as np

from .model import SceneModel, mapping_terms
from .monitor import steering_angle

STEER_SERVO_LIMIT = 1.5  # rad, the steering hinges' range in models/car.xml


class Actuation(ABC):
    """Writes one control period's actuator commands for every car."""

    name: str = ""

    @abstractmethod
    def apply(self, data: mujoco.MjData, car_state: np.ndarray, sigma: np.ndarray) -> None:
        """Set `data.ctrl` so that the cars (m, 5) accelerate as sigma (m, 2) asks."""

    def describe(self) -> dict[str, Any]:
        return {"mapping": self.name}


class ChassisForceMapping(Actuation):
    """sigma -> (drive force, steer torque) per car: `plain` or `inverse-dynamics`."""

    def __init__(self, scene: SceneModel, mapping: str, wheelbase: np.ndarray) -> None:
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

    def forces(self, car_state: np.ndarray, sigma: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(drive force (m,), steer torque (m,)) for cars (m, 5) and sigma (m, 2)."""
        v, w = car_state[:, 3], car_state[:, 4]
        force = self.effective_mass * sigma[:, 0] - self.coriolis * w * w
        torque = self.effective_inertia * sigma[:, 1] + self.coriolis * v * w
        return force, torque

    def apply(self, data: mujoco.MjData, car_state: np.ndarray, sigma: np.ndarray) -> None:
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


def make_actuation(scene: SceneModel, mapping: str, wheelbase: np.ndarray) -> Actuation:
    """The actuation named by the scenario's `mapping` for the cars of `scene`."""
    if mapping in ("plain", "inverse-dynamics"):
        return ChassisForceMapping(scene, mapping, wheelbase)
    raise ValueError(f"unknown mapping {mapping!r}")
