"""The per-step work around the LbCS kernels, compiled: the monitor's update and the MuJoCo
state readout, each one call per control step, the contact scan's common case, and the
boid-boid clearance sampled at the record times.

    code, boid_walls = monitor_step(params, scalars, boid_radius, acc, counts, last, car_state,
                                    boid_pos, S_raw, M_raw, min_Q, t, last_t, boid_walls,
                                    steer_in, compute_steer, steer, command)
    finite = read_cars(qpos, qvel, adr, geometry, theta, state, slip, max_slip, max_residual,
                       previous, sigma, dt, track, error_sq, command_sq)
    hit = any_collision(contact_geom, collides)
    clearance = nearest_clearance(boid_pos, radius, k, dist, clear)

Each is the numpy reference's arithmetic written out per car and per boid, in its order of
operations (record.monitor.Monitor.update with its trackers and lbcs.kinematics' `steering_angle`;
mujoco_backend.CarReadout.read, `_position_law_residual` and `_AccelerationTracker.update`;
the first test of ContactLog.update; Monitor.sample's k nearest neighbours, found on a grid
instead of a KD-tree, or the closest pair where every boid has one radius). Minima and maxima
follow np.minimum / np.maximum, a NaN on either side giving NaN. The wrappers
(monitor.CompiledMonitor, readout.CompiledReadout) own the arrays; the tolerances and speeds
of monitor.py come in `scalars` at run time, so a cached kernel never keeps an old constant.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, types

from .jit import INLINE, JIT

# Rows of `acc` (float, (MONITOR_ROWS, m)): each row is one Monitor or tracker field.
(MIN_BOIDS, MIN_CARS, MIN_WALLS, MAX_SPEED, MAX_YAW, MAX_STEER, INSIDE_SINCE, PATH, STALL,
 EFFORT) = range(10)
MONITOR_ROWS = 10
# Rows of `counts` (int64, (COUNT_ROWS, m)).
VIOLATED, AT_LIMIT, CLOSE = range(3)
COUNT_ROWS = 3
# Rows of `params` (float, (PARAM_ROWS, m)): per car.
P_RADIUS, P_V_MAX, P_W_MAX, P_PHI_MAX, P_WHEELBASE, P_TARGET_X, P_TARGET_Y, P_TOLERANCE = \
    range(8)
PARAM_ROWS = 8
# Entries of `scalars`: workspace, then monitor.py's constants.
S_WIDTH, S_HEIGHT, S_HOLD_SPEED, S_STEER_TOLERANCE, S_DISCOMFORT, S_STALL_SPEED, \
    S_STANDSTILL = range(7)
SCALARS = 7
# Bits of monitor_step's code.
TOUCHING = 1  # a boid touches a wall, or min Q <= 0 (or NaN): the overlap scan must run
COMMAND_FINITE = 2  # every entry of the command is finite


@njit(**INLINE)
def _min(a: float, b: float) -> float:
    """np.minimum(a, b): a if a <= b or a is NaN, else b (NaN wins)."""
    return a if (a <= b or a != a) else b


@njit(**INLINE)
def _max(a: float, b: float) -> float:
    """np.maximum(a, b): a if a >= b or a is NaN, else b (NaN wins)."""
    return a if (a >= b or a != a) else b


@njit(**INLINE)
def _clearance(half_gap: float, radius_sum: float) -> float:
    """Disk clearance sqrt(max(2 h + r^2, 0)) - r from a pair potential h = (|a - b|^2 - r^2)/2
    (monitor._clearance)."""
    square = 2.0 * half_gap + radius_sum * radius_sum
    return math.sqrt(_max(square, 0.0)) - radius_sum


@njit(**INLINE)
def _wall(x: float, y: float, r: float, width: float, height: float) -> float:
    """min(x - r, y - r, b1 - x - r, b2 - y - r): the disk's distance to the nearest wall."""
    return _min(_min(_min(x - r, y - r), width - x - r), height - y - r)


