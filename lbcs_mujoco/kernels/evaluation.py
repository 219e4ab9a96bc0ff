"""One LbCS evaluation as numba kernels: the compiled twin of `controller.Controller`.

    floats, ints = pack(controller)              # parameters and work, once per controller
    ok = evaluate_into(floats, ints, car_state, boid_pos, rows, f, nm)
    code = boid_velocity_into(floats, ints, car_state, boid_pos, velocity)
    code = barriers_hold(floats, ints, car_state, boid_pos)

Each kernel implements docs/math.md term by term, with its names (WV, U, M, Q, S, K,
H, f, g, Lx), and the same model choices as the numpy reference: a zero gain switches its term
off (it adds nothing and is not part of the domain; the *_raw outputs keep it), and with an
`interaction_radius` r_c each boid pair term beta/Q_ij becomes beta (1/Q_ij - 1/Q_c,ij) S(t_ij)
for |b_i - b_j| <= r_c and 0 beyond, Q_c,ij = (r_c^2 - (rb_i + rb_j)^2)/2, S the smoothstep
over [r_c - w, r_c] of `cutoff.py` (`interaction_width` w; w = 0: S = 1, the shifted
truncation).

The options beyond the paper that change L or the laws are compiled too (options.py,
docs/math.md): `avoid_range` and `car_range` (`_ranged`: psi(S) = u^3 / S in place of 1/S,
-psi'(S) in place of 1/S^2), `weight_floor` (R_i + r0 as the avoidance weight), `circulation`
(in `_car_laws`), `cruise` (the column CRUISE: the attraction factor 1/sqrt(1 + d^2/c^2)) and
`speed_guard` (the columns GUARD, GUARD_RATE, in `_car_laws`).

Few arguments (a compiled call costs ~1 us to enter, ~50 ns more per array): `floats` holds the
parameters (per car `car_p` (m, CAR_COLUMNS), per boid `boid_p` (n, BOID_COLUMNS), `scalars`)
and then the float work parts, `ints` the sizes, the parts' offsets, each boid's swarm and the
grid's work. Both are allocated once per controller, so an evaluation allocates nothing. An
evaluation's outputs are three arrays whose row slices are the Evaluation's fields (`rows`:
`row_offsets`; `f` (m, 3); `nm` (n + m, m): S_raw above M_raw). A kernel checks the shapes it
is given against `ints` (the arrays are not bounds-checked) and reports a mismatch.

Boid pairs: all pairs in tiles of TILE rows, each row summing its columns in order j = 0..n-1
(the inner loop runs over the tile's rows, so it vectorises without fastmath); with a cut-off,
a uniform grid of cells of side >= r_c visited with a half stencil, each pair once. Sums do
not depend on how the rows are tiled; they differ from numpy's order only by round-off.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .jit import HELPER, INLINE, JIT
from .steering import limited_rates, project_steering_into, steering_limited_car_derivative


def column_starts(*widths: int) -> tuple[int, ...]:
    """The first column of each block of `widths`, in order, then the total width: a packed
    parameter row's layout read from one ordered table of widths."""
    starts = [0]
    for width in widths:
        starts.append(starts[-1] + width)
    return tuple(starts)


# car_p columns (per car), in this order and of these widths
(RV, V_MAX_SQ, W_MAX_SQ, TAU, VARPHI, XI, DELTA, TARGET, HALF_LENGTH, KAPPA, CRUISE, GUARD,
 GUARD_RATE, CAR_COLUMNS) = column_starts(
    1,  # RV: the protective disk's radius rv
    1, 1,  # V_MAX_SQ, W_MAX_SQ: v_max^2, w_max^2
    4,  # TAU: the wall gains, left, bottom, right, top
    1,  # VARPHI: the car-car gain
    2,  # XI: the speed and yaw-rate bound gains
    2,  # DELTA: the damping of v and w
    3,  # TARGET: p_k1, p_k2, p_k3
    1,  # HALF_LENGTH: L / 2
    1,  # KAPPA: kappa_max = tan(phi_max) / P, read under the steering limit only (steering.py)
    1,  # CRUISE: the scale c of the `cruise` attraction (0: the paper's |p - target|^2 / 2)
    2,  # GUARD: the `speed_guard` caps of v and w
    1,  # GUARD_RATE: the speed guard's 1/dt (0: off)
)
# boid_p columns (per boid)
RB, GAMMA, ETA, BETA, SIGMA, ALPHA, SWARM_WEIGHT, BOID_COLUMNS = column_starts(
    1,  # RB: the radius rb
    1,  # GAMMA: the attraction to the swarm's centroid
    4,  # ETA: the wall gains, left, bottom, right, top
    1,  # BETA: the boid-boid gain
    1,  # SIGMA: the boid-car gain
    2,  # ALPHA: the mobility of x and y
    1,  # SWARM_WEIGHT: 1/n_S of the boid's own swarm
)
# scalars entries: workspace, cut-off radius (0: all pairs), mode (1: exact), the switch's scale
# 1/(r_c^2 - (r_c - w)^2) (`cutoff.band_scale`; 0: no switch, the shifted truncation),
# steering limit (1: clip), then the options beyond the paper (0: off; options.py):
# avoid_range, weight_floor r0, circulation c, car_range
(WIDTH, HEIGHT, RADIUS, EXACT, BAND, CLIP, AVOID_RANGE, WEIGHT_FLOOR, CIRCULATION,
 CAR_RANGE) = range(10)
SCALARS = 10
# An evaluation's rows[0] = (L, dL/dt), rows[1] = (min Q over all pairs, 1.0 if in the domain
# else 0.0); then sigma, boid_vel, g, boid_grad (`row_offsets`).
BAD_SHAPE = -1  # what boid_velocity_into and barriers_hold return for mismatched arrays

TILE = 16  # rows per all-pairs tile
_TILE_SLOTS = 11  # tile buffer: 7 accumulators and 4 row columns, TILE entries each
_INF = np.inf
_SLOTS = 5  # the cut-off grid's entries per sorted boid and part (`_near_pairs`)


# -- parameters and work arrays ---------------------------------------------------------------

# The int array ints: m, n, then the float array's parts' offsets (part W is
# floats[ints[W]:ints[W + 1]]; sizes: `pack`), whether the pair sums are kept (`_boid_terms`),
# each boid's swarm and the grid's work.
M_AT, N_AT = 0, 1
(W_CP, W_BP, W_SP, W_WV, W_U, W_K, W_G, W_V, W_DP3, W_X, W_Y, W_RB, W_RB_BETA, W_ON, W_R, W_E,
 W_H, W_WALL_SUM, W_WALL_GRAD, W_INV_S, W_DBC, W_CAR_COEF, W_SUM_INV_S, W_INV_SUM, W_PLAIN,
 W_WEIGHTED, W_LAW, W_CENTROID, W_MEAN, W_TILE, W_SORTED, W_PAPER_F, W_S, W_CAR_BOIDS,
 W_PAIR_MIN) = range(2, 37)
KEPT_AT = 38
SWARM_AT = 39


