"""One LbCS evaluation as numba kernels: the compiled twin of `controller.Controller`.

    wf, wi = pack(controller)                        # parameters and work, once per controller
    ok = evaluate_into(wf, wi, car_state, boid_pos, rows, f, nm)
    code = boid_velocity_into(wf, wi, car_state, boid_pos, velocity)
    code = barriers_hold(wf, wi, car_state, boid_pos)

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

Few arguments (a compiled call costs ~1 us to enter, ~50 ns more per array): `wf` holds the
parameters (per car `cp` (m, CAR_COLUMNS), per boid `bp` (n, BOID_COLUMNS), scalars `sp`)
and then the float work parts, `wi` the sizes, the parts' offsets, each boid's swarm and the
grid's work. Both are allocated once per controller, so an evaluation allocates nothing. An
evaluation's outputs are three arrays whose row slices are the Evaluation's fields (`rows`:
`row_offsets`; `f` (m, 3); `nm` (n + m, m): S_raw above M_raw). A kernel checks the shapes it
is given against `wi` (the arrays are not bounds-checked) and reports a mismatch.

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


# cp columns (per car), in this order and of these widths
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
# bp columns (per boid)
RB, GAMMA, ETA, BETA, SIGMA, ALPHA, SWARM_WEIGHT, BOID_COLUMNS = column_starts(
    1,  # RB: the radius rb
    1,  # GAMMA: the attraction to the swarm's centroid
    4,  # ETA: the wall gains, left, bottom, right, top
    1,  # BETA: the boid-boid gain
    1,  # SIGMA: the boid-car gain
    2,  # ALPHA: the mobility of x and y
    1,  # SWARM_WEIGHT: 1/n_S of the boid's own swarm
)
# sp entries: workspace, cut-off radius (0: all pairs), mode (1: exact), the switch's scale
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
_CELL_STENCIL = ((1, 0), (-1, 1), (0, 1), (1, 1))  # half stencil, the own cell apart
_INF = np.inf


# -- parameters and work arrays ---------------------------------------------------------------

# The int array wi: m, n, then the float array's parts' offsets (part W is
# wf[wi[W]:wi[W + 1]]; sizes: `pack`), each boid's swarm and the grid's work.
M_AT, N_AT = 0, 1
(W_CP, W_BP, W_SP, W_WV, W_U, W_K, W_G, W_V, W_DP3, W_X, W_Y, W_RB, W_RB_BETA, W_ON, W_R, W_E,
 W_H, W_WALL_SUM, W_WALL_GRAD, W_INV_S, W_DBC, W_CAR_COEF, W_SUM_INV_S, W_INV_SUM, W_PLAIN,
 W_WEIGHTED, W_LAW, W_CENTROID, W_MEAN, W_TILE, W_SORTED, W_PAPER_F, W_S, W_CAR_BOIDS
 ) = range(2, 36)
SWARM_AT = 37


@njit(**JIT)
def row_offsets(n: int, m: int) -> tuple:
    """First rows of sigma (m), boid_vel (n), g (m), boid_grad (n) in an evaluation's `rows`
    array, and its row count (the first two rows hold the scalars)."""
    return 2, 2 + m, 2 + m + n, 2 + 2 * m + n, 2 + 2 * m + 2 * n


@njit(**JIT)
def _cell_capacity(n: int) -> int:
    """Most cells the cut-off grid may use (its cell side grows beyond r_c to stay within)."""
    return 2 * n + 16


def pack(cp: np.ndarray, bp: np.ndarray, sp: np.ndarray, swarm_index: np.ndarray,
         swarms: int) -> tuple[np.ndarray, np.ndarray]:
    """(wf, wi) for the kernels: the parameters cp (m, CAR_COLUMNS), bp (n, BOID_COLUMNS),
    sp (SCALARS,), each boid's swarm, followed by zeroed work."""
    m, n = cp.shape[0], bp.shape[0]
    sizes = (m * CAR_COLUMNS, n * BOID_COLUMNS, SCALARS,
             4 * m, 2 * m, m, m, m, 3 * m,  # WV, U, K, G, V, (p - target, theta - p3)
             n, n, n, n, n, n, 2 * n,  # x, y, rb, R beta, pair switch, R, e = b - c_S
             n, n, 2 * n,  # H, sum eta/WB, wall gradient
             n * m, 2 * n * m, n * m, n,  # 1/S, b - p, R sigma/S^2, sum 1/S
             n, 2 * n, 2 * n,  # pair sums: 1/Q (shifted with a cut-off), plain, weighted
             2 * n, 2 * swarms, 2 * swarms,  # the law's gradient, centroids, swarm means
             _TILE_SLOTS * TILE, 10 * n,  # all-pairs tile; the grid's sorted copies and sums
             3 * m, n * m,  # the paper law's f, S when no evaluation asks for it
             2 * m)  # the boid term of f_k1, f_k2
    wi = np.zeros(SWARM_AT + n + 3 * n + _cell_capacity(n) + 1, dtype=np.int64)
    wi[M_AT], wi[N_AT] = m, n
    wi[W_CP:SWARM_AT] = np.concatenate([[0], np.cumsum(sizes)])
    wi[SWARM_AT:SWARM_AT + n] = swarm_index
    wf = np.zeros(int(wi[SWARM_AT - 1]))
    wf[wi[W_CP]:wi[W_CP + 1]] = cp.ravel()
    wf[wi[W_BP]:wi[W_BP + 1]] = bp.ravel()
    wf[wi[W_SP]:wi[W_SP + 1]] = sp
    return wf, wi


