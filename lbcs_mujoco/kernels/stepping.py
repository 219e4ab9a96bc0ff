"""One control period of RK4 with its recursive halving, each as a single compiled call: the
compiled twins of `rk4.IdealStepper` and `rk4.BoidStepper`.

    status, splits = ideal_step(floats, ints, cars, boids, sigma, vel, L, h, check_lyapunov,
                                max_depth, roundoff, work, out_cars, out_boids, rows, f, nm)
    status, splits = boid_step(floats, ints, cars, boids, vel, has_vel, h, max_depth, work, out)

The rules are integration/rk4.py's: a step whose stages or result leave the domain (or, with
`check_lyapunov`, whose result raises L by more than `roundoff` relative) is split into two
halves, recursively to `max_depth`; there a candidate inside the domain is accepted, one
outside it is returned with status FAILED so that the caller can name the broken term. The
recursion runs as a stack of pending (h, depth) intervals, in the same order. `floats`, `ints` are
the controller's packed arrays (evaluation.py), `work` a float array of `*_work_size`.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..integration.runge_kutta import RK4
from . import evaluation
from .evaluation import BAD_SHAPE, M_AT, N_AT, car_motion, car_params, project_steering
from .jit import INLINE, JIT

OK, FAILED = 0, 1
# RK4's tableau (integration/runge_kutta.py) in the shape the kernels index: stage i + 1 takes
# its slope at y + STAGE_STEP[i] h k_i; the result is y + (h / DENOMINATOR) sum_i WEIGHTS[i] k_i.
STAGE_STEP = np.array([RK4.A[i + 1][i] for i in range(RK4.n_stages - 1)])
WEIGHTS, DENOMINATOR, LAST_STAGE = tuple(RK4.B), RK4.B_DENOMINATOR, RK4.n_stages - 1
assert all(not any(row[:-1]) for row in RK4.A[1:])  # each stage uses the slope before it only


def ideal_work_size(n: int, m: int) -> int:
    """Floats `ideal_step` needs: 7 car states, 7 boid states, 3 evaluations."""
    rows = 2 + 2 * m + 2 * n
    return 7 * 5 * m + 7 * 2 * n + 3 * (2 * rows + 3 * m + (n + m) * m)


def boid_work_size(n: int) -> int:
    """Floats `boid_step` needs: 4 boid states and 4 RK4 slopes."""
    return 8 * 2 * n


@njit(**INLINE)
def _evaluation(work, o, m, n) -> tuple:
    """One evaluation's (rows, f, nm) carved from work[o:], and the offset after it."""
    r_end = evaluation.row_offsets(n, m)[-1]
    rows = work[o:o + 2 * r_end].reshape((r_end, 2))
    o += 2 * r_end
    f = work[o:o + 3 * m].reshape((m, 3))
    o += 3 * m
    nm = work[o:o + (n + m) * m].reshape((n + m, m))
    return rows, f, nm, o + (n + m) * m


@njit(**INLINE)
def _copy_evaluation(source, target) -> None:
    """target = source, both (rows, f, nm)."""
    target[0][:] = source[0]
    target[1][:] = source[1]
    target[2][:] = source[2]


@njit(**INLINE)
def _evaluate(floats, ints, x, b, ev) -> bool:
    """evaluate_into(x, b) into ev = (rows, f, nm); whether the state is in the domain."""
    evaluation.evaluate_into(floats, ints, x, b, ev[0], ev[1], ev[2])
    return ev[0][1, 1] > 0


@njit(**INLINE)
def _intervals(h, max_depth) -> tuple:
    """The stack of pending (h, depth) intervals of a period (the halving's recursion, in its
    order), holding the whole period h at depth 0."""
    pending_h = np.empty(max_depth + 2)
    pending_depth = np.empty(max_depth + 2, dtype=np.int64)
    pending_h[0], pending_depth[0] = h, 0
    return pending_h, pending_depth


@njit(**INLINE)
def _pop(pending_h, pending_depth, top) -> tuple:
    """The stack's top interval: (the new top, its h, its depth)."""
    top -= 1
    return top, pending_h[top], pending_depth[top]


