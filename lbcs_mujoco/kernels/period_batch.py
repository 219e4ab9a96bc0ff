"""periods.run_periods with a run's arrays bound: several MuJoCo control periods of the plain
LbCS loop in one compiled call (docs/performance.md, "Periods in one call"); with a policy's
PeriodDecision, a baseline's periods, its decision inside (decided_periods.py).

    batch = PeriodBatch(field, physics, monitor, recorder)   # after a reset, of that reset's
    batch = PeriodBatch(field, physics, monitor, recorder, policy.period_decision())
    done, outcome, taken, code, out, recorded = batch.run(step, periods, car_state, boid_pos, ev,
                                                          command)
    out.command, out.dLdt[0]     # under a decision: the command and dL/dt at the end

`out` (PeriodOutputs) holds new arrays each call, so a state or an evaluation the simulation
handed out is never written again. The monitor's trackers are packed into the kernel's array
before the call and unpacked after it (its step counters and overlap scan are the caller's:
CompiledMonitor.fold_periods); the recorded steps' rows go straight into the recorder's and the
physics' series, and the recorder's count follows.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..lbcs.field import Evaluation
from ..record.trajectory import Recorder
from .decided_periods import run_cbf_periods, run_orca_periods
from .engine import CompiledController, compile_kernels
from .monitor import CompiledMonitor
from .periods import INTEGER, OPTIONAL, TRACKER_FIELDS, run_periods

# run_periods' contact-gate arguments for a run without a gate (never read).
_NO_GATE = (np.zeros(0), np.zeros(0), np.zeros(0), 0.0, np.zeros(0, dtype=bool),
            np.zeros(0, dtype=np.int32), np.zeros(0, dtype=np.int32), np.zeros(0, dtype=np.int64),
            np.zeros(0, dtype=np.int64), 0)
# The recorder's series in run_periods' order.
RECORDED = ("t", "cars", "boids", "L", "dLdt", "sigma", "steer")
# The kernel of each batch group.
KERNELS = {"periods": run_periods, "cbf_periods": run_cbf_periods,
           "orca_periods": run_orca_periods}


@dataclass(frozen=True)
class PeriodDecision:
    """A policy's decision compiled into several MuJoCo periods per call (docs/
    performance.md, "Periods in one call"): the kernel group whose batch holds it
    (`KERNELS`: cbf_periods, orca_periods), the policy's arrays that batch takes
    after run_periods' arguments, and what carries the policy's Python-side state into
    those arrays before a call (`before`) and back after it (`after`)."""

    group: str
    args: tuple
    before: Callable[[], None] | None = None
    after: Callable[[], None] | None = None


class PeriodOutputs:
    """What one `PeriodBatch.run` fills (periods.run_periods' outputs)."""

    def __init__(self, field: CompiledController) -> None:
        m, n = field.m, field.n
        self.cars, self.boids = np.empty((m, 5)), np.empty((n, 2))
        self.period_boids = np.empty((n, 2))
        self.rows, self.f, self.nm = field.new_evaluation()
        self.slip, self.steer = np.empty(m), np.empty(m)
        self.command, self.dLdt = np.empty((m, 2)), np.empty(1)  # under a decision


class PeriodBatch:
    """The compiled field's parameters, the boid stepper's step control, the chassis
    mapping's terms, the contact gate's (if any), the MuJoCo period's arrays and the compiled
    monitor's, bound for `run_periods` (module docstring); the gate's counters are carried in
    and out like the trackers. `physics` is a MujocoPhysics with a compiled period
    (`period`), a compiled chassis mapping and the compiled dopri5 boid stepper. With a
    `decision` (a policy's), the batch is its group's: the command is the policy's, decided
    in the call after each period, not the field's sigma."""

    def __init__(self, field: CompiledController, physics: object, monitor: CompiledMonitor,
                 recorder: Recorder, decision: PeriodDecision | None = None) -> None:
        group = "periods" if decision is None else decision.group
        compile_kernels("dopri5", group)  # loaded already where DeferredKernels ran
        self._kernel, self.decision = KERNELS[group], decision
        self.field, self.monitor, self.recorder = field, monitor, recorder
        control = physics.boid_stepper.control
        mapping, actuators = physics.actuation.compiled_terms()
        period = physics.period
        self.gate = physics.gate
        gate = self.gate.kernel_arrays if self.gate is not None else _NO_GATE
        self._gate_counts = np.zeros(3, dtype=np.int64)
        self._bound = (*field.packed, control.tol, control.stats, mapping, actuators,
                       physics.data.ctrl, self.gate is not None, *gate, self._gate_counts,
                       *period.steps, *period.memory, *period.readout.accumulators,
                       *monitor.kernel_arrays)
        series = recorder.arrays
        self._records = (*monitor.neighbours, *(series[name] for name in RECORDED),
                         physics.slip_series, physics.qpos_series, recorder.every)
        self._total, self._dt = physics.scenario.steps, float(physics.scenario.dt)
        self._trackers = np.empty(len(TRACKER_FIELDS))
        self._recorded = np.zeros(2, dtype=np.int64)
        self._owners = [_part(monitor, path) for path, _ in TRACKER_FIELDS]

    def run(self, step: int, periods: int, car_state: np.ndarray, boid_pos: np.ndarray,
            ev: Evaluation, command: np.ndarray
            ) -> tuple[int, int, int, int, PeriodOutputs, int | None]:
        """Up to `periods` periods from control step `step` at the current state, whose
        evaluation is `ev` and command `command` (ev.sigma without a decision): (periods run
        to their end, outcome, physics steps of the last period or the integration's status,
        its monitor code, the outputs, the last step recorded in the call or None); the
        monitor's trackers, the recorder's count and the decision's state are updated."""
        out = PeriodOutputs(self.field)
        decision = self.decision
        extra = () if decision is None else (out.command, out.dLdt, *decision.args)
        if decision is not None and decision.before is not None:
            decision.before()
        trackers, owners, recorded = self._trackers, self._owners, self._recorded
        for i, (_, name) in enumerate(TRACKER_FIELDS):
            value = getattr(owners[i], name)
            trackers[i] = math.nan if value is None else value
        recorded[0], recorded[1] = self.recorder.count, -1
        gate, counts = self.gate, self._gate_counts
        if gate is not None:
            counts[:] = gate.steps, gate.on_total, gate.on_max
        done, outcome, taken, code = self._kernel(
            *self._bound, trackers, *self._records, recorded, car_state, boid_pos, command,
            ev.boid_vel, step, periods, self._total, self._dt, out.cars, out.boids,
            out.period_boids, out.rows, out.f, out.nm, out.slip, out.steer, *extra)
        if decision is not None and decision.after is not None:
            decision.after()
        self.recorder.count = int(recorded[0])
        if gate is not None:
            gate.steps, gate.on_total, gate.on_max = (int(c) for c in counts)
        for i, (_, name) in enumerate(TRACKER_FIELDS):
            value = float(trackers[i])
            if i in OPTIONAL and math.isnan(value):
                setattr(owners[i], name, None)
            else:
                setattr(owners[i], name, int(value) if i in INTEGER else value)
        last_recorded = int(recorded[1])
        return done, outcome, taken, code, out, last_recorded if last_recorded >= 0 else None


def _part(monitor: CompiledMonitor, path: str) -> object:
    """The monitor's part at the dotted `path` ("" for the monitor itself)."""
    owner: object = monitor
    for name in path.split(".") if path else ():
        owner = getattr(owner, name)
    return owner