@njit(**JIT)
def row_offsets(n: int, m: int) -> tuple:
    """First rows of sigma (m), boid_vel (n), g (m), boid_grad (n) in an evaluation's `rows`
    array, and its row count (the first two rows hold the scalars)."""
    return 2, 2 + m, 2 + m + n, 2 + 2 * m + n, 2 + 2 * m + 2 * n


@njit(**JIT)
def _cell_capacity(n: int) -> int:
    """Most cells the cut-off grid may use (its cell side grows beyond r_c to stay within)."""
    return 2 * n + 16


def pack(car_p: np.ndarray, boid_p: np.ndarray, scalars: np.ndarray, swarm_index: np.ndarray,
         swarms: int) -> tuple[np.ndarray, np.ndarray]:
    """(floats, ints) for the kernels: the parameters car_p (m, CAR_COLUMNS), boid_p (n,
    BOID_COLUMNS), scalars (SCALARS,), each boid's swarm, followed by zeroed work."""
    m, n = car_p.shape[0], boid_p.shape[0]
    sizes = (m * CAR_COLUMNS, n * BOID_COLUMNS, SCALARS,
             4 * m, 2 * m, m, m, m, 3 * m,  # WV, U, K, G, V, (p - target, theta - p3)
             n, n, n, n, n, n, 2 * n,  # x, y, rb, R beta, pair switch, R, e = b - c_S
             n, n, 2 * n,  # H, sum eta/WB, wall gradient
             n * m, 2 * n * m, n * m, n,  # 1/S, b - p, R sigma/S^2, sum 1/S
             n, 2 * n, 2 * n,  # pair sums: 1/Q (shifted with a cut-off), plain, weighted
             2 * n, 2 * swarms, 2 * swarms,  # the law's gradient, centroids, swarm means
             _TILE_SLOTS * TILE, 2 * _SLOTS * n,  # all-pairs tile; the grid's sorted boids, sums
             3 * m, n * m,  # the paper law's f, S when no evaluation asks for it
             2 * m,  # the boid term of f_k1, f_k2
             2)  # the pair minima of the kept sums
    ints = np.zeros(SWARM_AT + n + 3 * n + _cell_capacity(n) + 1, dtype=np.int64)
    ints[M_AT], ints[N_AT] = m, n
    ints[W_CP:KEPT_AT] = np.concatenate([[0], np.cumsum(sizes)])
    ints[SWARM_AT:SWARM_AT + n] = swarm_index
    floats = np.zeros(int(ints[KEPT_AT - 1]))
    floats[ints[W_CP]:ints[W_CP + 1]] = car_p.ravel()
    floats[ints[W_BP]:ints[W_BP + 1]] = boid_p.ravel()
    floats[ints[W_SP]:ints[W_SP + 1]] = scalars
    return floats, ints


@njit(**HELPER)
def _params(floats, ints) -> tuple:
    """(m, n, car_p, boid_p, swarm_of, scalars) as views of the packed arrays."""
    m, n = ints[M_AT], ints[N_AT]
    car_p = floats[ints[W_CP]:ints[W_CP + 1]].reshape((m, CAR_COLUMNS))
    boid_p = floats[ints[W_BP]:ints[W_BP + 1]].reshape((n, BOID_COLUMNS))
    return m, n, car_p, boid_p, ints[SWARM_AT:SWARM_AT + n], floats[ints[W_SP]:ints[W_SP + 1]]


@njit(**HELPER)
def _grid_arrays(ints: np.ndarray, n: int) -> tuple:
    """The int array's (order, cell, close, start) views for the cut-off grid."""
    o = SWARM_AT + n
    return ints[o:o + n], ints[o + n:o + 2 * n], ints[o + 2 * n:o + 3 * n], ints[o + 3 * n:]


# -- potentials -------------------------------------------------------------------------------


@njit(**INLINE)
def _ranged(S, radius_sum, avoid_range) -> tuple:
    """(psi(S), -psi'(S)) of the ranged barrier psi = u^3 / S, u = max(0, 1 - S / S_c),
    S_c = a (2 rs + a) / 2 (options.ranged_reciprocal, docs/math.md "Avoidance with a range")."""
    cutoff = 0.5 * avoid_range * (2.0 * radius_sum + avoid_range)
    u = 1.0 - S / cutoff
    if not u > 0:
        return 0.0, 0.0
    return (u * u * u) / S, ((u * u) / (S * S)) * (u + 3.0 * S / cutoff)


@njit(**INLINE)
def _wall_term(eta, wall, ok, total) -> tuple:
    """One wall of a boid: (whether `ok` and WB > 0, total + eta / WB, eta / WB^2, the size of
    its gradient); a zero gain adds nothing and leaves `ok` (0.0 for the gradient)."""
    if eta > 0:
        return ok and wall > 0, total + eta / wall, eta / (wall * wall)
    return ok, total, 0.0


@njit(**INLINE)
def _barrier_sum(weights, barriers, ok) -> tuple:
    """(sum_s w_s / B_s over the positive weights, in order; `ok` and every such B_s > 0):
    a car's walls (tau, WV) or speed bounds (xi, U)."""
    total = 0.0
    for s in range(weights.shape[0]):
        if weights[s] > 0:
            ok = ok and barriers[s] > 0
            total += weights[s] / barriers[s]
    return total, ok


@njit(**INLINE)
def _car_terms(car_p, scalars, cars, floats, ints, M_raw) -> bool:
    """WV, U, M (raw, inf on the diagonal), K, G, V and (p - target, theta - p3) into the work
    array; whether every switched-on WV, U, M is > 0 (docs/math.md, "The Lyapunov function")."""
    m = cars.shape[0]
    WV = floats[ints[W_WV]:ints[W_WV + 1]]
    U = floats[ints[W_U]:ints[W_U + 1]]
    K = floats[ints[W_K]:ints[W_K + 1]]
    G = floats[ints[W_G]:ints[W_G + 1]]
    V = floats[ints[W_V]:ints[W_V + 1]]
    dp3 = floats[ints[W_DP3]:ints[W_DP3 + 1]]
    b1, b2 = scalars[WIDTH], scalars[HEIGHT]
    ok = True
    for k in range(m):
        rv = car_p[k, RV]
        px, py = cars[k, 0], cars[k, 1]
        WV[4 * k] = px - rv
        WV[4 * k + 1] = py - rv
        WV[4 * k + 2] = (b1 - px) - rv
        WV[4 * k + 3] = (b2 - py) - rv
        v, w = cars[k, 3], cars[k, 4]
        U[2 * k] = 0.5 * (car_p[k, V_MAX_SQ] - v * v)
        U[2 * k + 1] = 0.5 * (car_p[k, W_MAX_SQ] - w * w)
        for l in range(m):
            if l == k:
                M_raw[k, l] = _INF
            else:
                dx, dy = px - cars[l, 0], py - cars[l, 1]
                rs = rv + car_p[l, RV]
                M_raw[k, l] = 0.5 * ((dx * dx + dy * dy) - rs * rs)
    for k in range(m):
        wall, ok = _barrier_sum(car_p[k, TAU:TAU + 4], WV[4 * k:4 * k + 4], ok)
        pair = 0.0
        for l in range(m):
            if l != k and car_p[k, VARPHI] + car_p[l, VARPHI] > 0:
                ok = ok and M_raw[k, l] > 0
                if scalars[CAR_RANGE] > 0:
                    pair += _ranged(M_raw[k, l], rv + car_p[l, RV], scalars[CAR_RANGE])[0]
                else:
                    pair += 1.0 / M_raw[k, l]
        bound, ok = _barrier_sum(car_p[k, XI:XI + 2], U[2 * k:2 * k + 2], ok)
        K[k] = (wall + car_p[k, VARPHI] * pair) + bound
        dx, dy = cars[k, 0] - car_p[k, TARGET], cars[k, 1] - car_p[k, TARGET + 1]
        dth = cars[k, 2] - car_p[k, TARGET + 2]
        dp3[3 * k], dp3[3 * k + 1], dp3[3 * k + 2] = dx, dy, dth
        dist_sq = dx * dx + dy * dy
        G[k] = 0.5 * (dist_sq + dth * dth)
        v, w = cars[k, 3], cars[k, 4]
        c = car_p[k, CRUISE]
        if c > 0:  # c^2 (sqrt(1 + d^2 / c^2) - 1) + (v^2 + w^2) / 2; G saturated alike
            huber = (c * c) * (np.sqrt(1.0 + dist_sq / (c * c)) - 1.0)
            V[k] = huber + 0.5 * (v * v + w * w)
            G[k] = huber + 0.5 * dth * dth
        else:
            V[k] = 0.5 * ((dist_sq + v * v) + w * w)
    return ok


