"""Several MuJoCo control periods of a baseline (cbf, orca) in one compiled call: the plain
loop's periods (periods.py) with the baseline's own decision between them (docs/
performance.md, "Periods in one call").

    done, outcome, taken, code = run_cbf_periods(<run_periods' arguments>, command, dLdt,
                                                 <cbf_act's arrays>)
    done, outcome, taken, code = run_orca_periods(<run_periods' arguments>, command, dLdt,
                                                  <orca_step's arrays>, carried)

Per period, in the order and with the arithmetic of the per-period loop (`Simulation._advance`,
`_evaluate` and `_observe` under another controller): periods.physics_period under the held
`command`, then the baseline's decision at the new state and time into `command` (the
policy's `act`: kernels.cbf.cbf_act, kernels.orca.orca_step), dL/dt under that command (the
chain rule, evaluation.chain_rule_dLdt: `Controller.dLdt_under`), and periods.check_period.
`sigma_in` is the command at the start (the policy's last `act`); `command` ends as the one at
the state the call ends in, and dLdt[0] as the dL/dt recorded there. The outcomes and the
outputs are run_periods'; the decision's state (the boids' velocity estimate, the QP's
counters, orca's last instant and most near boids: `carried` = (that instant, NaN for none;
the count)) lives in the policy's arrays, so a later `act` from Python goes on from it.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, types

from .cbf import cbf_act
from .evaluation import chain_rule_dLdt, row_offsets
from .orca import orca_step
from .periods import DONE, LOOK, RUN_PERIODS_TYPES, check_period, physics_period
from .substeps import WITH_GIL

SEEN_T, MOST_NEAR = range(2)  # orca's carried state


@njit(**WITH_GIL)
def _orca_elapsed(carried, t) -> float:
    """`OrcaPolicy._elapsed(t)` on carried[SEEN_T] (NaN: no instant yet)."""
    last = carried[SEEN_T]
    carried[SEEN_T] = t
    if math.isnan(last) or t < last:
        return -1.0
    return t - last


@njit(**WITH_GIL)
def run_cbf_periods(floats, ints, tol, stats, mapping, actuators, ctrl, gated, car_reach,
                    half_length, boid_rb, safety, gate_on, geom_affinity, body_affinity,
                    gate_geoms, gate_bodies, affinity, gate_counts, layout, collides, substeps,
                    mocap_pos, mocap_rows, boid_z, qpos, qvel, adr, geometry, theta, max_slip,
                    max_residual, error_sq, command_sq, monitor_params, monitor_scalars,
                    boid_radius, acc, counts, last, trackers, neighbours, dist, clear,
                    record_t, record_cars, record_boids, record_L, record_dLdt, record_sigma,
                    record_steer, slip_series, qpos_series, every, recorded, car_state,
                    boid_pos, sigma_in, vel_in, step, periods, total, dt, cars, boids,
                    period_boids, rows, f, nm, slip, steer, command, dLdt, params, reach, cost,
                    avoid_boids, memory, qp_counts, G, q, upper, lower, x) -> tuple:
    """Up to `periods` periods of the cbf baseline (module docstring): cbf_act with the
    policy's `params` .. `x` decides each."""
    m, n = car_state.shape[0], boid_pos.shape[0]
    _, vel_at, g_at, grad_at, end = row_offsets(n, m)
    rows[vel_at:vel_at + n] = vel_in
    cars[:] = car_state
    boids[:] = boid_pos
    command[:] = sigma_in
    state, moves = np.empty((m, 5)), np.empty(3)
    code, taken = 0, substeps
    for done in range(periods):
        t = (step + done + 1) * dt
        outcome, taken = physics_period(
            floats, ints, tol, stats, mapping, actuators, ctrl, gated, car_reach, half_length,
            boid_rb, safety, gate_on, geom_affinity, body_affinity, gate_geoms, gate_bodies,
            affinity, gate_counts, layout, collides, substeps, mocap_pos, mocap_rows, boid_z,
            qpos, qvel, adr, geometry, theta, max_slip, max_residual, error_sq, command_sq,
            trackers, command, t, dt, cars, boids, period_boids, rows, f, nm, slip, state,
            moves)
        if outcome != DONE:
            return done, outcome, taken, code
        cbf_act(params, reach, cost, cars, boids, t, avoid_boids, memory, qp_counts, G, q,
                upper, lower, x, command)
        under = chain_rule_dLdt(floats, ints, cars, f, rows[g_at:grad_at], rows[grad_at:end],
                                command, rows[vel_at:vel_at + n])
        code, look = check_period(
            monitor_params, monitor_scalars, boid_radius, acc, counts, last, trackers,
            neighbours, dist, clear, record_t, record_cars, record_boids, record_L,
            record_dLdt, record_sigma, record_steer, slip_series, qpos_series, every,
            recorded, qpos, cars, boids, rows, nm, slip, steer, command, rows[0, 1], under, t,
            step + done + 1, total, dLdt)
        if look:
            return done + 1, LOOK, taken, code
    return periods, DONE, substeps, code