@njit(**HELPER)
def _params(wf, wi) -> tuple:
    """(m, n, cp, bp, si, sp) as views of the packed arrays."""
    m, n = wi[M_AT], wi[N_AT]
    cp = wf[wi[W_CP]:wi[W_CP + 1]].reshape((m, CAR_COLUMNS))
    bp = wf[wi[W_BP]:wi[W_BP + 1]].reshape((n, BOID_COLUMNS))
    return m, n, cp, bp, wi[SWARM_AT:SWARM_AT + n], wf[wi[W_SP]:wi[W_SP + 1]]


@njit(**HELPER)
def _grid_arrays(wi: np.ndarray, n: int) -> tuple:
    """The int array's (order, cell, close, start) views for the cut-off grid."""
    o = SWARM_AT + n
    return wi[o:o + n], wi[o + n:o + 2 * n], wi[o + 2 * n:o + 3 * n], wi[o + 3 * n:]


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
def _car_terms(cp, sp, cars, wf, wi, M_raw) -> bool:
    """WV, U, M (raw, inf on the diagonal), K, G, V and (p - target, theta - p3) into the work
    array; whether every switched-on WV, U, M is > 0 (docs/math.md, "The Lyapunov function")."""
    m = cars.shape[0]
    WV = wf[wi[W_WV]:wi[W_WV + 1]]
    U = wf[wi[W_U]:wi[W_U + 1]]
    K = wf[wi[W_K]:wi[W_K + 1]]
    G = wf[wi[W_G]:wi[W_G + 1]]
    V = wf[wi[W_V]:wi[W_V + 1]]
    dp3 = wf[wi[W_DP3]:wi[W_DP3 + 1]]
    b1, b2 = sp[WIDTH], sp[HEIGHT]
    ok = True
    for k in range(m):
        rv = cp[k, RV]
        px, py = cars[k, 0], cars[k, 1]
        WV[4 * k] = px - rv
        WV[4 * k + 1] = py - rv
        WV[4 * k + 2] = (b1 - px) - rv
        WV[4 * k + 3] = (b2 - py) - rv
        v, w = cars[k, 3], cars[k, 4]
        U[2 * k] = 0.5 * (cp[k, V_MAX_SQ] - v * v)
        U[2 * k + 1] = 0.5 * (cp[k, W_MAX_SQ] - w * w)
        for l in range(m):
            if l == k:
                M_raw[k, l] = _INF
            else:
                dx, dy = px - cars[l, 0], py - cars[l, 1]
                rs = rv + cp[l, RV]
                M_raw[k, l] = 0.5 * ((dx * dx + dy * dy) - rs * rs)
    for k in range(m):
        wall, ok = _barrier_sum(cp[k, TAU:TAU + 4], WV[4 * k:4 * k + 4], ok)
        pair = 0.0
        for l in range(m):
            if l != k and cp[k, VARPHI] + cp[l, VARPHI] > 0:
                ok = ok and M_raw[k, l] > 0
                if sp[CAR_RANGE] > 0:
                    pair += _ranged(M_raw[k, l], rv + cp[l, RV], sp[CAR_RANGE])[0]
                else:
                    pair += 1.0 / M_raw[k, l]
        bound, ok = _barrier_sum(cp[k, XI:XI + 2], U[2 * k:2 * k + 2], ok)
        K[k] = (wall + cp[k, VARPHI] * pair) + bound
        dx, dy = cars[k, 0] - cp[k, TARGET], cars[k, 1] - cp[k, TARGET + 1]
        dth = cars[k, 2] - cp[k, TARGET + 2]
        dp3[3 * k], dp3[3 * k + 1], dp3[3 * k + 2] = dx, dy, dth
        dist_sq = dx * dx + dy * dy
        G[k] = 0.5 * (dist_sq + dth * dth)
        v, w = cars[k, 3], cars[k, 4]
        c = cp[k, CRUISE]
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
        for j in range(n):
            xj, yj, rbj, Rbj, onj = x[j], y[j], rb[j], Rb[j], on[j]
            if all_on:  # every pair on (the usual case): one select less, no second minimum
                for t in range(T):
                    dx, dy, q = _pair_q(tile, t, xj, yj, rbj)
                    _add_pair(tile, t, dx, dy, q, Rbj, i0 + t != j)
                continue
            for t in range(T):
                dx, dy, q = _pair_q(tile, t, xj, yj, rbj)
                other = i0 + t != j
                _add_pair(tile, t, dx, dy, q, Rbj, other and tile[10 * T + t] + onj > 0.0)
                tile[6 * T + t] = q if other and q < tile[6 * T + t] else tile[6 * T + t]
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
        for j in range(n):
            xj, yj, rbj, onj = x[j], y[j], rb[j], on[j]
            for t in range(T):
                _, _, q = _pair_q(tile, t, xj, yj, rbj)
                active = i0 + t != j and (all_on or tile[10 * T + t] + onj > 0.0)
                tile[t] = q if active and q < tile[t] else tile[t]
        for t in range(rows):
            min_q = min(min_q, tile[t])
        if not min_q > 0:
            break
    return min_q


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

    For each boid and neighbour cell the close candidates are first listed without a branch
    (`close`), then summed: the reciprocals of successive pairs then overlap instead of each
    waiting behind a mispredicted distance test."""
    nx, ny = _build_grid(n, x, y, r, order, cell_of, start)
    sx, sy, srb = sorted_work[0:n], sorted_work[n:2 * n], sorted_work[2 * n:3 * n]
    sRb, son = sorted_work[3 * n:4 * n], sorted_work[4 * n:5 * n]
    acc = sorted_work[5 * n:10 * n]  # per sorted boid: 1/Q, plain x, y, weighted x, y
    sums = len(inv_sum) > 0
    for a in range(n):
        i = order[a]
        sx[a], sy[a], srb[a], sRb[a], son[a] = x[i], y[i], rb[i], Rb[i], on[i]
    acc[:] = 0.0
    r2 = r * r
    min_q = _INF
    min_raw = _INF
    last_rs = -1.0
    inv_qc = 0.0
    for cy in range(ny):
        for cx in range(nx):
            c = cy * nx + cx
            for s in range(len(_CELL_STENCIL) + 1):
                ox, oy = (0, 0) if s == 0 else _CELL_STENCIL[s - 1]
                ncx, ncy = cx + ox, cy + oy
                if ncx < 0 or ncx >= nx or ncy >= ny:
                    continue
                nc = ncy * nx + ncx
                for a in range(start[c], start[c + 1]):
                    xa, ya, rba, Rba, ona = sx[a], sy[a], srb[a], sRb[a], son[a]
                    count = 0
                    for b in range(a + 1 if s == 0 else start[nc], start[nc + 1]):
                        dx, dy = xa - sx[b], ya - sy[b]
                        close[count] = b
                        count += dx * dx + dy * dy <= r2
                    s0 = s1 = s2 = s3 = s4 = 0.0  # boid a's sums over this cell
                    for k in range(count):
                        b = close[k]
                        dx, dy = xa - sx[b], ya - sy[b]
                        rs = rba + srb[b]
                        q = 0.5 * ((dx * dx + dy * dy) - rs * rs)
                        min_raw = min(min_raw, q)
                        if not ona + son[b] > 0.0:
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
                        s3 += sRb[b] * cdx
                        s4 += sRb[b] * cdy
                        acc[b] += shifted
                        acc[n + b] -= cdx
                        acc[2 * n + b] -= cdy
                        acc[3 * n + b] -= Rba * cdx
                        acc[4 * n + b] -= Rba * cdy
                    acc[a] += s0
                    acc[n + a] += s1
                    acc[2 * n + a] += s2
                    acc[3 * n + a] += s3
                    acc[4 * n + a] += s4
    if sums:
        for a in range(n):
            i = order[a]
            inv_sum[i] = acc[a]
            plain[2 * i], plain[2 * i + 1] = acc[n + a], acc[2 * n + a]
            weighted[2 * i], weighted[2 * i + 1] = acc[3 * n + a], acc[4 * n + a]
    return min_q, min_raw


@njit(**HELPER)
def _boid_terms(cp, bp, si, sp, cars, boids, wf, wi, S_raw) -> tuple:
    """WB, S (raw into S_raw), R, H, e = b - c_S and the boid-pair sums, the cars at `cars`
    (docs/math.md, the Lyapunov function); returns (whether every switched-on WB, Q, S is > 0, min Q
    over all pairs). Non-finite positions: not ok, the pair sums and min Q NaN."""
    n, m = boids.shape[0], cars.shape[0]
    x = wf[wi[W_X]:wi[W_X + 1]]
    y = wf[wi[W_Y]:wi[W_Y + 1]]
    rb = wf[wi[W_RB]:wi[W_RB + 1]]
    Rb = wf[wi[W_RB_BETA]:wi[W_RB_BETA + 1]]
    on = wf[wi[W_ON]:wi[W_ON + 1]]
    R = wf[wi[W_R]:wi[W_R + 1]]
    e = wf[wi[W_E]:wi[W_E + 1]]
    H = wf[wi[W_H]:wi[W_H + 1]]
    wall_sum = wf[wi[W_WALL_SUM]:wi[W_WALL_SUM + 1]]
    wall_grad = wf[wi[W_WALL_GRAD]:wi[W_WALL_GRAD + 1]]
    inv_S = wf[wi[W_INV_S]:wi[W_INV_S + 1]]
    dbc = wf[wi[W_DBC]:wi[W_DBC + 1]]
    car_coef = wf[wi[W_CAR_COEF]:wi[W_CAR_COEF + 1]]
    sum_inv_S = wf[wi[W_SUM_INV_S]:wi[W_SUM_INV_S + 1]]
    inv_sum = wf[wi[W_INV_SUM]:wi[W_INV_SUM + 1]]
    plain = wf[wi[W_PLAIN]:wi[W_PLAIN + 1]]
    weighted = wf[wi[W_WEIGHTED]:wi[W_WEIGHTED + 1]]
    centroid = wf[wi[W_CENTROID]:wi[W_CENTROID + 1]]
    b1, b2 = sp[WIDTH], sp[HEIGHT]
    finite = True
    all_on = True
    for i in range(n):
        x[i], y[i] = boids[i, 0], boids[i, 1]
        rb[i] = bp[i, RB]
        on[i] = 1.0 if bp[i, BETA] > 0 else 0.0
        finite = finite and np.isfinite(x[i]) and np.isfinite(y[i])
        all_on = all_on and on[i] > 0
    centroid[:] = 0.0  # 2 per swarm
    for i in range(n):
        s = si[i]
        centroid[2 * s] += bp[i, SWARM_WEIGHT] * x[i]
        centroid[2 * s + 1] += bp[i, SWARM_WEIGHT] * y[i]
    ok = finite
    for i in range(n):
        s = si[i]
        ex, ey = x[i] - centroid[2 * s], y[i] - centroid[2 * s + 1]
        e[2 * i], e[2 * i + 1] = ex, ey
        R[i] = 0.5 * (ex * ex + ey * ey)
        W = R[i] + sp[WEIGHT_FLOOR] if sp[WEIGHT_FLOOR] > 0 else R[i]  # the avoidance weight
        Rb[i] = W * bp[i, BETA]
        total = 0.0
        grad_x = 0.0
        grad_y = 0.0
        for s_ in range(4):
            eta = bp[i, ETA + s_]
            if eta > 0:
                if s_ == 0:
                    wall = x[i] - rb[i]
                elif s_ == 1:
                    wall = y[i] - rb[i]
                elif s_ == 2:
                    wall = (b1 - x[i]) - rb[i]
                else:
                    wall = (b2 - y[i]) - rb[i]
                ok = ok and wall > 0
                total += eta / wall
                ratio = eta / (wall * wall)
                if s_ == 0:
                    grad_x = grad_x - ratio
                elif s_ == 1:
                    grad_y = grad_y - ratio
                elif s_ == 2:
                    grad_x = ratio + grad_x
                else:
                    grad_y = ratio + grad_y
        wall_sum[i] = total
        wall_grad[2 * i], wall_grad[2 * i + 1] = grad_x, grad_y
        sigma = bp[i, SIGMA]
        total = 0.0
        for k in range(m):
            dx, dy = x[i] - cars[k, 0], y[i] - cars[k, 1]
            dbc[2 * (i * m + k)], dbc[2 * (i * m + k) + 1] = dx, dy
            rs = rb[i] + cp[k, RV]
            S = 0.5 * ((dx * dx + dy * dy) - rs * rs)
            S_raw[i, k] = S
            inv = 0.0
            slope = 0.0
            if sigma > 0:
                ok = ok and S > 0
                if sp[AVOID_RANGE] > 0:
                    inv, slope = _ranged(S, rs, sp[AVOID_RANGE])
                else:
                    inv = 1.0 / S
            inv_S[i * m + k] = inv
            if sp[AVOID_RANGE] > 0:
                car_coef[i * m + k] = (W * sigma) * slope
            else:
                car_coef[i * m + k] = ((W * sigma) * inv) * inv
            total += inv
        sum_inv_S[i] = total
    min_q, min_raw = _INF, _INF
    if not finite:
        inv_sum[:], plain[:], weighted[:] = np.nan, np.nan, np.nan
        min_raw = np.nan
    elif n and sp[RADIUS] > 0:
        order, cell_of, close, start = _grid_arrays(wi, n)
        min_q, min_raw = _near_pairs(n, x, y, rb, Rb, on, sp[RADIUS], sp[BAND], order, cell_of,
                                     start, close, wf[wi[W_SORTED]:wi[W_SORTED + 1]], inv_sum,
                                     plain, weighted)
    elif n:
        min_q, min_raw = _all_pairs(n, x, y, rb, Rb, on, all_on, wf[wi[W_TILE]:wi[W_TILE + 1]],
                                    inv_sum, plain, weighted)
    ok = ok and min_q > 0
    for i in range(n):
        H[i] = (wall_sum[i] + bp[i, BETA] * inv_sum[i]) + bp[i, SIGMA] * sum_inv_S[i]
    return ok, min_raw


# -- gradients and laws -----------------------------------------------------------------------
# A helper computes an optional output only when the array it gets for it is not empty (the
# choice stays a run-time value, so numba compiles each helper once).


@njit(**HELPER)
def _boid_gradients(bp, si, wf, wi, n, m, exact, paper) -> None:
    """Lx_i, Ly_i (n, 2) into `exact` (dL/db_i with the centroid coupling: docs/math.md,
    "Exact gradient", boid i) and into `paper` (the printed law: first factor
    gamma + sum beta/Q, factor 2 R beta/Q^2, no coupling term), each unless empty."""
    R = wf[wi[W_R]:wi[W_R + 1]]
    Rb = wf[wi[W_RB_BETA]:wi[W_RB_BETA + 1]]
    e = wf[wi[W_E]:wi[W_E + 1]]
    H = wf[wi[W_H]:wi[W_H + 1]]
    wall_grad = wf[wi[W_WALL_GRAD]:wi[W_WALL_GRAD + 1]]
    dbc = wf[wi[W_DBC]:wi[W_DBC + 1]]
    car_coef = wf[wi[W_CAR_COEF]:wi[W_CAR_COEF + 1]]
    inv_sum = wf[wi[W_INV_SUM]:wi[W_INV_SUM + 1]]
    plain = wf[wi[W_PLAIN]:wi[W_PLAIN + 1]]
    weighted = wf[wi[W_WEIGHTED]:wi[W_WEIGHTED + 1]]
    mean = wf[wi[W_MEAN]:wi[W_MEAN + 1]]
    floor = wf[wi[W_SP] + WEIGHT_FLOOR]
    with_exact, with_paper = exact.shape[0] > 0, paper.shape[0] > 0
    if with_exact:
        mean[:] = 0.0
        for i in range(n):
            s = si[i]
            factor = bp[i, GAMMA] + H[i]
            mean[2 * s] += bp[i, SWARM_WEIGHT] * (factor * e[2 * i])
            mean[2 * s + 1] += bp[i, SWARM_WEIGHT] * (factor * e[2 * i + 1])
    for i in range(n):
        W = R[i] + floor if floor > 0 else R[i]  # the avoidance weight R_i (+ r0)
        for c in range(2):
            a = 2 * i + c
            cars = 0.0
            for k in range(m):
                cars += car_coef[i * m + k] * dbc[2 * (i * m + k) + c]
            if with_exact:
                value = (bp[i, GAMMA] + H[i]) * e[a] - mean[2 * si[i] + c]
                value += W * wall_grad[a]
                value -= Rb[i] * plain[a] + weighted[a]
                exact[i, c] = value - cars
            if with_paper:
                first = bp[i, GAMMA] + bp[i, BETA] * inv_sum[i]
                value = first * e[a] + W * wall_grad[a]
                value -= (2.0 * Rb[i]) * plain[a]
                paper[i, c] = value - cars


@njit(**INLINE)
def _car_gradients(cp, cars, wf, wi, M_raw, n, m, f, g, paper_f) -> None:
    """f (m, 3) = the exact f_k1, f_k2, f_k3 = dL/d(x, y, theta) and g (m, 2) = g_k1, g_k2
    (docs/math.md, "The exact gradient", car k); unless empty, `paper_f` = the printed f_k1, f_k2
    (no boid terms, coefficient (G_k + G_l) varphi_k / M_kl^2) and f_k3 = 0."""
    WV = wf[wi[W_WV]:wi[W_WV + 1]]
    U = wf[wi[W_U]:wi[W_U + 1]]
    K = wf[wi[W_K]:wi[W_K + 1]]
    G = wf[wi[W_G]:wi[W_G + 1]]
    dp3 = wf[wi[W_DP3]:wi[W_DP3 + 1]]
    dbc = wf[wi[W_DBC]:wi[W_DBC + 1]]
    car_coef = wf[wi[W_CAR_COEF]:wi[W_CAR_COEF + 1]]
    boid_sums = wf[wi[W_CAR_BOIDS]:wi[W_CAR_BOIDS + 1]]  # sum_i R_i sigma_i / S_ik^2 (b_i - p_k)
    boid_sums[:] = 0.0
    for i in range(n):  # one pass in memory order; each sum still runs over i = 0..n-1
        for k in range(m):
            boid_sums[2 * k] += car_coef[i * m + k] * dbc[2 * (i * m + k)]
            boid_sums[2 * k + 1] += car_coef[i * m + k] * dbc[2 * (i * m + k) + 1]
    with_paper = paper_f.shape[0] > 0
    car_range = wf[wi[W_SP] + CAR_RANGE]
    for k in range(m):
        pull = 1.0  # dV/dp = dG/dp = pull (p - target): 1, or 1 / sqrt(1 + d^2 / c^2)
        if cp[k, CRUISE] > 0:
            d_sq = dp3[3 * k] * dp3[3 * k] + dp3[3 * k + 1] * dp3[3 * k + 1]
            pull = 1.0 / np.sqrt(1.0 + d_sq / (cp[k, CRUISE] * cp[k, CRUISE]))
        for c in range(2):
            low = high = 0.0  # tau_k(c+1) / WV^2 and tau_k(c+3) / WV^2, 0 when switched off
            if cp[k, TAU + c] > 0:
                low = cp[k, TAU + c] / (WV[4 * k + c] * WV[4 * k + c])
            if cp[k, TAU + c + 2] > 0:
                high = cp[k, TAU + c + 2] / (WV[4 * k + c + 2] * WV[4 * k + c + 2])
            base = dp3[3 * k + c] * (pull * (1.0 + K[k])) + G[k] * (high - low)
            exact_pairs = 0.0
            paper_pairs = 0.0
            for l in range(m):
                if l != k and cp[k, VARPHI] + cp[l, VARPHI] > 0:
                    M = M_raw[k, l]
                    d = cars[k, c] - cars[l, c]
                    if car_range > 0:  # -psi'(M) in place of 1/M^2
                        slope = _ranged(M, cp[k, RV] + cp[l, RV], car_range)[1]
                        exact_pairs += ((G[k] * cp[k, VARPHI] + G[l] * cp[l, VARPHI]) * slope) * d
                        paper_pairs += (((G[k] + G[l]) * cp[k, VARPHI]) * slope) * d
                        continue
                    exact_pairs += ((G[k] * cp[k, VARPHI] + G[l] * cp[l, VARPHI]) / (M * M)) * d
                    paper_pairs += (((G[k] + G[l]) * cp[k, VARPHI]) / (M * M)) * d
            f[k, c] = (base - exact_pairs) + boid_sums[2 * k + c]
            if with_paper:
                paper_f[k, c] = base - paper_pairs
        f[k, 2] = dp3[3 * k + 2] * K[k]
        if with_paper:
            paper_f[k, 2] = 0.0
        for u in range(2):
            xi = cp[k, XI + u]
            g[k, u] = 1.0 + (G[k] * xi) / (U[2 * k + u] * U[2 * k + u]) if xi > 0 else 1.0


@njit(**INLINE)
def _car_laws(cp, cars, f, g, sigma, circulation) -> None:
    """sigma1 = -(delta1 v + f1 cos th + f2 sin th)/g1,
    sigma2 = -(delta2 w + (L/2)(f2 cos th - f1 sin th) + f3)/g2 (docs/math.md, control laws);
    with a circulation c > 0 plus c (-w / g1, v / g2), which leaves dL/dt unchanged; with
    `speed_guard` limited on the side of the motion, which adds a term <= 0 to dL/dt."""
    for k in range(cars.shape[0]):
        th, v, w = cars[k, 2], cars[k, 3], cars[k, 4]
        cos, sin = np.cos(th), np.sin(th)
        sigma[k, 0] = -((cp[k, DELTA] * v + f[k, 0] * cos) + f[k, 1] * sin) / g[k, 0]
        sigma[k, 1] = -((cp[k, DELTA + 1] * w + cp[k, HALF_LENGTH] * (f[k, 1] * cos
                                                                     - f[k, 0] * sin))
                        + f[k, 2]) / g[k, 1]
        if circulation > 0:
            sigma[k, 0] -= circulation * w / g[k, 0]
            sigma[k, 1] += circulation * v / g[k, 1]
        rate = cp[k, GUARD_RATE]
        if rate > 0:  # `speed_guard`: limited on the side of the motion (options.guard_sigma)
            for u in range(2):
                speed, cap = cars[k, 3 + u], cp[k, GUARD + u]
                if speed >= 0:
                    sigma[k, u] = min(sigma[k, u], (cap - speed) * rate)
                else:
                    sigma[k, u] = max(sigma[k, u], (-cap - speed) * rate)


@njit(**HELPER)
def car_derivative(cp, cars, sigma, out) -> None:
    """Eq. (1): x' = v cos th - (L/2) w sin th, y' = v sin th + (L/2) w cos th, th' = w,
    v' = sigma1, w' = sigma2; cars, out (m, 5), sigma (m, 2)."""
    for k in range(cars.shape[0]):
        th, v, w = cars[k, 2], cars[k, 3], cars[k, 4]
        cos, sin = np.cos(th), np.sin(th)
        lever = cp[k, HALF_LENGTH] * w
        out[k, 0] = v * cos - lever * sin
        out[k, 1] = v * sin + lever * cos
        out[k, 2] = w
        out[k, 3] = sigma[k, 0]
        out[k, 4] = sigma[k, 1]


@njit(**INLINE)
def car_params(wf, wi, m) -> tuple:
    """The packed cars' columns (m, CAR_COLUMNS), and whether the steering limit clips
    (`controller.steering_limit: clip`)."""
    return wf[wi[W_CP]:wi[W_CP + 1]].reshape((m, CAR_COLUMNS)), wf[wi[W_SP] + CLIP] > 0


@njit(**INLINE)
def car_motion(cp, clip, cars, sigma, out) -> None:
    """`Controller.car_motion` into out (m, 5): eq. (1), or under `clip` the steering-limited
    motion (steering.py)."""
    if clip:
        steering_limited_car_derivative(cp[:, KAPPA], cp[:, HALF_LENGTH], cars, sigma, out)
    else:
        car_derivative(cp, cars, sigma, out)


@njit(**INLINE)
def project_steering(cp, clip, cars) -> None:
    """`Controller.project_steering` in place: under `clip` w onto |w| <= kappa_max |v|."""
    if clip:
        project_steering_into(cp[:, KAPPA], cars)


@njit(**INLINE)
def _chain_rule(cp, clip, cars, f, g, sigma, grad, vel) -> float:
    """dL/dt = grad L . x': x' from eq. (1) under `sigma` (the steering-limited motion under
    `clip`), the boids' from eq. (3) under `vel`; (sum over the cars' pose and speed terms)
    + sum over the boids' terms."""
    chain = 0.0
    speed = 0.0
    for k in range(cars.shape[0]):
        th, v, w = cars[k, 2], cars[k, 3], cars[k, 4]
        w_eff, w_dot = w, sigma[k, 1]  # eq. (1); the steering-limited motion under clip
        if clip:
            w_eff, w_dot = limited_rates(cp[k, KAPPA], v, w, sigma[k, 0], sigma[k, 1])
        cos, sin = np.cos(th), np.sin(th)
        lever = cp[k, HALF_LENGTH] * w_eff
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
def _shapes_ok(wi, cars, boids) -> bool:
    """Whether cars is (m, 5) and boids (n, 2) for the packed controller."""
    return (cars.shape[0] == wi[M_AT] and cars.shape[1] == 5 and boids.shape[0] == wi[N_AT]
            and boids.shape[1] == 2)