@njit(**INLINE)
def _load_tile(tile, i0, rows, x, y, rb, on) -> None:
    """Boids i0 .. i0 + rows - 1 into the tile's columns 7 .. 10 (x, y, rb, on), zeros in the
    rows past the swarm's end."""
    T = TILE
    for t in range(T):
        inside = t < rows
        tile[7 * T + t] = x[i0 + t] if inside else 0.0
        tile[8 * T + t] = y[i0 + t] if inside else 0.0
        tile[9 * T + t] = rb[i0 + t] if inside else 0.0
        tile[10 * T + t] = on[i0 + t] if inside else 0.0


@njit(**INLINE)
def _pair_q(tile, t, xj, yj, rbj) -> tuple:
    """(dx, dy, Q) of the tile's row t and boid j: Q = ((dx^2 + dy^2) - (rb_i + rb_j)^2) / 2."""
    T = TILE
    dx = tile[7 * T + t] - xj
    dy = tile[8 * T + t] - yj
    rs = tile[9 * T + t] + rbj
    return dx, dy, 0.5 * ((dx * dx + dy * dy) - rs * rs)


@njit(**INLINE)
def _add_pair(tile, t, dx, dy, q, Rbj, active) -> None:
    """Pair (t, j)'s terms into the tile's sums (columns 0 .. 4) and minimum (5), if `active`:
    1/Q, c dx, c dy, c R_j dx, c R_j dy with c = 1/Q^2."""
    T = TILE
    inv = 1.0 / q
    c = inv * inv
    tile[t] += inv if active else 0.0
    tile[T + t] += c * dx if active else 0.0
    tile[2 * T + t] += c * dy if active else 0.0
    tile[3 * T + t] += (c * Rbj) * dx if active else 0.0
    tile[4 * T + t] += (c * Rbj) * dy if active else 0.0
    tile[5 * T + t] = q if active and q < tile[5 * T + t] else tile[5 * T + t]


@njit(**INLINE)
def _tile_pairs(tile, i0, width, n, x, y, rb, Rb, on, all_on) -> None:
    """The tile's first `width` rows (boids i0 ..) against every boid j in order: their sums
    and minima (`_add_pair`). Called with width TILE for a full tile (a constant trip count,
    which LLVM vectorises) and with the rows left for the last one, so that no work goes to
    rows past the swarm's end; each row's sums run over j in the same order either way."""
    T = TILE
    for j in range(n):
        xj, yj, rbj, Rbj, onj = x[j], y[j], rb[j], Rb[j], on[j]
        if all_on:  # every pair on (the usual case): one select less, no second minimum
            for t in range(width):
                dx, dy, q = _pair_q(tile, t, xj, yj, rbj)
                _add_pair(tile, t, dx, dy, q, Rbj, i0 + t != j)
            continue
        for t in range(width):
            dx, dy, q = _pair_q(tile, t, xj, yj, rbj)
            other = i0 + t != j
            _add_pair(tile, t, dx, dy, q, Rbj, other and tile[10 * T + t] + onj > 0.0)
            tile[6 * T + t] = q if other and q < tile[6 * T + t] else tile[6 * T + t]


@njit(**INLINE)
def _all_pairs(n, x, y, rb, Rb, on, all_on, tile, inv_sum, plain, weighted) -> tuple:
    """Q_ij over all pairs (docs/math.md): per boid sum_j 1/Q_ij, sum_j c_ij (b_i - b_j) and
    sum_j c_ij R_j beta_j (b_i - b_j), c = 1/Q^2, over the switched-on pairs (beta_i or
    beta_j > 0); returns (min Q over those, min Q over all pairs)."""
    T = TILE
    min_q = _INF
    min_raw = _INF
    for i0 in range(0, n, T):
        rows = min(T, n - i0)
        for t in range(T):
            for a in range(7):
                tile[a * T + t] = _INF if a >= 5 else 0.0
        _load_tile(tile, i0, rows, x, y, rb, on)
        if rows == T:
            _tile_pairs(tile, i0, T, n, x, y, rb, Rb, on, all_on)
        else:
            _tile_pairs(tile, i0, rows, n, x, y, rb, Rb, on, all_on)
        for t in range(rows):
            i = i0 + t
            inv_sum[i] = tile[t]
            plain[2 * i], plain[2 * i + 1] = tile[T + t], tile[2 * T + t]
            weighted[2 * i], weighted[2 * i + 1] = tile[3 * T + t], tile[4 * T + t]
            min_q = min(min_q, tile[5 * T + t])
            min_raw = min(min_raw, tile[6 * T + t])
    return min_q, min_q if all_on else min_raw


@njit(**INLINE)
def _all_pairs_min(n, x, y, rb, on, all_on, tile) -> float:
    """min Q_ij over the switched-on pairs, all pairs (the barrier check: no reciprocals);
    stops at the first tile of rows holding a pair with Q <= 0."""
    T = TILE
    min_q = _INF
    for i0 in range(0, n, T):
        rows = min(T, n - i0)
        tile[:T] = _INF
        _load_tile(tile, i0, rows, x, y, rb, on)
        if rows == T:
            _tile_min(tile, i0, T, n, x, y, rb, on, all_on)
        else:
            _tile_min(tile, i0, rows, n, x, y, rb, on, all_on)
        for t in range(rows):
            min_q = min(min_q, tile[t])
        if not min_q > 0:
            break
    return min_q


