"""monitor.Monitor with its per-step update one compiled call (glue.monitor_step).

    monitor = CompiledMonitor(scenario)                      # a monitor.Monitor
    steer, finite = monitor.observe(t, car_state, boid_pos, ev, command)   # each step
    monitor.update(t, car_state, boid_pos, steer, ev)        # the reference's call, also here

The fields, trackers and summaries are the reference's: the per-car arrays (min_clearance_*,
max_*_ratio, inside_since, the trackers' accumulators) are rows of two arrays the kernel
updates in place, so they read as before. What stays Python: the step counters, and the
boid overlap scan (`Monitor._update_boids`), entered only when the kernel reports a boid on a
wall or min Q <= 0, or while an overlap episode is open. `sample` finds the KD-tree's k
nearest neighbours on a uniform grid in one compiled call (3 us at n = 20 against the
KD-tree's 35 us; 0.6 ms at n = 1000 against 1.9 ms). The Lyapunov tracker is the
reference's own.
"""

from __future__ import annotations

import math

import numpy as np

from ..lbcs.field import Evaluation
from ..lbcs.kinematics import STEER_HOLD_SPEED
from ..record import monitor as reference
from ..scenario.spec import Scenario
from .engine import compile_kernels
from .glue import (
    COMMAND_FINITE,
    COUNT_ROWS,
    MONITOR_ROWS,
    PARAM_ROWS,
    SCALARS,
    TOUCHING,
    largest_moves,
    monitor_step,
    nearest_clearance,
)

# monitor.Monitor.sample's neighbours: the k = min(n, NEIGHBOURS) nearest by the KD-tree, the
# boid itself among them.
NEIGHBOURS = 9
# (tracker or None for the monitor itself, field): glue's rows of `acc`, then of `counts`.
FLOAT_FIELDS = ((None, "min_clearance_boids"), (None, "min_clearance_cars"),
                (None, "min_clearance_walls"), (None, "max_speed_ratio"),
                (None, "max_yaw_rate_ratio"), (None, "max_steer_ratio"), (None, "inside_since"),
                ("motion", "path_length"), ("motion", "stall_time"), ("motion", "effort"))
COUNT_FIELDS = (("steering", "violated"), ("steering", "at_limit"), ("motion", "close_steps"))
assert len(FLOAT_FIELDS) == MONITOR_ROWS and len(COUNT_FIELDS) == COUNT_ROWS


def _f8(value: object) -> np.ndarray:
    return np.asarray(value, dtype=np.float64)


