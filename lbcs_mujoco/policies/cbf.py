"""The CBF-QP baseline: the tracking law to the target, filtered by one joint QP for all cars.

    policy = CbfPolicy(scenario, params)       # controller.kind: cbf (needs [baselines])
    sigma = policy.act(t, car_state, boid_pos)
    policy.describe()["qp"]                    # solves, failed, slack_active, max_slack, ...

The disk centre p_k is L/2 ahead of the rear axle, so eq. (1) gives (lbcs-math.md, "State")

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
SLACK_QUADRATIC delta^2 + SLACK_LINEAR delta, solved by daqp through qpsolvers. The linear
slack cost is an exact penalty, so delta > 0 (counted as `slack_active`) essentially only when
the hard QP has no solution (a ring of boids closing in). With the slack the QP is always
feasible; a solver failure (`failed`) falls back to braking (v_d = w_d = 0).

Boid velocities are estimated from consecutive positions (`tracking.BoidVelocityEstimate`) and
their acceleration is taken as zero: the boids' law makes their velocity spike near boid-boid
barriers (to ~26 units/s), and a finite-difference acceleration of that was ~2300 in the
prototype, which would make the rows meaningless. Only boids and cars whose disk clearance is
below `sensing_range` get rows (built with numpy over those pairs, no Python loop).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import qpsolvers

from ..scenario import Scenario
from .base import Policy
from .clock import ActClock
from .tracking import BoidVelocityEstimate, TrackingLaw

SLACK_QUADRATIC, SLACK_LINEAR = 1e4, 1e3
SLACK_ACTIVE = 1e-6  # delta above this counts the step as slack-active


class CbfPolicy(Policy):
    kind = "cbf"

    def __init__(self, scenario: Scenario, params: dict[str, float],
                 avoid_boids: bool = True) -> None:
        """`avoid_boids=False` drops the boid rows (the negative control of the tests)."""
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
        self.car_rsum = (self.rv[:, None] + self.rv[None, :])[self.car_pairs]
        self.wall_low = self.rv + self.margin  # (m,) x, y >= this
        self.wall_high = np.array([scenario.width, scenario.height])[None, :] \
            - self.wall_low[:, None]  # (m, 2) x, y <= this
        weights = np.column_stack([np.ones(m), self.half ** 2]).ravel()  # (2m,)
        self.weights = weights
        self.P = np.diag(np.concatenate([2 * weights, [2 * SLACK_QUADRATIC]]))
        self._wall_index = np.repeat(np.arange(m), 4)  # the car of each wall row
        self.boid_velocity = BoidVelocityEstimate()
        self.clock = ActClock()
        self.reset()

    def reset(self) -> None:
        self.boid_velocity.reset()
        self.clock.reset()
        self.solves = self.failed = self.slack_active = self.max_rows = 0
        self.max_slack = 0.0

    def act(self, t: float, car_state: np.ndarray, boid_pos: np.ndarray) -> np.ndarray:
        with self.clock:
            return self._filtered(t, car_state, boid_pos)

    def _filtered(self, t: float, car_state: np.ndarray, boid_pos: np.ndarray) -> np.ndarray:
        """The nominal sigma through the QP (module docstring)."""
        boid_vel = self.boid_velocity.update(t, boid_pos)
        law = self.law
        nominal = law.sigma(car_state, law.attraction(car_state))  # (m, 2)
        G, h = self.rows(car_state, boid_pos, boid_vel)
        v, w = car_state[:, 3], car_state[:, 4]
        k = self.speed_decay
        lb = np.column_stack([-k * (law.v_cap + v), -k * (law.w_cap + w)]).ravel()
        ub = np.column_stack([k * (law.v_cap - v), k * (law.w_cap - w)]).ravel()
        q = np.concatenate([-2 * self.weights * nominal.ravel(), [SLACK_LINEAR]])
        x = qpsolvers.daqp_solve_qp(self.P, q, G, h, lb=np.append(lb, 0.0),
                                    ub=np.append(ub, np.inf))
        self.solves += 1
        self.max_rows = max(self.max_rows, len(h))
        if x is None or not np.all(np.isfinite(x)):
            self.failed += 1
            return law.gain * (0.0 - car_state[:, 3:5])
        slack = float(x[-1])
        self.max_slack = max(self.max_slack, slack)
        self.slack_active += slack > SLACK_ACTIVE
        return x[:-1].reshape(self.m, 2)

    def rows(self, car_state: np.ndarray, boid_pos: np.ndarray,
             boid_vel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(G (rows, 2m + 1), h (rows,)) of G x <= h, x = (sigma_1, ..., sigma_m, delta):
        the boid, car and wall rows of the module docstring. A row of car k with normal n
        has coefficients -n^T B_k = -(n . e_k, n . f_k), e_k and f_k the columns of B_k."""
        m, lam = self.m, self.lam
        p = car_state[:, :2]
        e, f, d0 = centre_acceleration_terms(car_state, self.half)
        pd = car_state[:, 3:4] * e + car_state[:, 4:5] * f  # p' of eq. (1)
        # Walls, per car (left, bottom, right, top): n = +x, +y, -x, -y, h = WV - margin.
        wall_h = np.concatenate([p - self.wall_low[:, None], self.wall_high - p], axis=1)
        wall_bound = (np.concatenate([d0, -d0], axis=1) + 2 * lam * np.concatenate(
            [pd, -pd], axis=1) + lam * lam * wall_h).ravel()
        blocks = [(self._wall_index, np.concatenate([e, -e], axis=1).ravel(),
                   np.concatenate([f, -f], axis=1).ravel(), None, wall_bound)]
        if self.avoid_boids and len(boid_pos):
            diff = p[:, None, :] - boid_pos[None, :, :]  # (m, n, 2)
            dist = np.sqrt(np.einsum("knc,knc->kn", diff, diff))
            k_idx, i_idx = np.nonzero(dist - self.boid_rsum < self.sensing_range)
            if len(k_idx):
                blocks.append(self._pair_block(
                    diff[k_idx, i_idx], dist[k_idx, i_idx], pd[k_idx] - boid_vel[i_idx],
                    self.boid_rsum[k_idx, i_idx] + self.margin, d0[k_idx], k_idx, None, e, f))
        if m > 1:
            a, b = self.car_pairs
            diff = p[a] - p[b]
            dist = np.hypot(diff[:, 0], diff[:, 1])
            near = dist - self.car_rsum < self.sensing_range
            if np.any(near):
                a, b = a[near], b[near]
                blocks.append(self._pair_block(diff[near], dist[near], pd[a] - pd[b],
                                               self.car_rsum[near] + self.margin,
                                               d0[a] - d0[b], a, b, e, f))
        count = sum(len(block[4]) for block in blocks)
        G = np.zeros((count, 2 * m + 1))
        G[:, -1] = -1.0
        start = 0
        for car, coef_e, coef_f, other, _ in blocks:
            rows = np.arange(start, start + len(car))
            G[rows, 2 * car] = -coef_e
            G[rows, 2 * car + 1] = -coef_f
            if other is not None:  # the other car's acceleration, with the opposite sign
                G[rows, 2 * other[0]] = other[1]
                G[rows, 2 * other[0] + 1] = other[2]
            start += len(car)
        return G, np.concatenate([block[4] for block in blocks])

    def _pair_block(self, diff: np.ndarray, dist: np.ndarray, rel_vel: np.ndarray,
                    D: np.ndarray, d0: np.ndarray, car: np.ndarray, other: np.ndarray | None,
                    e: np.ndarray, f: np.ndarray) -> tuple:
        """Rows for pairs (P,) of car `car` against q (a boid, or car `other`): offsets
        p_k - q (P, 2), |p_k - q| (P,), p_k' - q' (P, 2), the distance D to keep (P,) and
        d0_k - d0_q (P, 2). Returns (car, n . e_k, n . f_k, other's (car, n . e_l, n . f_l)
        or None, bound)."""
        lam = self.lam
        n = diff / dist[:, None]
        h = dist * dist - D * D
        h_dot = 2 * np.einsum("pc,pc->p", diff, rel_vel)
        bound = (2 * np.einsum("pc,pc->p", rel_vel, rel_vel) + 2 * lam * h_dot
                 + lam * lam * h) / (2 * dist) + np.einsum("pc,pc->p", n, d0)
        coef_e = np.einsum("pc,pc->p", n, e[car])
        coef_f = np.einsum("pc,pc->p", n, f[car])
        if other is not None:
            other = (other, np.einsum("pc,pc->p", n, e[other]),
                     np.einsum("pc,pc->p", n, f[other]))
        return car, coef_e, coef_f, other, bound

    def describe(self) -> dict[str, Any]:
        return {"kind": self.kind, "params": self.params,
                "qp": {"solver": "daqp", "solves": self.solves, "failed": self.failed,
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