@njit(**INLINE)
def _tile_min(tile, i0, width, n, x, y, rb, on, all_on) -> None:
    """`_tile_pairs` for the minimum alone (into the tile's first column)."""
    T = TILE
    for j in range(n):
        xj, yj, rbj, onj = x[j], y[j], rb[j], on[j]
        for t in range(width):
            _, _, q = _pair_q(tile, t, xj, yj, rbj)
            active = i0 + t != j and (all_on or tile[10 * T + t] + onj > 0.0)
            tile[t] = q if active and q < tile[t] else tile[t]


@njit(**INLINE)
def _build_grid(n, x, y, r, order, cell_of, start) -> tuple:
    """Sort the boids into square cells of side >= r (a counting sort, so within a cell the
    boids keep their order): cell c holds order[start[c]:start[c + 1]]. Returns (nx, ny)."""
    x0, x1, y0, y1 = x[0], x[0], y[0], y[0]
    for i in range(n):
        x0, x1 = min(x0, x[i]), max(x1, x[i])
        y0, y1 = min(y0, y[i]), max(y1, y[i])
    side = r
    nx, ny = int((x1 - x0) / side) + 1, int((y1 - y0) / side) + 1
    while nx * ny > _cell_capacity(n):
        side *= 2.0
        nx, ny = int((x1 - x0) / side) + 1, int((y1 - y0) / side) + 1
    cells = nx * ny
    start[:cells + 1] = 0
    for i in range(n):
        cx = min(int((x[i] - x0) / side), nx - 1)
        cy = min(int((y[i] - y0) / side), ny - 1)
        cell_of[i] = cy * nx + cx
        start[cell_of[i] + 1] += 1
    for c in range(cells):
        start[c + 1] += start[c]
    for i in range(n):  # start[c] runs through cell c during the sort and ends at its end
        order[start[cell_of[i]]] = i
        start[cell_of[i]] += 1
    for c in range(cells, 0, -1):
        start[c] = start[c - 1]
    start[0] = 0
    return nx, ny


@njit(**INLINE)
def _stencil_runs(nx, ny, c, start, ends) -> int:
    """The half stencil of cell c (itself, then (1, 0), (-1, 1), (0, 1), (1, 1)) as two runs of
    the sorted boids, since cells are numbered row by row: this cell and its right neighbour
    end at ends[1], the three cells above run from the returned first index to ends[4];
    ends[0..4] close each cell's part (a missing neighbour's part is empty)."""
    cx, cy = c % nx, c // nx
    right = cx < nx - 1
    ends[0] = start[c + 1]
    ends[1] = start[c + 2] if right else ends[0]
    if cy + 1 >= ny:
        ends[2] = ends[3] = ends[4] = ends[1]
        return ends[1]
    u = c + nx
    ends[2] = start[u]
    ends[3] = start[u + 1]
    ends[4] = start[u + 2] if right else ends[3]
    return start[u - 1] if cx > 0 else ends[2]


@njit(**HELPER)
def _near_pairs(n, x, y, rb, Rb, on, r, band, order, cell_of, start, close, sorted_work,
                inv_sum, plain, weighted) -> tuple:
    """`_all_pairs` with the cut-off radius r: the pairs with |b_i - b_j| <= r, each visited
    once through a uniform grid (half stencil), the term shifted by 1/Q_c and, with
    band = 1/(r^2 - (r - w)^2) > 0, switched: 1/Q - 1/Q_c becomes (1/Q - 1/Q_c) S(t) and 1/Q^2
    becomes c = S/Q^2 + 2 band S'(t) (1/Q - 1/Q_c), t = min(1, (r^2 - |b_i - b_j|^2) band),
    S(t) = t^3 (10 - 15 t + 6 t^2) (docs/math.md, "The cut-off"). With `inv_sum` empty only
    the minima (the barrier check). Returns (min Q over the switched-on close pairs,
    min Q over all close pairs).

    For each boid the close candidates of its stencil's two runs (`_stencil_runs`) are first
    listed without a branch (`close`), then summed: the reciprocals of successive pairs then
    overlap instead of each waiting behind a mispredicted distance test. A boid's own sums are
    added cell by cell, and each boid's sums in the order of the cells, then of the boids."""
    nx, ny = _build_grid(n, x, y, r, order, cell_of, start)
    # per sorted boid a, each in one run of _SLOTS entries at _SLOTS a (a pair then touches
    # one cache line per boid): x, y, rb, R beta, switch; then 1/Q, plain x, y, weighted x, y
    own, acc = sorted_work[0:_SLOTS * n], sorted_work[_SLOTS * n:2 * _SLOTS * n]
    sums = len(inv_sum) > 0
    for a in range(n):
        i = order[a]
        o = _SLOTS * a
        own[o], own[o + 1], own[o + 2], own[o + 3], own[o + 4] = x[i], y[i], rb[i], Rb[i], on[i]
    acc[:] = 0.0
    r2 = r * r
    min_q = _INF
    min_raw = _INF
    last_rs = -1.0
    inv_qc = 0.0
    ends = np.empty(5, dtype=np.int64)
    for c in range(nx * ny):
        if start[c] == start[c + 1]:
            continue
        above = _stencil_runs(nx, ny, c, start, ends)
        for a in range(start[c], start[c + 1]):
            o = _SLOTS * a
            xa, ya, rba, Rba, ona = own[o], own[o + 1], own[o + 2], own[o + 3], own[o + 4]
            count = 0
            for b in range(a + 1, ends[1]):
                dx, dy = xa - own[_SLOTS * b], ya - own[_SLOTS * b + 1]
                close[count] = b
                count += dx * dx + dy * dy <= r2
            for b in range(above, ends[4]):
                dx, dy = xa - own[_SLOTS * b], ya - own[_SLOTS * b + 1]
                close[count] = b
                count += dx * dx + dy * dy <= r2
            s0 = s1 = s2 = s3 = s4 = 0.0  # boid a's sums over one cell
            part = 0
            for k in range(count):
                b = close[k]
                ob = _SLOTS * b
                if b >= ends[part]:  # the next cell's part: add the last one's sums
                    acc[o] += s0
                    acc[o + 1] += s1
                    acc[o + 2] += s2
                    acc[o + 3] += s3
                    acc[o + 4] += s4
                    s0 = s1 = s2 = s3 = s4 = 0.0
                    while b >= ends[part]:
                        part += 1
                dx, dy = xa - own[ob], ya - own[ob + 1]
                rs = rba + own[ob + 2]
                q = 0.5 * ((dx * dx + dy * dy) - rs * rs)
                min_raw = min(min_raw, q)
                if not ona + own[ob + 4] > 0.0:
                    continue
                min_q = min(min_q, q)
                if not sums:
                    continue
                if rs != last_rs:
                    last_rs, inv_qc = rs, 2.0 / (r2 - rs * rs)
                inv = 1.0 / q
                shifted = inv - inv_qc
                cq = inv * inv
                if band > 0.0:
                    t = min(1.0, (r2 - (dx * dx + dy * dy)) * band)
                    t2 = t * t
                    switch = t2 * t * (10.0 + t * (6.0 * t - 15.0))
                    slope = 30.0 * t2 * (1.0 - t) * (1.0 - t)
                    cq = switch * cq + (2.0 * band) * slope * shifted
                    shifted = switch * shifted
                cdx, cdy = cq * dx, cq * dy
                s0 += shifted
                s1 += cdx
                s2 += cdy
                s3 += own[ob + 3] * cdx
                s4 += own[ob + 3] * cdy
                acc[ob] += shifted
                acc[ob + 1] -= cdx
                acc[ob + 2] -= cdy
                acc[ob + 3] -= Rba * cdx
                acc[ob + 4] -= Rba * cdy
            acc[o] += s0
            acc[o + 1] += s1
            acc[o + 2] += s2
            acc[o + 3] += s3
            acc[o + 4] += s4
    if sums:
        for a in range(n):
            i, o = order[a], _SLOTS * a
            inv_sum[i] = acc[o]
            plain[2 * i], plain[2 * i + 1] = acc[o + 1], acc[o + 2]
            weighted[2 * i], weighted[2 * i + 1] = acc[o + 3], acc[o + 4]
    return min_q, min_raw


