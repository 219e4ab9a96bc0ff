"""One control period of the Dormand-Prince 5(4) pair as a single compiled call: the compiled
twins of `dopri5_steppers.AdaptiveIdealStepper`, `AdaptiveHeldSigmaStepper` and
`AdaptiveBoidStepper`.

    status = ideal_period(floats, ints, held, switched, cars, boids, sigma, vel, L, dt, tol,
                          stats, modes, out_cars, out_boids, rows, f, nm)
    status = boid_period(floats, ints, cars, boids, vel, has_vel, dt, tol, stats, out)

The rules, constants and the order of every sum are `dopri5.py`'s (docs/numerics.md), so the
two agree to round-off: stages in tableau order, a domain exit halves the step, an error norm
(max over components of |h sum E_i k_i| / (atol + rtol max(|y|, |y_new|))) above 1 shrinks it
by max(FAC_MIN, SAFETY err^(-1/5)), a rise of L (`check_lyapunov`) halves it; below the floor a
domain exit is FAILED (the candidate goes to the out arrays for naming the term), an error is
UNDERFLOW, a rise of L is accepted. `tol` = (rtol, atol, floor, check_lyapunov, roundoff);
`stats` (STATS floats, kept across calls by the caller) holds the carried step proposal and
the counts. `held`: the cars' sigma is `sigma` throughout (else the law's at every stage, and
`sigma`, `vel`, `L` are the evaluation at the start). Under the packed steering limit (CLIP,
`controller.steering_limit: clip`) every slope is the steering-limited motion and every
step's result is projected onto |w| <= kappa_max |v| before it is evaluated, as in
integration/dopri5_steppers.py. With `switched` as well the cars are the switched system
(integration/switched.py, compiled in steering.py) with its modes in `modes` (m, 2), kept
across calls by the caller: the modes are decided at the period's start, every slope is the
field of the modes in force, a step whose switching functions cross is retried shorter to end
within the last EVENT_WINDOW of the first switch (an EVENT rejection), a mode found at its
switch at a step's start is re-decided once and the step retried, and the modes are
re-decided at the end of every accepted step, the slope there recomputed where one changed:
`dopri5.advance`'s rule with `switching`, decision for decision.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..integration.dopri5 import (
    A_MATRIX,
    B_ARRAY,
    E_ARRAY,
    EVENT_WINDOW,
    FAC_MAX,
    end_clamped,
    growth,
    shrunk,
)
from . import evaluation
from .evaluation import (
    BAD_SHAPE,
    HALF_LENGTH,
    KAPPA,
    M_AT,
    N_AT,
    car_motion,
    car_params,
    project_steering,
)
from .jit import HELPER, INLINE, JIT
from .steering import crossing, decide_modes, mode_margins, mode_motion

OK, FAILED, UNDERFLOW = 0, 1, 2
# stats entries
(H_NEXT, ACCEPTED, REJ_DOMAIN, REJ_ERROR, REJ_LYAPUNOV, AT_FLOOR, MIN_STEP, FAIL_AT,
 REJ_EVENT, SWITCHES) = range(10)
assert (REJ_ERROR, REJ_LYAPUNOV) == (REJ_DOMAIN + 1, REJ_DOMAIN + 2)  # _rejected's offsets
STATS = 10
# tol entries
RTOL, ATOL, FLOOR, CHECK_L, ROUNDOFF = range(5)
ACCEPT, RETRY, SHORTER = range(3)  # what `_event` makes of a step the error control accepted

@njit(**INLINE)
def _stage(y, k, weights, count, h, out) -> None:
    """out = y + h (w_0 k_0 + w_1 k_1 + ...), over the first `count` slopes, in order."""
    flat_y, flat_out = y.reshape(-1), out.reshape(-1)
    size = flat_y.shape[0]
    flat_k = k.reshape((k.shape[0], size))
    for c in range(size):
        acc = weights[0] * flat_k[0, c]
        for j in range(1, count):
            acc = acc + weights[j] * flat_k[j, c]
        flat_out[c] = flat_y[c] + h * acc


@njit(**INLINE)
def _error_norm(y, y_new, k, h, rtol, atol, current) -> float:
    """max(current, max_c |h sum_i E_i k_i[c]| / (atol + rtol max(|y|, |y_new|)))."""
    flat_y, flat_new = y.reshape(-1), y_new.reshape(-1)
    flat_k = k.reshape((7, flat_y.shape[0]))
    worst = current
    for c in range(flat_y.shape[0]):
        acc = E_ARRAY[0] * flat_k[0, c]
        for j in range(1, 7):
            acc = acc + E_ARRAY[j] * flat_k[j, c]
        scale = atol + rtol * max(abs(flat_y[c]), abs(flat_new[c]))
        ratio = abs(h * acc) / scale
        if not ratio <= worst:  # NaN propagates as "too large"
            worst = ratio if ratio == ratio else np.inf
    return worst


# The step-size rule is dopri5.py's own functions, compiled as they are.
_end_clamped, _growth, _shrunk = (njit(**INLINE)(rule) for rule in (end_clamped, growth, shrunk))


@njit(**INLINE)
def _retry(stats, reason, h, facmax, err, floor) -> tuple:
    """Count a step rejected for `reason` (1 domain, 2 error, 3 a rise of L: the stats
    entries REJ_DOMAIN, REJ_ERROR, REJ_LYAPUNOV in that order). (h, facmax, True) to retry
    with: the smaller step and no growth; below the floor (h, facmax, False) as they were."""
    stats[REJ_DOMAIN + reason - 1] += 1
    retry = _shrunk(h, err, reason == 2)
    if retry >= floor:
        return retry, 1.0, True
    return h, facmax, False


@njit(**INLINE)
def _accepted(stats, h) -> None:
    """Count an accepted step of size h."""
    stats[ACCEPTED] += 1
    stats[MIN_STEP] = min(stats[MIN_STEP], h)


@njit(**INLINE)
def _copy_evaluation(rows, f, nm, rows_to, f_to, nm_to) -> None:
    rows_to[:] = rows
    f_to[:] = f
    nm_to[:] = nm


@njit(**INLINE)
def _slopes(car_p, clip, switched, modes, held, sigma, x, rows, r_sigma, r_vel, r_g, kx, kb
            ) -> None:
    """The slope at x whose evaluation is `rows`: eq. (1) (steering-limited under `clip`, the
    field of the modes in force when `switched`) under the law's or the held sigma, the boid
    law (eq. 3)."""
    law = sigma if held else rows[r_sigma:r_vel]
    if switched:
        mode_motion(car_p[:, KAPPA], car_p[:, HALF_LENGTH], modes, x, law, kx)
    else:
        car_motion(car_p, clip, x, law, kx)
    kb[:] = rows[r_vel:r_g]


@njit(**INLINE)
def _switch(car_p, modes, held, sigma, x, rows, r_sigma, r_vel, atol, rtol, stats, kx) -> bool:
    """The modes re-decided at x whose evaluation is `rows` (`_SwitchedSystem.switch`): the
    changes counted, and where a mode changed the cars' slope kx recomputed under the new
    modes; whether one changed."""
    law = sigma if held else rows[r_sigma:r_vel]
    changed = decide_modes(car_p[:, KAPPA], x, law, atol, rtol, modes)
    if changed == 0:
        return False
    stats[SWITCHES] += changed
    mode_motion(car_p[:, KAPPA], car_p[:, HALF_LENGTH], modes, x, law, kx)
    return True


@njit(**HELPER)
def _event(car_p, modes, held, sigma, x, ev_rows, x_new, rows, r_sigma, r_vel, atol, rtol,
           stats, kx, h, floor, redecided, margins) -> tuple:
    """The switching rule after a step from x (evaluation `ev_rows`, slope kx[0]) to x_new
    (`rows`, kx[6]) that the error control accepted (`dopri5.advance` with `switching`):
    (RETRY, h) when a mode at its switch at the step's start was re-decided there and changed
    (kx[0] recomputed), (SHORTER, the step cut to end within the last EVENT_WINDOW of the
    first switch) when the step ran past it, both counted as EVENT rejections; else (ACCEPT,
    h) with the modes re-decided at x_new (kx[6] recomputed where one changed). `margins`
    (4, m, 2): the switching functions and tolerances at the two ends."""
    kappa = car_p[:, KAPPA]
    start, start_tols, end, end_tols = margins[0], margins[1], margins[2], margins[3]
    mode_margins(kappa, modes, x, sigma if held else ev_rows[r_sigma:r_vel], atol, rtol, start,
                 start_tols)
    mode_margins(kappa, modes, x_new, sigma if held else rows[r_sigma:r_vel], atol, rtol, end,
                 end_tols)
    reach = crossing(start, start_tols, end, end_tols)
    if reach == 0.0 and not redecided:  # a mode at its switch: re-decided, retried
        if _switch(car_p, modes, held, sigma, x, ev_rows, r_sigma, r_vel, atol, rtol, stats,
                   kx[0]):
            stats[REJ_EVENT] += 1
            return RETRY, h
    elif 0.0 < reach < 1.0 - EVENT_WINDOW and h > floor:
        stats[REJ_EVENT] += 1
        return SHORTER, max(floor, h * reach * (1 + EVENT_WINDOW / 4))
    _switch(car_p, modes, held, sigma, x_new, rows, r_sigma, r_vel, atol, rtol, stats, kx[6])
    return ACCEPT, h


@njit(**JIT)
def ideal_period(floats, ints, held, switched, cars, boids, sigma, vel, L, dt, tol, stats, modes,
                 out_cars, out_boids, rows, f, nm) -> int:
    """One period dt of `dopri5_steppers.AdaptiveIdealStepper` (`held` False) or
    `AdaptiveHeldSigmaStepper` (`held` True) from (cars, boids); the end state to out_cars,
    out_boids and its evaluation to (rows, f, nm) (OK), or the candidate that broke the
    domain at the floor (FAILED), or the last valid state at an underflow (UNDERFLOW; the time
    of failure, from the period's start, in stats[FAIL_AT]). `switched`: the steering limit's
    switched system, its modes in `modes` (module docstring). BAD_SHAPE for mismatched
    arrays."""
    m, n = cars.shape[0], boids.shape[0]
    r_sigma, r_vel, r_g, _, r_end = evaluation.row_offsets(n, m)
    if not (m == ints[M_AT] and n == ints[N_AT] and cars.shape[1] == 5 and boids.shape[1] == 2
            and sigma.shape[0] == m and sigma.shape[1] == 2 and vel.shape[0] == n
            and vel.shape[1] == 2 and out_cars.shape[0] == m and out_boids.shape[0] == n
            and rows.shape[0] == r_end and modes.shape[0] == m and modes.shape[1] == 2):
        return BAD_SHAPE
    car_p, clip = car_params(floats, ints, m)
    rtol, atol, floor = tol[RTOL], tol[ATOL], tol[FLOOR]
    check_lyapunov, roundoff = tol[CHECK_L] > 0 and not held, tol[ROUNDOFF]
    x, b = cars.copy(), boids.copy()
    xs, bs = np.empty((m, 5)), np.empty((n, 2))
    kx, kb = np.empty((7, m, 5)), np.empty((7, n, 2))
    ev_rows, ev_f, ev_nm = np.empty((r_end, 2)), np.empty((m, 3)), np.empty((n + m, m))
    st_rows, st_f, st_nm = np.empty((r_end, 2)), np.empty((m, 3)), np.empty((n + m, m))
    if held:  # the start's evaluation gives the boid law there
        evaluation.evaluate_into(floats, ints, x, b, ev_rows, ev_f, ev_nm)
        if not ev_rows[1, 1] > 0:
            out_cars[:] = x
            out_boids[:] = b
            return FAILED
    else:
        ev_rows[r_sigma:r_vel] = sigma
        ev_rows[r_vel:r_g] = vel
        ev_rows[0, 0] = L
    margins = np.empty((4, m if switched else 0, 2))  # the switching functions (`_event`)
    if switched:  # the modes at the period's start, under the law there or the held sigma
        stats[SWITCHES] += decide_modes(car_p[:, KAPPA], x, sigma, atol, rtol, modes)
    _slopes(car_p, clip, switched, modes, held, sigma, x, ev_rows, r_sigma, r_vel, r_g, kx[0],
            kb[0])
    done, facmax = 0.0, FAC_MAX
    h = min(stats[H_NEXT], dt)
    redecided = False  # the modes at this step's start re-decided once already
    while True:
        proposal = h
        h, last = _end_clamped(h, dt - done)
        reason, err, broke_stage = 0, 0.0, False  # reason 1 domain, 2 error, 3 lyapunov
        for stage in range(1, 6):
            _stage(x, kx, A_MATRIX[stage], stage, h, xs)
            _stage(b, kb, A_MATRIX[stage], stage, h, bs)
            evaluation.evaluate_into(floats, ints, xs, bs, st_rows, st_f, st_nm)
            if not st_rows[1, 1] > 0:
                reason, broke_stage = 1, True
                break
            _slopes(car_p, clip, switched, modes, held, sigma, xs, st_rows, r_sigma, r_vel, r_g,
                    kx[stage], kb[stage])
        if reason == 0:
            _stage(x, kx, B_ARRAY, 6, h, out_cars)
            project_steering(car_p, clip, out_cars)  # as dopri5_steppers._IdealSystem.project
            _stage(b, kb, B_ARRAY, 6, h, out_boids)
            evaluation.evaluate_into(floats, ints, out_cars, out_boids, rows, f, nm)
            if not rows[1, 1] > 0:
                reason = 1
            else:
                _slopes(car_p, clip, switched, modes, held, sigma, out_cars, rows, r_sigma, r_vel,
                        r_g, kx[6], kb[6])
                err = _error_norm(x, out_cars, kx, h, rtol, atol, 0.0)
                err = _error_norm(b, out_boids, kb, h, rtol, atol, err)
                if not err <= 1.0:
                    reason = 2
                elif check_lyapunov and not (ev_rows[0, 0] + roundoff
                                             * max(1.0, abs(ev_rows[0, 0])) >= rows[0, 0]):
                    reason = 3
        if reason == 0 and switched:
            action, h = _event(car_p, modes, held, sigma, x, ev_rows, out_cars, rows, r_sigma,
                               r_vel, atol, rtol, stats, kx, h, floor, redecided, margins)
            if action == RETRY:
                redecided = True
                continue
            if action == SHORTER:
                facmax = 1.0
                continue
            redecided = False
        if reason != 0:
            h, facmax, retrying = _retry(stats, reason, h, facmax, err, floor)
            if retrying:
                continue
            if reason == 1:
                if broke_stage:  # the candidate to name is the stage
                    out_cars[:] = xs
                    out_boids[:] = bs
                stats[FAIL_AT] = done
                return FAILED
            if reason == 2:
                out_cars[:] = x
                out_boids[:] = b
                _copy_evaluation(ev_rows, ev_f, ev_nm, rows, f, nm)
                stats[FAIL_AT] = done
                return UNDERFLOW
            stats[AT_FLOOR] += 1  # reason 3 at the floor: accept the valid state
        _accepted(stats, h)
        factor = _growth(err, facmax) if reason == 0 else 1.0
        if last:
            if reason == 0:
                stats[H_NEXT] = max(h * factor, proposal)
            return OK
        x[:] = out_cars
        b[:] = out_boids
        _copy_evaluation(rows, f, nm, ev_rows, ev_f, ev_nm)
        kx[0] = kx[6]
        kb[0] = kb[6]
        done += h
        if reason == 0:
            h *= factor
            facmax = FAC_MAX


@njit(**JIT)
def boid_period(floats, ints, cars, boids, vel, has_vel, dt, tol, stats, out) -> int:
    """One period dt of `dopri5_steppers.AdaptiveBoidStepper`: the boids alone, the cars held at
    `cars`, bounded by the boids' own barriers (WB, Q, S). `vel` is the boid law at `boids`
    when `has_vel`. `out` (n, 2) receives the end (OK), the candidate that broke a barrier at
    the floor (FAILED) or the last valid boids (UNDERFLOW). BAD_SHAPE for mismatched arrays."""
    n = boids.shape[0]
    if not (n == ints[N_AT] and boids.shape[1] == 2 and vel.shape[0] == n and vel.shape[1] == 2
            and out.shape[0] == n and cars.shape[0] == ints[M_AT] and cars.shape[1] == 5):
        return BAD_SHAPE
    rtol, atol, floor = tol[RTOL], tol[ATOL], tol[FLOOR]
    b, bs, kb = boids.copy(), np.empty((n, 2)), np.empty((7, n, 2))
    if has_vel:
        kb[0] = vel
    elif evaluation.boid_velocity_into(floats, ints, cars, b, kb[0]) <= 0:
        out[:] = b
        return FAILED
    done, facmax = 0.0, FAC_MAX
    h = min(stats[H_NEXT], dt)
    while True:
        proposal = h
        h, last = _end_clamped(h, dt - done)
        reason, err, broke_stage = 0, 0.0, False
        for stage in range(1, 6):
            _stage(b, kb, A_MATRIX[stage], stage, h, bs)
            if evaluation.boid_velocity_into(floats, ints, cars, bs, kb[stage]) <= 0:
                reason, broke_stage = 1, True
                break
        if reason == 0:
            _stage(b, kb, B_ARRAY, 6, h, out)
            if evaluation.boid_velocity_into(floats, ints, cars, out, kb[6]) <= 0:
                reason = 1
            else:
                err = _error_norm(b, out, kb, h, rtol, atol, 0.0)
                if not err <= 1.0:
                    reason = 2
        if reason != 0:
            h, facmax, retrying = _retry(stats, reason, h, facmax, err, floor)
            if retrying:
                continue
            stats[FAIL_AT] = done
            if reason == 1:
                if broke_stage:
                    out[:] = bs
                return FAILED
            out[:] = b
            return UNDERFLOW
        _accepted(stats, h)
        factor = _growth(err, facmax)
        if last:
            stats[H_NEXT] = max(h * factor, proposal)
            return OK
        b[:] = out
        kb[0] = kb[6]
        done += h
        h *= factor
        facmax = FAC_MAX
