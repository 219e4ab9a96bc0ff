"""One stepping simulation of a scenario, on either backend: what every front end drives.

    sim = Simulation(scenario, backend="mujoco")     # or "ode"; starts at t = 0
    sim.step()                                       # one control period under the controller
    sim.step(n=100)                                  # up to 100 periods (stops early when done)
    sim.step(sigma=np.zeros((m, 2)))                 # these accelerations for one period
    sim.t, sim.car_state, sim.boid_pos, sim.evaluation, sim.done, sim.stop_reason
    result = sim.result()                            # a RunResult, as `run` reports it

The simulation owns the physics (a `physics.base.Physics`: `OdePhysics` or `MujocoPhysics`), the
controller of the cars (a `policies.Policy`, from `controller.kind`), the LbCS controller that
gives the boids their law and L (`evaluation`), the running checks (`monitor.Monitor`) and the
recorder. `run`, `sweep`, `view` and the Gymnasium environment only drive it (dm_control's
split: physics, task, environment).

Semantics a caller can trip on:
- `car_state` (m, 5: x y theta v w) and `boid_pos` (n, 2) are read-only views of the current
  state; they are replaced, not updated, by `step`, so keep a copy if you need an old one.
- The state at every control step is evaluated once: `evaluation` is the LbCS evaluation at
  the current state (L, dL/dt, the boid law, the LbCS sigma). Under the lbcs controller on the
  ode backend, sigma is re-evaluated at every integrator stage (the paper's closed loop; with
  `escape`, the law of the cars' modes, switched at sample instants only); anything else
  (another controller kind, lbcs with `delay`, a fault on the controller's view or the
  actuators, `step(sigma=...)`, every MuJoCo step) holds sigma over the period. So
  `step(sigma=sim.evaluation.sigma)` equals `step()` bit for bit on MuJoCo, and to the
  sample-and-hold difference on ode.
- On MuJoCo the plain lbcs loop (no fault, escape, delay or clip; the compiled engine) runs
  the periods of a `step(n)` in as few compiled calls as it can (kernels/periods.py, the
  records included), with the same numbers as one call per period; the policy's `act` then
  runs at a few steps only.
- A step that leaves the domain of L (divergence) or an interrupt (`interrupt`) ends the run:
  `done` is True, `stop_reason` says why, and the last valid state is kept and recorded.
  `step` on a finished simulation raises RuntimeError; `reset()` starts again.
"""

from __future__ import annotations

import math
import time
from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np

from .errors import DivergenceError
from .lbcs.field import Controller, Evaluation, held_steering_command
from .lbcs.kinematics import steering_angle
from .lbcs.options import LbcsOptions
from .physics.base import Physics
from .physics.faults import FaultInjector
from .physics.ode import OdePhysics
from .physics.steppers import make_steppers
from .policies import Policy, make_policy
from .record.monitor import Monitor, rise_tolerance
from .record.run_result import NOISY_VIEW_STOP, RunResult
from .record.trajectory import Recorder
from .scenario.spec import Scenario

if TYPE_CHECKING:
    import mujoco

BACKENDS = ("mujoco", "ode")
UNLIMITED_CARS = "unlimited_cars"  # run_reference's extra array under mapping: ackermann


