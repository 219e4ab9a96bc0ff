"""The MuJoCo backend: the shared controller drives real cars; boids are mocap spheres.

    result = run_mujoco(scenario)           # a RunResult; result.physics holds the MuJoCo checks
    result.physics["collisions"]            # [{"time", "body1", "body2", "depth"}, ...]
    result.physics["tracking"]              # MuJoCo vs the ideal ODE under the same controller

Each control period `dt` (lbcs-math.md, "From sigma to MuJoCo"; mujoco-notes.md):
1. read every car's state from MuJoCo: centre position, yaw (unwrapped continuously), v = the
   rear-axle velocity along the heading, w = the yaw rate;
2. evaluate the controller there; a state outside the domain of L (the physics carried a car
   past a barrier) or a non-finite sigma stops the run, naming the term: nothing non-finite is
   ever written to an actuator;
3. map sigma to the actuators: `plain` F = m s1, Gamma = I_c s2 (m, I_c from the compiled
   model), or `inverse-dynamics` in its complete form (mujoco-notes.md, "The mapping"):
   F = m_eff s1 - c w^2, Gamma = I_eff s2 + c v w with c = m L/2 + mu_f P, which reduces to
   lbcs-math.md's F = m (s1 - (L/2) w^2), Gamma = (I_c + m L^2/4) s2 + (m L/2) v w when the
   wheels' spin inertia is zero; steered front wheels get phi = atan(P w / v);
4. move the boids by RK4 over the period with the cars held (`BoidStepper`, the same law as
   the ode backend) and write `mocap_pos`;
5. step the physics `dt / timestep` times, recording every contact between two of {chassis of
   different cars, chassis and boids, chassis and walls} (wheel-ground contacts are not
   collisions; the bitmasks of `model.CONTYPE` admit no other pairs).
The ode reference of the same scenario runs too, so tracking errors are always reported.
"""

from __future__ import annotations

import math
import os
import time
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from multiprocessing import get_context

import mujoco
import numpy as np

from .controller import Controller, Evaluation
from .errors import DivergenceError
from .integrate import BoidStepper
from .model import ROLE_GROUND, SceneModel, build_scene, mapping_terms
from .monitor import Monitor, steering_angle
from .ode import Progress, StopCheck, initial_state, run_ode
from .run_result import RunResult
from .scenario import Scenario
from .trajectory import Recorder

STEER_SERVO_LIMIT = 1.5  # rad, the steering hinges' range in models/car.xml


