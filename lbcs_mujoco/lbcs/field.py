"""The LbCS controller: L, its gradient, the car accelerations and the boid velocities.

    controller = Controller(scenario)                        # mode "exact" or "paper"
    ev = controller.evaluate(car_state, boid_pos)            # car_state (m, 5), boid_pos (n, 2)
    ev.sigma      # (m, 2) sigma1, sigma2 for the cars
    ev.boid_vel   # (n, 2) vb, wb for the boids
    ev.L, ev.dLdt

Implements docs/math.md term by term, with its names (`WV`, `U`, `M`, `Q`, `S`, `K`,
`H`, `f`, `g`, `Lx`). Pure numpy, vectorized over all pairs; it never imports mujoco, so one
controller drives both backends. `dLdt` is always the true derivative of L along the ideal
dynamics of eq. (1)+(3) under the laws of the chosen mode: in `exact` mode it equals the
closed form `-sum(delta v^2) - sum(alpha Lx^2)`; in `paper` mode it is the exact gradient
dotted with the state derivative that the printed laws produce, so it can be positive.

With `controller.steering_limit: clip` the cars are the steering-limited model of docs/math.md
(`steering_limited_car_derivative`: the yaw rate stays within |w| <= |v| tan(phi_max) / P, the
motion an Ackermann car can make); sigma is the same law, and `dLdt` is the true derivative
along the limited motion, so it can be positive in either mode. `car_motion` and
`project_steering` are what the integrators call; both are plain eq. (1) without the limit.

The options beyond the paper that change L or the laws (`controller.params` of the lbcs kind,
options.py, docs/math.md "Options beyond the paper"), all off by default: `avoid_range` and
`car_range` (each 1/S, 1/M a C2 ranged barrier psi), `weight_floor` (W_i = R_i + r0 weights
boid i's avoidance terms), `circulation` (sigma += c (-w / g1, v / g2)), `cruise` (a
pseudo-Huber distance in V and G), `delta_auto`, `speed_guard` (sigma limited on the side of the
motion, which adds a term <= 0 to dL/dt); `retargeted` gives the L of other targets (the
`escape` sub-goals). With every option off each expression is the paper's, in its order.

Outside the domain of L (a WV, WB, U, M, Q or S <= 0) `ev.in_domain` is False and the values
are not meaningful; `domain_violation` names the broken term. Nothing here raises on that.
A term whose gain is zero is switched off: it adds nothing and is not part of the domain.

Performance: the boid-boid pairs, the only O(n^2) part, are visited once per
evaluation in row blocks of bounded size, and every pair sum the gradient needs is one matrix
product: sum_j c_ij (b_i - b_j) = b_i sum_j c_ij - (c @ b)_i, with c_ij = 1/Q_ij^2. Positions
are taken relative to the boids' mean first, so that product loses no precision.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from ..scenario.spec import Scenario
from .cutoff import band_scale, smoothstep
from .options import (
    LbcsOptions,
    auto_delta,
    cruise_damping,
    guard_sigma,
    range_cutoff,
    ranged_reciprocal,
    speed_guard_caps,
)

PAIR_BLOCK_ELEMENTS = 1 << 18  # boid-boid pairs per block: bounds memory, stays in cache


@dataclass(frozen=True)
class Evaluation:
    """One evaluation of the controller at a state."""

    L: float
    dLdt: float
    sigma: np.ndarray  # (m, 2) sigma1, sigma2
    boid_vel: np.ndarray  # (n, 2)
    f: np.ndarray  # (m, 3) f_k1, f_k2, f_k3 of the exact gradient
    g: np.ndarray  # (m, 2) g_k1, g_k2 (dL/dv = v g1, dL/dw = w g2)
    boid_grad: np.ndarray  # (n, 2) exact Lx, Ly
    in_domain: bool
    # Pair terms shared with the checks (monitor.py), switched-off terms included:
    S_raw: np.ndarray  # (n, m) boid-car S_ik
    M_raw: np.ndarray  # (m, m) car-car M_kl, inf on the diagonal
    min_Q_raw: float  # min over boid pairs of Q_ij


@dataclass(frozen=True)
class BoidTerms:
    """The boids' potentials and pair sums (docs/math.md, the Lyapunov function), cars held."""

    WB: np.ndarray  # (n, 4)
    S: np.ndarray  # (n, m) boid-car
    dbc: np.ndarray  # (n, m, 2) b_i - p_k
    e: np.ndarray  # (n, 2) b_i - c_S
    R: np.ndarray  # (n,)
    H: np.ndarray  # (n,)
    inv_Q_sum: np.ndarray  # (n,) sum_j 1/Q_ij
    pair_grad: np.ndarray  # (n, 2) sum_j (R_i b_i + R_j b_j)/Q_ij^2 (b_i - b_j), beta included
    paper_pair_grad: np.ndarray  # (n, 2) sum_j 2 R_i beta_i / Q_ij^2 (b_i - b_j)
    car_coef: np.ndarray  # (n, m) W_i sigma_i / S_ik^2 (W_i sigma_i (-psi'(S_ik)) with a range)
    min_Q: float
    min_Q_raw: float  # min Q over all pairs, switched-off ones included
    S_raw: np.ndarray  # (n, m) S before switching off zero-gain terms
    ok: bool  # WB, Q, S all > 0
    W: np.ndarray  # (n,) the avoidance weight: R_i, or R_i + r0 with `weight_floor`


