"""The CBF-QP baseline: the tracking law to the target, filtered by one joint QP for all cars.

    policy = CbfPolicy(scenario, params)       # controller.kind: cbf (needs [baselines])
    sigma = policy.act(t, car_state, boid_pos)
    policy.describe()["qp"]                    # solves, failed, slack_active, max_slack, ...

The disk centre p_k is L/2 ahead of the rear axle, so eq. (1) gives (docs/math.md, "State")

    p'' = B(theta) sigma + d0,   B = R(theta) diag(1, L/2),   d0 = R(theta) (-(L/2) w^2, v w)

and B is invertible: every barrier on p has relative degree 2 in sigma. For every boid i,
every other car l and the four walls the QP asks for the exponential CBF condition

    h'' + 2 lam h' + lam^2 h >= -delta                       (delta >= 0, one shared slack)

    boid:  h = |p_k - b_i|^2 - D^2,  D = rv_k + rb_i + margin, b_i'' = 0, b_i' estimated
    car:   h = |p_k - p_l|^2 - D^2,  D = rv_k + rv_l + margin (both cars' sigma: joint QP)
    wall:  h = x_k - rv_k - margin (and the other three walls, the same in y)

Each pair row is divided by 2 |p_k - q| so that every obstacle row reads in acceleration units:

    -n^T B_k sigma_k (+ n^T B_l sigma_l) - delta <= (2|dp'|^2 + 2 lam h' + lam^2 h) / (2|dp|)
                                                    + n . (d0_k - d0_l)

with n = (p_k - q) / |p_k - q| and h' = 2 (p_k - q) . dp'. The speed rows are hard bounds
(first-order CBFs on v_cap -/+ v and w_cap -/+ w, always jointly satisfiable):

    -speed_decay (v_cap + v) <= sigma1 <= speed_decay (v_cap - v), the same for sigma2 with w.

Cost: sum_k (sigma1 - nom1)^2 + (L/2)^2 (sigma2 - nom2)^2 (the centre acceleration error) +
SLACK_QUADRATIC delta^2 + SLACK_LINEAR delta. The linear slack cost is an exact penalty, so
delta > 0 (counted as `slack_active`) essentially only when the hard QP has no solution (a ring
of boids closing in). With the slack the QP is always feasible; a solver failure (`failed`:
no solution, or one that is not finite, or a problem with a NaN in it) falls back to braking
(v_d = w_d = 0).

Three solvers, `solver=`: "compiled" (the default under the compiled engine) solves the QP
exactly with the dual active-set method of Goldfarb and Idnani (`kernels/qp.py`); "daqp" (the
default under the numpy engine) calls `daqp.solve` directly with the arrays qpsolvers'
`daqp_solve_qp` would build (the box bounds first, then G x <= h above -1e30), so both give the
same sigma; "qpsolvers" goes through qpsolvers, the documented interface, whose conversions
cost ~4 times daqp's solve on these small QPs (benchmarks/bench_policies.py measures them).
The solution is unique, so the solvers agree to their tolerances: the compiled solver's x is
daqp's within 1e-9 on the QPs of recorded runs and on random ones (tests/test_cbf_solver.py)
with daqp at a primal tolerance of 1e-12; at daqp's default, 1e-6, daqp may stop with a row
still violated by up to that, and its x is then up to that far from the exact one. A cbf
trajectory under the compiled solver is therefore the daqp one to round-off, not bit for bit.

Boid velocities are estimated from consecutive positions (`tracking.BoidVelocityEstimate`) and
their acceleration is taken as zero: the boids' law makes their velocity spike near boid-boid
barriers (to ~26 units/s), and a finite-difference acceleration of that reaches ~2300, which
would make the rows meaningless. Only boids and cars whose disk clearance is
below `sensing_range` get rows (built with numpy over those pairs, no Python loop). Under the
compiled engine (the default) a control period is one kernels.cbf call into buffers made once
(`cbf_act`: the velocity estimate, the nominal sigma, the rows, the solve and the counters);
with solver "daqp" or "qpsolvers" the problem is one kernels.cbf call and the solver gets
those arrays as they are.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import daqp
import numpy as np
import qpsolvers

from ..scenario.spec import Scenario
from .base import Policy
from .clock import ActClock
from .tracking import BoidVelocityEstimate, TrackingLaw

if TYPE_CHECKING:
    from ..kernels.period_batch import PeriodDecision

SLACK_QUADRATIC, SLACK_LINEAR = 1e4, 1e3
SLACK_ACTIVE = 1e-6  # delta above this counts the step as slack-active
NO_LOWER = -1e30  # daqp's "no lower bound" (qpsolvers' choice for G x <= h rows)
SOLVES, FAILED, SLACKED, MAX_ROWS = range(4)  # the counters' slots (kernels.cbf's too)
MAX_SLACK = 0  # the largest slack's slot in the memory (kernels.cbf's too)
SOLVERS = ("compiled", "daqp", "qpsolvers")
SOLVER_NAMES = {"compiled": "goldfarb-idnani (compiled)", "daqp": "daqp",
                "qpsolvers": "daqp (qpsolvers)"}  # describe()'s
_INWARD = np.array([[-1.0], [1.0]])  # -n per wall pair (low, high): n = +axis, -axis


class CbfPolicy(Policy):
    kind = "cbf"

    def __init__(self, scenario: Scenario, params: dict[str, float],
                 avoid_boids: bool = True, solver: str | None = None,
                 engine: str | None = None) -> None:
        """`avoid_boids=False` drops the boid rows (the negative control of the tests);
        `engine` (default the scenario's `controller.engine`) "compiled" builds the whole
        problem (the nominal sigma, the rows, q and the bounds) in one compiled call
        (kernels.cbf), "numpy" with `problem` and `rows` below; the same arrays either way.
        `solver` is "compiled" (the default under the compiled engine, which it needs),
        "daqp" (called directly; the numpy engine's default) or "qpsolvers" (module
        docstring)."""
        engine = engine or scenario.controller.engine
        solver = solver or ("compiled" if engine == "compiled" else "daqp")
        if solver not in SOLVERS:
            raise ValueError(f"solver: expected one of {', '.join(SOLVERS)}, got {solver!r}")
        if solver == "compiled" and engine != "compiled":
            raise ValueError("solver: 'compiled' needs the compiled engine")
        self.solver = solver
        self.params = dict(params)
        self.law = TrackingLaw(scenario, params)
        self.lam, self.margin = params["decay"], params["margin"]
        self.sensing_range, self.speed_decay = params["sensing_range"], params["speed_decay"]
        self.avoid_boids = avoid_boids
        cars = scenario.cars
        self.m = m = cars.count
        self.half = np.asarray(cars.length, dtype=float) / 2
        self.rv = np.asarray(cars.radius, dtype=float)
        self.boid_rsum = self.rv[:, None] + np.asarray(scenario.boids.radius)[None, :]  # (m, n)
        self.car_pairs = np.triu_indices(m, 1)
        car_rsum = self.rv[:, None] + self.rv[None, :]  # (m, m)
        # Pairs get rows while their disk clearance is below sensing_range (|d| < reach); each
        # keeps |d| >= D = the radii + margin.
        self.boid_reach_sq = (self.boid_rsum + self.sensing_range) ** 2
        self.boid_keep_sq = (self.boid_rsum + self.margin) ** 2
        self.car_reach_sq = (car_rsum + self.sensing_range) ** 2
        self.car_keep_sq = (car_rsum + self.margin) ** 2
        self.wall_low = self.rv + self.margin  # (m,) x, y >= this
        self.wall_high = np.array([scenario.width, scenario.height])[None, :] \
            - self.wall_low[:, None]  # (m, 2) x, y <= this
        weights = np.column_stack([np.ones(m), self.half ** 2]).ravel()  # (2m,)
        self.weights = weights
        self.P = np.diag(np.concatenate([2 * weights, [2 * SLACK_QUADRATIC]]))
        self._caps = np.column_stack([self.law.v_cap, self.law.w_cap]).ravel()  # (2m,)
        self._wall_rows = np.arange(4 * m)  # row 4k + s: car k, wall s
        self._wall_cols = 2 * np.repeat(np.arange(m), 4)  # car k's sigma1 column
        self.boid_velocity = BoidVelocityEstimate()
        self.clock = ActClock()
        self._kernel = self._problem = self._act = None
        # The counters (`describe`): solves, failed, slack_active, max_rows; the largest slack.
        self._counts, self._memory = np.zeros(4, dtype=np.int64), np.zeros(1)
        if engine == "compiled":
            self._compile(scenario.boids.count)
        self.reset()

    def _compile(self, n: int) -> None:
        """The compiled problem's parameters and buffers (kernels.cbf's layout)."""
        from ..kernels import cbf as layout
        from ..kernels import cbf_act, cbf_problem, cbf_rows, compile_kernels

        compile_kernels("cbf")
        m, law = self.m, self.law
        self._kernel, self._problem = cbf_rows, cbf_problem
        self._params = np.empty((m, layout.PARAMS))
        columns = {layout.HALF: self.half, layout.LOW: self.wall_low,
                   layout.HIGH_X: self.wall_high[:, 0], layout.HIGH_Y: self.wall_high[:, 1],
                   layout.LAM: self.lam, layout.TARGET_X: law.target[:, 0],
                   layout.TARGET_Y: law.target[:, 1], layout.ATTRACTION: law.attraction_gain,
                   layout.V_CAP: law.v_cap, layout.W_CAP: law.w_cap,
                   layout.GAIN_V: law.gain[0], layout.GAIN_W: law.gain[1],
                   layout.SPEED_DECAY: self.speed_decay}
        for column, value in columns.items():
            self._params[:, column] = value
        self._reach = np.zeros((4, m, max(n, m)))
        self._reach[layout.BOID_REACH, :, :n], self._reach[layout.BOID_KEEP, :, :n] = \
            self.boid_reach_sq, self.boid_keep_sq
        self._reach[layout.CAR_REACH, :, :m], self._reach[layout.CAR_KEEP, :, :m] = \
            self.car_reach_sq, self.car_keep_sq
        self._most_rows = 4 * m + m * n + m * (m - 1) // 2
        size = 2 * m + 1
        self._G = np.empty((self._most_rows, size))
        self._q = np.empty(size)
        self._upper, self._lower = np.empty(size + self._most_rows), \
            np.empty(size + self._most_rows)
        if self.solver == "compiled":
            self._act = cbf_act
            cost, x = np.ascontiguousarray(np.diag(self.P)), np.empty(size)
            # the largest slack first (MAX_SLACK), then the velocity estimate's state
            self._memory = np.zeros(layout.memory_size(n))
            self._bad_shape = layout.BAD_SHAPE
            self._boid_shape = (n, 2)
            # cbf_act's arguments before (car_state, boid_pos, t, avoid_boids) and after
            self._act_head = (self._params, self._reach, cost)
            self._act_tail = (self._memory, self._counts, self._G, self._q, self._upper,
                              self._lower, x)

    def reset(self) -> None:
        self.boid_velocity.reset()
        self.clock.reset()
        self._counts[:] = 0
        self._memory[:] = 0.0

    def period_decision(self) -> PeriodDecision | None:
        """cbf_act's arrays for kernels.decided_periods.run_cbf_periods; None unless the
        solver is the compiled one."""
        if self._act is None:
            return None
        from ..kernels.period_batch import PeriodDecision

        return PeriodDecision("cbf_periods", (*self._act_head, self.avoid_boids,
                                              *self._act_tail))

    @property
    def solves(self) -> int:
        return int(self._counts[SOLVES])

    @property
    def failed(self) -> int:
        return int(self._counts[FAILED])

    @property
    def slack_active(self) -> int:
        return int(self._counts[SLACKED])

    @property
    def max_rows(self) -> int:
        return int(self._counts[MAX_ROWS])

    @property
    def max_slack(self) -> float:
        return float(self._memory[MAX_SLACK])

    def act(self, t: float, car_state: np.ndarray, boid_pos: np.ndarray) -> np.ndarray:
        with self.clock:
            if self._act is None:
                return self._filtered(t, car_state, boid_pos)
            sigma = np.empty((self.m, 2))
            if self._act(*self._act_head, car_state, boid_pos, float(t), self.avoid_boids,
                         *self._act_tail, sigma) == self._bad_shape:
                raise ValueError(f"expected car_state ({self.m}, 5) and boid_pos "
                                 f"{self._boid_shape}, got {np.shape(car_state)} and "
                                 f"{np.shape(boid_pos)}")
            return sigma

    def _filtered(self, t: float, car_state: np.ndarray, boid_pos: np.ndarray) -> np.ndarray:
        """The nominal sigma through the QP by daqp or qpsolvers (module docstring)."""
        q, G, upper, lower = self.problem(car_state, boid_pos,
                                          self.boid_velocity.update(t, boid_pos))
        if not math.isfinite(float(G.sum()) + float(upper[len(q):].sum())):
            # a row that is not finite (daqp would skip a NaN one): refused, as the compiled
            # solver does; a NaN in q or the box comes with a NaN speed, and a NaN x below
            x = None
        elif self.solver == "daqp":
            x, _, exitflag, _ = daqp.solve(self.P, q, G, upper, lower,
                                           np.zeros(len(upper), dtype=np.intc))
            x = x if exitflag > 0 else None
        else:
            size = len(q)
            x = qpsolvers.daqp_solve_qp(self.P, q, G, upper[size:], lb=lower[:size],
                                        ub=upper[:size])
        return self._solved(x, len(G), car_state)

    def problem(self, car_state: np.ndarray, boid_pos: np.ndarray, boid_vel: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(q, G, upper, lower): the QP as daqp takes it, x = (sigma_1, ..., sigma_m, delta)
        with the cost's linear term q (2m + 1,) (the nominal sigma's), G (rows, 2m + 1) and
        the bounds (2m + 1 + rows,): the box (the speed rows, delta >= 0 unbounded above),
        then G x <= h above NO_LOWER. Under the compiled engine one kernels.cbf call builds
        the same arrays (views into buffers the next call overwrites)."""
        if self._problem is not None:
            count = self._problem(self._params, self._reach, car_state, boid_pos, boid_vel,
                                  self.avoid_boids, self._G, self._q, self._upper,
                                  self._lower)
            end = len(self._q) + count
            return self._q, self._G[:count], self._upper[:end], self._lower[:end]
        law = self.law
        nominal = law.sigma(car_state, law.attraction(car_state))  # (m, 2)
        G, h = self.rows(car_state, boid_pos, boid_vel)
        k, speed = self.speed_decay, car_state[:, 3:5].ravel()  # v_1, w_1, v_2, ...
        size = 2 * self.m + 1
        q = np.full(size, SLACK_LINEAR)
        q[:-1] = -2 * self.weights * nominal.ravel()
        upper, lower = np.empty(size + len(h)), np.full(size + len(h), NO_LOWER)
        lower[:size - 1] = -k * (self._caps + speed)
        lower[size - 1] = 0.0
        upper[:size - 1] = k * (self._caps - speed)
        upper[size - 1] = np.inf
        upper[size:] = h
        return q, G, upper, lower

    def _solved(self, x: np.ndarray | None, rows: int, car_state: np.ndarray) -> np.ndarray:
        """sigma from the QP's solution x (None: the solver failed), counted."""
        counts = self._counts
        counts[SOLVES] += 1
        counts[MAX_ROWS] = max(counts[MAX_ROWS], rows)
        values = [] if x is None else x.tolist()
        if not values or not all(map(math.isfinite, values)):
            counts[FAILED] += 1
            return self.law.gain * (0.0 - car_state[:, 3:5])
        slack = values[-1]
        self._memory[MAX_SLACK] = max(self._memory[MAX_SLACK], slack)
        counts[SLACKED] += slack > SLACK_ACTIVE
        return x[:-1].reshape(self.m, 2)

    def rows(self, car_state: np.ndarray, boid_pos: np.ndarray,
             boid_vel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(G (rows, 2m + 1), h (rows,)) of G x <= h, x = (sigma_1, ..., sigma_m, delta):
        4 wall rows per car, then the boid rows, then the car-car rows (module docstring).
        A row of car k with normal n has the coefficients -n^T B_k = -(n . e_k, n . f_k).
        Under the compiled engine one kernels.cbf call builds the same rows."""
        if self._kernel is not None:
            G, h = np.empty((self._most_rows, 2 * self.m + 1)), np.empty(self._most_rows)
            count = self._kernel(self._params, self._reach, car_state, boid_pos, boid_vel,
                                 self.avoid_boids, G, h)
            return G[:count], h[:count]
        m, lam = self.m, self.lam
        p = car_state[:, :2]
        e, f, d0 = centre_acceleration_terms(car_state, self.half)
        pd = car_state[:, 3:4] * e + car_state[:, 4:5] * f  # p' of eq. (1)
        per_car = np.concatenate([d0, e, f], axis=1).reshape(m, 3, 2)  # dotted with offsets
        boids = (self._near_boids(p, boid_pos) if self.avoid_boids and len(boid_pos)
                 else None)
        cars = self._near_cars(p) if m > 1 else None
        count = 4 * m + (len(boids[0]) if boids else 0) + (len(cars[0]) if cars else 0)
        G = np.zeros((count, 2 * m + 1))
        G[:, -1] = -1.0
        h = np.empty(count)
        # Walls (left, bottom, right, top): normals +x, +y, -x, -y; h = WV - margin. A row
        # reads -(n . B sigma) - delta <= n . (d0 + 2 lam p') + lam^2 h.
        G[self._wall_rows, self._wall_cols] = (e[:, None, :] * _INWARD).ravel()
        G[self._wall_rows, self._wall_cols + 1] = (f[:, None, :] * _INWARD).ravel()
        h[:4 * m] = (-(d0 + 2 * lam * pd)[:, None, :] * _INWARD).ravel() + lam * lam * (
            np.concatenate([p - self.wall_low[:, None], self.wall_high - p], axis=1).ravel())
        start = 4 * m
        if boids:
            k, i, diff, dist_sq = boids
            dots = np.einsum("pc,pjc->pj", diff, per_car[k])  # d . d0_k, d . e_k, d . f_k
            rows = np.arange(start, start + len(k))
            coef, h[rows] = self._pair_terms(diff, dist_sq, pd[k] - boid_vel[i],
                                             self.boid_keep_sq[k, i], dots)
            G[rows, 2 * k] = -coef[:, 0]
            G[rows, 2 * k + 1] = -coef[:, 1]
            start += len(k)
        if cars:
            a, b, diff, dist_sq = cars
            dots = np.einsum("pc,pjc->pj", diff, per_car[a])
            dots_b = np.einsum("pc,pjc->pj", diff, per_car[b])
            dots[:, 0] -= dots_b[:, 0]  # d . (d0_k - d0_l)
            rows = np.arange(start, start + len(a))
            coef, h[rows] = self._pair_terms(diff, dist_sq, pd[a] - pd[b],
                                             self.car_keep_sq[a, b], dots)
            G[rows, 2 * a] = -coef[:, 0]
            G[rows, 2 * a + 1] = -coef[:, 1]
            # The other car's acceleration enters with the opposite sign: +n^T B_l.
            G[rows, 2 * b] = dots_b[:, 1] / np.sqrt(dist_sq)
            G[rows, 2 * b + 1] = dots_b[:, 2] / np.sqrt(dist_sq)
        return G, h

    def _near_boids(self, p: np.ndarray, boid_pos: np.ndarray) -> tuple | None:
        """(car k, boid i, p_k - b_i, |p_k - b_i|^2) of the pairs within sensing range."""
        diff = p[:, None, :] - boid_pos[None, :, :]  # (m, n, 2)
        dist_sq = np.einsum("knc,knc->kn", diff, diff)
        k, i = np.nonzero(dist_sq < self.boid_reach_sq)
        return (k, i, diff[k, i], dist_sq[k, i]) if len(k) else None

    def _near_cars(self, p: np.ndarray) -> tuple | None:
        """(car k, car l > k, p_k - p_l, |p_k - p_l|^2) of the pairs within sensing range."""
        a, b = self.car_pairs
        diff = p[a] - p[b]
        dist_sq = np.einsum("pc,pc->p", diff, diff)
        near = dist_sq < self.car_reach_sq[a, b]
        return (a[near], b[near], diff[near], dist_sq[near]) if np.any(near) else None

    def _pair_terms(self, diff: np.ndarray, dist_sq: np.ndarray, rel_vel: np.ndarray,
                    keep_sq: np.ndarray, dots: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """For pairs (P,) with offsets d = p_k - q (P, 2), |d|^2, relative velocity
        p_k' - q' (P, 2), D^2 and dots (P, 3) = d . (d0 difference, e_k, f_k): the
        coefficients (n . e_k, n . f_k) (P, 2) and the bounds
        (2 |dp'|^2 + 2 lam h' + lam^2 h + 2 d . d0) / (2 |d|), h' = 2 d . dp'."""
        lam = self.lam
        dist = np.sqrt(dist_sq)
        rel_sq = np.einsum("pc,pc->p", rel_vel, rel_vel)
        h_dot = 2 * np.einsum("pc,pc->p", diff, rel_vel)
        bound = (2 * rel_sq + 2 * lam * h_dot + lam * lam * (dist_sq - keep_sq)
                 + 2 * dots[:, 0]) / (2 * dist)
        return dots[:, 1:] / dist[:, None], bound

    def describe(self) -> dict[str, Any]:
        return {"kind": self.kind, "params": self.params,
                "qp": {"solver": SOLVER_NAMES[self.solver],
                       "solves": self.solves, "failed": self.failed,
                       "slack_active": self.slack_active, "max_slack": self.max_slack,
                       "max_rows": self.max_rows}, "act": self.clock.describe()}


def centre_acceleration_terms(car_state: np.ndarray, half_length: np.ndarray
                              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(e, f, d0), each (m, 2), with p'' = e sigma1 + f sigma2 + d0 for the disk centre under
    eq. (1): e = (cos th, sin th) and f = (L/2) (-sin th, cos th) are the columns of
    B = R(theta) diag(1, L/2), and d0 = R(theta) (-(L/2) w^2, v w)."""
    m = len(car_state)
    v, w = car_state[:, 3], car_state[:, 4]
    e = np.empty((m, 2))
    normal = np.empty((m, 2))  # (-s, c)
    e[:, 0] = normal[:, 1] = np.cos(car_state[:, 2])
    e[:, 1] = np.sin(car_state[:, 2])
    normal[:, 0] = -e[:, 1]
    f = half_length[:, None] * normal
    d0 = (v * w)[:, None] * normal - (half_length * w * w)[:, None] * e
    return e, f, d0