@njit(**JIT)
def evaluate_into(wf, wi, cars, boids, rows, f, nm) -> bool:
    """One evaluation (docs/math.md, every section): into `rows` L, dL/dt (the exact gradient
    dotted with the state derivative the mode's laws give, along the steering-limited motion
    under sp[CLIP]), min Q over all pairs, in_domain,
    sigma, boid_vel, g, boid_grad (the exact gradient; `row_offsets`), into `f` the exact
    f, into `nm` S_raw over M_raw. False, and nothing computed, when a shape is wrong."""
    m, n, cp, bp, si, sp = _params(wf, wi)
    r_sigma, r_vel, r_g, r_grad, r_end = row_offsets(n, m)
    if not (_shapes_ok(wi, cars, boids) and rows.shape[0] == r_end and f.shape[0] == m
            and nm.shape[0] == n + m and nm.shape[1] == m):
        return False
    sigma, vel, g, grad = rows[r_sigma:r_vel], rows[r_vel:r_g], rows[r_g:r_grad], \
        rows[r_grad:r_end]
    M_raw = nm[n:]
    car_ok = _car_terms(cp, sp, cars, wf, wi, M_raw)
    boid_ok, min_raw = _boid_terms(cp, bp, si, sp, cars, boids, wf, wi, nm[:n])
    exact = sp[EXACT] > 0
    law_f, law_grad = f, grad
    if not exact:
        law_f = wf[wi[W_PAPER_F]:wi[W_PAPER_F + 1]].reshape((m, 3))
        law_grad = wf[wi[W_LAW]:wi[W_LAW + 1]].reshape((n, 2))
    _car_gradients(cp, cars, wf, wi, M_raw, n, m, f, g, f[:0] if exact else law_f)
    _boid_gradients(bp, si, wf, wi, n, m, grad, grad[:0] if exact else law_grad)
    _car_laws(cp, cars, law_f, g, sigma, sp[CIRCULATION])
    for i in range(n):
        vel[i, 0] = -bp[i, ALPHA] * law_grad[i, 0]
        vel[i, 1] = -bp[i, ALPHA + 1] * law_grad[i, 1]
    K = wf[wi[W_K]:wi[W_K + 1]]
    G = wf[wi[W_G]:wi[W_G + 1]]
    V = wf[wi[W_V]:wi[W_V + 1]]
    R = wf[wi[W_R]:wi[W_R + 1]]
    H = wf[wi[W_H]:wi[W_H + 1]]
    car_L = 0.0
    for k in range(m):
        car_L += V[k] + G[k] * K[k]
    boid_L = 0.0
    for i in range(n):
        boid_L += R[i] * (bp[i, GAMMA] + H[i])
        if sp[WEIGHT_FLOOR] > 0:  # L's avoidance part weighted by R_i + r0
            boid_L += sp[WEIGHT_FLOOR] * H[i]
    rows[0, 0] = boid_L + car_L
    rows[0, 1] = _chain_rule(cp, sp[CLIP] > 0, cars, f, g, sigma, grad, vel)
    rows[1, 0], rows[1, 1] = min_raw, 1.0 if car_ok and boid_ok else 0.0
    return True


