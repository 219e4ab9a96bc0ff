"""Several MuJoCo control periods of the plain LbCS loop in one compiled call (docs/
performance.md, "Periods in one call").

    done, outcome, taken, code = run_periods(<the run's arrays>, trackers, car_state, boid_pos,
                                             sigma, boid_vel, step, periods, dt, <outputs>)

Per period, in the order and with the arithmetic of the per-period loop (`Simulation._advance`
and `_observe` with `MujocoPhysics.advance`'s compiled path): the chassis mapping
(chassis.chassis_apply), the boids over the period with the cars held (adaptive.boid_period),
contact gating's decision where the run gates (gate.gate_update), the physics steps and the
readout (substeps.steps_then_read), the largest displacements and the speed tracker's fold,
the LbCS evaluation at the new state (evaluation.evaluate_into), the monitor's step
(glue.monitor_step) and, where the state is valid, the Lyapunov tracker's fold.
So every number is the per-period loop's, bit for bit.

A period that ends on a recorded step is recorded in the call too (the recorder's and the
physics' series, the boids' sampled clearance). The call stops early where Python must look,
and says why (`outcome`):
- DONE: all `periods` ran;
- LOOK: the last period ran and ended touching (a boid on a wall or min Q <= 0: the overlap
  scan runs in Python) or outside the domain (the record and the stop are Python's): that
  period is not recorded here;
- BOIDS_FAILED, PERIOD_COLLIDED, PERIOD_NOT_FINITE: the last period did not end (the boids'
  integration failed; a physics step had a collision after `taken` steps; MuJoCo's state is
  not finite): the caller finishes that period as the per-period loop does, from the state of `done`
  periods and the boids the failed period's integration left (`outputs`' period boids).

The trackers' scalar fields travel in one float array (`TRACKER_FIELDS`, None as NaN):
period_batch.PeriodBatch packs them from the monitor before the call and unpacks them after.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, types

from .adaptive import OK, boid_period
from .chassis import chassis_apply
from .evaluation import evaluate_into, row_offsets
from .gate import gate_update
from .glue import (
    COMMAND_FINITE,
    TOUCHING,
    largest_moves,
    monitor_step,
    nearest_clearance,
)
from .substeps import COLLIDED, NOT_FINITE, WITH_GIL, steps_then_read

# Outcomes of run_periods.
DONE, LOOK, BOIDS_FAILED, PERIOD_COLLIDED, PERIOD_NOT_FINITE = range(5)
# Entries of the trackers' array: (the monitor's part holding it, "" for the monitor itself; its
# field). OPTIONAL fields may be None (NaN here), INTEGER ones are ints.
TRACKER_FIELDS = (
    ("", "boid_min_clearance_walls"), ("", "boid_min_clearance_boids"), ("motion", "_t"),
    ("speeds", "max_boid_speed"), ("speeds", "boid"), ("speeds", "boid_time"),
    ("speeds", "max_car_speed"), ("speeds", "car_time"),
    ("lyapunov", "L_first"), ("lyapunov", "L_last"), ("lyapunov", "max_dLdt"),
    ("lyapunov", "positive_steps"), ("lyapunov", "steps"), ("lyapunov", "first_positive_time"),
    ("lyapunov.count", "rises"), ("lyapunov.count", "max_increase"),
    ("lyapunov.count", "max_increase_time"), ("lyapunov.count", "first_rise_time"),
    ("lyapunov.count", "tolerance"),
)
(WALLS, BOIDS, LAST_T, MAX_BOID_SPEED, BOID, BOID_TIME, MAX_CAR_SPEED, CAR_TIME, L_FIRST, L_LAST,
 MAX_DLDT, POSITIVE_STEPS, STEPS, FIRST_POSITIVE_TIME, RISES, MAX_INCREASE, MAX_INCREASE_TIME,
 FIRST_RISE_TIME, RISE_TOLERANCE) = range(len(TRACKER_FIELDS))
OPTIONAL = frozenset({LAST_T, BOID, BOID_TIME, CAR_TIME, L_FIRST, L_LAST, FIRST_POSITIVE_TIME,
                      MAX_INCREASE_TIME, FIRST_RISE_TIME})
INTEGER = frozenset({BOID, POSITIVE_STEPS, STEPS, RISES})


@njit(**WITH_GIL)
def _fold_speeds(trackers, t, moves, dt) -> None:
    """monitor.SpeedTracker.update(t, moves[0], int(moves[1]), moves[2])."""
    boid_sq, boid, car_sq = moves[0], moves[1], moves[2]
    if boid >= 0 and boid_sq > (trackers[MAX_BOID_SPEED] * dt) ** 2:
        trackers[MAX_BOID_SPEED] = math.sqrt(boid_sq) / dt
        trackers[BOID], trackers[BOID_TIME] = boid, t
    if car_sq > (trackers[MAX_CAR_SPEED] * dt) ** 2:
        trackers[MAX_CAR_SPEED], trackers[CAR_TIME] = math.sqrt(car_sq) / dt, t


@njit(**WITH_GIL)
def _fold_lyapunov(trackers, t, L, dLdt) -> None:
    """monitor.LyapunovTracker.update(t, L, dLdt) with its RiseCount.fold."""
    if math.isnan(trackers[L_LAST]):
        trackers[L_FIRST] = L
    else:
        before = trackers[L_LAST]
        rise = L - before
        if rise > trackers[MAX_INCREASE]:
            trackers[MAX_INCREASE], trackers[MAX_INCREASE_TIME] = rise, t
        scale = abs(before) if abs(before) > 1.0 else 1.0  # Python's max(1.0, |before|)
        if rise > trackers[RISE_TOLERANCE] * scale:
            trackers[RISES] += 1
            if math.isnan(trackers[FIRST_RISE_TIME]):
                trackers[FIRST_RISE_TIME] = t
    trackers[L_LAST] = L
    if dLdt > trackers[MAX_DLDT]:  # Python's max(max_dLdt, dLdt)
        trackers[MAX_DLDT] = dLdt
    trackers[STEPS] += 1
    if dLdt > 0:
        trackers[POSITIVE_STEPS] += 1
        if math.isnan(trackers[FIRST_POSITIVE_TIME]):
            trackers[FIRST_POSITIVE_TIME] = t


@njit(**WITH_GIL)
def physics_period(floats, ints, tol, stats, mapping, actuators, ctrl, gated, car_reach,
                   half_length, boid_rb, safety, gate_on, geom_affinity, body_affinity,
                   gate_geoms, gate_bodies, affinity, gate_counts, layout, collides, substeps,
                   mocap_pos, mocap_rows, boid_z, qpos, qvel, adr, geometry, theta, max_slip,
                   max_residual, error_sq, command_sq, trackers, command, t, dt, cars, boids,
                   period_boids, rows, f, nm, slip, state, moves) -> tuple:
    """One period's motion under the held `command` (m, 2), from (cars, boids) whose
    evaluation is in `rows` (its boid law): the chassis mapping, the boids' period, the gate,
    the physics steps and the readout, the speed tracker's fold at `t` (the period's end),
    then (cars, boids) the new state and (rows, f, nm) its evaluation. Returns (DONE or why
    the period did not end, the physics steps taken or the integration's status)."""
    m, n = cars.shape[0], boids.shape[0]
    _, vel_at, _, _, _ = row_offsets(n, m)
    chassis_apply(mapping[0], mapping[1], mapping[2], actuators[0], actuators[1], cars,
                  command, ctrl)
    if n > 0:
        status = boid_period(floats, ints, cars, boids, rows[vel_at:vel_at + n], True, dt,
                             tol, stats, period_boids)
        if status != OK:
            return BOIDS_FAILED, status
    else:
        period_boids[:] = boids
    if gated:
        count = gate_update(car_reach, half_length, boid_rb, dt, safety, cars, period_boids,
                            command, rows[vel_at:vel_at + n], gate_on, geom_affinity,
                            body_affinity, gate_geoms, gate_bodies, affinity)
        gate_counts[0] += 1
        gate_counts[1] += count
        if count > gate_counts[2]:  # Python's max(on_max, count)
            gate_counts[2] = count
    taken, outcome = steps_then_read(layout, collides, substeps, mocap_pos, mocap_rows,
                                     period_boids, boid_z, qpos, qvel, adr, geometry, theta,
                                     state, slip, max_slip, max_residual, cars, command, dt,
                                     error_sq, command_sq)
    if outcome == COLLIDED:
        return PERIOD_COLLIDED, taken
    if outcome == NOT_FINITE:
        return PERIOD_NOT_FINITE, taken
    largest_moves(cars, state, boids, period_boids, moves)
    _fold_speeds(trackers, t, moves, dt)
    cars[:] = state
    boids[:] = period_boids
    evaluate_into(floats, ints, cars, boids, rows, f, nm)
    return DONE, taken


@njit(**WITH_GIL)
def check_period(monitor_params, monitor_scalars, boid_radius, acc, counts, last, trackers,
                 neighbours, dist, clear, record_t, record_cars, record_boids, record_L,
                 record_dLdt, record_sigma, record_steer, slip_series, qpos_series, every,
                 recorded, qpos, cars, boids, rows, nm, slip, steer, command, law_dLdt,
                 command_dLdt, t, now, total, dLdt_out) -> tuple:
    """The checks of the state a period ended in (step `now`, time `t`), whose evaluation is
    in (rows, nm), under the next `command`: the monitor's step, then where the state is
    valid the Lyapunov tracker's fold of L and `command_dLdt` (dL/dt under the command;
    `law_dLdt`, the law's, where it is not: `Simulation._observe`'s choice, into dLdt_out[0]),
    and on a recorded step the record (`run_periods`' docstring). Returns (monitor_step's
    code, whether Python must look: the state touches or is not valid, unrecorded)."""
    n = boids.shape[0]
    code, trackers[WALLS] = monitor_step(monitor_params, monitor_scalars, boid_radius, acc,
                                         counts, last, cars, boids, nm[:n], nm[n:], rows[1, 0],
                                         t, trackers[LAST_T], trackers[WALLS], steer, True,
                                         steer, command)
    trackers[LAST_T] = t
    valid = rows[1, 1] > 0 and code & COMMAND_FINITE != 0
    dLdt = command_dLdt if valid else law_dLdt
    dLdt_out[0] = dLdt
    if valid:
        _fold_lyapunov(trackers, t, rows[0, 0], dLdt)
    if code & TOUCHING or not valid:
        return code, True
    if now % every == 0 or now == total:
        if n >= 2:
            nearest = nearest_clearance(boids, boid_radius, neighbours, dist, clear)
            if nearest < trackers[BOIDS]:  # Python's min, a NaN never taken
                trackers[BOIDS] = nearest
        row = recorded[0]
        record_t[row], record_L[row], record_dLdt[row] = t, rows[0, 0], dLdt
        record_cars[row] = cars
        record_boids[row] = boids
        record_sigma[row] = command
        record_steer[row] = steer
        slip_series[row] = slip
        qpos_series[row] = qpos
        recorded[0], recorded[1] = row + 1, now
    return code, False


@njit(**WITH_GIL)
def run_periods(floats, ints, tol, stats, mapping, actuators, ctrl, gated, car_reach,
                half_length, boid_rb, safety, gate_on, geom_affinity, body_affinity, gate_geoms,
                gate_bodies, affinity, gate_counts, layout, collides, substeps, mocap_pos,
                mocap_rows, boid_z, qpos, qvel, adr, geometry, theta, max_slip,
                max_residual, error_sq, command_sq, monitor_params, monitor_scalars, boid_radius,
                acc, counts, last, trackers, neighbours, dist, clear, record_t, record_cars,
                record_boids, record_L, record_dLdt, record_sigma, record_steer, slip_series,
                qpos_series, every, recorded, car_state, boid_pos, sigma_in, vel_in, step,
                periods, total, dt, cars, boids, period_boids, rows, f, nm, slip, steer
                ) -> tuple:
    """Up to `periods` control periods from step `step` at (car_state, boid_pos), whose
    evaluation has the sigma `sigma_in` (the command) and the boid law `vel_in` (module
    docstring): each `physics_period` under the law's sigma, then `check_period`. `mapping`
    (3, m): effective mass, effective inertia, coriolis; `actuators` (2, m): the drive and
    steer actuators. With `gated`, contact gating decides after the boids' period which
    boids collide (gate.gate_update with the gate's arrays; gate_counts = its periods, boids
    on in all, most on in one).

    Out: `cars`, `boids` the state after the periods run, (`rows`, `f`, `nm`) the evaluation
    there, `slip` and `steer` its readout and steering angle; `period_boids` the boids of an
    unfinished period. A period that ends on a recorded step (a multiple of `every`, or
    `total`, the last) and needs no look from Python is recorded here, as
    `Simulation._record` records it: the boids' nearest-neighbour clearance sampled
    (glue.nearest_clearance, `neighbours` of each), the state, L, dL/dt, sigma and the
    steering angle into row recorded[0] of the recorder's arrays, the slip and qpos into the
    physics' series; recorded = (the rows filled, the last step recorded).

    Returns (periods run to their end, outcome, the physics steps the last period took
    (BOIDS_FAILED: the integration's status), monitor_step's code of the last period run)."""
    m, n = car_state.shape[0], boid_pos.shape[0]
    sigma_at, vel_at, _, _, _ = row_offsets(n, m)
    rows[sigma_at:vel_at] = sigma_in  # the rest of rows is the first evaluation's
    rows[vel_at:vel_at + n] = vel_in
    cars[:] = car_state
    boids[:] = boid_pos
    state, moves, dLdt = np.empty((m, 5)), np.empty(3), np.empty(1)
    code, taken = 0, substeps
    for done in range(periods):
        t = (step + done + 1) * dt
        outcome, taken = physics_period(
            floats, ints, tol, stats, mapping, actuators, ctrl, gated, car_reach, half_length,
            boid_rb, safety, gate_on, geom_affinity, body_affinity, gate_geoms, gate_bodies,
            affinity, gate_counts, layout, collides, substeps, mocap_pos, mocap_rows, boid_z,
            qpos, qvel, adr, geometry, theta, max_slip, max_residual, error_sq, command_sq,
            trackers, rows[sigma_at:vel_at], t, dt, cars, boids, period_boids, rows, f, nm,
            slip, state, moves)
        if outcome != DONE:
            return done, outcome, taken, code
        code, look = check_period(
            monitor_params, monitor_scalars, boid_radius, acc, counts, last, trackers,
            neighbours, dist, clear, record_t, record_cars, record_boids, record_L,
            record_dLdt, record_sigma, record_steer, slip_series, qpos_series, every,
            recorded, qpos, cars, boids, rows, nm, slip, steer, rows[sigma_at:vel_at],
            rows[0, 1], rows[0, 1], t, step + done + 1, total, dLdt)
        if look:
            return done + 1, LOOK, taken, code
    return periods, DONE, substeps, code


_F1, _F2, _I1, _I2 = types.float64[::1], types.float64[:, ::1], types.int64[::1], \
    types.int64[:, ::1]
_IN2 = types.Array(types.float64, 2, "A", readonly=True)
_LAYOUT = types.Array(types.int64, 1, "C", readonly=True)
_F8, _I8 = types.float64, types.int64
_F3 = types.float64[:, :, ::1]
_RO1, _I4 = types.Array(types.float64, 1, "A", readonly=True), types.int32[::1]
# run_periods' argument types; the batches of a baseline's decision
# (decided_periods.py) take these, then their own.
RUN_PERIODS_TYPES = (
    _F1, _I1, _F1, _F1,  # floats, ints, tol, stats
    _F2, _I2, _F1,  # mapping, actuators, ctrl
    types.boolean, _RO1, _RO1, _RO1, _F8, types.boolean[::1], _I4, _I4, _I1, _I1, _I8,
    _I1,  # the contact gate: gated, its arrays, affinity, counts
    _LAYOUT, types.Array(types.boolean, 1, "C", readonly=True), _I8,  # the steps
    _F2, _LAYOUT, _F8, _F1, _F1,  # mocap_pos, mocap_rows, boid_z, qpos, qvel
    _I2, _F2, _F1, _F1, _F1, _F2, _F2,  # the readout: adr .. command_sq
    _F2, _F1, _F1, _F2, _I2, _F2, _F1,  # the monitor: params .. last, trackers
    _I8, _F1, _F1,  # the clearance sample's neighbours and work
    _F1, _F3, _F3, _F1, _F1, _F3, _F2, _F2, _F2,  # the recorder's and physics' series
    _I8, _I1,  # every, recorded
    _IN2, _IN2, _IN2, _IN2, _I8, _I8, _I8, _F8,  # state, sigma, vel, step, periods, total, dt
    _F2, _F2, _F2, _F2, _F2, _F2, _F1, _F1)  # the outputs
ENTRY_POINTS = ((run_periods, RUN_PERIODS_TYPES),)