@dataclass(frozen=True)
class CarTerms:
    """The cars' potentials (docs/math.md, "The Lyapunov function")."""

    WV: np.ndarray  # (m, 4)
    U: np.ndarray  # (m, 2)
    dp: np.ndarray  # (m, m, 2) p_k - p_l
    M: np.ndarray  # (m, m), inf on the diagonal
    M_raw: np.ndarray  # (m, m) M before switching off zero-gain terms
    dpt: np.ndarray  # (m, 2) p_k - target_k
    dth: np.ndarray  # (m,) theta_k - p_k3
    G: np.ndarray  # (m,)
    V: np.ndarray  # (m,)
    K: np.ndarray  # (m,)
    ok: bool  # WV, U, M all > 0
    M_slope: np.ndarray | None = None  # (m, m) -psi'(M) with `car_range` (else 1/M^2)
    attraction: np.ndarray | None = None  # (m,) 1 / sqrt(1 + d^2 / c^2) with `cruise`


class Controller:
    """The control laws of one scenario; all gains are per-agent arrays."""

    def __init__(self, scenario: Scenario, mode: str | None = None) -> None:
        cars, boids = scenario.cars, scenario.boids
        self.mode = mode or scenario.mode
        if self.mode not in ("exact", "paper"):
            raise ValueError(f"unknown controller mode {self.mode!r}")
        self.b = np.array([scenario.width, scenario.height])
        self.target = cars.target
        self.half_length = cars.length / 2
        self.rv = cars.radius
        self.v_max, self.w_max = cars.v_max, cars.w_max
        self.tau, self.varphi, self.xi = cars.tau, cars.varphi, cars.xi
        # The options beyond the paper (options.py, docs/math.md), all off by default.
        self.options = options = LbcsOptions.of(scenario)
        # `cruise`: the scale c of the pseudo-Huber distance in V and G (None: the paper's d^2 / 2)
        self.cruise_scale = 2.0 * options.cruise * cars.v_max if options.cruise > 0 else None
        self.weight_floor, self.circulation = options.weight_floor, options.circulation
        # `speed_guard` g: the caps (1 - g) (v_max, w_max) and the rate 1/dt of the guard
        # (options.speed_guard_caps; None: off)
        self.guard_caps = speed_guard_caps(options.speed_guard, cars.v_max, cars.w_max)
        self.guard_rate = 1.0 / scenario.dt
        self.rb = boids.radius
        self.gamma, self.eta, self.beta = boids.gamma, boids.eta, boids.beta
        self.sigma_gain, self.alpha = boids.sigma, boids.alpha
        self.swarm_index = boids.swarm_index
        self.swarm_count = np.bincount(boids.swarm_index,
                                       minlength=len(boids.swarm_names)).astype(float)
        self.car_names = cars.names
        self.m, self.n = cars.count, boids.count
        self.car_rsum_sq = (self.rv[:, None] + self.rv[None, :]) ** 2
        self.boid_car_rsum_sq = (self.rb[:, None] + self.rv[None, :]) ** 2
        self.v_max_sq, self.w_max_sq = self.v_max ** 2, self.w_max ** 2
        # S_c with `avoid_range`, M_c with `car_range` (None: the paper's 1/S, 1/M)
        self.boid_car_cutoff = self.car_cutoff = None
        if options.avoid_range > 0:
            self.boid_car_cutoff = range_cutoff(self.rb[:, None] + self.rv[None, :],
                                                options.avoid_range)
        if options.car_range > 0:
            self.car_cutoff = range_cutoff(self.rv[:, None] + self.rv[None, :],
                                           options.car_range)
        # A zero gain switches its term off: such a term is not part of the domain.
        self.active_WV = np.all(self.tau > 0)
        self.active_U = np.all(self.xi > 0)
        self.M_mask = None if np.all(self.varphi > 0) else \
            (self.varphi[:, None] + self.varphi[None, :]) > 0
        self.active_WB = np.all(self.eta > 0)
        self.Q_pair_on = None if np.all(self.beta > 0) else self.beta > 0
        self.S_on = None if np.all(self.sigma_gain > 0) else self.sigma_gain > 0
        self.interaction_radius = scenario.interaction_radius
        self.interaction_width = scenario.interaction_width
        self.band_scale = band_scale(self.interaction_radius, self.interaction_width or 0.0) \
            if self.interaction_radius is not None else 0.0
        # controller.steering_limit: clip bounds the yaw rate by |v| times this curvature.
        self.steering_limit = scenario.steering_limit
        self.max_curvature = np.tan(cars.phi_max) / cars.wheelbase \
            if scenario.steering_limit == "clip" else None
        self._uniform_rb = bool(self.n) and bool(np.all(self.rb == self.rb[0]))
        rows = max(1, min(self.n, PAIR_BLOCK_ELEMENTS // max(self.n, 1)))
        self._blocks = [(start, min(self.n, start + rows),
                         (np.arange(min(self.n, start + rows) - start),
                          np.arange(start, min(self.n, start + rows))))
                        for start in range(0, self.n, rows)]  # row blocks and their diagonals
        self._boid_rsum_sq = (2 * self.rb[0]) ** 2 if self._uniform_rb else None
        # Work arrays for the pair blocks, allocated once: (rows, n) each.
        self._block_x = np.empty((rows, self.n))
        self._block_y = np.empty((rows, self.n))
        self._swarm_matrix = self._build_swarm_matrix()
        self.delta = auto_delta(cars.delta, cars.start, cars.target, cars.v_max,
                                options.delta_auto)
        if options.cruise > 0:  # critical damping 2 sqrt(1 + K_k) at the target, at rest
            at_rest = np.zeros((self.m, 5))
            at_rest[:, :3] = self.target
            with np.errstate(divide="ignore", invalid="ignore"):
                self.delta = cruise_damping(self.delta, self.car_terms(at_rest).K)

    # -- public ---------------------------------------------------------------------------------

    def evaluate(self, car_state: np.ndarray, boid_pos: np.ndarray) -> Evaluation:
        """L, gradient, controls and dL/dt at one state (docs/math.md, every section)."""
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            car = self.car_terms(car_state)
            boid = self.boid_terms(car_state, boid_pos)
            f, g = self._car_gradient(car, boid)
            boid_grad = self._boid_gradient(boid)
            if self.mode == "exact":
                law_f, law_boid = f, boid_grad
            else:
                law_f, law_boid = self._paper_car_gradient(car), self._paper_boid_gradient(boid)
            sigma = self._car_laws(car_state, law_f, g)
            boid_vel = -self.alpha * law_boid
            dLdt = self._chain_rule_dLdt(car_state, f, g, boid_grad, sigma, boid_vel)
            L = self._lyapunov(car, boid)
        return Evaluation(L=L, dLdt=dLdt, sigma=sigma, boid_vel=boid_vel, f=f, g=g,
                          boid_grad=boid_grad, in_domain=car.ok and boid.ok,
                          S_raw=boid.S_raw, M_raw=car.M_raw, min_Q_raw=boid.min_Q_raw)

    def retargeted(self, target: np.ndarray) -> Controller:
        """This controller with the cars' targets (m, 3) replaced: the L of the `escape`
        sub-goals (its own work arrays; gains, options and delta unchanged)."""
        twin = copy.copy(self)
        twin.target = np.asarray(target, dtype=float)
        twin._block_x, twin._block_y = np.empty_like(self._block_x), np.empty_like(self._block_y)
        return twin

    def lyapunov(self, car_state: np.ndarray, boid_pos: np.ndarray) -> float:
        """L alone (docs/math.md, "The Lyapunov function"); NaN outside the domain."""
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            car = self.car_terms(car_state)
            boid = self.boid_terms(car_state, boid_pos)
            return self._lyapunov(car, boid) if car.ok and boid.ok else float("nan")

    def boid_velocity(self, car_state: np.ndarray,
                      boid_pos: np.ndarray) -> tuple[np.ndarray, bool]:
        """Boid velocity law vb = -alpha Lx with the cars held at `car_state` (eq. 3), and
        whether the boids' own barriers (WB, Q, S) hold there; the cars' terms are ignored."""
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            boid = self.boid_terms(car_state, boid_pos)
            grad = self._boid_gradient(boid) if self.mode == "exact" else \
                self._paper_boid_gradient(boid)
        return -self.alpha * grad, boid.ok

    def car_motion(self, car_state: np.ndarray, sigma: np.ndarray) -> np.ndarray:
        """(m, 5) the cars' state derivative under sigma: eq. (1) (`car_derivative`), or the
        steering-limited motion with `steering_limit: clip`."""
        if self.max_curvature is None:
            return car_derivative(car_state, sigma, self.half_length)
        return steering_limited_car_derivative(car_state, sigma, self.half_length,
                                               self.max_curvature)

    def project_steering(self, car_state: np.ndarray) -> np.ndarray:
        """`car_state` with w clipped to |w| <= kappa_max |v| (`steering_limit: clip`, after
        each integration step, so round-off cannot carry w past the limit); unchanged (the
        same array) without the limit."""
        if self.max_curvature is None:
            return car_state
        return project_steering(car_state, self.max_curvature)

    def dLdt_under(self, car_state: np.ndarray, ev: Evaluation, sigma: np.ndarray) -> float:
        """dL/dt at the state of `ev` when the cars follow `sigma` (m, 2), not the law's
        own: another controller, a sigma given from outside, a noisy view. The same chain
        rule as `Evaluation.dLdt`, the boids under their law."""
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            return self._chain_rule_dLdt(car_state, ev.f, ev.g, ev.boid_grad, sigma,
                                         ev.boid_vel)

    def closed_form_dLdt(self, car_state: np.ndarray, boid_grad: np.ndarray) -> float:
        """dL/dt = -sum(delta v^2 + delta w^2) - sum(alpha Lx^2 + alpha Ly^2); exact mode only."""
        return float(-np.sum(self.delta * car_state[:, 3:5] ** 2)
                     - np.sum(self.alpha * boid_grad ** 2))

    def omitted_boid_term(self, car_state: np.ndarray, boid_pos: np.ndarray) -> np.ndarray:
        """(m, 2): sum_i R_i sigma_ik / S_ik^2 (b_i - p_k), the boid term of f_k1, f_k2 that
        the paper's car law leaves out (its cars ignore boids)."""
        boid = self.boid_terms(car_state, boid_pos)
        return np.einsum("ik,ikc->kc", boid.car_coef, boid.dbc)

    def domain_violation(self, car_state: np.ndarray, boid_pos: np.ndarray,
                         boids_only: bool = False) -> str | None:
        """Name the first broken term of the domain of L (`car A speed bound`, `boids 3-7
        overlap`), or None inside. Non-finite values count as broken. `boids_only` ignores the
        cars' own terms (WV, U, M), as docs/model.md asks of the boid integrator."""
        names = self.car_names
        if not np.all(np.isfinite(car_state)):
            return f"car {names[int(np.argwhere(~np.isfinite(car_state))[0][0])]} state is " \
                   "not finite"
        if not np.all(np.isfinite(boid_pos)):
            return f"boid {int(np.argwhere(~np.isfinite(boid_pos))[0][0])} position is not finite"
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            car = self.car_terms(car_state)
            boid = self.boid_terms(car_state, boid_pos)
        walls = ("left", "bottom", "right", "top")
        if not boids_only:
            if (bad := _first_not_positive(car.WV)) is not None:
                return f"car {names[bad[0]]} {walls[bad[1]]} wall"
            if (bad := _first_not_positive(car.U)) is not None:
                return f"car {names[bad[0]]} {('speed', 'yaw-rate')[bad[1]]} bound"
            if (bad := _first_not_positive(car.M)) is not None:
                return f"cars {names[bad[0]]}-{names[bad[1]]} overlap"
        if (bad := _first_not_positive(boid.WB)) is not None:
            return f"boid {bad[0]} {walls[bad[1]]} wall"
        if not boid.min_Q > 0 and (bad := self._first_bad_boid_pair(boid_pos)) is not None:
            return f"boids {bad[0]}-{bad[1]} overlap"
        if (bad := _first_not_positive(boid.S)) is not None:
            return f"boid {bad[0]} - car {names[bad[1]]} overlap"
        return None

    def boid_barriers_hold(self, car_state: np.ndarray, boid_pos: np.ndarray) -> bool:
        """Whether WB, Q and S (the boids' own barriers) are all > 0; NaN counts as broken.
        Only the signs are computed (no reciprocals, no gradient): the cheap check after a
        boid step."""
        if self.n == 0:
            return True
        rb = self.rb[:, None]
        WB = np.concatenate([boid_pos - rb, self.b - boid_pos - rb], axis=1)
        if not self.active_WB:
            WB = np.where(self.eta > 0, WB, np.inf)
        if not WB.min() > 0:
            return False
        if self.m:
            dbc = boid_pos[:, None, :] - car_state[None, :, :2]
            S = dbc[..., 0] ** 2 + dbc[..., 1] ** 2 - self.boid_car_rsum_sq
            if self.S_on is not None:
                S = np.where(self.S_on[:, None], S, np.inf)
            if not S.min() > 0:
                return False
        return self._first_bad_boid_pair(boid_pos) is None

    # -- potentials -----------------------------------------------------------------------------

    def car_terms(self, car_state: np.ndarray) -> CarTerms:
        """WV, U, M, G, V, K (docs/math.md, "The Lyapunov function")."""
        p, th = car_state[:, :2], car_state[:, 2]
        v, w = car_state[:, 3], car_state[:, 4]
        rv = self.rv[:, None]
        WV = np.concatenate([p - rv, self.b - p - rv], axis=1)
        U = 0.5 * np.stack([self.v_max_sq - v * v, self.w_max_sq - w * w], axis=1)
        dp = p[:, None, :] - p[None, :, :]
        M = 0.5 * (dp[..., 0] ** 2 + dp[..., 1] ** 2 - self.car_rsum_sq)
        np.fill_diagonal(M, np.inf)
        M_raw = M
        if self.M_mask is not None:
            M = np.where(self.M_mask, M, np.inf)
        WV_on = WV if self.active_WV else np.where(self.tau > 0, WV, np.inf)
        U_on = U if self.active_U else np.where(self.xi > 0, U, np.inf)
        ok = bool(WV_on.min() > 0 and U_on.min() > 0 and M.min() > 0)
        dpt = p - self.target[:, :2]
        dth = th - self.target[:, 2]
        dist_sq = dpt[:, 0] ** 2 + dpt[:, 1] ** 2
        G = 0.5 * (dist_sq + dth * dth)
        attraction = None
        if self.cruise_scale is None:
            V = 0.5 * (dist_sq + v * v + w * w)
        else:  # c^2 (sqrt(1 + d^2 / c^2) - 1) + (v^2 + w^2) / 2, gradient factor 1 / sqrt(...)
            c_sq = self.cruise_scale ** 2
            root = np.sqrt(1.0 + dist_sq / c_sq)
            V = c_sq * (root - 1.0) + 0.5 * (v * v + w * w)
            G = c_sq * (root - 1.0) + 0.5 * dth * dth  # the same saturated distance in G
            attraction = 1.0 / root
        M_slope = None
        if self.car_cutoff is None:
            inv_M = 1.0 / M
        else:
            inv_M, M_slope = ranged_reciprocal(M, self.car_cutoff)
        K = ((self.tau / WV_on).sum(axis=1) + self.varphi * inv_M.sum(axis=1)
             + (self.xi / U_on).sum(axis=1))
        return CarTerms(WV=WV_on, U=U_on, dp=dp, M=M, M_raw=M_raw, dpt=dpt, dth=dth, G=G, V=V,
                        K=K, ok=ok, M_slope=M_slope, attraction=attraction)

    def boid_terms(self, car_state: np.ndarray, boid_pos: np.ndarray) -> BoidTerms:
        """WB, Q, S, R, H and the boid-boid pair sums, with the cars at `car_state`."""
        n, m = self.n, self.m
        if n == 0:
            empty = np.zeros((0, 2))
            return BoidTerms(WB=np.zeros((0, 4)), S=np.zeros((0, m)), dbc=np.zeros((0, m, 2)),
                             e=empty, R=np.zeros(0), H=np.zeros(0), inv_Q_sum=np.zeros(0),
                             pair_grad=empty, paper_pair_grad=empty, car_coef=np.zeros((0, m)),
                             min_Q=np.inf, min_Q_raw=np.inf, S_raw=np.zeros((0, m)), ok=True,
                             W=np.zeros(0))
        rb = self.rb[:, None]
        WB = np.concatenate([boid_pos - rb, self.b - boid_pos - rb], axis=1)
        if not self.active_WB:
            WB = np.where(self.eta > 0, WB, np.inf)
        p = car_state[:, :2]
        dbc = boid_pos[:, None, :] - p[None, :, :]
        S = S_raw = 0.5 * (dbc[..., 0] ** 2 + dbc[..., 1] ** 2 - self.boid_car_rsum_sq)
        if self.S_on is not None:
            S = np.where(self.S_on[:, None], S, np.inf)
        e = boid_pos - self._swarm_mean(boid_pos)[self.swarm_index]
        R = 0.5 * (e[:, 0] ** 2 + e[:, 1] ** 2)
        W = R + self.weight_floor if self.weight_floor else R  # the avoidance weight
        inv_Q_sum, pair_grad, paper_pair_grad, min_Q, min_Q_raw = self._boid_pairs(boid_pos, W)
        if self.boid_car_cutoff is None:
            inv_S = 1.0 / S
            car_coef = (W * self.sigma_gain)[:, None] * inv_S * inv_S
        else:
            inv_S, slope_S = ranged_reciprocal(S, self.boid_car_cutoff)
            car_coef = (W * self.sigma_gain)[:, None] * slope_S
        H = ((self.eta / WB).sum(axis=1) + self.beta * inv_Q_sum
             + self.sigma_gain * inv_S.sum(axis=1))
        ok = bool(WB.min() > 0 and min_Q > 0 and (S.min() > 0 if m else True))
        return BoidTerms(WB=WB, S=S, dbc=dbc, e=e, R=R, H=H, inv_Q_sum=inv_Q_sum,
                         pair_grad=pair_grad, paper_pair_grad=paper_pair_grad,
                         car_coef=car_coef, min_Q=min_Q, min_Q_raw=min_Q_raw, S_raw=S_raw,
                         ok=ok, W=W)

    def _boid_pairs(self, boid_pos: np.ndarray,
                    R: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, float]:
        """One pass over the boid-boid pairs Q_ij (docs/math.md), in row blocks.

        Returns sum_j 1/Q_ij, the exact pair gradient sum_j (R_i beta_i + R_j beta_j)/Q_ij^2
        (b_i - b_j), the paper's sum_j 2 R_i beta_i/Q_ij^2 (b_i - b_j), min Q over the active
        pairs and min Q over all pairs."""
        if self.interaction_radius is not None:
            return self._near_boid_pairs(boid_pos, R)
        n = self.n
        b = boid_pos - boid_pos.sum(axis=0) / n  # differences unchanged, products well scaled
        Rb = R * self.beta
        columns = np.empty((n, 6))
        columns[:, 0] = 1.0
        columns[:, 1:3] = b
        columns[:, 3] = Rb
        np.multiply(Rb[:, None], b, out=columns[:, 4:6])
        inv_sum = np.empty(n)
        products = np.empty((n, 6))
        min_Q = min_Q_raw = np.inf
        for start, stop, Q, raw_min in self._Q_blocks(b):
            min_Q = min(min_Q, float(Q.min()))
            min_Q_raw = min(min_Q_raw, min_Q if raw_min is None else raw_min)
            inv = np.reciprocal(Q, out=Q)
            inv_sum[start:stop] = inv.sum(axis=1)
            inv *= inv
            products[start:stop] = inv @ columns
        # sum_j c_ij (b_i - b_j) = b_i (c 1)_i - (c b)_i, c = 1/Q^2
        plain = b * products[:, 0:1] - products[:, 1:3]  # sum_j c_ij (b_i - b_j)
        weighted = b * products[:, 3:4] - products[:, 4:6]  # sum_j c_ij Rb_j (b_i - b_j)
        pair_grad = Rb[:, None] * plain + weighted
        paper_pair_grad = 2.0 * Rb[:, None] * plain
        return inv_sum, pair_grad, paper_pair_grad, min_Q, min_Q_raw

    def _near_boid_pairs(self, boid_pos: np.ndarray,
                         R: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, float]:
        """`_boid_pairs` with the `interaction_radius` cut-off r_c (docs/math.md, "The
        cut-off"): only pairs closer than the radius, found with a KD-tree. This
        changes the model: each pair term beta/Q_ij becomes phi_ij = beta (1/Q_ij - 1/Q_c,ij)
        S(t_ij), Q_c,ij = (r_c^2 - (rb_i + rb_j)^2)/2, S the smoothstep of `cutoff.py` over
        [r_c - w, r_c], so L is twice continuously differentiable (w = 0: S = 1 inside r_c,
        the shifted truncation, whose gradient jumps at r_c). Every sum over 1/Q_ij^2 becomes
        one over c_ij = -dphi/dQ_ij / beta = S/Q_ij^2 + 2 S'(t_ij) (1/Q_ij - 1/Q_c,ij) /
        (r_c^2 - (r_c - w)^2); the laws are the exact gradient of this L."""
        n = self.n
        if not np.all(np.isfinite(boid_pos)):
            nan = np.full((n, 2), np.nan)
            return np.full(n, np.nan), nan, nan, np.nan, np.nan
        i, j, Q, raw_min = self._near_pairs(boid_pos)
        diff = boid_pos[i] - boid_pos[j]  # b_i - b_j
        inv = 1.0 / Q
        radius_sq = self.interaction_radius ** 2
        shifted = inv - 2.0 / (radius_sq - (self.rb[i] + self.rb[j]) ** 2)
        coef = inv * inv  # c_ij
        if self.band_scale > 0:
            t = np.minimum(1.0, (radius_sq - (diff[:, 0] ** 2 + diff[:, 1] ** 2))
                           * self.band_scale)
            switch, slope = smoothstep(t)
            coef = switch * coef + (2.0 * self.band_scale) * slope * shifted
            shifted = switch * shifted
        inv_sum = np.bincount(i, shifted, n) + np.bincount(j, shifted, n)
        Rb = R * self.beta
        exact = ((Rb[i] + Rb[j]) * coef)[:, None] * diff
        paper_i = (2.0 * Rb[i] * coef)[:, None] * diff
        paper_j = (2.0 * Rb[j] * coef)[:, None] * diff
        pair_grad = np.empty((n, 2))
        paper_pair_grad = np.empty((n, 2))
        for c in range(2):
            pair_grad[:, c] = np.bincount(i, exact[:, c], n) - np.bincount(j, exact[:, c], n)
            paper_pair_grad[:, c] = (np.bincount(i, paper_i[:, c], n)
                                     - np.bincount(j, paper_j[:, c], n))
        min_Q = float(Q.min()) if len(Q) else np.inf
        return inv_sum, pair_grad, paper_pair_grad, min_Q, raw_min

    def _near_pairs(self, boid_pos: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
        """(i, j, Q_ij) for the active pairs i < j closer than `interaction_radius`, and the
        min Q over all close pairs, switched-off ones included."""
        pairs = cKDTree(boid_pos).query_pairs(self.interaction_radius, output_type="ndarray")
        i, j = pairs[:, 0], pairs[:, 1]
        diff = boid_pos[i] - boid_pos[j]
        Q = 0.5 * (diff[:, 0] ** 2 + diff[:, 1] ** 2 - (self.rb[i] + self.rb[j]) ** 2)
        raw_min = float(Q.min()) if len(Q) else np.inf
        if self.Q_pair_on is not None:
            keep = self.Q_pair_on[i] | self.Q_pair_on[j]
            i, j, Q = i[keep], j[keep], Q[keep]
        return i, j, Q, raw_min

    def _first_bad_boid_pair(self, boid_pos: np.ndarray) -> tuple[int, int] | None:
        """The first (i, j), i < j, with Q_ij <= 0 among active pairs, or None."""
        if self.interaction_radius is not None:
            if not np.all(np.isfinite(boid_pos)):
                return 0, 1
            i, j, Q, _ = self._near_pairs(boid_pos)
            bad = np.flatnonzero(~(Q > 0))
            if not len(bad):
                return None
            return min(zip(i[bad].tolist(), j[bad].tolist(), strict=True))
        for start, _, Q, _ in self._Q_blocks(boid_pos):
            if Q.min() > 0:
                continue
            bad = np.argwhere(~(Q > 0))  # row-major: the first with i < j is the answer
            bad = bad[bad[:, 0] + start < bad[:, 1]]
            if len(bad):
                return int(bad[0, 0]) + start, int(bad[0, 1])
        return None

    def _Q_blocks(self, boid_pos: np.ndarray):
        """Yield (start, stop, Q[start:stop], raw min) over row blocks; Q_ii and switched-off
        pairs are +inf (docs/math.md, Q_ij = (|b_i - b_j|^2 - (rb_i + rb_j)^2) / 2); the raw
        min includes the switched-off pairs (None when there are none). Q is a view of a
        work array that the next block (or call) overwrites: use it before advancing."""
        x, y = boid_pos[:, 0], boid_pos[:, 1]
        for start, stop, diagonal in self._blocks:
            Q = np.subtract(x[start:stop, None], x[None, :], out=self._block_x[:stop - start])
            dy = np.subtract(y[start:stop, None], y[None, :], out=self._block_y[:stop - start])
            Q *= Q
            dy *= dy
            Q += dy
            if self._boid_rsum_sq is not None:
                Q -= self._boid_rsum_sq
            else:
                Q -= (self.rb[start:stop, None] + self.rb[None, :]) ** 2
            Q *= 0.5
            Q[diagonal] = np.inf
            raw_min = None
            if self.Q_pair_on is not None:
                raw_min = float(Q.min())
                Q[~(self.Q_pair_on[start:stop, None] | self.Q_pair_on[None, :])] = np.inf
            yield start, stop, Q, raw_min

    def _lyapunov(self, car: CarTerms, boid: BoidTerms) -> float:
        """L = sum_i R_i (gamma_i + H_i) + sum_k (V_k + G_k K_k); with `weight_floor` r0,
        L = sum_i (R_i gamma_i + (R_i + r0) H_i) + sum_k (V_k + G_k K_k)."""
        if self.weight_floor:
            return float(np.dot(boid.R, self.gamma) + np.dot(boid.W, boid.H)
                         + np.sum(car.V + car.G * car.K))
        return float(np.dot(boid.R, self.gamma + boid.H) + np.sum(car.V + car.G * car.K))

    def _build_swarm_matrix(self) -> np.ndarray | None:
        """(swarms, n) averaging matrix, so a per-swarm mean is one product (None if n = 0)."""
        if self.n == 0:
            return None
        matrix = np.zeros((len(self.swarm_count), self.n))
        matrix[self.swarm_index, np.arange(self.n)] = 1.0 / self.swarm_count[self.swarm_index]
        return matrix

    def _swarm_mean(self, per_boid: np.ndarray) -> np.ndarray:
        """(swarms, 2): the mean of a per-boid (n, 2) quantity over each swarm."""
        return self._swarm_matrix @ per_boid

    # -- gradients ------------------------------------------------------------------------------

    @staticmethod
    def _wall_gradient(gains: np.ndarray, walls: np.ndarray) -> np.ndarray:
        """(., 2): tau3/WV3^2 - tau1/WV1^2 in x, tau4/WV4^2 - tau2/WV2^2 in y."""
        ratio = gains / (walls * walls)
        return ratio[:, 2:4] - ratio[:, 0:2]

    @staticmethod
    def _attraction(car: CarTerms) -> np.ndarray:
        """(m, 2) d(V_k + G_k K_k)/dp_k without the walls' and pairs' K gradients:
        (p_k - target_k)(1 + K_k), or (p_k - target_k)(1 + K_k) / sqrt(1 + d^2 / c^2) with
        `cruise` (whose V and G share the saturated distance)."""
        if car.attraction is None:
            return car.dpt * (1.0 + car.K[:, None])
        return car.dpt * (car.attraction * (1.0 + car.K))[:, None]

    def _car_gradient(self, car: CarTerms, boid: BoidTerms) -> tuple[np.ndarray, np.ndarray]:
        """Exact f_k1, f_k2, f_k3 and g_k1, g_k2 (docs/math.md, "The exact gradient", car k)."""
        G = car.G[:, None]
        f_xy = self._attraction(car) + G * self._wall_gradient(self.tau, car.WV)
        if self.m > 1:
            Gphi = car.G * self.varphi
            if car.M_slope is None:
                coef = (Gphi[:, None] + Gphi[None, :]) / (car.M * car.M)
            else:
                coef = (Gphi[:, None] + Gphi[None, :]) * car.M_slope
            f_xy -= np.einsum("kl,klc->kc", coef, car.dp)
        if self.n:
            f_xy += np.einsum("ik,ikc->kc", boid.car_coef, boid.dbc)
        f = np.empty((self.m, 3))
        f[:, 0:2] = f_xy
        np.multiply(car.dth, car.K, out=f[:, 2])
        g = 1.0 + G * self.xi / (car.U * car.U)
        return f, g

    def _boid_gradient(self, boid: BoidTerms) -> np.ndarray:
        """Exact Lx_i, Ly_i, with the centroid coupling (docs/math.md, exact gradient, boid i)."""
        if self.n == 0:
            return np.zeros((0, 2))
        A_e = (self.gamma + boid.H)[:, None] * boid.e
        grad = A_e - self._swarm_mean(A_e)[self.swarm_index]
        grad += boid.W[:, None] * self._wall_gradient(self.eta, boid.WB)
        grad -= boid.pair_grad
        if self.m:
            grad -= np.einsum("ik,ikc->ic", boid.car_coef, boid.dbc)
        return grad

    def _paper_car_gradient(self, car: CarTerms) -> np.ndarray:
        """f_k1, f_k2 as printed (typo W_kl -> M_kl fixed): no boid terms, no f_k3."""
        G = car.G[:, None]
        f_xy = self._attraction(car) + G * self._wall_gradient(self.tau, car.WV)
        if self.m > 1:
            coef = (car.G[:, None] + car.G[None, :]) * self.varphi[:, None]
            coef = coef / (car.M * car.M) if car.M_slope is None else coef * car.M_slope
            f_xy -= np.einsum("kl,klc->kc", coef, car.dp)
        f = np.zeros((self.m, 3))
        f[:, 0:2] = f_xy
        return f

    def _paper_boid_gradient(self, boid: BoidTerms) -> np.ndarray:
        """Lx_i, Ly_i as printed: first factor gamma + sum beta/Q, factor 2 R beta/Q^2, no
        centroid coupling (the centroid is the boid's own swarm's)."""
        if self.n == 0:
            return np.zeros((0, 2))
        first = self.gamma + self.beta * boid.inv_Q_sum
        grad = first[:, None] * boid.e + boid.W[:, None] * self._wall_gradient(self.eta, boid.WB)
        grad -= boid.paper_pair_grad
        if self.m:
            grad -= np.einsum("ik,ikc->ic", boid.car_coef, boid.dbc)
        return grad

    # -- laws -----------------------------------------------------------------------------------

    def _car_laws(self, car_state: np.ndarray, f: np.ndarray, g: np.ndarray) -> np.ndarray:
        """sigma1 = -(delta1 v + f1 cos + f2 sin)/g1,
        sigma2 = -(delta2 w + (L/2)(f2 cos - f1 sin) + f3)/g2; with `circulation` c, plus
        c (-w / g1, v / g2), along which v g1 sigma1 + w g2 sigma2 (so dL/dt) is unchanged;
        with `speed_guard`, limited on the side of the motion (options.guard_sigma)."""
        th, v, w = car_state[:, 2], car_state[:, 3], car_state[:, 4]
        cos, sin = np.cos(th), np.sin(th)
        sigma = np.empty((self.m, 2))
        sigma[:, 0] = -(self.delta[:, 0] * v + f[:, 0] * cos + f[:, 1] * sin) / g[:, 0]
        sigma[:, 1] = -(self.delta[:, 1] * w + self.half_length * (f[:, 1] * cos - f[:, 0] * sin)
                        + f[:, 2]) / g[:, 1]
        if self.circulation:
            sigma[:, 0] -= self.circulation * w / g[:, 0]
            sigma[:, 1] += self.circulation * v / g[:, 1]
        if self.guard_caps is not None:
            return guard_sigma(sigma, car_state[:, 3:5], self.guard_caps, self.guard_rate)
        return sigma

    def _chain_rule_dLdt(self, car_state: np.ndarray, f: np.ndarray, g: np.ndarray,
                         boid_grad: np.ndarray, sigma: np.ndarray, boid_vel: np.ndarray) -> float:
        """dL/dt = grad L . x' with x' from eq. (1) under `sigma` (or the steering-limited
        motion, `car_motion`) and eq. (3) under `boid_vel`."""
        xdot = self.car_motion(car_state, sigma)
        v, w = car_state[:, 3], car_state[:, 4]
        return float(np.sum(f * xdot[:, 0:3])
                     + np.sum(v * g[:, 0] * xdot[:, 3] + w * g[:, 1] * xdot[:, 4])
                     + np.sum(boid_grad * boid_vel))


def _first_not_positive(values: np.ndarray) -> tuple[int, ...] | None:
    """Index of the first entry that is not > 0 (NaN included), or None."""
    bad = np.argwhere(~(values > 0))
    return tuple(int(v) for v in bad[0]) if len(bad) else None


def car_derivative(car_state: np.ndarray, sigma: np.ndarray, half_length: np.ndarray) -> np.ndarray:
    """Eq. (1): x' = v cos th - (L/2) w sin th, y' = v sin th + (L/2) w cos th, th' = w,
    v' = sigma1, w' = sigma2. Shapes (m, 5) in and out."""
    return car_rates(car_state, car_state[:, 4], sigma[:, 0], sigma[:, 1], half_length)


def steering_limited_car_derivative(car_state: np.ndarray, sigma: np.ndarray,
                                    half_length: np.ndarray,
                                    max_curvature: np.ndarray) -> np.ndarray:
    """Eq. (1) with the yaw rate limited to |w| <= b = kappa_max |v| (docs/math.md, "The
    steering limit"), kappa_max = tan(phi_max) / P: the kinematics use w_eff = clip(w, -b, b);
    v' = sigma1; w' = sigma2 inside the limit, and on it (w >= b, or w <= -b) w' follows the
    limit whenever sigma2 would leave it: w' = min(sigma2, kappa_max d|v|/dt) at the upper,
    max(sigma2, -kappa_max d|v|/dt) at the lower limit, d|v|/dt = sign(v) sigma1 (|sigma1|
    at v = 0, where both limits hold and w' = clip(sigma2, +-kappa_max |sigma1|)).
    Shapes (m, 5) in and out."""
    v, w = car_state[:, 3], car_state[:, 4]
    bound = max_curvature * np.abs(v)
    w_eff = np.clip(w, -bound, bound)
    speed_rate = np.where(v > 0, sigma[:, 0], np.where(v < 0, -sigma[:, 0], np.abs(sigma[:, 0])))
    limit_rate = max_curvature * speed_rate
    w_dot = np.where(w >= bound, np.minimum(sigma[:, 1], limit_rate), sigma[:, 1])
    w_dot = np.where(w <= -bound, np.maximum(w_dot, -limit_rate), w_dot)
    return car_rates(car_state, w_eff, sigma[:, 0], w_dot, half_length)


def car_rates(car_state: np.ndarray, w: np.ndarray, v_dot: np.ndarray, w_dot: np.ndarray,
               half_length: np.ndarray) -> np.ndarray:
    """Eq. (1) with the yaw rate `w` that moves the car and the accelerations (v', w'):
    x' = v cos th - (L/2) w sin th, y' = v sin th + (L/2) w cos th, th' = w. Shapes (m, 5)
    in and out, (m,) for w, v', w'."""
    th, v = car_state[:, 2], car_state[:, 3]
    cos, sin = np.cos(th), np.sin(th)
    lever = half_length * w
    xdot = np.empty_like(car_state)
    xdot[:, 0] = v * cos - lever * sin
    xdot[:, 1] = v * sin + lever * cos
    xdot[:, 2] = w
    xdot[:, 3] = v_dot
    xdot[:, 4] = w_dot
    return xdot


def project_steering(car_state: np.ndarray, max_curvature: np.ndarray) -> np.ndarray:
    """A copy of `car_state` (m, 5) with w clipped to |w| <= kappa_max |v|."""
    bound = max_curvature * np.abs(car_state[:, 3])
    projected = car_state.copy()
    projected[:, 4] = np.clip(car_state[:, 4], -bound, bound)
    return projected


def held_steering_command(car_state: np.ndarray, sigma: np.ndarray,
                          max_curvature: np.ndarray, period: float) -> np.ndarray:
    """A copy of `sigma` (m, 2) whose sigma2 keeps a period of length T = `period` held within
    the steering limit (docs/math.md, "The steering limit under a held sigma"). Under the held
    sigma v and w are linear in time. With v1 = v + T sigma1 and b1 = kappa_max |v1|, sigma2
    is clipped to [(-b1 - w) / T, (b1 - w) / T], so that w + T sigma2 is within [-b1, b1]:
    where v keeps its sign, kappa_max |v| is linear too, and |w| <= kappa_max |v| at both ends
    holds throughout. Where v changes sign inside the period (v v1 < 0), sigma2 is
    w sigma1 / v before the clip: w then reaches 0 at the instant v does and w / v stays as it
    was at the start, within the limit throughout if it was at the start."""
    v, w = car_state[:, 3], car_state[:, 4]
    v1 = v + period * sigma[:, 0]
    bound = max_curvature * np.abs(v1)
    asked = np.divide(w * sigma[:, 0], v, out=sigma[:, 1].copy(), where=v * v1 < 0)
    held = sigma.copy()
    held[:, 1] = np.clip(asked, (-bound - w) / period, (bound - w) / period)
    return held