@njit(**JIT)
def monitor_step(params, scalars, boid_radius, acc, counts, last, car_state, boid_pos, S_raw, M_raw,
                 min_Q, t, last_t, boid_walls, steer_in, compute_steer, steer, command):
    """One control step of the monitor, in place (monitor.Monitor.update). Per car k:

    - steer_k = atan(P_k w_k / v_k) where |v_k| >= hold speed, else 0 (`steering_angle`),
      into `steer`; with `compute_steer` False it is `steer_in`'s;
    - clearances: to the boids min_i sqrt(max(2 S_ik + (rb_i + rv_k)^2, 0)) - (rb_i + rv_k),
      to the cars the same over M_kl (m > 1), to the walls min WV_ks; running minima;
    - running maxima of |v_k| / v_max, |w_k| / w_max, |steer_k| / phi_max; counts of
      |steer_k| / phi_max > 1 + tol (violated) and >= 1 - tol (at the limit); the steering
      ratio is 0 where |v_k| < standstill speed;
    - inside_since: NaN while |p_k - target_k| > tolerance, else the first t inside;
    - since `last_t` (if t > last_t, dt = t - last_t): path += |p_k - p_k(last)|,
      effort += ((v_k - v_k(last))^2 + (w_k - w_k(last))^2) / dt^2 dt, stall += dt where
      |v_k| < stall speed outside the tolerance; close += (nearest clearance < discomfort);
      `last` = the state.

    Boids: the minimum over i of min WB_is folded into `boid_walls` (Python's min). Returns
    (code, boid_walls): code has TOUCHING when a WB_is <= 0 or not min_Q > 0, COMMAND_FINITE
    when every command entry is finite."""
    m, n = car_state.shape[0], boid_pos.shape[0]
    width, height = scalars[S_WIDTH], scalars[S_HEIGHT]
    hold, tolerance = scalars[S_HOLD_SPEED], scalars[S_STEER_TOLERANCE]
    above, below = 1.0 + tolerance, 1.0 - tolerance
    code = COMMAND_FINITE
    for k in range(command.shape[0]):
        for c in range(command.shape[1]):
            if not math.isfinite(command[k, c]):
                code = 0
    moved = t > last_t  # False for the first step (last_t NaN)
    dt = t - last_t
    for k in range(m):
        r = params[P_RADIUS, k]
        px, py, v, w = car_state[k, 0], car_state[k, 1], car_state[k, 3], car_state[k, 4]
        nearest = math.inf
        if n > 0:
            nearest = _clearance(S_raw[0, k], boid_radius[0] + r)
            for i in range(1, n):
                nearest = _min(nearest, _clearance(S_raw[i, k], boid_radius[i] + r))
            acc[MIN_BOIDS, k] = _min(acc[MIN_BOIDS, k], nearest)
        if m > 1:
            to_cars = _clearance(M_raw[k, 0], r + params[P_RADIUS, 0])
            for j in range(1, m):
                to_cars = _min(to_cars, _clearance(M_raw[k, j], r + params[P_RADIUS, j]))
            acc[MIN_CARS, k] = _min(acc[MIN_CARS, k], to_cars)
            nearest = _min(nearest, to_cars)
        acc[MIN_WALLS, k] = _min(acc[MIN_WALLS, k], _wall(px, py, r, width, height))
        acc[MAX_SPEED, k] = _max(acc[MAX_SPEED, k], abs(v) / params[P_V_MAX, k])
        acc[MAX_YAW, k] = _max(acc[MAX_YAW, k], abs(w) / params[P_W_MAX, k])
        if compute_steer:
            s = math.atan(params[P_WHEELBASE, k] * w / v) if abs(v) >= hold else 0.0
        else:
            s = steer_in[k]
        steer[k] = s
        ratio = abs(s) / params[P_PHI_MAX, k] if abs(v) >= scalars[S_STANDSTILL] else 0.0
        acc[MAX_STEER, k] = _max(acc[MAX_STEER, k], ratio)
        counts[VIOLATED, k] += 1 if ratio > above else 0
        counts[AT_LIMIT, k] += 1 if ratio >= below else 0
        dx, dy = px - params[P_TARGET_X, k], py - params[P_TARGET_Y, k]
        outside = math.sqrt(dx * dx + dy * dy) > params[P_TOLERANCE, k]
        if outside:
            acc[INSIDE_SINCE, k] = math.nan
        elif math.isnan(acc[INSIDE_SINCE, k]):
            acc[INSIDE_SINCE, k] = t
        if moved:
            acc[PATH, k] += math.hypot(px - last[k, 0], py - last[k, 1])
            rate_v, rate_w = (v - last[k, 3]) / dt, (w - last[k, 4]) / dt
            acc[EFFORT, k] += (rate_v * rate_v + rate_w * rate_w) * dt
            acc[STALL, k] += dt * (1.0 if (abs(v) < scalars[S_STALL_SPEED] and outside) else 0.0)
        counts[CLOSE, k] += 1 if nearest < scalars[S_DISCOMFORT] else 0
        for c in range(5):
            last[k, c] = car_state[k, c]
    if n > 0:
        touching = not min_Q > 0
        walls = _wall(boid_pos[0, 0], boid_pos[0, 1], boid_radius[0], width, height)
        touching |= walls <= 0
        for i in range(1, n):
            wall = _wall(boid_pos[i, 0], boid_pos[i, 1], boid_radius[i], width, height)
            touching |= wall <= 0
            walls = _min(walls, wall)
        if walls < boid_walls:
            boid_walls = walls
        if touching:
            code |= TOUCHING
    return code, boid_walls