class Simulation:
    """A scenario on one backend, stepped one control period at a time (module docstring)."""

    def __init__(self, scenario: Scenario, backend: str = "mujoco",
                 policy: Policy | None = None) -> None:
        if backend not in BACKENDS:
            raise ValueError(f"backend: expected one of {', '.join(BACKENDS)}, got {backend!r}")
        self.backend = backend
        self._batch_kernels = None  # kernels.DeferredKernels of the batch, once one is possible
        self._build(scenario, policy)
        self.reset()

    def _build(self, scenario: Scenario, policy: Policy | None) -> None:
        """The parts for `scenario`: the LbCS field, the car controller, the physics."""
        self.scenario = scenario
        self.faults = scenario.physics.faults
        # Fixed for the run, read every step (each property walks the dataclass's fields, and
        # `steps`, the last control step, is computed).
        self._sampled, self._sensor_noise = self.faults.sampled, self.faults.sensor_noise.active
        self._noisy_actuators = self.faults.actuation_noise > 0
        self._dt, self._steps_total = scenario.dt, scenario.steps
        self._sigma_shape = (scenario.cars.count, 2)
        self.engine = scenario.controller.engine
        self.field = _make_controller(boids_at_their_speed(scenario), self.engine)
        steppers = make_steppers(self.field, scenario, self.engine)
        # The compiled engine's monitor also gives the steering angle and whether the command
        # is finite, in its one call per step (kernels.CompiledMonitor.observe).
        self._monitor_class = _monitor_class(self.engine)
        self._monitor_observes = self._monitor_class is not Monitor
        # a rise of L, the scenario's or a mode's, is judged at the backend's tolerance
        self._rise_tolerance = rise_tolerance(scenario, self.backend)
        self.policy = policy if policy is not None \
            else make_policy(scenario, self.field, self._rise_tolerance)
        self._given_policy = policy is not None  # a caller's policy survives reset(scenario)
        # The lbcs policy's sigma is the field's own: one evaluation per state serves both.
        # Under escape's modes the law in force changes at sample instants (`_evaluate`).
        self._shares_field = self.policy.continuous_law is self.field \
            and not self.policy.switches_modes
        self._law_ev: Evaluation | None = None  # the evaluation of the law in force, if not L's
        # Under `steering_limit: clip` the ode car is the steering-limited model; a MuJoCo car
        # is not, so there the command keeps each held period within the limit (`_evaluate`),
        # unless it acts later than it is made: an actuation delay, or the law's own `delay`,
        # whose prediction counts the law's command in flight.
        delayed = self.faults.actuation_delay > 0 or LbcsOptions.of(scenario).delay > 0
        self._held_curvature = self.field.max_curvature \
            if self.backend == "mujoco" and not delayed else None
        self._seen_car = np.empty(0)  # the state the controller saw last, under sensor noise
        # The plain LbCS loop on MuJoCo runs several periods per compiled call where the
        # physics allows it (`_batch`, made at reset): the field's law as the command (the
        # run's own lbcs policy) or a baseline's compiled decision (`period_decision`), no
        # fault between the controller and the physics, no command clip.
        self._decision = None if self._given_policy else self.policy.period_decision()
        self._batchable = self.backend == "mujoco" and self.engine == "compiled" \
            and (self._shares_field or self._decision is not None) \
            and not self._given_policy and not self._sampled \
            and self._held_curvature is None and scenario.integration.method == "dopri5"
        self._physics: Physics
        # Only the ideal backend integrates a state-feedback law continuously (`_advance`).
        self._integrates_law = self.backend == "ode" and not self._sampled
        if self.backend == "ode":
            self._physics = OdePhysics(scenario, steppers)
        else:
            from .physics.mujoco_physics import MujocoPhysics

            self._physics = MujocoPhysics(scenario, self.field, Recorder(scenario).capacity,
                                          steppers, self.engine)

    # -- state ----------------------------------------------------------------------------------

    @property
    def t(self) -> float:
        return self._step * self._dt

    @property
    def steps(self) -> int:
        """Control periods stepped since the last reset."""
        return self._step

    @property
    def car_state(self) -> np.ndarray:
        return _readonly_view(self._car)

    @property
    def boid_pos(self) -> np.ndarray:
        return _readonly_view(self._boid)

    @property
    def evaluation(self) -> Evaluation:
        return self._ev

    def current(self) -> tuple[float, np.ndarray, np.ndarray, Evaluation]:
        """(t, car state (m, 5), boid positions (n, 2), the evaluation there): the arrays
        are the simulation's own, not the read-only views `car_state` and `boid_pos` give,
        for a reader that only reads them before the next step (the environments' per-step
        judges); writing into them would change the run."""
        return self._step * self._dt, self._car, self._boid, self._ev

    @property
    def command(self) -> np.ndarray:
        """(m, 2): the sigma the controller asks for at the current state."""
        return _readonly_view(self._command)

    @property
    def done(self) -> bool:
        return self._stop is not None or self._step >= self._steps_total

    @property
    def stop_reason(self) -> str | None:
        return None if self._stop is None else self._stop["reason"]

    @property
    def collisions(self) -> list[dict] | None:
        """MuJoCo's collisions since the last reset, one per contact episode of two bodies
        (`time`, `body1`, `body2`, `depth`, as the report lists them; a live list, appended
        to by `step`); None on ode, which has no contacts."""
        return self._physics.collisions

    @property
    def model(self) -> mujoco.MjModel:
        return self._mujoco().model

    @property
    def data(self) -> mujoco.MjData:
        return self._mujoco().data

    # -- stepping -------------------------------------------------------------------------------

    def reset(self, scenario: Scenario | None = None) -> None:
        """Back to t = 0. A `scenario` of the same shape (cars, boids, backend-relevant keys)
        replaces the current one first, e.g. with regenerated swarms (`study.grid`)."""
        if scenario is not None and scenario is not self.scenario:
            self._build(scenario, self.policy if self._given_policy else None)
        started = time.perf_counter()
        self._wall = 0.0
        self.monitor = self._monitor_class(self.scenario, self._rise_tolerance)
        self.recorder = Recorder(self.scenario)
        self.policy.reset()
        self._step, self._stop, self._recorded_step = 0, None, -1
        self._seen_violation: str | None = None  # the noisy view left the domain of L
        self._injector = FaultInjector(self.faults, self.scenario.cars.count,
                                       self.scenario.boids.count)
        self._car, self._boid = self._physics.reset()
        self._batch = None
        self._batch_possible = self._batch_fits()
        self._take_batch()
        self._ev, self._command = self._evaluate(None)
        self._observe()
        self._wall += time.perf_counter() - started

    def step(self, n: int = 1, sigma: np.ndarray | None = None) -> None:
        """Advance `n` control periods under the controller, or one period with `sigma`
        (m, 2) applied to the cars (the boids keep their law). Stops early when done."""
        if sigma is not None:
            if n != 1:
                raise ValueError("step(sigma=...) advances exactly one period (n = 1)")
            sigma = self._checked_sigma(sigma)
        if self.done:
            raise RuntimeError(f"the simulation is done at t = {self.t:g} "
                               f"({self.stop_reason or 'end of the scenario'}); call reset()")
        started = time.perf_counter()
        left = n
        while left > 0 and not self.done:
            if self._batch is None and self._batch_possible:
                self._take_batch()
            if sigma is None and self._batch is not None and not self.monitor.overlapping \
                    and not self._physics.contacts.in_episode:
                left -= self._advance_periods(left)
            else:
                self._advance(sigma)
                left -= 1
        self._wall += time.perf_counter() - started

    def interrupt(self, reason: str) -> None:
        """End the run here (a signal, a closed viewer): `stop_reason` = 'interrupted by ...'."""
        if not self.done:
            self._finish(self.t, f"interrupted by {reason}")

    def result(self, reference: RunResult | None = None,
               compute_reference: bool = True) -> RunResult:
        """The run so far as a RunResult. On MuJoCo the tracking error needs the ode run of
        the same scenario: `reference` if given, else (with `compute_reference`, and unless
        the run was interrupted) it is run here, a second Simulation on ode (`run_reference`:
        the steering-limited one under `mapping: ackermann`, whose unlimited twin gives the
        extra array `ode_unlimited_cars`)."""
        trajectory = self.recorder.finish()
        interrupted = self.stop_reason is not None and \
            self.stop_reason.startswith("interrupted by")
        if reference is None and compute_reference and self._physics.tracks_reference \
                and not interrupted:
            reference = run_reference(self.scenario)
        physics, extra = self._physics.details(trajectory, reference)
        if physics is not None and reference is not None \
                and UNLIMITED_CARS in reference.extra_arrays:
            extra["ode_unlimited_cars"] = _at_times(reference.trajectory.t,
                                                    reference.extra_arrays[UNLIMITED_CARS],
                                                    trajectory.t)
        return RunResult(scenario=self.scenario, backend=self.backend, trajectory=trajectory,
                         monitor=self.monitor, final_car_state=self._car.copy(),
                         steps=self._step, wall_s=self._wall, stop=self._stop,
                         integration={**self._physics.integration(), "engine": self.engine},
                         physics=physics,
                         extra_arrays=extra, controller=self.policy.describe())

    # -- internals ------------------------------------------------------------------------------

    def _advance(self, sigma: np.ndarray | None) -> None:
        t = self._step * self._dt
        # The state-feedback law in force (the field's, or that of escape's modes), integrated
        # continuously on ode; None: sigma held over the period (every MuJoCo period).
        law = self.policy.continuous_law if sigma is None and self._integrates_law else None
        continuous = law is not None
        law_ev = self._ev  # the field's evaluation: MuJoCo's boid law, the ode steppers' k1
        if continuous:
            if law is not self.field:
                law_ev = self._law_ev
            self._physics.integrate(law)
        command = self._command if sigma is None else sigma
        if self._noisy_actuators:
            command = self._injector.actuate(command)
        try:
            car, boid, ev = self._physics.advance(t, self._car, self._boid, law_ev, command,
                                                  continuous)
        except DivergenceError as err:
            self._finish(err.t, err.term)
            return
        self._after_physics(car, boid, ev, law if continuous else self.field)

    def _after_physics(self, car: np.ndarray, boid: np.ndarray, ev: Evaluation | None,
                       owner: Controller) -> None:
        """A period's end once the physics moved the state to (car, boid): the step, the
        speeds, the evaluation and command there (`ev`: the physics' own, of `owner`), the
        checks."""
        self._step += 1
        self.monitor.track_speeds(self._step * self._dt, self._car, car, self._boid, boid)
        self._car, self._boid = car, boid
        self._ev, self._command = self._evaluate(ev, owner)
        self._observe()

    def _batch_fits(self) -> bool:
        """Whether this run is the plain LbCS loop, or a baseline with a compiled decision, on
        a compiled MuJoCo period (`_batchable` and a compiled chassis mapping): what
        kernels.PeriodBatch runs."""
        physics = self._physics
        return self._batchable and physics.period is not None \
            and physics.actuation.compiled_terms() is not None

    def _take_batch(self) -> None:
        """The run's kernels.PeriodBatch once its kernels are loaded: on a cold cache a helper
        compiles them while the run steps period by period (the same numbers either way)."""
        if not self._batch_possible:
            return
        from .kernels import DeferredKernels, PeriodBatch

        if self._batch_kernels is None:
            decision = self._decision
            self._batch_kernels = DeferredKernels(["periods" if decision is None
                                                   else decision.group])
        if self._batch_kernels.ready():
            self._batch = PeriodBatch(self.field, self._physics, self.monitor, self.recorder,
                                      self._decision)

    def _advance_periods(self, limit: int) -> int:
        """Up to `limit` periods in one compiled call (kernels.periods, the per-period loop's
        arithmetic, the records of its sample steps included); a period where Python must
        look is concluded here, one the call leaves unfinished is ended as `_advance` ends
        it. Returns the periods advanced."""
        from .kernels.glue import COMMAND_FINITE
        from .kernels.periods import DONE, LOOK

        step = self._step
        periods = min(limit, self._steps_total - step)
        done, outcome, taken, code, out, recorded = self._batch.run(
            step, periods, self._car, self._boid, self._ev, self._command)
        if recorded is not None:
            self._recorded_step = recorded
        self._step = step + done
        t = self._step * self._dt
        if done:
            self._car, self._boid = out.cars, out.boids
            self._physics.take_measured(out.cars, out.slip)
            self._ev = self.field.wrap(out.rows, out.f, out.nm)
            if self._decision is None:
                self._command, self._dLdt = self._ev.sigma, self._ev.dLdt
            else:
                self._command, self._dLdt = out.command, float(out.dLdt[0])
            self.monitor.fold_periods(done, t, self._boid, self._ev.min_Q_raw, code)
        if outcome == DONE:  # every period valid, the sample steps recorded
            return done
        if outcome == LOOK:
            self._conclude(t, out.steer, self._ev.in_domain and bool(code & COMMAND_FINITE))
            return done
        try:
            car, boid, ev = self._physics.finish_period(t, outcome, taken, self._car,
                                                        out.period_boids, self._command,
                                                        self._ev)
        except DivergenceError as err:
            self._finish(err.t, err.term)
            return done + 1
        self._after_physics(car, boid, ev, self.field)
        return done + 1

    def _evaluate(self, ev: Evaluation | None,
                  owner: Controller | None = None) -> tuple[Evaluation, np.ndarray]:
        """(LbCS evaluation, the command) at the current state: the controller's sigma
        (`_law_command`), which under `steering_limit: clip` on MuJoCo without a delay keeps
        its held period within the steering limit (field.held_steering_command, at the state
        the controller sees): there the car is not the steering-limited model."""
        ev, sigma = self._law_command(ev, owner)
        if self._held_curvature is None:
            return ev, sigma
        seen = self._seen_car if self._sensor_noise else self._car
        return ev, held_steering_command(seen, sigma, self._held_curvature, self._dt)

    def _law_command(self, ev: Evaluation | None,
                     owner: Controller | None = None) -> tuple[Evaluation, np.ndarray]:
        """(LbCS evaluation, the controller's sigma) at the current state; `ev` is the
        evaluation there if the physics already made it (the ode steppers do), of the
        controller `owner` it integrated. With sensor noise the controller sees a noisy state;
        the LbCS evaluation is of the true one. Under escape's modes the policy acts at every
        sample instant (its modes may switch there) and the evaluation of the law in force is
        kept for the next continuous period."""
        if self._sensor_noise:
            ev = ev if ev is not None else self.field.evaluate(self._car, self._boid)
            seen_car, seen_boid = self._injector.observe(self._car, self._boid)
            self._seen_car = seen_car
            sigma = np.asarray(self.policy.act(self.t, seen_car, seen_boid), dtype=float)
            seen = self.policy.evaluation
            if seen is not None and not seen.in_domain:
                term = self.field.domain_violation(seen_car, seen_boid)
                self._seen_violation = term or "the measured state is outside the domain of L"
            return ev, sigma
        if self._shares_field:
            if ev is None:
                sigma = self.policy.act(self.t, self._car, self._boid)
                return self.policy.evaluation, sigma
            return ev, ev.sigma
        if self.policy.switches_modes:
            known = (owner, ev) if ev is not None else None
            sigma = self.policy.act(self.t, self._car, self._boid, known=known)
            self._law_ev = self.policy.evaluation
            if ev is None or owner is not self.field:
                ev = self._law_ev if self.policy.continuous_law is self.field \
                    and self._law_ev is not None else self.field.evaluate(self._car, self._boid)
            return ev, np.asarray(sigma, dtype=float)
        if ev is None:
            ev = self.field.evaluate(self._car, self._boid)
        return ev, np.asarray(self.policy.act(self.t, self._car, self._boid), dtype=float)

    def _observe(self) -> None:
        """Fold the current state into the checks; record it at a sample time, at the end,
        or when it leaves the domain of L (which ends the run)."""
        t, ev, car = self.t, self._ev, self._car
        if self._monitor_observes:
            steer, finite = self.monitor.observe(t, car, self._boid, ev, self._command)
        else:
            finite = bool(np.all(np.isfinite(self._command)))
            steer = steering_angle(car, self.scenario.cars.wheelbase)
            self.monitor.update(t, car, self._boid, steer, ev)
        valid = ev.in_domain and finite and self._seen_violation is None
        self._physics.observe(car)
        # dL/dt along the motion the command asks for: the law's own (ev.dLdt) under the
        # LbCS law, the chain rule under any other sigma (a baseline, a noisy view).
        self._dLdt = ev.dLdt if self._command is ev.sigma or not valid else \
            self.field.dLdt_under(car, ev, self._command)
        if valid:
            self.monitor.lyapunov.update(t, ev.L, self._dLdt)
        self._conclude(t, steer, valid)

    def _conclude(self, t: float, steer: np.ndarray, valid: bool) -> None:
        """The record of the current state at a sample time, at the end or when it is not
        `valid`, which ends the run (as why: the domain of L, or the noisy view's)."""
        ev, car = self._ev, self._car
        if self.recorder.due(self._step) or self._step == self._steps_total or not valid:
            self._record(steer)
        if not valid and ev.in_domain and self._seen_violation is not None:
            # the true state is fine: only the noisy view left the domain
            self._stop = {"time": t, "reason": f"{NOISY_VIEW_STOP}: {self._seen_violation}"}
        elif not valid:
            term = self.field.domain_violation(car, self._boid) or "sigma is not finite"
            self._stop = {"time": t, "reason": self._physics.domain_exit(term)}

    def _record(self, steer: np.ndarray) -> None:
        self._physics.on_record(self.recorder.count)
        self.monitor.sample(self._boid)
        ev = self._ev
        self.recorder.record(self.t, self._car, self._boid, ev.L, self._dLdt, self._command,
                             steer)
        self._recorded_step = self._step

    def _finish(self, time_s: float, reason: str) -> None:
        """Stop at the current (last valid) state, recording it if it is not yet."""
        self._stop = {"time": time_s, "reason": reason}
        if self._recorded_step < self._step:
            self._record(steering_angle(self._car, self.scenario.cars.wheelbase))

    def _checked_sigma(self, sigma: np.ndarray) -> np.ndarray:
        """A float copy of `sigma`; ValueError for a shape other than (m, 2) or an entry
        that is not finite (the sum is finite when every entry is, unless it overflows)."""
        array = np.array(sigma, dtype=float)
        if array.shape != self._sigma_shape:
            raise ValueError(f"sigma: expected shape {self._sigma_shape} (sigma1, sigma2 per "
                             f"car), got {array.shape}")
        if not math.isfinite(array.sum()):
            bad = np.argwhere(~np.isfinite(array))
            if len(bad):
                k, c = (int(i) for i in bad[0])
                raise ValueError(f"sigma[{k}, {c}] is not finite ({array[k, c]!r})")
        return array

    def _mujoco(self):
        if not hasattr(self._physics, "data"):
            raise AttributeError("model and data exist on the mujoco backend only")
        return self._physics