@njit(**JIT)
def boid_velocity_into(wf, wi, cars, boids, vel) -> int:
    """The boid law vb = -alpha Lx of the mode (eq. 3), the cars held at `cars`, into vel
    (n, 2). Returns 1 when the boids' own barriers WB, Q, S hold (the cars' terms are
    ignored), 0 when not, BAD_SHAPE for mismatched arrays."""
    m, n, cp, bp, si, sp = _params(wf, wi)
    if not (_shapes_ok(wi, cars, boids) and vel.shape[0] == n):
        return BAD_SHAPE
    ok, _ = _boid_terms(cp, bp, si, sp, cars, boids, wf, wi,
                        wf[wi[W_S]:wi[W_S + 1]].reshape((n, m)))
    exact = sp[EXACT] > 0
    _boid_gradients(bp, si, wf, wi, n, m, vel if exact else vel[:0], vel[:0] if exact else vel)
    for i in range(n):
        vel[i, 0] = -bp[i, ALPHA] * vel[i, 0]
        vel[i, 1] = -bp[i, ALPHA + 1] * vel[i, 1]
    return 1 if ok else 0


@njit(**JIT)
def barriers_hold(wf, wi, cars, boids) -> int:
    """1 when every switched-on WB, Q and S is > 0 (NaN counts as broken), else 0 (BAD_SHAPE
    for mismatched arrays): signs only, no reciprocals and no gradient, the cheap check after
    a boid step."""
    m, n, cp, bp, _, sp = _params(wf, wi)
    if not _shapes_ok(wi, cars, boids):
        return BAD_SHAPE
    b1, b2 = sp[WIDTH], sp[HEIGHT]
    x = wf[wi[W_X]:wi[W_X + 1]]
    y = wf[wi[W_Y]:wi[W_Y + 1]]
    rb = wf[wi[W_RB]:wi[W_RB + 1]]
    on = wf[wi[W_ON]:wi[W_ON + 1]]
    all_on = True
    for i in range(n):
        x[i], y[i], rb[i] = boids[i, 0], boids[i, 1], bp[i, RB]
        on[i] = 1.0 if bp[i, BETA] > 0 else 0.0
        all_on = all_on and on[i] > 0
        if not (np.isfinite(x[i]) and np.isfinite(y[i])):
            return 0
        walls = (x[i] - rb[i], y[i] - rb[i], (b1 - x[i]) - rb[i], (b2 - y[i]) - rb[i])
        for s in range(4):
            if bp[i, ETA + s] > 0 and not walls[s] > 0:
                return 0
        if bp[i, SIGMA] > 0:
            for k in range(m):
                dx, dy = x[i] - cars[k, 0], y[i] - cars[k, 1]
                rs = rb[i] + cp[k, RV]
                if not 0.5 * ((dx * dx + dy * dy) - rs * rs) > 0:
                    return 0
    if n < 2:
        return 1
    if sp[RADIUS] > 0:
        order, cell_of, close, start = _grid_arrays(wi, n)
        none = wf[:0]
        min_q, _ = _near_pairs(n, x, y, rb, wf[wi[W_RB_BETA]:wi[W_RB_BETA + 1]], on, sp[RADIUS],
                               sp[BAND], order, cell_of, start, close,
                               wf[wi[W_SORTED]:wi[W_SORTED + 1]], none, none, none)
    else:
        min_q = _all_pairs_min(n, x, y, rb, on, all_on, wf[wi[W_TILE]:wi[W_TILE + 1]])
    return 1 if min_q > 0 else 0


@njit(**JIT)
def chain_rule_dLdt(wf, wi, cars, f, g, grad, sigma, vel) -> float:
    """dL/dt under another sigma (m, 2) than the law's (`Controller.dLdt_under`): the chain
    rule of evaluate_into on an evaluation's exact f (m, 3), g (m, 2) and boid gradient
    (n, 2), the boids under `vel` (n, 2). NaN for mismatched arrays."""
    m, n, cp, _, _, sp = _params(wf, wi)
    if not (cars.shape[0] == m and cars.shape[1] == 5 and f.shape[0] == m and g.shape[0] == m
            and sigma.shape[0] == m and sigma.shape[1] == 2 and grad.shape[0] == n
            and vel.shape[0] == n):
        return np.nan
    return _chain_rule(cp, sp[CLIP] > 0, cars, f, g, sigma, grad, vel)