@njit(**INLINE)
def _keep_nearest(d: float, c: float, count: int, k: int, dist, clear) -> int:
    """Insert the pair (distance d, clearance c) into the k nearest so far (`dist`, `clear`,
    the first `count` sorted by distance) if it is one of them; returns the new count."""
    if count < k:
        slot = count
        count += 1
    elif d < dist[k - 1]:
        slot = k - 1
    else:
        return count
    while slot > 0 and dist[slot - 1] > d:
        dist[slot], clear[slot] = dist[slot - 1], clear[slot - 1]
        slot -= 1
    dist[slot], clear[slot] = d, c
    return count


@njit(**JIT)
def nearest_clearance(boid_pos, radius, k, dist, clear) -> float:
    """min over boids i, and over the k boids j != i nearest to i by centre distance, of
    |b_i - b_j| - (rb_i + rb_j): monitor.Monitor.sample's k-nearest-neighbour clearance
    (KD-tree there). NaN when a position is not finite; inf for fewer than two boids.

    Where every boid has the same radius r it is the closest pair's (`_closest_pair`), the
    same float: each boid's nearest neighbour is among its k, so the minimum over those pairs
    is the minimum over all pairs, and the clearance fl(fl(sqrt(d^2)) - fl(r + r)) of a pair
    grows with its d^2, computed alike for (i, j) and (j, i). Radii that differ need the k
    nearest themselves (`_knn_clearance`): a big boid may be closest by clearance to one
    that is not among its k nearest by centre distance."""
    n = boid_pos.shape[0]
    for i in range(n):
        if not (math.isfinite(boid_pos[i, 0]) and math.isfinite(boid_pos[i, 1])):
            return math.nan
    if n < 2 or k < 1:
        return math.inf
    equal = True
    for i in range(1, n):
        equal = equal and radius[i] == radius[0]
    if equal:
        return math.sqrt(_closest_pair(boid_pos)) - (radius[0] + radius[0])
    return _knn_clearance(boid_pos, radius, k, dist, clear)


@njit(**INLINE)
def _closest_pair(boid_pos) -> float:
    """The least squared centre distance over pairs of boids (n >= 2): the boids sorted along
    the axis of their box's longer side, each compared with those after it until the gap
    along that axis alone reaches the least so far."""
    n = boid_pos.shape[0]
    span_x = boid_pos[:, 0].max() - boid_pos[:, 0].min()
    span_y = boid_pos[:, 1].max() - boid_pos[:, 1].min()
    axis = 0 if span_x >= span_y else 1
    other = 1 - axis
    order = np.argsort(boid_pos[:, axis])
    best = math.inf
    for a in range(n - 1):
        i = order[a]
        ui, vi = boid_pos[i, axis], boid_pos[i, other]
        for b in range(a + 1, n):
            j = order[b]
            du = ui - boid_pos[j, axis]
            if du * du >= best:  # sorted: every later boid is at least as far along the axis
                break
            dv = vi - boid_pos[j, other]
            d2 = du * du + dv * dv
            if d2 < best:
                best = d2
    return best