def prepare_engine(scenario: Scenario) -> None:
    """Compile (or load from numba's cache) the kernels of `scenario`'s engine now, in this
    process: a caller about to start other processes (the ode reference, study workers) or a
    progress bar calls it first, so a cold cache is compiled once, announced on a line of its
    own, and the compile is not counted in a bar's rate. The numpy engine needs nothing."""
    if scenario.controller.engine == "compiled":
        from .kernels import compile_kernels, kernel_groups

        compile_kernels(*kernel_groups(scenario))


def _make_controller(scenario: Scenario, engine: str) -> Controller:
    """The LbCS controller of `engine`; the numpy engine never imports numba."""
    if engine == "compiled":
        from .kernels import CompiledController

        return CompiledController(scenario)
    return Controller(scenario)


def _monitor_class(engine: str) -> type[Monitor]:
    """monitor.Monitor, or under the compiled engine its compiled twin."""
    if engine == "compiled":
        from .kernels import CompiledMonitor

        return CompiledMonitor
    return Monitor


def boids_at_their_speed(scenario: Scenario) -> Scenario:
    """`scenario` with the boids' alpha scaled by `physics.faults.boid_speed_factor`
    (vb = -alpha Lx, eq. 3; the cars' laws do not involve alpha); itself when the factor is 1."""
    factor = scenario.physics.faults.boid_speed_factor
    if factor == 1.0:
        return scenario
    alpha = scenario.boids.alpha * factor
    alpha.setflags(write=False)
    return replace(scenario, boids=replace(scenario.boids, alpha=alpha))