class CarReadout:
    """Reads (m, 5) car states x y theta v w from MuJoCo, unwrapping theta continuously."""

    def __init__(self, scene: SceneModel, start_theta: np.ndarray) -> None:
        self.qpos_adr = np.asarray(scene.qpos_adr)
        self.dof_adr = np.asarray(scene.dof_adr)
        self.rear_offset = np.asarray(mapping_terms(scene).rear_to_centre)  # centre - rear axle
        self.theta = np.asarray(start_theta, dtype=float).copy()
        self._pos_index = self.qpos_adr[:, None] + np.arange(7)[None, :]
        self._vel_index = self.dof_adr[:, None] + np.arange(6)[None, :]

    def read(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        """(car_state (m, 5), lateral slip speed of the rear axle (m,))."""
        qpos = data.qpos[self._pos_index]
        qvel = data.qvel[self._vel_index]
        qw, qx, qy, qz = qpos[:, 3], qpos[:, 4], qpos[:, 5], qpos[:, 6]
        yaw = np.arctan2(2 * (qw * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))
        self.theta += _wrap(yaw - self.theta)
        # Angular velocity is in the body frame; its world z component is the yaw rate.
        rot_z = np.stack([2 * (qx * qz - qw * qy), 2 * (qy * qz + qw * qx),
                          1 - 2 * (qx * qx + qy * qy)], axis=1)
        w = np.einsum("kc,kc->k", rot_z, qvel[:, 3:6])
        heading = np.stack([np.cos(self.theta), np.sin(self.theta)], axis=1)
        normal = np.stack([-heading[:, 1], heading[:, 0]], axis=1)
        # Rear axle velocity: centre velocity + w z x (rear - centre), rear - centre = -a heading.
        rear_vel = qvel[:, 0:2] - (self.rear_offset * w)[:, None] * normal
        v = np.einsum("kc,kc->k", rear_vel, heading)
        slip = np.einsum("kc,kc->k", rear_vel, normal)
        state = np.column_stack([qpos[:, 0], qpos[:, 1], self.theta, v, w])
        return state, slip

    def centre_velocity(self, data: mujoco.MjData) -> np.ndarray:
        return data.qvel[self._vel_index][:, 0:2]


class ForceMapping:
    """sigma -> (drive force, steer torque) per car (module docstring, step 3)."""

    def __init__(self, scene: SceneModel, mapping: str) -> None:
        terms = mapping_terms(scene)  # holds car_mass_properties' m and I_c too
        self.mapping = mapping
        self.mass, self.inertia = terms.mass, terms.inertia_centre
        if mapping == "plain":
            self.effective_mass, self.effective_inertia = self.mass, self.inertia
            self.coriolis = np.zeros_like(self.mass)
        elif mapping == "inverse-dynamics":
            self.effective_mass, self.effective_inertia = terms.m_eff, terms.I_eff
            self.coriolis = terms.coriolis
        else:
            raise ValueError(f"unknown mapping {mapping!r}")

    def forces(self, car_state: np.ndarray, sigma: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        v, w = car_state[:, 3], car_state[:, 4]
        force = self.effective_mass * sigma[:, 0] - self.coriolis * w * w
        torque = self.effective_inertia * sigma[:, 1] + self.coriolis * v * w
        return force, torque

    def describe(self) -> dict:
        return {"mapping": self.mapping, "mass": self.mass.tolist(),
                "inertia_centre": self.inertia.tolist(),
                "effective_mass": self.effective_mass.tolist(),
                "effective_inertia": self.effective_inertia.tolist(),
                "coriolis": self.coriolis.tolist()}


class ContactLog:
    """Collisions from MuJoCo contacts: one entry per contact episode of a pair of bodies."""

    def __init__(self, scene: SceneModel) -> None:
        model = scene.model
        self.role = np.asarray(scene.geom_role)
        # Walls are geoms of the world body: name them by geom (wall_left, ...), cars and
        # boids by body (A/chassis, boid/bees/3).
        self.body_names = [model.geom(g).name if model.geom_bodyid[g] == 0
                           else model.body(model.geom_bodyid[g]).name for g in range(model.ngeom)]
        self.events: list[dict] = []
        self._open: dict[tuple[int, int], dict] = {}

    def update(self, t: float, data: mujoco.MjData) -> None:
        ncon = data.ncon
        touching: set[tuple[int, int]] = set()
        if ncon:
            geoms = data.contact.geom[:ncon]
            depth = -data.contact.dist[:ncon]
            keep = (self.role[geoms[:, 0]] != ROLE_GROUND) & (self.role[geoms[:, 1]] != ROLE_GROUND)
            for (g1, g2), d in zip(geoms[keep], depth[keep], strict=False):
                pair = (int(min(g1, g2)), int(max(g1, g2)))
                touching.add(pair)
                event = self._open.get(pair)
                if event is None:
                    event = {"time": t, "body1": self.body_names[pair[0]],
                             "body2": self.body_names[pair[1]], "depth": float(d),
                             "source": "contact"}
                    self._open[pair] = event
                    self.events.append(event)
                else:
                    event["depth"] = max(event["depth"], float(d))
        for pair in list(self._open):
            if pair not in touching:
                del self._open[pair]


def run_mujoco(scenario: Scenario, progress: Progress | None = None,
               should_stop: StopCheck | None = None, reference: RunResult | None = None,
               with_reference: bool = True) -> RunResult:
    """Run the scenario in MuJoCo; never raises on divergence or interrupt (see `stop`).

    `reference` is the ode run of the same scenario for the tracking error; when not given it
    is computed here, in a second process while MuJoCo runs when the run is long and a second
    core exists (`timing` counts the MuJoCo loop only); `with_reference=False` skips it (the
    report's tracking is then null)."""
    pending_reference = None if reference is not None or not with_reference else \
        _start_reference(scenario)
    started = time.perf_counter()
    scene = build_scene(scenario)
    model, data = scene.model, mujoco.MjData(scene.model)
    mujoco.mj_forward(model, data)
    controller = Controller(scenario)
    boid_stepper = BoidStepper(controller)
    mapping = ForceMapping(scene, scenario.mapping)
    readout = CarReadout(scene, scenario.cars.start[:, 2])
    contacts = ContactLog(scene)
    monitor, recorder = Monitor(scenario), Recorder(scenario)
    cars = scenario.cars
    dt, steps = scenario.dt, scenario.steps
    substeps = max(1, round(dt / scenario.physics.timestep))
    model.opt.timestep = dt / substeps
    _, boid_pos = initial_state(scenario)
    boid_z = scene.boid_z
    m = cars.count
    max_slip = np.zeros(m)
    max_residual = np.zeros(m)
    slip_series = np.full((recorder.capacity, m), np.nan)
    qpos_series = np.full((recorder.capacity, model.nq), np.nan)  # for rendering afterwards
    accel = _AccelerationTracker(m)
    steered = scene.front_wheels == "steered"
    stop, interrupted_by, step = None, None, 0

    def record(t: float, car_state: np.ndarray, boid_pos: np.ndarray, slip: np.ndarray,
               ev: Evaluation, steer: np.ndarray) -> None:
        slip_series[recorder.count] = slip
        qpos_series[recorder.count] = data.qpos
        monitor.sample(boid_pos)
        recorder.record(t, car_state, boid_pos, ev.L, ev.dLdt, ev.sigma, steer)

    car_state, slip = readout.read(data)
    while True:
        t = step * dt
        ev = controller.evaluate(car_state, boid_pos)
        sigma_ok = bool(np.all(np.isfinite(ev.sigma)))
        steer = steering_angle(car_state, cars.wheelbase)
        np.maximum(max_slip, np.abs(slip), out=max_slip)
        residual = _position_law_residual(readout.centre_velocity(data), car_state,
                                          cars.length / 2)
        np.maximum(max_residual, residual, out=max_residual)
        monitor.update(t, car_state, boid_pos, steer, ev)
        valid = ev.in_domain and sigma_ok
        if valid:
            monitor.lyapunov.update(t, ev.L, ev.dLdt)
        interrupted_by = should_stop() if should_stop and step < steps else None
        last = step == steps or not valid or bool(interrupted_by)
        if recorder.due(step) or last:
            record(t, car_state, boid_pos, slip, ev, steer)
        if not valid:
            term = controller.domain_violation(car_state, boid_pos) or "sigma is not finite"
            stop = {"time": t, "reason": f"physics left the controller's domain: {term}"}
            break
        if interrupted_by:
            stop = {"time": t, "reason": f"interrupted by {interrupted_by}"}
            break
        if step == steps:
            break
        force, torque = mapping.forces(car_state, ev.sigma)
        data.ctrl[scene.drive_actuator] = force
        data.ctrl[scene.steer_actuator] = torque
        if steered:
            angle = np.clip(steer, -STEER_SERVO_LIMIT, STEER_SERVO_LIMIT)
            data.ctrl[scene.steer_servo[:, 0]] = angle
            data.ctrl[scene.steer_servo[:, 1]] = angle
        try:
            boid_pos = boid_stepper.step(t, car_state, boid_pos, dt, ev.boid_vel)
        except DivergenceError as err:
            stop = {"time": err.t, "reason": err.term}
            if not recorder.due(step):
                record(t, car_state, boid_pos, slip, ev, steer)  # keep the last valid state
            break
        data.mocap_pos[scene.boid_mocap, 0:2] = boid_pos
        data.mocap_pos[scene.boid_mocap, 2] = boid_z
        for sub in range(substeps):
            mujoco.mj_step(model, data)
            contacts.update(t + (sub + 1) * dt / substeps, data)
        if not np.all(np.isfinite(data.qpos)):
            stop = {"time": t + dt, "reason": "MuJoCo state is not finite"}
            break
        previous = car_state
        car_state, slip = readout.read(data)
        accel.update(previous, car_state, ev.sigma, dt)
        step += 1
        if progress:
            progress(step)
    wall_s = time.perf_counter() - started
    trajectory = recorder.finish()
    if reference is None and with_reference:
        reference = _finish_reference(scenario, pending_reference, interrupted=bool(interrupted_by))
    ideal = _resample(reference.trajectory, trajectory.t) if reference is not None else None
    tracking = _tracking(trajectory, ideal, reference.complete) if ideal is not None else None
    physics = {
        "collisions": contacts.events,
        "max_lateral_slip": max_slip.tolist(),
        "tracking": tracking,
        "details": {
            **mapping.describe(),
            "front_wheels": scene.front_wheels,
            "timestep": float(model.opt.timestep),
            "substeps": substeps,
            "max_position_law_residual": max_residual.tolist(),
            "acceleration_tracking": accel.summary(),
            "boid_splits": boid_stepper.splits,
            "reference_complete": reference.complete if reference is not None else None,
        },
    }
    extra = {"slip": slip_series[:recorder.count], "qpos": qpos_series[:recorder.count]}
    if reference is not None:
        extra["ode_cars"] = ideal
    return RunResult(scenario=scenario, backend="mujoco", trajectory=trajectory,
                     monitor=monitor, final_car_state=car_state, steps=step, wall_s=wall_s,
                     stop=stop,
                     integration={"method": "mujoco", "boids": "rk4", "dt": dt,
                                  "boid_splits": boid_stepper.splits},
                     physics=physics, extra_arrays=extra)


PARALLEL_REFERENCE_STEPS = 20000  # below this a second process costs more than it saves


def _start_reference(scenario: Scenario) -> Future | None:
    """Start the ode reference in a second process (None: run it in this one afterwards)."""
    if scenario.steps < PARALLEL_REFERENCE_STEPS or (os.cpu_count() or 1) < 2:
        return None
    executor = ProcessPoolExecutor(max_workers=1, mp_context=get_context("spawn"))
    future = executor.submit(run_ode, scenario)
    executor.shutdown(wait=False)
    return future


def _finish_reference(scenario: Scenario, pending: Future | None,
                      interrupted: bool) -> RunResult | None:
    """The ode reference run; None if it could not be had (interrupted run, dead worker)."""
    if pending is None:
        return None if interrupted else run_ode(scenario)
    if interrupted:
        pending.cancel()
        return None
    try:
        return pending.result()
    except (BrokenProcessPool, OSError, KeyboardInterrupt):
        return None


class _AccelerationTracker:
    """Relative RMS error of the achieved v', w' against the commanded sigma1, sigma2."""

    def __init__(self, m: int) -> None:
        self.error_sq = np.zeros((m, 2))
        self.command_sq = np.zeros((m, 2))

    def update(self, before: np.ndarray, after: np.ndarray, sigma: np.ndarray,
               dt: float) -> None:
        achieved = (after[:, 3:5] - before[:, 3:5]) / dt
        self.error_sq += (achieved - sigma) ** 2
        self.command_sq += sigma ** 2

    def summary(self) -> dict:
        rel = np.sqrt(self.error_sq / np.maximum(self.command_sq, 1e-300))
        return {"v_relative_rms": rel[:, 0].tolist(), "w_relative_rms": rel[:, 1].tolist()}


def _position_law_residual(centre_vel: np.ndarray, car_state: np.ndarray,
                           half_length: np.ndarray) -> np.ndarray:
    """|p' - (v cos th - (L/2) w sin th, v sin th + (L/2) w cos th)| per car (eq. 1)."""
    th, v, w = car_state[:, 2], car_state[:, 3], car_state[:, 4]
    law = np.stack([v * np.cos(th) - half_length * w * np.sin(th),
                    v * np.sin(th) + half_length * w * np.cos(th)], axis=1)
    return np.linalg.norm(centre_vel - law, axis=1)


def _resample(reference, times: np.ndarray) -> np.ndarray:
    """Reference car states at `times` (same record period: matching samples; NaN past its end)."""
    out = np.full((len(times), *reference.cars.shape[1:]), np.nan)
    index = np.searchsorted(reference.t, times - 1e-9)
    valid = (index < len(reference.t))
    valid[valid] &= np.abs(reference.t[index[valid]] - times[valid]) < 1e-9
    out[valid] = reference.cars[index[valid]]
    return out


def _tracking(trajectory, ideal: np.ndarray, reference_complete: bool) -> dict:
    """Position error of MuJoCo's car centres against the ode run resampled at the same times
    (`ideal`, (T, m, 5), NaN where the reference has no sample), over common samples."""
    error = np.linalg.norm(trajectory.cars[:, :, :2] - ideal[:, :, :2], axis=2)  # (T, m)
    valid = np.all(np.isfinite(error), axis=1)
    if not np.any(valid):
        return {"max_position_error": None, "rms_position_error": None, "per_car": []}
    error = error[valid]
    return {
        "max_position_error": float(error.max()),
        "rms_position_error": float(math.sqrt(np.mean(error ** 2))),
        "per_car_max": error.max(axis=0).tolist(),
        "samples": int(valid.sum()),
        "reference_complete": reference_complete,
    }


def _wrap(angle: np.ndarray) -> np.ndarray:
    return (angle + np.pi) % (2 * np.pi) - np.pi