@njit(**HELPER)
def _boid_terms(car_p, boid_p, swarm_of, scalars, cars, boids, floats, ints, S_raw) -> tuple:
    """WB, S (raw into S_raw), R, H, e = b - c_S and the boid-pair sums, the cars at `cars`
    (docs/math.md, the Lyapunov function); returns (whether every switched-on WB, Q, S is > 0, min Q
    over all pairs). Non-finite positions: not ok, the pair sums and min Q NaN.

    The pair sums and their minima depend on the boids' positions alone (rb, beta and the
    weight floor are fixed per controller; R beta follows from the positions), so where the
    last call here had the very same positions they are kept (ints[KEPT_AT]) instead of
    computed again: a MuJoCo period's evaluation is at the boids its integration's last stage
    evaluated."""
    n, m = boids.shape[0], cars.shape[0]
    x = floats[ints[W_X]:ints[W_X + 1]]
    y = floats[ints[W_Y]:ints[W_Y + 1]]
    rb = floats[ints[W_RB]:ints[W_RB + 1]]
    Rb = floats[ints[W_RB_BETA]:ints[W_RB_BETA + 1]]
    on = floats[ints[W_ON]:ints[W_ON + 1]]
    R = floats[ints[W_R]:ints[W_R + 1]]
    e = floats[ints[W_E]:ints[W_E + 1]]
    H = floats[ints[W_H]:ints[W_H + 1]]
    wall_sum = floats[ints[W_WALL_SUM]:ints[W_WALL_SUM + 1]]
    wall_grad = floats[ints[W_WALL_GRAD]:ints[W_WALL_GRAD + 1]]
    inv_S = floats[ints[W_INV_S]:ints[W_INV_S + 1]]
    dbc = floats[ints[W_DBC]:ints[W_DBC + 1]]
    car_coef = floats[ints[W_CAR_COEF]:ints[W_CAR_COEF + 1]]
    sum_inv_S = floats[ints[W_SUM_INV_S]:ints[W_SUM_INV_S + 1]]
    inv_sum = floats[ints[W_INV_SUM]:ints[W_INV_SUM + 1]]
    plain = floats[ints[W_PLAIN]:ints[W_PLAIN + 1]]
    weighted = floats[ints[W_WEIGHTED]:ints[W_WEIGHTED + 1]]
    centroid = floats[ints[W_CENTROID]:ints[W_CENTROID + 1]]
    b1, b2 = scalars[WIDTH], scalars[HEIGHT]
    pair_min = floats[ints[W_PAIR_MIN]:ints[W_PAIR_MIN + 1]]
    finite = True
    all_on = True
    kept = ints[KEPT_AT] == 1  # the sums in the work are those of the positions x, y
    for i in range(n):
        kept = kept and x[i] == boids[i, 0] and y[i] == boids[i, 1]
        x[i], y[i] = boids[i, 0], boids[i, 1]
        rb[i] = boid_p[i, RB]
        on[i] = 1.0 if boid_p[i, BETA] > 0 else 0.0
        finite = finite and np.isfinite(x[i]) and np.isfinite(y[i])
        all_on = all_on and on[i] > 0
    centroid[:] = 0.0  # 2 per swarm
    for i in range(n):
        s = swarm_of[i]
        centroid[2 * s] += boid_p[i, SWARM_WEIGHT] * x[i]
        centroid[2 * s + 1] += boid_p[i, SWARM_WEIGHT] * y[i]
    ok = finite
    floor, avoid_range = scalars[WEIGHT_FLOOR], scalars[AVOID_RANGE]
    for i in range(n):  # the parameters read into locals: every array here views `floats`
        s = swarm_of[i]
        xi, yi, rbi = x[i], y[i], rb[i]
        ex, ey = xi - centroid[2 * s], yi - centroid[2 * s + 1]
        e[2 * i], e[2 * i + 1] = ex, ey
        R[i] = Ri = 0.5 * (ex * ex + ey * ey)
        W = Ri + floor if floor > 0 else Ri  # the avoidance weight
        Rb[i] = W * boid_p[i, BETA]
        # the walls left, bottom, right, top: sum eta / WB and its gradient
        ok, total, left = _wall_term(boid_p[i, ETA], xi - rbi, ok, 0.0)
        ok, total, bottom = _wall_term(boid_p[i, ETA + 1], yi - rbi, ok, total)
        ok, total, right = _wall_term(boid_p[i, ETA + 2], (b1 - xi) - rbi, ok, total)
        ok, total, top = _wall_term(boid_p[i, ETA + 3], (b2 - yi) - rbi, ok, total)
        grad_x, grad_y = right + (0.0 - left), top + (0.0 - bottom)
        wall_sum[i] = total
        wall_grad[2 * i], wall_grad[2 * i + 1] = grad_x, grad_y
        sigma = boid_p[i, SIGMA]
        weight = W * sigma
        total = 0.0
        for k in range(m):
            at = i * m + k
            dx, dy = xi - cars[k, 0], yi - cars[k, 1]
            dbc[2 * at], dbc[2 * at + 1] = dx, dy
            rs = rbi + car_p[k, RV]
            S = 0.5 * ((dx * dx + dy * dy) - rs * rs)
            S_raw[i, k] = S
            inv = 0.0
            slope = 0.0
            if sigma > 0:
                ok = ok and S > 0
                if avoid_range > 0:
                    inv, slope = _ranged(S, rs, avoid_range)
                else:
                    inv = 1.0 / S
            inv_S[at] = inv
            car_coef[at] = weight * slope if avoid_range > 0 else (weight * inv) * inv
            total += inv
        sum_inv_S[i] = total
    min_q, min_raw = _INF, _INF
    if not finite:
        inv_sum[:], plain[:], weighted[:] = np.nan, np.nan, np.nan
        min_raw = np.nan
    elif kept:
        min_q, min_raw = pair_min[0], pair_min[1]
    elif n and scalars[RADIUS] > 0:
        order, cell_of, close, start = _grid_arrays(ints, n)
        min_q, min_raw = _near_pairs(n, x, y, rb, Rb, on, scalars[RADIUS], scalars[BAND], order,
                                     cell_of, start, close,
                                     floats[ints[W_SORTED]:ints[W_SORTED + 1]], inv_sum, plain,
                                     weighted)
    elif n:
        min_q, min_raw = _all_pairs(n, x, y, rb, Rb, on, all_on,
                                    floats[ints[W_TILE]:ints[W_TILE + 1]], inv_sum, plain,
                                    weighted)
    ints[KEPT_AT] = 1 if finite and n else 0
    pair_min[0], pair_min[1] = min_q, min_raw
    ok = ok and min_q > 0
    for i in range(n):
        H[i] = (wall_sum[i] + boid_p[i, BETA] * inv_sum[i]) + boid_p[i, SIGMA] * sum_inv_S[i]
    return ok, min_raw