class CompiledMonitor(reference.Monitor):
    """`monitor.Monitor` whose update is glue.monitor_step (module docstring)."""

    def __init__(self, scenario: Scenario, rise_tolerance: float | None = None) -> None:
        super().__init__(scenario, rise_tolerance)
        compile_kernels("core")
        cars, boids, m = scenario.cars, scenario.boids, scenario.cars.count
        self._acc = self._adopt(FLOAT_FIELDS, np.empty((MONITOR_ROWS, m)))
        self._counts = self._adopt(COUNT_FIELDS, np.empty((COUNT_ROWS, m), dtype=np.int64))
        self.motion._state = np.zeros((m, 5))  # the kernel's copy of the last state
        self._params = np.ascontiguousarray(np.stack(
            [cars.radius, cars.v_max, cars.w_max, self.steering.phi_max, cars.wheelbase,
             cars.target[:, 0], cars.target[:, 1], cars.target_tolerance]), dtype=np.float64)
        assert self._params.shape == (PARAM_ROWS, m)
        self._sp = np.array([scenario.width, scenario.height, STEER_HOLD_SPEED,
                             reference.STEER_TOLERANCE, reference.DISCOMFORT_CLEARANCE,
                             reference.STALL_SPEED, reference.STANDSTILL_SPEED],
                            dtype=np.float64)
        assert len(self._sp) == SCALARS
        self._boid_radius = np.array(boids.radius, dtype=np.float64)  # writable, C order
        self._no_command = np.zeros((0, 2))
        self._steer = np.empty(m)
        self._moves = np.empty(3)
        k = min(boids.count, NEIGHBOURS) - 1  # neighbours of each boid, itself apart
        self._neighbours = (max(k, 0), np.empty(max(k, 1)), np.empty(max(k, 1)))

    def _adopt(self, fields: tuple, packed: np.ndarray) -> np.ndarray:
        """Copy each field's initial value into its row of `packed`; the field becomes the row."""
        for row, (owner, name) in enumerate(fields):
            target = self if owner is None else getattr(self, owner)
            packed[row] = getattr(target, name)
            setattr(target, name, packed[row])
        return packed

    @property
    def kernel_arrays(self) -> tuple:
        """(params, scalars, boid radius, acc, counts, last state): monitor_step's arrays
        before the state, in its order (periods.run_periods takes them so)."""
        return (self._params, self._sp, self._boid_radius, self._acc, self._counts,
                self.motion._state)

    def update(self, t: float, car_state: np.ndarray, boid_pos: np.ndarray, steer: np.ndarray,
               ev: Evaluation) -> None:
        """Fold one control step's state in, as monitor.Monitor.update (steer given)."""
        self._step(t, car_state, boid_pos, _f8(steer), False, self._steer, ev, self._no_command)

    def observe(self, t: float, car_state: np.ndarray, boid_pos: np.ndarray, ev: Evaluation,
                command: np.ndarray) -> tuple[np.ndarray, bool]:
        """update() with the steering angle computed in the same call (`steering_angle`);
        returns (steer (m,), a new array; whether every entry of `command` is finite)."""
        steer = np.empty(len(self._steer))
        code = self._step(t, car_state, boid_pos, steer, True, steer, ev, command)
        return steer, bool(code & COMMAND_FINITE)

    def _step(self, t: float, car_state: np.ndarray, boid_pos: np.ndarray,
              steer_in: np.ndarray, compute: bool, steer: np.ndarray, ev: Evaluation,
              command: np.ndarray) -> int:
        motion = self.motion
        last_t = math.nan if motion._t is None else motion._t
        args = [car_state, boid_pos, ev.S_raw, ev.M_raw]
        try:
            code, walls = monitor_step(self._params, self._sp, self._boid_radius, self._acc,
                                       self._counts, motion._state, *args, ev.min_Q_raw, t,
                                       last_t, self.boid_min_clearance_walls, steer_in,
                                       compute, steer, command)
        except TypeError:  # a list or another dtype: once more as float64 arrays
            code, walls = monitor_step(self._params, self._sp, self._boid_radius, self._acc,
                                       self._counts, motion._state, *map(_f8, args),
                                       float(ev.min_Q_raw), float(t), last_t,
                                       self.boid_min_clearance_walls, steer_in, compute,
                                       steer, _f8(command))
        self.boid_min_clearance_walls = walls
        self.steering.steps += 1
        motion.steps += 1
        motion._t = t
        if code & TOUCHING or self._overlapping:
            self._update_boids(t, boid_pos, ev.min_Q_raw)
        return code

    @property
    def neighbours(self) -> tuple:
        """(k, dist, clear): `sample`'s neighbour count and work arrays (glue.nearest_clearance)."""
        return self._neighbours

    @property
    def overlapping(self) -> bool:
        """Whether a boid overlap episode is open (every step then runs the overlap scan)."""
        return bool(self._overlapping)

    def fold_periods(self, periods: int, t: float, boid_pos: np.ndarray, min_Q: float,
                     code: int) -> None:
        """What `observe` leaves to Python after `periods` steps that a compiled batch ran
        (periods.run_periods, whose last monitor_step gave `code` at t): the step counters,
        and the overlap scan where that last step touches."""
        self.steering.steps += periods
        self.motion.steps += periods
        if code & TOUCHING:
            self._update_boids(t, boid_pos, min_Q)

    def track_speeds(self, t: float, cars_before: np.ndarray, cars_after: np.ndarray,
                     boids_before: np.ndarray, boids_after: np.ndarray) -> None:
        """As monitor.Monitor.track_speeds, the displacements one compiled call."""
        out = self._moves
        try:  # float64 arrays, the usual case: no conversion
            largest_moves(cars_before, cars_after, boids_before, boids_after, out)
        except TypeError:
            largest_moves(_f8(cars_before), _f8(cars_after), _f8(boids_before),
                          _f8(boids_after), out)
        self.speeds.update(t, out[0], int(out[1]), out[2])

    def sample(self, boid_pos: np.ndarray) -> None:
        """Boid-boid minimum clearance at a record time, as monitor.Monitor.sample: over each
        boid's k nearest neighbours (glue.nearest_clearance)."""
        if len(self._boid_radius) < 2:
            return
        k, dist, clear = self._neighbours
        value = nearest_clearance(_f8(boid_pos), self._boid_radius, k, dist, clear)
        if value == value:  # NaN: a position is not finite, nothing to fold
            self.boid_min_clearance_boids = min(self.boid_min_clearance_boids, value)