@njit(**WITH_GIL)
def run_orca_periods(floats, ints, tol, stats, mapping, actuators, ctrl, gated, car_reach,
                     half_length, boid_rb, safety, gate_on, geom_affinity, body_affinity,
                     gate_geoms, gate_bodies, affinity, gate_counts, layout, collides, substeps,
                     mocap_pos, mocap_rows, boid_z, qpos, qvel, adr, geometry, theta, max_slip,
                     max_residual, error_sq, command_sq, monitor_params, monitor_scalars,
                     boid_radius, acc, counts, last, trackers, neighbours, dist, clear,
                     record_t, record_cars, record_boids, record_L, record_dLdt, record_sigma,
                     record_steer, slip_series, qpos_series, every, recorded, car_state,
                     boid_pos, sigma_in, vel_in, step, periods, total, dt, cars, boids,
                     period_boids, rows, f, nm, slip, steer, command, dLdt, cars_p, near_sq,
                     seen, boid_vel, world_geometry, links, tree, agents, passes, near,
                     carried) -> tuple:
    """Up to `periods` periods of the orca baseline (module docstring): orca_step with the
    policy's `cars_p` .. `near` decides each; `carried` holds its last instant and the most
    near boids seen."""
    m, n = car_state.shape[0], boid_pos.shape[0]
    _, vel_at, g_at, grad_at, end = row_offsets(n, m)
    rows[vel_at:vel_at + n] = vel_in
    cars[:] = car_state
    boids[:] = boid_pos
    command[:] = sigma_in
    state, moves = np.empty((m, 5)), np.empty(3)
    code, taken = 0, substeps
    for done in range(periods):
        t = (step + done + 1) * dt
        outcome, taken = physics_period(
            floats, ints, tol, stats, mapping, actuators, ctrl, gated, car_reach, half_length,
            boid_rb, safety, gate_on, geom_affinity, body_affinity, gate_geoms, gate_bodies,
            affinity, gate_counts, layout, collides, substeps, mocap_pos, mocap_rows, boid_z,
            qpos, qvel, adr, geometry, theta, max_slip, max_residual, error_sq, command_sq,
            trackers, command, t, dt, cars, boids, period_boids, rows, f, nm, slip, state,
            moves)
        if outcome != DONE:
            return done, outcome, taken, code
        count = orca_step(cars_p, near_sq, cars, boids, _orca_elapsed(carried, t), seen,
                          boid_vel, world_geometry, links, tree, agents, dt, passes, near,
                          command)
        if count > carried[MOST_NEAR]:
            carried[MOST_NEAR] = count
        under = chain_rule_dLdt(floats, ints, cars, f, rows[g_at:grad_at], rows[grad_at:end],
                                command, rows[vel_at:vel_at + n])
        code, look = check_period(
            monitor_params, monitor_scalars, boid_radius, acc, counts, last, trackers,
            neighbours, dist, clear, record_t, record_cars, record_boids, record_L,
            record_dLdt, record_sigma, record_steer, slip_series, qpos_series, every,
            recorded, qpos, cars, boids, rows, nm, slip, steer, command, rows[0, 1], under, t,
            step + done + 1, total, dLdt)
        if look:
            return done + 1, LOOK, taken, code
    return periods, DONE, substeps, code


_F1, _F2, _F3 = types.float64[::1], types.float64[:, ::1], types.float64[:, :, ::1]
_OUTPUTS = (_F2, _F1)  # command, dLdt
CBF_ENTRY_POINTS = ((run_cbf_periods, (
    *RUN_PERIODS_TYPES, *_OUTPUTS,
    _F2, _F3, _F1, types.boolean, _F1, types.int64[::1], _F2, _F1, _F1, _F1, _F1)),)
ORCA_ENTRY_POINTS = ((run_orca_periods, (
    *RUN_PERIODS_TYPES, *_OUTPUTS,
    _F2, types.float64, _F2, _F2, types.float32[:, ::1], types.int64[:, ::1],
    types.int64[:, ::1], types.float32[:, ::1], types.int64, types.int64[::1], _F1)),)
