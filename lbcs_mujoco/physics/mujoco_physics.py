"""The MuJoCo backend: the cars are MJCF bodies driven by actuators; boids are mocap spheres.

    physics = MujocoPhysics(scenario, controller, capacity, steppers)  # Simulation(.., "mujoco")
    car_state, boid_pos = physics.reset()
    car_state, boid_pos, _ = physics.advance(t, car_state, boid_pos, ev, sigma, False)
    physics.details(trajectory, reference)    # collisions, slip, tracking vs the ode reference

Each control period `dt` (docs/model.md, "The mappings" and "The boids on MuJoCo"):
1. read every car's state from MuJoCo: centre position, yaw (unwrapped continuously), v = the
   rear-axle velocity along the heading, w = the yaw rate;
2. the simulation evaluates the controller there; a state outside the domain of L (the
   physics carried a car past a barrier) or a non-finite sigma stops the run, naming the term:
   nothing non-finite is ever written to an actuator;
3. map sigma to the actuators through the scenario's `mapping` (`actuation.py`);
4. move the boids over the period with the cars held at their measured state
   (`steppers.boids`: the same law as the ode backend, error-controlled under dopri5) and
   write `mocap_pos`; with `physics.boid_coupling: substep` the boids move over each physics
   step instead, the cars' centres read from MuJoCo before it (docs/numerics.md);
5. step the physics `dt / timestep` times, recording every contact between two of {chassis of
   different cars, chassis and boids, chassis and walls} (wheel-ground contacts are not
   collisions; the bitmasks of `model.CONTYPE` admit no other pairs). With many boids, those
   out of every car's reach over the period are left out of collision detection first
   (`contact_gate.ContactGate`): they could not touch a car, so the contacts are unchanged.
The ode reference of the same scenario (a second Simulation) gives the tracking errors.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace

import numpy as np

from ..errors import DivergenceError
from ..lbcs.field import Controller, Evaluation
from ..record.run_result import RunResult
from ..record.trajectory import Trajectory
from ..scenario.spec import Scenario
from ._mujoco import mujoco
from .actuation import make_actuation
from .base import initial_state
from .contact_gate import MIN_BOIDS as GATE_MIN_BOIDS
from .contact_gate import ContactGate
from .faults import DelayLine, delay_slots
from .scene import ROLE_GROUND, SceneModel, build_scene, mapping_terms
from .steppers import Steppers, make_steppers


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


class ContactLog:
    """Collisions from MuJoCo contacts: one entry per contact episode of a pair of bodies."""

    def __init__(self, scene: SceneModel,
                 any_collision: Callable[[np.ndarray, np.ndarray], bool] | None = None) -> None:
        model = scene.model
        self._collides = np.asarray(scene.geom_role) != ROLE_GROUND  # (ngeom,) not the ground
        # The compiled engine's test of the common case (kernels.any_collision): whether any
        # contact.geom row joins two colliding geoms; None: the numpy test below only.
        self._any_collision = any_collision
        # Walls are geoms of the world body: name them by geom (wall_left, ...), cars and
        # boids by body (A/chassis, boid/bees/3).
        self.body_names = [model.geom(g).name if model.geom_bodyid[g] == 0
                           else model.body(model.geom_bodyid[g]).name for g in range(model.ngeom)]
        self.events: list[dict] = []
        self._open: dict[tuple[int, int], dict] = {}

    @property
    def collides(self) -> np.ndarray:
        """(ngeom,) bool: the geoms whose contacts are collisions (all but the ground)."""
        return self._collides

    @property
    def in_episode(self) -> bool:
        """Whether a pair is touching since the last update (an episode is open)."""
        return bool(self._open)

    def update(self, t: float, data: mujoco.MjData) -> None:
        """Fold the contacts after one physics step in (called every substep). Most steps
        hold only wheel-ground contacts: those return after one masked lookup."""
        ncon = data.ncon
        if ncon == 0 and not self._open:
            return
        if self._any_collision is not None \
                and not self._any_collision(data.contact.geom, self._collides):
            self._open.clear()
            return
        geoms = data.contact.geom[:ncon]
        collides = self._collides[geoms]
        keep = collides[:, 0] & collides[:, 1]
        if not keep.any():
            self._open.clear()
            return
        depth = -data.contact.dist[:ncon]
        touching: set[tuple[int, int]] = set()
        for (g1, g2), d in zip(geoms[keep], depth[keep], strict=True):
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


class MujocoPhysics:
    """The MuJoCo scene of one scenario, stepped one control period at a time (module
    docstring, steps 1-5); what `Simulation(scenario, "mujoco")` drives."""

    backend = "mujoco"
    tracks_reference = True

    def __init__(self, scenario: Scenario, controller: Controller, capacity: int,
                 steppers: Steppers | None = None, engine: str = "numpy") -> None:
        self.scenario = scenario
        # engine "compiled": the readout, its checks and the contact test run as compiled
        # calls (kernels.CompiledReadout, kernels.any_collision); "numpy": the code below.
        self.engine = engine
        faults = scenario.physics.faults
        if faults.friction is not None:  # a slippery (or grippier) floor: tyres and ground
            scenario = replace(scenario, physics=replace(scenario.physics,
                                                         friction=faults.friction))
        self.scene = build_scene(scenario)
        self.model = self.scene.model
        self.data = mujoco.MjData(self.model)
        self.controller = controller
        # the boids' integrator (numpy or compiled), the run's own when given
        self.steppers = steppers if steppers is not None else \
            make_steppers(controller, scenario, engine)
        self.boid_stepper = self.steppers.boids
        # The mapping's terms come from the nominal model; mass and inertia errors then make
        # the simulated cars differ from it.
        self.actuation = make_actuation(self.scene, scenario.mapping, scenario.cars.wheelbase,
                                        engine)
        _apply_model_errors(self.scene, faults.mass_error, faults.inertia_error)
        self.substeps = max(1, round(scenario.dt / scenario.physics.timestep))
        self.model.opt.timestep = scenario.dt / self.substeps
        # Fixed for the run, read every period.
        self._dt, self._h = scenario.dt, scenario.dt / self.substeps
        self._per_substep = scenario.physics.boid_coupling == "substep"
        self.delay_substeps = delay_slots(faults.actuation_delay, self.model.opt.timestep)
        self.capacity = capacity  # rows of the recorded series (the recorder's capacity)
        # The boids' rows of data.mocap_pos: a slice when consecutive (a cheaper write).
        mocap = np.asarray(self.scene.boid_mocap)
        first = int(mocap[0]) if len(mocap) else 0
        consecutive = np.array_equal(mocap, np.arange(first, first + len(mocap)))
        self._boid_rows = slice(first, first + len(mocap)) if consecutive else mocap
        self._boid_mocap = np.ascontiguousarray(mocap, dtype=np.int64)  # the compiled write's
        # Boids out of every car's reach leave the broad phase (contact_gate.py); the
        # contacts, and so the physics, stay those of the ungated model.
        self.gate = ContactGate(self.scene, engine=engine) \
            if self.scene.boid_count >= GATE_MIN_BOIDS else None

    @property
    def collisions(self) -> list[dict]:
        return self.contacts.events

    def reset(self) -> tuple[np.ndarray, np.ndarray]:
        """Back to the scenario's start; returns the measured (car_state, boid_pos)."""
        scenario, m = self.scenario, self.scenario.cars.count
        mujoco.mj_resetData(self.model, self.data)
        self.steppers.reset()
        _, boid_pos = initial_state(scenario)
        self._write_boids(boid_pos)
        if self.gate is not None:
            self.gate.reset()
        mujoco.mj_forward(self.model, self.data)
        self.readout = CarReadout(self.scene, scenario.cars.start[:, 2])
        self.accel = _AccelerationTracker(m)
        self.max_slip = np.zeros(m)
        self.max_residual = np.zeros(m)
        self.slip_series = np.full((self.capacity, m), np.nan)
        self.qpos_series = np.full((self.capacity, self.model.nq), np.nan)  # for rendering
        if self.engine == "compiled":
            from ..kernels import CompiledPeriod, CompiledReadout, any_collision

            self.contacts = ContactLog(self.scene, any_collision)
            # Folds slip and residual as it reads: `observe` has nothing left to do.
            self._compiled_readout = CompiledReadout(self.readout, scenario.cars.length / 2,
                                                     self.max_slip, self.max_residual,
                                                     self.accel)
            self.car_state, self.slip = self._compiled_readout.read(self.data, None, None, 0.0)
            # The physics steps of a period in one compiled call where it can (advance)
            from .mujoco_memory import step_layout

            self._step_layout = step_layout(self.model, self.data)
            # A period's steps and readout are one call (`advance`) with the layout checked,
            # no delay line and the boids moved once per period.
            one_call = self._step_layout is not None and not self._per_substep \
                and not self.delay_substeps
            self._period = CompiledPeriod(self._compiled_readout, self._step_layout,
                                          self.contacts.collides, self.substeps,
                                          self.data.mocap_pos, self._boid_mocap,
                                          self.scene.boid_z, self.data.qpos, self.data.qvel) \
                if one_call else None
        else:
            self.contacts = ContactLog(self.scene)
            self._compiled_readout = None
            self._step_layout = None
            self._period = None
            self.car_state, self.slip = self.readout.read(self.data)
        self.delay = DelayLine(self.delay_substeps, np.zeros(self.model.nu))
        return self.car_state, boid_pos

    def advance(self, t: float, car_state: np.ndarray, boid_pos: np.ndarray, ev: Evaluation,
                sigma: np.ndarray, continuous: bool
                ) -> tuple[np.ndarray, np.ndarray, None]:
        """Map sigma to the actuators, move the boids over the period with the cars held,
        step the physics; returns the measured state (the evaluation there is the caller's)."""
        data, dt, per_substep = self.data, self._dt, self._per_substep
        self.actuation.apply(data, car_state, sigma)
        # The boids' mocap write, the physics steps, each step's contact test and the readout
        # in one compiled call, until a step has a collision (the log folds that one in and
        # the period goes on below); from Python with a delay line or an open episode.
        compiled_steps = self._period is not None and not self.contacts.in_episode
        if not per_substep:
            boid_pos = self.boid_stepper.step(t, car_state, boid_pos, dt, ev.boid_vel)
            if not compiled_steps:
                self._write_boids(boid_pos)
            if self.gate is not None:
                self.gate.update(car_state, boid_pos, sigma, ev.boid_vel)
        if compiled_steps:
            stepped, collided, measured = self._period.run(boid_pos, car_state, sigma, dt)
            if not collided:
                return self._measured(t, measured, boid_pos)
            return self.after_collision(t, stepped, car_state, boid_pos, sigma, ev)
        return self._python_period(t, 0, car_state, boid_pos, sigma, ev)

    def take_measured(self, car_state: np.ndarray, slip: np.ndarray) -> None:
        """The state and slip that compiled periods (kernels.PeriodBatch) measured last."""
        self.car_state, self.slip = car_state, slip

    @property
    def period(self) -> object | None:
        """The compiled period (kernels.CompiledPeriod), None where the period's steps run
        from Python (module docstring)."""
        return self._period

    def after_collision(self, t: float, stepped: int, car_state: np.ndarray,
                        boid_pos: np.ndarray, sigma: np.ndarray, ev: Evaluation
                        ) -> tuple[np.ndarray, np.ndarray, None]:
        """The rest of a period whose compiled steps stopped at a collision after `stepped`
        physics steps (`boid_pos`: the boids written for it): that step's contacts, then the
        period's other steps from Python; returns the measured state."""
        self.contacts.update(t + stepped * self._h, self.data)
        return self._python_period(t, stepped, car_state, boid_pos, sigma, ev)

    def finish_period(self, t: float, outcome: int, taken: int, car_state: np.ndarray,
                      boid_pos: np.ndarray, sigma: np.ndarray, ev: Evaluation
                      ) -> tuple[np.ndarray, np.ndarray, None]:
        """The period from t that kernels.periods.run_periods left unfinished (its `outcome`
        and `taken`, `boid_pos` the boids its integration left), as `advance` ends it: the
        boids' integration's error, the steps after a collision, or the divergence."""
        from ..kernels.periods import BOIDS_FAILED, PERIOD_COLLIDED

        if outcome == BOIDS_FAILED:
            self.boid_stepper.fail(taken, t, car_state, boid_pos, boids_only=True)
        if outcome == PERIOD_COLLIDED:
            return self.after_collision(t, taken, car_state, boid_pos, sigma, ev)
        return self._measured(t, None, boid_pos)

    def _python_period(self, t: float, stepped: int, car_state: np.ndarray,
                       boid_pos: np.ndarray, sigma: np.ndarray, ev: Evaluation
                       ) -> tuple[np.ndarray, np.ndarray, None]:
        """The period's physics steps from step `stepped` on from Python, then the readout."""
        data, dt = self.data, self._dt
        boid_pos = self._python_steps(t, stepped, car_state, boid_pos, sigma, ev)
        if self._compiled_readout is not None:
            return self._measured(t, self._compiled_readout.read(data, car_state, sigma, dt),
                                  boid_pos)
        if not np.all(np.isfinite(data.qpos)):
            raise DivergenceError(t + dt, "MuJoCo state is not finite")
        self.car_state, self.slip = self.readout.read(data)
        self.accel.update(car_state, self.car_state, sigma, dt)
        return self.car_state, boid_pos, None

    def _python_steps(self, t: float, first: int, car_state: np.ndarray, boid_pos: np.ndarray,
                      sigma: np.ndarray, ev: Evaluation) -> np.ndarray:
        """The period's physics steps from step `first` on, from Python (module docstring,
        steps 4 and 5): the boids over each physics step under `boid_coupling: substep`, the
        delay line's command, each step's contacts. Returns the boids at the period's end."""
        data, per_substep = self.data, self._per_substep
        commanded = data.ctrl.copy() if self.delay_substeps else None
        h = self._h
        for sub in range(first, self.substeps):
            if per_substep:  # the boids over this physics step, the cars where MuJoCo has them
                cars_now = self._cars_now(car_state, sub)
                boid_pos = self.boid_stepper.step(t + sub * h, cars_now, boid_pos, h,
                                                  ev.boid_vel if sub == 0 else None)
                self._write_boids(boid_pos)
                if self.gate is not None:  # the boids moved: decide again, a period's margin
                    self.gate.update(cars_now, boid_pos, sigma, ev.boid_vel)
            if commanded is not None:  # the actuators get the command of `delay` ago
                data.ctrl[:] = self.delay.push(commanded)
            mujoco.mj_step(self.model, data)
            self.contacts.update(t + (sub + 1) * h, data)
        return boid_pos

    def _measured(self, t: float, measured: tuple[np.ndarray, np.ndarray] | None,
                  boid_pos: np.ndarray) -> tuple[np.ndarray, np.ndarray, None]:
        """The compiled readout's (car_state, slip) kept, or the divergence when None."""
        if measured is None:
            raise DivergenceError(t + self._dt, "MuJoCo state is not finite")
        self.car_state, self.slip = measured
        return self.car_state, boid_pos, None

    def _cars_now(self, car_state: np.ndarray, sub: int) -> np.ndarray:
        """The cars as the boids' law sees them at physics step `sub` of the period: the
        measured state with the centres where MuJoCo has them now (the law uses only them)."""
        if sub == 0:
            return car_state
        cars = car_state.copy()
        cars[:, :2] = self.data.qpos[self.readout.qpos_adr[:, None] + np.arange(2)[None, :]]
        return cars

    def observe(self, car_state: np.ndarray) -> None:
        """Rear-axle slip and the eq. (1) position-law residual at the current state (the
        compiled readout folds them in as it reads)."""
        if self._compiled_readout is not None:
            return
        np.maximum(self.max_slip, np.abs(self.slip), out=self.max_slip)
        residual = _position_law_residual(self.readout.centre_velocity(self.data), car_state,
                                          self.scenario.cars.length / 2)
        np.maximum(self.max_residual, residual, out=self.max_residual)

    def on_record(self, row: int) -> None:
        self.slip_series[row] = self.slip
        self.qpos_series[row] = self.data.qpos

    @staticmethod
    def domain_exit(term: str) -> str:
        return f"physics left the controller's domain: {term}"

    def integration(self) -> dict:
        """The boids' integrator (the cars are MuJoCo's: `physics.details.timestep`)."""
        return {"method": self.steppers.method, "dt": self.scenario.dt,
                "cars": "mujoco", "timestep": float(self.model.opt.timestep),
                "substeps": self.substeps, "boid_splits": self.boid_stepper.splits,
                **self.steppers.summary(("boids",))}

    def details(self, trajectory: Trajectory, reference: RunResult | None
                ) -> tuple[dict, dict[str, np.ndarray]]:
        """(the report's physics section, the extra trajectory arrays) after `rows` samples:
        collisions, slip, tracking against the ode `reference` (None: not computed)."""
        rows = len(trajectory.t)
        ideal = _resample(reference.trajectory, trajectory.t) if reference is not None else None
        tracking = _tracking(trajectory, ideal, reference.complete) if ideal is not None \
            else None
        physics = {
            "collisions": self.contacts.events,
            "max_lateral_slip": self.max_slip.tolist(),
            "tracking": tracking,
            "details": {
                **self.actuation.describe(),
                "front_wheels": self.scene.front_wheels,
                "timestep": float(self.model.opt.timestep),
                "substeps": self.substeps,
                "max_position_law_residual": self.max_residual.tolist(),
                "acceleration_tracking": self.accel.summary(),
                "boid_splits": self.boid_stepper.splits,
                "reference_complete": reference.complete if reference is not None else None,
            },
        }
        extra = {"slip": self.slip_series[:rows], "qpos": self.qpos_series[:rows]}
        if ideal is not None:
            extra["ode_cars"] = ideal
        return physics, extra

    def _write_boids(self, boid_pos: np.ndarray) -> None:
        self.data.mocap_pos[self._boid_rows, 0:2] = boid_pos  # a slice when contiguous
        self.data.mocap_pos[self._boid_rows, 2] = self.scene.boid_z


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


def _apply_model_errors(scene: SceneModel, mass_error: float, inertia_error: float) -> None:
    """physics.faults.mass_error / inertia_error: every body of every car (chassis and
    wheels) gets (1 + mass_error) times its mass and (1 + mass_error)(1 + inertia_error) times
    its inertia tensor (a denser car has proportionally more inertia)."""
    if mass_error == 0 and inertia_error == 0:
        return
    model = scene.model
    bodies = np.flatnonzero(np.isin(model.body_rootid, scene.chassis_body))  # car subtrees
    model.body_mass[bodies] *= 1.0 + mass_error
    model.body_inertia[bodies] *= (1.0 + mass_error) * (1.0 + inertia_error)
    mujoco.mj_setConst(model, mujoco.MjData(model))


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