# -- gradients and laws -----------------------------------------------------------------------
# A helper computes an optional output only when the array it gets for it is not empty (the
# choice stays a run-time value, so numba compiles each helper once).


@njit(**HELPER)
def _boid_gradients(boid_p, swarm_of, floats, ints, n, m, exact, paper) -> None:
    """Lx_i, Ly_i (n, 2) into `exact` (dL/db_i with the centroid coupling: docs/math.md,
    "Exact gradient", boid i) and into `paper` (the printed law: first factor
    gamma + sum beta/Q, factor 2 R beta/Q^2, no coupling term), each unless empty."""
    R = floats[ints[W_R]:ints[W_R + 1]]
    Rb = floats[ints[W_RB_BETA]:ints[W_RB_BETA + 1]]
    e = floats[ints[W_E]:ints[W_E + 1]]
    H = floats[ints[W_H]:ints[W_H + 1]]
    wall_grad = floats[ints[W_WALL_GRAD]:ints[W_WALL_GRAD + 1]]
    dbc = floats[ints[W_DBC]:ints[W_DBC + 1]]
    car_coef = floats[ints[W_CAR_COEF]:ints[W_CAR_COEF + 1]]
    inv_sum = floats[ints[W_INV_SUM]:ints[W_INV_SUM + 1]]
    plain = floats[ints[W_PLAIN]:ints[W_PLAIN + 1]]
    weighted = floats[ints[W_WEIGHTED]:ints[W_WEIGHTED + 1]]
    mean = floats[ints[W_MEAN]:ints[W_MEAN + 1]]
    floor = floats[ints[W_SP] + WEIGHT_FLOOR]
    with_exact, with_paper = exact.shape[0] > 0, paper.shape[0] > 0
    if with_exact:
        mean[:] = 0.0
        for i in range(n):
            s = swarm_of[i]
            factor = boid_p[i, GAMMA] + H[i]
            mean[2 * s] += boid_p[i, SWARM_WEIGHT] * (factor * e[2 * i])
            mean[2 * s + 1] += boid_p[i, SWARM_WEIGHT] * (factor * e[2 * i + 1])
    for i in range(n):
        W = R[i] + floor if floor > 0 else R[i]  # the avoidance weight R_i (+ r0)
        for c in range(2):
            a = 2 * i + c
            cars = 0.0
            for k in range(m):
                cars += car_coef[i * m + k] * dbc[2 * (i * m + k) + c]
            if with_exact:
                value = (boid_p[i, GAMMA] + H[i]) * e[a] - mean[2 * swarm_of[i] + c]
                value += W * wall_grad[a]
                value -= Rb[i] * plain[a] + weighted[a]
                exact[i, c] = value - cars
            if with_paper:
                first = boid_p[i, GAMMA] + boid_p[i, BETA] * inv_sum[i]
                value = first * e[a] + W * wall_grad[a]
                value -= (2.0 * Rb[i]) * plain[a]
                paper[i, c] = value - cars


@njit(**INLINE)
def _car_gradients(car_p, cars, floats, ints, M_raw, n, m, f, g, paper_f) -> None:
    """f (m, 3) = the exact f_k1, f_k2, f_k3 = dL/d(x, y, theta) and g (m, 2) = g_k1, g_k2
    (docs/math.md, "The exact gradient", car k); unless empty, `paper_f` = the printed f_k1, f_k2
    (no boid terms, coefficient (G_k + G_l) varphi_k / M_kl^2) and f_k3 = 0."""
    WV = floats[ints[W_WV]:ints[W_WV + 1]]
    U = floats[ints[W_U]:ints[W_U + 1]]
    K = floats[ints[W_K]:ints[W_K + 1]]
    G = floats[ints[W_G]:ints[W_G + 1]]
    dp3 = floats[ints[W_DP3]:ints[W_DP3 + 1]]
    dbc = floats[ints[W_DBC]:ints[W_DBC + 1]]
    car_coef = floats[ints[W_CAR_COEF]:ints[W_CAR_COEF + 1]]
    # sum_i R_i sigma_i / S_ik^2 (b_i - p_k)
    boid_sums = floats[ints[W_CAR_BOIDS]:ints[W_CAR_BOIDS + 1]]
    boid_sums[:] = 0.0
    for i in range(n):  # one pass in memory order; each sum still runs over i = 0..n-1
        for k in range(m):
            boid_sums[2 * k] += car_coef[i * m + k] * dbc[2 * (i * m + k)]
            boid_sums[2 * k + 1] += car_coef[i * m + k] * dbc[2 * (i * m + k) + 1]
    with_paper = paper_f.shape[0] > 0
    car_range = floats[ints[W_SP] + CAR_RANGE]
    for k in range(m):
        pull = 1.0  # dV/dp = dG/dp = pull (p - target): 1, or 1 / sqrt(1 + d^2 / c^2)
        if car_p[k, CRUISE] > 0:
            d_sq = dp3[3 * k] * dp3[3 * k] + dp3[3 * k + 1] * dp3[3 * k + 1]
            pull = 1.0 / np.sqrt(1.0 + d_sq / (car_p[k, CRUISE] * car_p[k, CRUISE]))
        for c in range(2):
            low = high = 0.0  # tau_k(c+1) / WV^2 and tau_k(c+3) / WV^2, 0 when switched off
            if car_p[k, TAU + c] > 0:
                low = car_p[k, TAU + c] / (WV[4 * k + c] * WV[4 * k + c])
            if car_p[k, TAU + c + 2] > 0:
                high = car_p[k, TAU + c + 2] / (WV[4 * k + c + 2] * WV[4 * k + c + 2])
            base = dp3[3 * k + c] * (pull * (1.0 + K[k])) + G[k] * (high - low)
            exact_pairs = 0.0
            paper_pairs = 0.0
            for l in range(m):
                if l != k and car_p[k, VARPHI] + car_p[l, VARPHI] > 0:
                    M = M_raw[k, l]
                    d = cars[k, c] - cars[l, c]
                    weight = G[k] * car_p[k, VARPHI] + G[l] * car_p[l, VARPHI]
                    if car_range > 0:  # -psi'(M) in place of 1/M^2
                        slope = _ranged(M, car_p[k, RV] + car_p[l, RV], car_range)[1]
                        exact_pairs += (weight * slope) * d
                        paper_pairs += (((G[k] + G[l]) * car_p[k, VARPHI]) * slope) * d
                        continue
                    exact_pairs += (weight / (M * M)) * d
                    paper_pairs += (((G[k] + G[l]) * car_p[k, VARPHI]) / (M * M)) * d
            f[k, c] = (base - exact_pairs) + boid_sums[2 * k + c]
            if with_paper:
                paper_f[k, c] = base - paper_pairs
        f[k, 2] = dp3[3 * k + 2] * K[k]
        if with_paper:
            paper_f[k, 2] = 0.0
        for u in range(2):
            xi = car_p[k, XI + u]
            g[k, u] = 1.0 + (G[k] * xi) / (U[2 * k + u] * U[2 * k + u]) if xi > 0 else 1.0


