"""A plain Python-loop transcription of the exact LbCS laws (docs/math.md), the way the paper's
authors would have coded it: float arithmetic, one loop per sum, no numpy in the sums.

    sigma, boid_vel, L = loop_controller(scenario, car_state, boid_pos)

It is the baseline of `bench_controller.py` (speed ratio) and an independent transcription the
tests compare the vectorized controller with (same answers to 1e-12).
"""

from __future__ import annotations

import math

import numpy as np


def loop_controller(scenario, car_state: np.ndarray,
                    boid_pos: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """(sigma (m, 2), boid velocity (n, 2), L) in `exact` mode, all pairs."""
    cars, boids = scenario.cars, scenario.boids
    b1, b2 = scenario.width, scenario.height
    m, n = cars.count, boids.count
    X = car_state.tolist()
    B = boid_pos.tolist()
    rv, rb = cars.radius.tolist(), boids.radius.tolist()
    tau, xi, phi = cars.tau.tolist(), cars.xi.tolist(), cars.varphi.tolist()
    eta, beta, sig = boids.eta.tolist(), boids.beta.tolist(), boids.sigma.tolist()
    gamma, swarm = boids.gamma.tolist(), boids.swarm_index.tolist()
    target = cars.target.tolist()

    # centroids and R_i
    members: dict[int, list[int]] = {}
    for i in range(n):
        members.setdefault(swarm[i], []).append(i)
    centroid = {}
    for s, idx in members.items():
        centroid[s] = (sum(B[i][0] for i in idx) / len(idx), sum(B[i][1] for i in idx) / len(idx))
    e = [(B[i][0] - centroid[swarm[i]][0], B[i][1] - centroid[swarm[i]][1]) for i in range(n)]
    R = [0.5 * (ex * ex + ey * ey) for ex, ey in e]

    def WV(k):
        x, y = X[k][0], X[k][1]
        return [x - rv[k], y - rv[k], b1 - x - rv[k], b2 - y - rv[k]]

    def WB(i):
        x, y = B[i]
        return [x - rb[i], y - rb[i], b1 - x - rb[i], b2 - y - rb[i]]

    def M(k, l):
        dx, dy = X[k][0] - X[l][0], X[k][1] - X[l][1]
        return 0.5 * (dx * dx + dy * dy - (rv[k] + rv[l]) ** 2)

    def Q(i, j):
        dx, dy = B[i][0] - B[j][0], B[i][1] - B[j][1]
        return 0.5 * (dx * dx + dy * dy - (rb[i] + rb[j]) ** 2)

    def S(i, k):
        dx, dy = B[i][0] - X[k][0], B[i][1] - X[k][1]
        return 0.5 * (dx * dx + dy * dy - (rb[i] + rv[k]) ** 2)

    vmax, wmax = cars.v_max.tolist(), cars.w_max.tolist()
    U = [[0.5 * (vmax[k] ** 2 - X[k][3] ** 2), 0.5 * (wmax[k] ** 2 - X[k][4] ** 2)]
         for k in range(m)]
    G, V, K = [], [], []
    for k in range(m):
        dx, dy = X[k][0] - target[k][0], X[k][1] - target[k][1]
        dth = X[k][2] - target[k][2]
        G.append(0.5 * (dx * dx + dy * dy + dth * dth))
        V.append(0.5 * (dx * dx + dy * dy + X[k][3] ** 2 + X[k][4] ** 2))
        walls = WV(k)
        total = sum(tau[k][s] / walls[s] for s in range(4))
        total += sum(phi[k] / M(k, l) for l in range(m) if l != k)
        total += sum(xi[k][u] / U[k][u] for u in range(2))
        K.append(total)
    H = []
    for i in range(n):
        walls = WB(i)
        total = sum(eta[i][s] / walls[s] for s in range(4))
        total += sum(beta[i] / Q(i, j) for j in range(n) if j != i)
        total += sum(sig[i] / S(i, k) for k in range(m))
        H.append(total)
    L = sum(R[i] * (gamma[i] + H[i]) for i in range(n)) + sum(V[k] + G[k] * K[k]
                                                              for k in range(m))

    sigma = np.zeros((m, 2))
    half = (cars.length / 2).tolist()
    delta = cars.delta.tolist()
    for k in range(m):
        walls = WV(k)
        f = [0.0, 0.0]
        for c in range(2):
            f[c] = (X[k][c] - target[k][c]) * (1 + K[k])
            f[c] += G[k] * (tau[k][c + 2] / walls[c + 2] ** 2 - tau[k][c] / walls[c] ** 2)
            for l in range(m):
                if l != k:
                    f[c] -= (G[k] * phi[k] + G[l] * phi[l]) / M(k, l) ** 2 * (X[k][c] - X[l][c])
            for i in range(n):
                f[c] -= R[i] * sig[i] / S(i, k) ** 2 * (X[k][c] - B[i][c])
        f3 = (X[k][2] - target[k][2]) * K[k]
        g1 = 1 + G[k] * xi[k][0] / U[k][0] ** 2
        g2 = 1 + G[k] * xi[k][1] / U[k][1] ** 2
        th, v, w = X[k][2], X[k][3], X[k][4]
        sigma[k, 0] = -(delta[k][0] * v + f[0] * math.cos(th) + f[1] * math.sin(th)) / g1
        sigma[k, 1] = -(delta[k][1] * w + half[k] * (f[1] * math.cos(th) - f[0] * math.sin(th))
                        + f3) / g2

    alpha = boids.alpha.tolist()
    velocity = np.zeros((n, 2))
    for i in range(n):
        walls = WB(i)
        idx = members[swarm[i]]
        for c in range(2):
            grad = (gamma[i] + H[i]) * e[i][c]
            grad -= sum((gamma[j] + H[j]) * e[j][c] for j in idx) / len(idx)
            grad += R[i] * (eta[i][c + 2] / walls[c + 2] ** 2 - eta[i][c] / walls[c] ** 2)
            for j in range(n):
                if j != i:
                    grad -= (R[i] * beta[i] + R[j] * beta[j]) / Q(i, j) ** 2 * (B[i][c] - B[j][c])
            for k in range(m):
                grad -= R[i] * sig[i] / S(i, k) ** 2 * (B[i][c] - X[k][c])
            velocity[i, c] = -alpha[i][c] * grad
    return sigma, velocity, L