@njit(**INLINE)
def _push_halves(pending_h, pending_depth, top, dt, depth) -> int:
    """Push the two halves of the interval (dt, depth); the new top."""
    for _ in range(2):
        pending_h[top], pending_depth[top] = dt / 2, depth + 1
        top += 1
    return top


@njit(**INLINE)
def _rk4_update(y, k, stage, h, out) -> None:
    """out = y + STAGE_STEP[stage] h k[stage] (stage 0 .. 2: where the next stage's slope is
    taken), or RK4's result y + (h / 6) (((k0 + 2 k1) + 2 k2) + k3) (stage 3), per entry."""
    if stage == LAST_STAGE:
        scale = h / DENOMINATOR
        b0, b1, b2, b3 = WEIGHTS
        for i in range(y.shape[0]):
            for c in range(y.shape[1]):
                out[i, c] = y[i, c] + scale * (((b0 * k[0, i, c] + b1 * k[1, i, c])
                                                + b2 * k[2, i, c]) + b3 * k[3, i, c])
        return
    scale = STAGE_STEP[stage] * h
    for i in range(y.shape[0]):
        for c in range(y.shape[1]):
            out[i, c] = y[i, c] + scale * k[stage, i, c]


@njit(**INLINE)
def _rk4_ideal(floats, ints, x, b, ev, h, xs, bs, kx, kb, x_new, b_new, ev_stage, ev_new) -> bool:
    """Classic RK4 on eq. (1)+(3) from (x, b), whose evaluation `ev` gives k1; under the
    packed steering limit (CLIP) each stage's car motion is the steering-limited one and the
    result's w is projected onto |w| <= kappa_max |v| (`rk4.IdealStepper`). True: the
    result is in (x_new, b_new, ev_new); False: a stage left the domain, and the candidate
    is that stage, in (xs, bs, ev_stage)."""
    m, n = x.shape[0], b.shape[0]
    car_p, clip = car_params(floats, ints, m)
    r_sigma, r_vel, r_g = evaluation.row_offsets(n, m)[:3]
    for stage in range(4):
        rows = ev[0] if stage == 0 else ev_stage[0]
        car_motion(car_p, clip, x if stage == 0 else xs, rows[r_sigma:r_vel], kx[stage])
        kb[stage] = rows[r_vel:r_g]
        final = stage == 3
        target_x, target_b = (x_new, b_new) if final else (xs, bs)
        _rk4_update(x, kx, stage, h, target_x)
        _rk4_update(b, kb, stage, h, target_b)
        if final:
            project_steering(car_p, clip, target_x)
        inside = _evaluate(floats, ints, target_x, target_b, ev_new if final else ev_stage)
        if not (final or inside):
            return False
    return True