@njit(**INLINE)
def _car_laws(car_p, cars, f, g, sigma, circulation) -> None:
    """sigma1 = -(delta1 v + f1 cos th + f2 sin th)/g1,
    sigma2 = -(delta2 w + (L/2)(f2 cos th - f1 sin th) + f3)/g2 (docs/math.md, control laws);
    with a circulation c > 0 plus c (-w / g1, v / g2), which leaves dL/dt unchanged; with
    `speed_guard` limited on the side of the motion, which adds a term <= 0 to dL/dt."""
    for k in range(cars.shape[0]):
        th, v, w = cars[k, 2], cars[k, 3], cars[k, 4]
        cos, sin = np.cos(th), np.sin(th)
        sigma[k, 0] = -((car_p[k, DELTA] * v + f[k, 0] * cos) + f[k, 1] * sin) / g[k, 0]
        sigma[k, 1] = -((car_p[k, DELTA + 1] * w + car_p[k, HALF_LENGTH] * (f[k, 1] * cos
                                                                     - f[k, 0] * sin))
                        + f[k, 2]) / g[k, 1]
        if circulation > 0:
            sigma[k, 0] -= circulation * w / g[k, 0]
            sigma[k, 1] += circulation * v / g[k, 1]
        rate = car_p[k, GUARD_RATE]
        if rate > 0:  # `speed_guard`: limited on the side of the motion (options.guard_sigma)
            for u in range(2):
                speed, cap = cars[k, 3 + u], car_p[k, GUARD + u]
                if speed >= 0:
                    sigma[k, u] = min(sigma[k, u], (cap - speed) * rate)
                else:
                    sigma[k, u] = max(sigma[k, u], (-cap - speed) * rate)


@njit(**HELPER)
def car_derivative(car_p, cars, sigma, out) -> None:
    """Eq. (1): x' = v cos th - (L/2) w sin th, y' = v sin th + (L/2) w cos th, th' = w,
    v' = sigma1, w' = sigma2; cars, out (m, 5), sigma (m, 2)."""
    for k in range(cars.shape[0]):
        th, v, w = cars[k, 2], cars[k, 3], cars[k, 4]
        cos, sin = np.cos(th), np.sin(th)
        lever = car_p[k, HALF_LENGTH] * w
        out[k, 0] = v * cos - lever * sin
        out[k, 1] = v * sin + lever * cos
        out[k, 2] = w
        out[k, 3] = sigma[k, 0]
        out[k, 4] = sigma[k, 1]


@njit(**INLINE)
def car_params(floats, ints, m) -> tuple:
    """The packed cars' columns (m, CAR_COLUMNS), and whether the steering limit clips
    (`controller.steering_limit: clip`)."""
    return (floats[ints[W_CP]:ints[W_CP + 1]].reshape((m, CAR_COLUMNS)),
            floats[ints[W_SP] + CLIP] > 0)


@njit(**INLINE)
def car_motion(car_p, clip, cars, sigma, out) -> None:
    """`Controller.car_motion` into out (m, 5): eq. (1), or under `clip` the steering-limited
    motion (steering.py)."""
    if clip:
        steering_limited_car_derivative(car_p[:, KAPPA], car_p[:, HALF_LENGTH], cars, sigma, out)
    else:
        car_derivative(car_p, cars, sigma, out)


@njit(**INLINE)
def project_steering(car_p, clip, cars) -> None:
    """`Controller.project_steering` in place: under `clip` w onto |w| <= kappa_max |v|."""
    if clip:
        project_steering_into(car_p[:, KAPPA], cars)


@njit(**INLINE)
def _chain_rule(car_p, clip, cars, f, g, sigma, grad, vel) -> float:
    """dL/dt = grad L . x': x' from eq. (1) under `sigma` (the steering-limited motion under
    `clip`), the boids' from eq. (3) under `vel`; (sum over the cars' pose and speed terms)
    + sum over the boids' terms."""
    chain = 0.0
    speed = 0.0
    for k in range(cars.shape[0]):
        th, v, w = cars[k, 2], cars[k, 3], cars[k, 4]
        w_eff, w_dot = w, sigma[k, 1]  # eq. (1); the steering-limited motion under clip
        if clip:
            w_eff, w_dot = limited_rates(car_p[k, KAPPA], v, w, sigma[k, 0], sigma[k, 1])
        cos, sin = np.cos(th), np.sin(th)
        lever = car_p[k, HALF_LENGTH] * w_eff
        chain += f[k, 0] * (v * cos - lever * sin)
        chain += f[k, 1] * (v * sin + lever * cos)
        chain += f[k, 2] * w_eff
        speed += (v * g[k, 0]) * sigma[k, 0] + (w * g[k, 1]) * w_dot
    boid = 0.0
    for i in range(grad.shape[0]):
        boid += grad[i, 0] * vel[i, 0]
        boid += grad[i, 1] * vel[i, 1]
    return (chain + speed) + boid


@njit(**HELPER)
def _shapes_ok(ints, cars, boids) -> bool:
    """Whether cars is (m, 5) and boids (n, 2) for the packed controller."""
    return (cars.shape[0] == ints[M_AT] and cars.shape[1] == 5 and boids.shape[0] == ints[N_AT]
            and boids.shape[1] == 2)