def run_reference(scenario: Scenario) -> RunResult:
    """The ideal run of `scenario` on the ode backend, start to end (a MuJoCo run's
    reference for the tracking error). Under `mapping: ackermann` it is the steering-limited
    ideal run (`controller.steering_limit: clip`, the motion the car can make), and the car
    states of the unlimited one (`steering_limit: none`, the paper's) ride along as its extra
    array `unlimited_cars`, at its sample times: the report gives the distance to both."""
    if scenario.mapping != "ackermann":
        return _run_ode(scenario)
    reference = _run_ode(scenario.with_steering_limit("clip"))
    unlimited = _run_ode(scenario.with_steering_limit("none")).trajectory
    reference.extra_arrays[UNLIMITED_CARS] = _at_times(unlimited.t, unlimited.cars,
                                                       reference.trajectory.t)
    return reference


def _run_ode(scenario: Scenario) -> RunResult:
    sim = Simulation(scenario, "ode")
    while not sim.done:
        sim.step(n=1000)
    return sim.result()


def _at_times(times: np.ndarray, values: np.ndarray, wanted: np.ndarray) -> np.ndarray:
    """`values` (T, ...) sampled at `times`, taken at `wanted` (same record period: matching
    samples); NaN where there is no sample (past the end of a run that stopped early)."""
    out = np.full((len(wanted), *values.shape[1:]), np.nan)
    index = np.minimum(np.searchsorted(times, wanted - 1e-9), len(times) - 1)
    found = np.abs(times[index] - wanted) < 1e-9
    out[found] = values[index[found]]
    return out


def _readonly_view(array: np.ndarray) -> np.ndarray:
    view = array.view()
    view.setflags(write=False)
    return view
