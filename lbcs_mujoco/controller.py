"""The LbCS controller: L, its gradient, the car accelerations and the boid velocities.

    controller = Controller.from_scenario(scenario)          # mode "exact" or "paper"
    ev = controller.evaluate(car_state, boid_pos)            # car_state (m, 5), boid_pos (n, 2)
    ev.sigma      # (m, 2) sigma1, sigma2 for the cars
    ev.boid_vel   # (n, 2) vb, wb for the boids
    ev.L, ev.dLdt

Implements `design/lbcs-math.md` term by term, with its names (`WV`, `U`, `M`, `Q`, `S`, `K`,
`H`, `f`, `g`, `Lx`). Pure numpy, vectorized over all pairs; it never imports mujoco, so one
controller drives both backends. `dLdt` is always the true derivative of L along the ideal
dynamics of eq. (1)+(3) under the laws of the chosen mode: in `exact` mode it equals the
closed form `-sum(delta v^2) - sum(alpha Lx^2)`; in `paper` mode it is the exact gradient
dotted with the state derivative that the printed laws produce, so it can be positive.

Outside the domain of L (a WV, WB, U, M, Q or S <= 0) `ev.in_domain` is False and the values
are not meaningful; `domain_violation` names the broken term. Nothing here raises on that.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .scenario import Scenario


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


@dataclass(frozen=True)
class _PairTerms:
    """Everything L and its gradient share: potentials and the pair geometry (lbcs-math.md)."""

    WV: np.ndarray  # (m, 4)
    U: np.ndarray  # (m, 2)
    dp: np.ndarray  # (m, m, 2) p_k - p_l
    M: np.ndarray  # (m, m), inf on the diagonal
    WB: np.ndarray  # (n, 4)
    db: np.ndarray  # (n, n, 2) b_i - b_j
    Q: np.ndarray  # (n, n), inf on the diagonal
    dbc: np.ndarray  # (n, m, 2) b_i - p_k
    S: np.ndarray  # (n, m)
    dpt: np.ndarray  # (m, 2) p_k - target_k
    dth: np.ndarray  # (m,) theta_k - p_k3
    G: np.ndarray  # (m,)
    V: np.ndarray  # (m,)
    K: np.ndarray  # (m,)
    e: np.ndarray  # (n, 2) b_i - c_S
    R: np.ndarray  # (n,)
    H: np.ndarray  # (n,)
    in_domain: bool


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
        self.tau, self.varphi, self.xi, self.delta = cars.tau, cars.varphi, cars.xi, cars.delta
        self.rb = boids.radius
        self.gamma, self.eta, self.beta = boids.gamma, boids.eta, boids.beta
        self.sigma_gain, self.alpha = boids.sigma, boids.alpha
        self.swarm_index = boids.swarm_index
        self.swarm_count = np.bincount(boids.swarm_index,
                                       minlength=len(boids.swarm_names)).astype(float)
        self.car_rsum = self.rv[:, None] + self.rv[None, :]
        self.boid_rsum = self.rb[:, None] + self.rb[None, :]
        self.boid_car_rsum = self.rb[:, None] + self.rv[None, :]
        self.car_names = cars.names
        self.m, self.n = cars.count, boids.count
        # A zero gain switches its term off (issue 2): such a term is not part of the domain.
        self.active_WV = self.tau > 0
        self.active_U = self.xi > 0
        self.active_M = (self.varphi[:, None] + self.varphi[None, :]) > 0
        self.active_WB = self.eta > 0
        self.active_Q = (self.beta[:, None] + self.beta[None, :]) > 0
        self.active_S = np.broadcast_to((self.sigma_gain > 0)[:, None], (self.n, self.m))
        self._masks = {name: (mask if not np.all(mask) else None) for name, mask in (
            ("WV", self.active_WV), ("U", self.active_U), ("M", self.active_M),
            ("WB", self.active_WB), ("Q", self.active_Q), ("S", self.active_S))}

    @classmethod
    def from_scenario(cls, scenario: Scenario, mode: str | None = None) -> Controller:
        return cls(scenario, mode)

    # -- public ---------------------------------------------------------------------------------

    def evaluate(self, car_state: np.ndarray, boid_pos: np.ndarray) -> Evaluation:
        """L, gradient, controls and dL/dt at one state (lbcs-math.md, all sections)."""
        terms = self._terms(car_state, boid_pos)
        f, g = self._car_gradient(terms)
        boid_grad = self._boid_gradient(terms)
        if self.mode == "exact":
            law_f, law_g, law_boid = f, g, boid_grad
        else:
            law_f, law_g = self._paper_car_gradient(terms), g
            law_boid = self._paper_boid_gradient(terms)
        sigma = self._car_laws(car_state, law_f, law_g)
        boid_vel = -self.alpha * law_boid
        dLdt = self._chain_rule_dLdt(car_state, f, g, boid_grad, sigma, boid_vel)
        return Evaluation(L=self._lyapunov(terms), dLdt=dLdt, sigma=sigma, boid_vel=boid_vel,
                          f=f, g=g, boid_grad=boid_grad, in_domain=terms.in_domain)

    def lyapunov(self, car_state: np.ndarray, boid_pos: np.ndarray) -> float:
        """L alone (lbcs-math.md, "Potentials"); NaN outside the domain."""
        terms = self._terms(car_state, boid_pos)
        return self._lyapunov(terms) if terms.in_domain else float("nan")

    def boid_velocity(self, car_state: np.ndarray,
                      boid_pos: np.ndarray) -> tuple[np.ndarray, bool]:
        """Boid velocity law vb = -alpha Lx with the cars held at `car_state` (eq. 3), and
        whether the boids' own barriers (WB, Q, S) hold there; the cars' terms are ignored."""
        terms = self._terms(car_state, boid_pos)
        grad = self._boid_gradient(terms) if self.mode == "exact" else \
            self._paper_boid_gradient(terms)
        ok = bool(np.all(terms.WB > 0) and np.all(terms.Q > 0) and np.all(terms.S > 0))
        return -self.alpha * grad, ok

    def boid_barriers_hold(self, car_state: np.ndarray, boid_pos: np.ndarray) -> bool:
        """Whether WB, Q and S (the boids' own barriers) are all > 0; NaN counts as broken."""
        return self.boid_velocity(car_state, boid_pos)[1]

    def closed_form_dLdt(self, car_state: np.ndarray, boid_grad: np.ndarray) -> float:
        """dL/dt = -sum(delta v^2 + delta w^2) - sum(alpha Lx^2 + alpha Ly^2); exact mode only."""
        return float(-np.sum(self.delta * car_state[:, 3:5] ** 2)
                     - np.sum(self.alpha * boid_grad ** 2))

    def domain_violation(self, car_state: np.ndarray, boid_pos: np.ndarray,
                         cars_only: bool = False, boids_only: bool = False) -> str | None:
        """Name the first broken term of the domain of L (`car A speed bound`, `boids 3-7
        overlap`), or None when the state is inside. Non-finite values count as broken.
        `boids_only` ignores the cars' own terms (WV, U, M), as mujoco-notes.md asks for the
        boid integrator; `cars_only` ignores the boids' own terms (WB, Q)."""
        names = self.car_names
        if not np.all(np.isfinite(car_state)):
            k = int(np.argwhere(~np.isfinite(car_state))[0][0])
            return f"car {names[k]} state is not finite"
        if not np.all(np.isfinite(boid_pos)):
            i = int(np.argwhere(~np.isfinite(boid_pos))[0][0])
            return f"boid {i} position is not finite"
        terms = self._terms(car_state, boid_pos)
        walls = ("left", "bottom", "right", "top")
        checks: list[tuple[np.ndarray, object]] = []
        if not boids_only:
            checks += [
                (terms.WV, lambda k, s: f"car {names[k]} {walls[s]} wall"),
                (terms.U, lambda k, u: f"car {names[k]} {('speed', 'yaw-rate')[u]} bound"),
                (terms.M, lambda k, l: f"cars {names[k]}-{names[l]} overlap"),
            ]
        if not cars_only:
            checks += [
                (terms.WB, lambda i, s: f"boid {i} {walls[s]} wall"),
                (terms.Q, lambda i, j: f"boids {i}-{j} overlap"),
            ]
        checks.append((terms.S, lambda i, k: f"boid {i} - car {names[k]} overlap"))
        for values, describe in checks:
            bad = np.argwhere(~(values > 0))
            if len(bad):
                return describe(*(int(v) for v in bad[0]))
        return None

    # -- potentials -----------------------------------------------------------------------------

    def _terms(self, car_state: np.ndarray, boid_pos: np.ndarray) -> _PairTerms:
        """All potentials of lbcs-math.md, "Potentials (corrected)"."""
        p, th, v, w = car_state[:, :2], car_state[:, 2], car_state[:, 3], car_state[:, 4]
        rv, rb, b = self.rv[:, None], self.rb[:, None], self.b
        WV = np.concatenate([p - rv, b - p - rv], axis=1)
        U = 0.5 * np.stack([self.v_max ** 2 - v ** 2, self.w_max ** 2 - w ** 2], axis=1)
        dp = p[:, None, :] - p[None, :, :]
        M = 0.5 * (np.einsum("klc,klc->kl", dp, dp) - self.car_rsum ** 2)
        np.fill_diagonal(M, np.inf)
        WB = np.concatenate([boid_pos - rb, b - boid_pos - rb], axis=1)
        db = boid_pos[:, None, :] - boid_pos[None, :, :]
        Q = 0.5 * (np.einsum("ijc,ijc->ij", db, db) - self.boid_rsum ** 2)
        np.fill_diagonal(Q, np.inf)
        dbc = boid_pos[:, None, :] - p[None, :, :]
        S = 0.5 * (np.einsum("ikc,ikc->ik", dbc, dbc) - self.boid_car_rsum ** 2)
        WV, U, M, WB, Q, S = (self._switch_off(name, values) for name, values in (
            ("WV", WV), ("U", U), ("M", M), ("WB", WB), ("Q", Q), ("S", S)))
        in_domain = bool(np.all(WV > 0) and np.all(U > 0) and np.all(M > 0) and np.all(WB > 0)
                         and np.all(Q > 0) and np.all(S > 0))
        dpt = p - self.target[:, :2]
        dth = th - self.target[:, 2]
        dist_sq = np.sum(dpt ** 2, axis=1)
        G = 0.5 * (dist_sq + dth ** 2)
        V = 0.5 * (dist_sq + v ** 2 + w ** 2)
        K = (np.sum(self.tau / WV, axis=1) + self.varphi * np.sum(1.0 / M, axis=1)
             + np.sum(self.xi / U, axis=1))
        e = boid_pos - self._centroids(boid_pos)
        R = 0.5 * np.sum(e ** 2, axis=1)
        H = (np.sum(self.eta / WB, axis=1) + self.beta * np.sum(1.0 / Q, axis=1)
             + self.sigma_gain * np.sum(1.0 / S, axis=1))
        return _PairTerms(WV=WV, U=U, dp=dp, M=M, WB=WB, db=db, Q=Q, dbc=dbc, S=S, dpt=dpt,
                          dth=dth, G=G, V=V, K=K, e=e, R=R, H=H, in_domain=in_domain)

    def _switch_off(self, name: str, values: np.ndarray) -> np.ndarray:
        """Terms whose gain is zero become +inf: they add nothing to L or its gradient and
        cannot leave the domain."""
        mask = self._masks[name]
        return values if mask is None else np.where(mask, values, np.inf)

    def _lyapunov(self, t: _PairTerms) -> float:
        """L = sum_i R_i (gamma_i + H_i) + sum_k (V_k + G_k K_k)."""
        return float(np.sum(t.R * (self.gamma + t.H)) + np.sum(t.V + t.G * t.K))

    def _centroids(self, boid_pos: np.ndarray) -> np.ndarray:
        """(n, 2): the centroid c_S of each boid's own swarm."""
        if self.n == 0:
            return boid_pos.copy()
        return self._swarm_mean(boid_pos)[self.swarm_index]

    def _swarm_mean(self, per_boid: np.ndarray) -> np.ndarray:
        """(swarms, 2): the mean of a per-boid (n, 2) quantity over each swarm."""
        sums = np.stack([np.bincount(self.swarm_index, weights=per_boid[:, c],
                                     minlength=len(self.swarm_count)) for c in range(2)], axis=1)
        return sums / np.maximum(self.swarm_count, 1.0)[:, None]

    # -- gradients ------------------------------------------------------------------------------

    def _wall_gradient(self, gains: np.ndarray, walls: np.ndarray) -> np.ndarray:
        """(., 2): tau3/WV3^2 - tau1/WV1^2 in x, tau4/WV4^2 - tau2/WV2^2 in y."""
        ratio = gains / walls ** 2
        return ratio[:, 2:4] - ratio[:, 0:2]

    def _car_gradient(self, t: _PairTerms) -> tuple[np.ndarray, np.ndarray]:
        """Exact f_k1, f_k2, f_k3 and g_k1, g_k2 (lbcs-math.md, "Exact gradient", car k)."""
        G = t.G[:, None]
        f_xy = t.dpt * (1.0 + t.K[:, None]) + G * self._wall_gradient(self.tau, t.WV)
        car_pair = (t.G * self.varphi)[:, None] + (t.G * self.varphi)[None, :]
        f_xy -= np.einsum("kl,klc->kc", car_pair / t.M ** 2, t.dp)
        boid_coef = (t.R * self.sigma_gain)[:, None] / t.S ** 2  # (n, m) R_i sigma_ik / S_ik^2
        f_xy += np.einsum("ik,ikc->kc", boid_coef, t.dbc)
        f3 = t.dth * t.K
        g = 1.0 + G * self.xi / t.U ** 2
        return np.column_stack([f_xy, f3]), g

    def _boid_gradient(self, t: _PairTerms) -> np.ndarray:
        """Exact Lx_i, Ly_i, with the centroid coupling (lbcs-math.md, "Exact gradient", boid i)."""
        if self.n == 0:
            return np.zeros((0, 2))
        A_e = (self.gamma + t.H)[:, None] * t.e
        grad = A_e - self._swarm_mean(A_e)[self.swarm_index]
        grad += t.R[:, None] * self._wall_gradient(self.eta, t.WB)
        Rb = t.R * self.beta
        grad -= np.einsum("ij,ijc->ic", (Rb[:, None] + Rb[None, :]) / t.Q ** 2, t.db)
        grad -= np.einsum("ik,ikc->ic", (t.R * self.sigma_gain)[:, None] / t.S ** 2, t.dbc)
        return grad

    def _paper_car_gradient(self, t: _PairTerms) -> np.ndarray:
        """f_k1, f_k2 as printed (typo W_kl -> M_kl fixed): no boid terms, no f_k3."""
        G = t.G[:, None]
        f_xy = t.dpt * (1.0 + t.K[:, None]) + G * self._wall_gradient(self.tau, t.WV)
        car_pair = (t.G[:, None] + t.G[None, :]) * self.varphi[:, None]  # G_k + G_l, phi_kl
        f_xy -= np.einsum("kl,klc->kc", car_pair / t.M ** 2, t.dp)
        return np.column_stack([f_xy, np.zeros(self.m)])

    def _paper_boid_gradient(self, t: _PairTerms) -> np.ndarray:
        """Lx_i, Ly_i as printed: first factor gamma + sum beta/Q, factor 2 R beta/Q^2, no
        centroid coupling (the centroid is the boid's own swarm's)."""
        if self.n == 0:
            return np.zeros((0, 2))
        first = self.gamma + self.beta * np.sum(1.0 / t.Q, axis=1)
        grad = first[:, None] * t.e + t.R[:, None] * self._wall_gradient(self.eta, t.WB)
        grad -= 2.0 * np.einsum("ij,ijc->ic", (t.R * self.beta)[:, None] / t.Q ** 2, t.db)
        grad -= np.einsum("ik,ikc->ic", (t.R * self.sigma_gain)[:, None] / t.S ** 2, t.dbc)
        return grad

    # -- laws -----------------------------------------------------------------------------------

    def _car_laws(self, car_state: np.ndarray, f: np.ndarray, g: np.ndarray) -> np.ndarray:
        """sigma1 = -(delta1 v + f1 cos + f2 sin)/g1,
        sigma2 = -(delta2 w + (L/2)(f2 cos - f1 sin) + f3)/g2."""
        th, v, w = car_state[:, 2], car_state[:, 3], car_state[:, 4]
        cos, sin = np.cos(th), np.sin(th)
        s1 = -(self.delta[:, 0] * v + f[:, 0] * cos + f[:, 1] * sin) / g[:, 0]
        s2 = -(self.delta[:, 1] * w + self.half_length * (f[:, 1] * cos - f[:, 0] * sin)
               + f[:, 2]) / g[:, 1]
        return np.column_stack([s1, s2])

    def _chain_rule_dLdt(self, car_state: np.ndarray, f: np.ndarray, g: np.ndarray,
                         boid_grad: np.ndarray, sigma: np.ndarray, boid_vel: np.ndarray) -> float:
        """dL/dt = grad L . x' with x' from eq. (1) under `sigma` and eq. (3) under `boid_vel`."""
        xdot = car_derivative(car_state, sigma, self.half_length)
        v, w = car_state[:, 3], car_state[:, 4]
        return float(np.sum(f[:, 0] * xdot[:, 0] + f[:, 1] * xdot[:, 1] + f[:, 2] * xdot[:, 2])
                     + np.sum(v * g[:, 0] * sigma[:, 0] + w * g[:, 1] * sigma[:, 1])
                     + np.sum(boid_grad * boid_vel))


def car_derivative(car_state: np.ndarray, sigma: np.ndarray, half_length: np.ndarray) -> np.ndarray:
    """Eq. (1): x' = v cos th - (L/2) w sin th, y' = v sin th + (L/2) w cos th, th' = w,
    v' = sigma1, w' = sigma2. Shapes (m, 5) in and out."""
    th, v, w = car_state[:, 2], car_state[:, 3], car_state[:, 4]
    cos, sin = np.cos(th), np.sin(th)
    return np.column_stack([v * cos - half_length * w * sin, v * sin + half_length * w * cos, w,
                            sigma[:, 0], sigma[:, 1]])