@njit(**JIT)
def evaluate_into(floats, ints, cars, boids, rows, f, nm) -> bool:
    """One evaluation (docs/math.md, every section): into `rows` L, dL/dt (the exact gradient
    dotted with the state derivative the mode's laws give, along the steering-limited motion
    under scalars[CLIP]), min Q over all pairs, in_domain,
    sigma, boid_vel, g, boid_grad (the exact gradient; `row_offsets`), into `f` the exact
    f, into `nm` S_raw over M_raw. False, and nothing computed, when a shape is wrong."""
    m, n, car_p, boid_p, swarm_of, scalars = _params(floats, ints)
    r_sigma, r_vel, r_g, r_grad, r_end = row_offsets(n, m)
    if not (_shapes_ok(ints, cars, boids) and rows.shape[0] == r_end and f.shape[0] == m
            and nm.shape[0] == n + m and nm.shape[1] == m):
        return False
    sigma, vel, g, grad = rows[r_sigma:r_vel], rows[r_vel:r_g], rows[r_g:r_grad], \
        rows[r_grad:r_end]
    M_raw = nm[n:]
    car_ok = _car_terms(car_p, scalars, cars, floats, ints, M_raw)
    boid_ok, min_raw = _boid_terms(car_p, boid_p, swarm_of, scalars, cars, boids, floats, ints,
                                   nm[:n])
    exact = scalars[EXACT] > 0
    law_f, law_grad = f, grad
    if not exact:
        law_f = floats[ints[W_PAPER_F]:ints[W_PAPER_F + 1]].reshape((m, 3))
        law_grad = floats[ints[W_LAW]:ints[W_LAW + 1]].reshape((n, 2))
    _car_gradients(car_p, cars, floats, ints, M_raw, n, m, f, g, f[:0] if exact else law_f)
    _boid_gradients(boid_p, swarm_of, floats, ints, n, m, grad, grad[:0] if exact else law_grad)
    _car_laws(car_p, cars, law_f, g, sigma, scalars[CIRCULATION])
    for i in range(n):
        vel[i, 0] = -boid_p[i, ALPHA] * law_grad[i, 0]
        vel[i, 1] = -boid_p[i, ALPHA + 1] * law_grad[i, 1]
    K = floats[ints[W_K]:ints[W_K + 1]]
    G = floats[ints[W_G]:ints[W_G + 1]]
    V = floats[ints[W_V]:ints[W_V + 1]]
    R = floats[ints[W_R]:ints[W_R + 1]]
    H = floats[ints[W_H]:ints[W_H + 1]]
    car_L = 0.0
    for k in range(m):
        car_L += V[k] + G[k] * K[k]
    boid_L = 0.0
    for i in range(n):
        boid_L += R[i] * (boid_p[i, GAMMA] + H[i])
        if scalars[WEIGHT_FLOOR] > 0:  # L's avoidance part weighted by R_i + r0
            boid_L += scalars[WEIGHT_FLOOR] * H[i]
    rows[0, 0] = boid_L + car_L
    rows[0, 1] = _chain_rule(car_p, scalars[CLIP] > 0, cars, f, g, sigma, grad, vel)
    rows[1, 0], rows[1, 1] = min_raw, 1.0 if car_ok and boid_ok else 0.0
    return True


@njit(**JIT)
def boid_velocity_into(floats, ints, cars, boids, vel) -> int:
    """The boid law vb = -alpha Lx of the mode (eq. 3), the cars held at `cars`, into vel
    (n, 2). Returns 1 when the boids' own barriers WB, Q, S hold (the cars' terms are
    ignored), 0 when not, BAD_SHAPE for mismatched arrays."""
    m, n, car_p, boid_p, swarm_of, scalars = _params(floats, ints)
    if not (_shapes_ok(ints, cars, boids) and vel.shape[0] == n):
        return BAD_SHAPE
    ok, _ = _boid_terms(car_p, boid_p, swarm_of, scalars, cars, boids, floats, ints,
                        floats[ints[W_S]:ints[W_S + 1]].reshape((n, m)))
    exact = scalars[EXACT] > 0
    _boid_gradients(boid_p, swarm_of, floats, ints, n, m, vel if exact else vel[:0],
                    vel[:0] if exact else vel)
    for i in range(n):
        vel[i, 0] = -boid_p[i, ALPHA] * vel[i, 0]
        vel[i, 1] = -boid_p[i, ALPHA + 1] * vel[i, 1]
    return 1 if ok else 0


@njit(**JIT)
def barriers_hold(floats, ints, cars, boids) -> int:
    """1 when every switched-on WB, Q and S is > 0 (NaN counts as broken), else 0 (BAD_SHAPE
    for mismatched arrays): signs only, no reciprocals and no gradient, the cheap check after
    a boid step."""
    m, n, car_p, boid_p, _, scalars = _params(floats, ints)
    if not _shapes_ok(ints, cars, boids):
        return BAD_SHAPE
    b1, b2 = scalars[WIDTH], scalars[HEIGHT]
    x = floats[ints[W_X]:ints[W_X + 1]]
    y = floats[ints[W_Y]:ints[W_Y + 1]]
    rb = floats[ints[W_RB]:ints[W_RB + 1]]
    on = floats[ints[W_ON]:ints[W_ON + 1]]
    ints[KEPT_AT] = 0  # x, y change here and no sums follow them
    all_on = True
    for i in range(n):
        x[i], y[i], rb[i] = boids[i, 0], boids[i, 1], boid_p[i, RB]
        on[i] = 1.0 if boid_p[i, BETA] > 0 else 0.0
        all_on = all_on and on[i] > 0
        if not (np.isfinite(x[i]) and np.isfinite(y[i])):
            return 0
        walls = (x[i] - rb[i], y[i] - rb[i], (b1 - x[i]) - rb[i], (b2 - y[i]) - rb[i])
        for s in range(4):
            if boid_p[i, ETA + s] > 0 and not walls[s] > 0:
                return 0
        if boid_p[i, SIGMA] > 0:
            for k in range(m):
                dx, dy = x[i] - cars[k, 0], y[i] - cars[k, 1]
                rs = rb[i] + car_p[k, RV]
                if not 0.5 * ((dx * dx + dy * dy) - rs * rs) > 0:
                    return 0
    if n < 2:
        return 1
    if scalars[RADIUS] > 0:
        order, cell_of, close, start = _grid_arrays(ints, n)
        none = floats[:0]
        min_q, _ = _near_pairs(n, x, y, rb, floats[ints[W_RB_BETA]:ints[W_RB_BETA + 1]], on,
                               scalars[RADIUS], scalars[BAND], order, cell_of, start, close,
                               floats[ints[W_SORTED]:ints[W_SORTED + 1]], none, none, none)
    else:
        min_q = _all_pairs_min(n, x, y, rb, on, all_on, floats[ints[W_TILE]:ints[W_TILE + 1]])
    return 1 if min_q > 0 else 0


@njit(**JIT)
def chain_rule_dLdt(floats, ints, cars, f, g, grad, sigma, vel) -> float:
    """dL/dt under another sigma (m, 2) than the law's (`Controller.dLdt_under`): the chain
    rule of evaluate_into on an evaluation's exact f (m, 3), g (m, 2) and boid gradient
    (n, 2), the boids under `vel` (n, 2). NaN for mismatched arrays."""
    m, n, car_p, _, _, scalars = _params(floats, ints)
    if not (cars.shape[0] == m and cars.shape[1] == 5 and f.shape[0] == m and g.shape[0] == m
            and sigma.shape[0] == m and sigma.shape[1] == 2 and grad.shape[0] == n
            and vel.shape[0] == n):
        return np.nan
    return _chain_rule(car_p, scalars[CLIP] > 0, cars, f, g, sigma, grad, vel)