@njit(**INLINE)
def _knn_clearance(boid_pos, radius, k, dist, clear) -> float:
    """`nearest_clearance` for finite positions of n >= 2 boids, k >= 1, on a uniform grid over
    the boids' bounding box, about one boid per cell of side h: each i visits the rings of
    cells around its own (Chebyshev distance r = 0, 1, ...) and keeps its k nearest so far
    (`dist`, `clear`, k floats each); it stops after ring r once it has k within r h, since
    every boid beyond ring r is farther than r h."""
    n = boid_pos.shape[0]
    x0, x1, y0, y1 = boid_pos[0, 0], boid_pos[0, 0], boid_pos[0, 1], boid_pos[0, 1]
    for i in range(1, n):
        x0, x1 = min(x0, boid_pos[i, 0]), max(x1, boid_pos[i, 0])
        y0, y1 = min(y0, boid_pos[i, 1]), max(y1, boid_pos[i, 1])
    # Side: ~one boid per cell of the box, at least 1/n of its longer edge (so at most
    # ~3n + 1 cells however flat the box).
    side = max(math.sqrt((x1 - x0) * (y1 - y0) / n), max(x1 - x0, y1 - y0) / n, 1e-12)
    gx, gy = int((x1 - x0) / side) + 1, int((y1 - y0) / side) + 1
    cell = np.empty(n, dtype=np.int64)
    start = np.zeros(gx * gy + 1, dtype=np.int64)
    for i in range(n):
        cx = min(int((boid_pos[i, 0] - x0) / side), gx - 1)
        cy = min(int((boid_pos[i, 1] - y0) / side), gy - 1)
        cell[i] = cx + gx * cy
        start[cell[i] + 1] += 1
    for c in range(gx * gy):
        start[c + 1] += start[c]
    order, filled = np.empty(n, dtype=np.int64), start[:-1].copy()
    for i in range(n):
        order[filled[cell[i]]] = i
        filled[cell[i]] += 1
    best = math.inf
    for i in range(n):
        xi, yi, ri = boid_pos[i, 0], boid_pos[i, 1], radius[i]
        cx, cy = cell[i] % gx, cell[i] // gx
        count = 0
        for r in range(max(gx, gy)):
            for dy in range(-r, r + 1):
                y = cy + dy
                if y < 0 or y >= gy:
                    continue
                step = 1 if (dy == -r or dy == r) else 2 * r  # the ring only
                for dx in range(-r, r + 1, max(step, 1)):
                    x = cx + dx
                    if x < 0 or x >= gx:
                        continue
                    c = x + gx * y
                    for q in range(start[c], start[c + 1]):
                        j = order[q]
                        if j == i:
                            continue
                        ex, ey = xi - boid_pos[j, 0], yi - boid_pos[j, 1]
                        d = math.sqrt(ex * ex + ey * ey)
                        count = _keep_nearest(d, d - (ri + radius[j]), count, k, dist, clear)
            if count == k and dist[k - 1] <= r * side:
                break
        for q in range(count):
            best = _min(best, clear[q])
    return best