@njit(**JIT)
def ideal_step(floats, ints, cars, boids, sigma, vel, L, h, check_lyapunov, max_depth, roundoff,
               work, out_cars, out_boids, rows, f, nm) -> tuple:
    """One control period of `rk4.IdealStepper` (eq. (1)+(3), RK4 with halving) from
    (cars, boids), whose evaluation's sigma, boid velocity and L are given. The end state goes
    to out_cars, out_boids and its evaluation to (rows, f, nm) (status OK), or the rejected
    candidate's state to out_cars, out_boids (FAILED). Returns (status, halvings); status
    BAD_SHAPE for mismatched arrays."""
    m, n = cars.shape[0], boids.shape[0]
    r_sigma, r_vel, r_g = evaluation.row_offsets(n, m)[:3]
    if not (m == ints[M_AT] and n == ints[N_AT] and cars.shape[1] == 5 and boids.shape[1] == 2
            and sigma.shape[0] == m and sigma.shape[1] == 2 and vel.shape[0] == n
            and vel.shape[1] == 2 and out_cars.shape[0] == m and out_boids.shape[0] == n):
        return BAD_SHAPE, 0
    x = work[:5 * m].reshape((m, 5))
    xs = work[5 * m:10 * m].reshape((m, 5))
    x_new = work[10 * m:15 * m].reshape((m, 5))
    kx = work[15 * m:35 * m].reshape((4, m, 5))
    o = 35 * m
    b = work[o:o + 2 * n].reshape((n, 2))
    bs = work[o + 2 * n:o + 4 * n].reshape((n, 2))
    b_new = work[o + 4 * n:o + 6 * n].reshape((n, 2))
    kb = work[o + 6 * n:o + 14 * n].reshape((4, n, 2))
    ev_rows, ev_f, ev_nm, o = _evaluation(work, o + 14 * n, m, n)
    stage_rows, stage_f, stage_nm, o = _evaluation(work, o, m, n)
    new_rows, new_f, new_nm, o = _evaluation(work, o, m, n)
    ev, ev_stage, ev_new = (ev_rows, ev_f, ev_nm), (stage_rows, stage_f, stage_nm), \
        (new_rows, new_f, new_nm)
    x[:] = cars
    b[:] = boids
    ev_rows[r_sigma:r_vel] = sigma
    ev_rows[r_vel:r_g] = vel
    ev_rows[0, 0] = L
    pending_h, pending_depth = _intervals(h, max_depth)
    top, splits = 1, 0
    while top:
        top, dt, depth = _pop(pending_h, pending_depth, top)
        finished = _rk4_ideal(floats, ints, x, b, ev, dt, xs, bs, kx, kb, x_new, b_new, ev_stage,
                              ev_new)
        cand_x, cand_b, cand = (x_new, b_new, ev_new) if finished else (xs, bs, ev_stage)
        inside = cand[0][1, 1] > 0
        L_old, L_new = ev_rows[0, 0], cand[0][0, 0]
        accept = inside and (not check_lyapunov
                             or L_old + roundoff * max(1.0, abs(L_old)) >= L_new)
        if accept or (inside and depth >= max_depth):
            x[:] = cand_x
            b[:] = cand_b
            _copy_evaluation(cand, ev)
            continue
        if depth >= max_depth:
            out_cars[:] = cand_x
            out_boids[:] = cand_b
            return FAILED, splits
        splits += 1
        top = _push_halves(pending_h, pending_depth, top, dt, depth)
    out_cars[:] = x
    out_boids[:] = b
    _copy_evaluation(ev, (rows, f, nm))
    return OK, splits


@njit(**JIT)
def boid_step(floats, ints, cars, boids, vel, has_vel, h, max_depth, work, out) -> tuple:
    """One control period of `rk4.BoidStepper`: RK4 on eq. (3) alone, the cars held at
    `cars`, halving when a stage breaks the boids' own barriers (WB, Q, S) or the result does
    (checked by sign only). `vel` is the boid law at `boids` when `has_vel`. `out` (n, 2)
    receives the boids at the end (status OK) or the candidate that broke a barrier (FAILED).
    Returns (status, halvings); status BAD_SHAPE for mismatched arrays."""
    n = boids.shape[0]
    if not (n == ints[N_AT] and boids.shape[1] == 2 and vel.shape[0] == n and vel.shape[1] == 2
            and out.shape[0] == n and cars.shape[0] == ints[M_AT] and cars.shape[1] == 5):
        return BAD_SHAPE, 0
    states = work[:16 * n].reshape((8, n, 2))
    b, bs, b_new, k_known, kb = states[0], states[1], states[2], states[3], states[4:8]
    b[:] = boids
    known = has_vel
    if known:
        k_known[:] = vel
    pending_h, pending_depth = _intervals(h, max_depth)
    top, splits = 1, 0
    while top:
        top, dt, depth = _pop(pending_h, pending_depth, top)
        ok = known or evaluation.boid_velocity_into(floats, ints, cars, b, k_known) > 0
        known = ok
        broken = 0  # which candidate broke a barrier: 0 the start, 1 a stage, 2 the result
        if ok:
            kb[0] = k_known
            for stage in range(3):
                _rk4_update(b, kb, stage, dt, bs)
                ok = evaluation.boid_velocity_into(floats, ints, cars, bs, kb[stage + 1]) > 0
                if not ok:
                    broken = 1
                    break
        if ok:
            _rk4_update(b, kb, 3, dt, b_new)
            ok = evaluation.barriers_hold(floats, ints, cars, b_new) > 0
            broken = 2
        if ok:
            b[:] = b_new
            known = False
            continue
        if depth >= max_depth:
            out[:] = b if broken == 0 else (bs if broken == 1 else b_new)
            return FAILED, splits
        splits += 1
        top = _push_halves(pending_h, pending_depth, top, dt, depth)
    out[:] = b
    return OK, splits
