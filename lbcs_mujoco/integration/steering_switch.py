"""The steering-limited motion under a held sigma, integrated piece by piece (docs/
numerics.md, "The steering limit under a held sigma").

    cars, boids, ev = held_pieces(step, t, cars, boids, sigma, h, max_curvature, shortest,
                                  rtol, atol)

Under `controller.steering_limit: clip` a car's yaw rate is bounded by |w| <= b = kappa |v|
(docs/math.md, "The steering limit"); on the bound, w' follows it whenever sigma2 would
leave it. That slope is discontinuous twice over, and the error control of dopri5 can only
find a discontinuity by rejecting steps (measured: some 40 accepted and 65 rejected steps per
period, down to ~1e-9 s, once a noisy command near standstill keeps a car on its bound):

- on the bound with sigma2 pointing out of the limit the car slides along it (w = +-b), but
  a stage a round-off inside the limit gets w' = sigma2, one on or past it the bound's rate:
  the slope chatters between the two. With sigma held the car slides for the whole piece, so
  the piece is integrated with sigma2 replaced by the bound's rate, +-kappa d|v|/dt
  (`sliding_sigma`): the same motion (the Filippov solution, w on the bound), with a smooth
  slope;
- v crosses zero at s = -v / sigma1 (the bound's rate flips sign there), and a car inside the
  limit meets a bound line w = +-kappa v at s = (+-kappa v - w) / (sigma2 -+ kappa sigma1):
  both known in closed form, so a piece ends at the first of them (`first_switch`) and the
  next starts from there.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

# A car is on its bound when |w| >= b - (ON_BOUND rtol b + atol): a piece that ended where
# w met the bound leaves it within the integration's error of it.
ON_BOUND = 100.0


def _sliding(v: float, w: float, s1: float, s2: float, kappa: float, piece: float,
             near: tuple[float, float]) -> float | None:
    """The bound's rate +-kappa d|v|/dt when the car slides on its bound over the piece (v of
    one sign in it: its middle's), None when it does not; `near` is (rtol, atol)."""
    bound = kappa * abs(v)
    middle = v + 0.5 * piece * s1
    rate = kappa * (s1 if middle > 0 else -s1 if middle < 0 else abs(s1))
    edge = bound - (ON_BOUND * near[0] * bound + near[1])
    if w >= edge and s2 >= rate:
        return rate
    if w <= -edge and s2 <= -rate:
        return -rate
    return None


def first_switch(car_state: np.ndarray, sigma: np.ndarray, max_curvature: np.ndarray,
                 h: float, shortest: float, near: tuple[float, float]) -> float | None:
    """The first s in (shortest, h - shortest) at which a car's v crosses zero or, off its
    bound, its w meets a bound line under the held sigma (module docstring); None if none."""
    first = None
    for k in range(len(max_curvature)):
        v, w = float(car_state[k, 3]), float(car_state[k, 4])
        s1, s2, kappa = float(sigma[k, 0]), float(sigma[k, 1]), float(max_curvature[k])
        candidates = [-v / s1] if s1 != 0.0 else []
        if _sliding(v, w, s1, s2, kappa, h, near) is None:
            for side in (1.0, -1.0):
                closing = s2 - side * kappa * s1
                if closing != 0.0:
                    candidates.append((side * kappa * v - w) / closing)
        for s in candidates:
            if shortest < s < h - shortest and (first is None or s < first):
                first = s
    return first


def sliding_sigma(car_state: np.ndarray, sigma: np.ndarray, max_curvature: np.ndarray,
                  piece: float, near: tuple[float, float]) -> np.ndarray:
    """`sigma` with sigma2 of each car sliding on its bound over the piece replaced by the
    bound's rate (module docstring); `sigma` itself when no car slides."""
    acting = sigma
    for k in range(len(max_curvature)):
        rate = _sliding(float(car_state[k, 3]), float(car_state[k, 4]), float(sigma[k, 0]),
                        float(sigma[k, 1]), float(max_curvature[k]), piece, near)
        if rate is not None:
            if acting is sigma:
                acting = sigma.copy()
            acting[k, 1] = rate
    return acting


def held_pieces(step: Callable, t: float, car_state: np.ndarray, boid_pos: np.ndarray,
                sigma: np.ndarray, h: float, max_curvature: np.ndarray | None,
                shortest: float, rtol: float, atol: float) -> tuple:
    """`step(t, cars, boids, sigma, piece)` over the interval h, piece by piece (module
    docstring), each switch found again from the state where the last piece ended; one call
    with `sigma` itself without the steering limit (`max_curvature` None). Pieces are longer
    than `shortest`; rtol, atol are the integration's (how near a car is to its bound)."""
    if max_curvature is None:
        return step(t, car_state, boid_pos, sigma, h)
    done = 0.0
    while True:
        piece = h - done
        switch = first_switch(car_state, sigma, max_curvature, piece, shortest, (rtol, atol))
        if switch is not None:
            piece = switch
        acting = sliding_sigma(car_state, sigma, max_curvature, piece, (rtol, atol))
        car_state, boid_pos, ev = step(t + done, car_state, boid_pos, acting, piece)
        if switch is None:
            return car_state, boid_pos, ev
        done += piece