@njit(**INLINE)
def _wrap(angle: float) -> float:
    """(angle + pi) mod 2 pi - pi, the mod taking the divisor's sign (mujoco_backend._wrap)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


@njit(**JIT)
def read_cars(qpos, qvel, adr, geometry, theta, state, slip, max_slip, max_residual, previous,
              sigma, dt, track, error_sq, command_sq) -> bool:
    """The cars' states from MuJoCo's qpos, qvel, in place (CarReadout.read and what folds
    it in). False, touching nothing, when a qpos entry is not finite. Per car k, with the free
    joint at qpos adr[k, 0] (x y z qw qx qy qz) and qvel adr[k, 1] (vx vy vz world, angular
    velocity in the body frame), rear axle offset a = geometry[k, 0], half length geometry[k, 1]:

    - yaw = atan2(2 (qw qz + qx qy), 1 - 2 (qy^2 + qz^2)); theta += wrap(yaw - theta);
    - w = R e_z . omega, R e_z = (2 (qx qz - qw qy), 2 (qy qz + qw qx), 1 - 2 (qx^2 + qy^2));
    - rear axle velocity u = (vx, vy) - a w n, h = (cos theta, sin theta), n = (-sin, cos);
      v = u . h, slip = u . n; state = (x, y, theta, v, w);
    - max_slip = max(max_slip, |slip|); max_residual = max(max_residual, |(vx, vy) -
      (v cos th - (L/2) w sin th, v sin th + (L/2) w cos th)|) (eq. 1's position law);
    - with `track`: error_sq += ((state - previous)[v, w] / dt - sigma)^2,
      command_sq += sigma^2 (_AccelerationTracker)."""
    for j in range(qpos.shape[0]):
        if not math.isfinite(qpos[j]):
            return False
    for k in range(theta.shape[0]):
        a, d = adr[k, 0], adr[k, 1]
        qw, qx, qy, qz = qpos[a + 3], qpos[a + 4], qpos[a + 5], qpos[a + 6]
        yaw = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
        th = theta[k] + _wrap(yaw - theta[k])
        theta[k] = th
        w = (2.0 * (qx * qz - qw * qy) * qvel[d + 3] + 2.0 * (qy * qz + qw * qx) * qvel[d + 4]
             + (1.0 - 2.0 * (qx * qx + qy * qy)) * qvel[d + 5])
        cos, sin = math.cos(th), math.sin(th)
        turn = geometry[k, 0] * w
        ux, uy = qvel[d] - turn * -sin, qvel[d + 1] - turn * cos
        v = ux * cos + uy * sin
        lateral = ux * -sin + uy * cos
        state[k, 0], state[k, 1], state[k, 2] = qpos[a], qpos[a + 1], th
        state[k, 3], state[k, 4] = v, w
        slip[k] = lateral
        max_slip[k] = _max(max_slip[k], abs(lateral))
        half = geometry[k, 1]
        ex = qvel[d] - (v * cos - half * w * sin)
        ey = qvel[d + 1] - (v * sin + half * w * cos)
        max_residual[k] = _max(max_residual[k], math.sqrt(ex * ex + ey * ey))
        if track:
            for c in range(2):
                achieved = (state[k, 3 + c] - previous[k, 3 + c]) / dt
                error = achieved - sigma[k, c]
                error_sq[k, c] += error * error
                command_sq[k, c] += sigma[k, c] * sigma[k, c]
    return True


@njit(**JIT)
def any_collision(contact_geom, collides) -> bool:
    """Whether a contact joins two geoms that both collide (neither is the ground): the
    first test of ContactLog.update, over MuJoCo's contact.geom (ncon, 2)."""
    for c in range(contact_geom.shape[0]):
        if collides[contact_geom[c, 0]] and collides[contact_geom[c, 1]]:
            return True
    return False


@njit(**JIT)
def largest_moves(cars_before, cars_after, boids_before, boids_after, out) -> None:
    """monitor.SpeedTracker's one pass: out = (the largest squared displacement of a boid,
    that boid, the largest squared displacement of a car centre) over one control period."""
    best, index = 0.0, -1.0
    for i in range(boids_after.shape[0]):
        dx = boids_after[i, 0] - boids_before[i, 0]
        dy = boids_after[i, 1] - boids_before[i, 1]
        moved = dx * dx + dy * dy
        if moved > best or index < 0:
            best, index = moved, float(i)
    car = 0.0
    for k in range(cars_after.shape[0]):
        dx = cars_after[k, 0] - cars_before[k, 0]
        dy = cars_after[k, 1] - cars_before[k, 1]
        car = max(car, dx * dx + dy * dy)
    out[0], out[1], out[2] = best, index, car


_F1, _F2 = types.float64[::1], types.float64[:, ::1]
_I2 = types.int64[:, ::1]
_F8, _B = types.float64, types.boolean
# The caller's arrays are taken read-only in any layout (engine.py's convention).
_IN1 = types.Array(types.float64, 1, "A", readonly=True)
_IN2 = types.Array(types.float64, 2, "A", readonly=True)
_GEOM = types.Array(types.int32, 2, "A", readonly=True)
READ_CARS_SIGNATURE = (_IN1, _IN1, _I2, _F2, _F1, _F2, _F1, _F1, _F1, _IN2, _IN2, _F8, _B, _F2,
                       _F2)
ENTRY_POINTS = (
    (monitor_step, (_F2, _F1, _F1, _F2, _I2, _F2, _IN2, _IN2, _IN2, _IN2, _F8, _F8, _F8, _F8,
                    _IN1, _B, _F1, _IN2)),
    (read_cars, READ_CARS_SIGNATURE),
    (any_collision, (_GEOM, types.Array(types.boolean, 1, "C", readonly=True))),
    (nearest_clearance, (_IN2, _F1, types.int64, _F1, _F1)),
    (largest_moves, (_IN2, _IN2, _IN2, _IN2, _F1)),
)
