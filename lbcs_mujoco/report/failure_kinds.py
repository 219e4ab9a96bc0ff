"""Why a car missed its target: `cars[k].failure_kind` and `failure_detail` in report.json
(docs/failures.md gives the kinds, their thresholds and examples).

    kind, detail = classify(scenario, trajectory, k, stop)   # (None, None) for a car that arrived

The kinds, checked in this order on the recorded samples of car k:

- `stopped`: the run ended early (`stop`: a domain exit names its barrier term, a divergence,
  an interrupt); the detail gives the time and the reason.
- `overshoot`: the car drove past its target: the target went from ahead of it to behind it
  while it drove forward within max(target_tolerance, rv) of it sideways, and it ended outside
  the tolerance; the detail gives when, and |v| / v_max there (a car riding its speed barrier
  U_k1 reads ~1: too fast to stop).
- `held`: over the last HOLD_WINDOW_S seconds |v| stayed below HELD_SPEED and the distance to
  the target shrank by less than HELD_PROGRESS: an equilibrium of L short of the target. The
  detail names what holds the car: the repulsive terms of its position gradient
  f_k = (f_k1, f_k2) at the final state (docs/math.md, "The exact gradient"), one per wall,
  other car and boid, each with its share of their summed magnitudes, largest first.
- `slow`: still approaching at the end: the detail gives the approach rate over the window
  and the time it would need at that rate, (final error - tolerance) / rate.
- `wandering`: none of these: moving at the end, but not toward the target.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..record.trajectory import Trajectory
from ..scenario.spec import Scenario

HOLD_WINDOW_S = 2.0  # the last seconds of the run that `held` and `slow` look at
HELD_SPEED = 0.05  # m/s: below this over the whole window the car is not moving (STALL_SPEED)
HELD_PROGRESS = 0.05  # m: the distance to the target shrank by less over the window
HOLDERS_SHOWN = 3  # holders named in the console line (report.json lists up to HOLDERS_LISTED)
HOLDERS_LISTED = 10
KINDS = ("stopped", "overshoot", "held", "slow", "wandering")
WALLS = ("left wall", "bottom wall", "right wall", "top wall")  # WV_k1 .. WV_k4


def classify(scenario: Scenario, trajectory: Trajectory, k: int, stop: dict | None,
             reached: bool) -> tuple[str | None, dict[str, Any] | None]:
    """(kind, detail) of car k (module docstring); (None, None) when it reached its target."""
    if reached:
        return None, None
    if stop is not None:
        return "stopped", {"time": stop["time"], "reason": stop["reason"]}
    cars = scenario.cars
    t = trajectory.t
    state = trajectory.cars[:, k, :]
    ok = np.all(np.isfinite(state), axis=1)
    t, state = t[ok], state[ok]
    error = np.hypot(state[:, 0] - cars.target[k, 0], state[:, 1] - cars.target[k, 1])
    final, tolerance = float(error[-1]), float(cars.target_tolerance[k])
    speed_ratio = np.abs(state[:, 3]) / cars.v_max[k]
    passed = _passed(state, cars.target[k, :2], max(tolerance, float(cars.radius[k])))
    if passed is not None:
        return "overshoot", {"passed_time": float(t[passed]),
                             "passed_distance": float(error[passed]),
                             "speed_ratio_there": float(speed_ratio[passed]),
                             "max_speed_ratio": float(speed_ratio.max())}
    window = t >= t[-1] - HOLD_WINDOW_S
    start = int(np.argmax(window))
    duration = float(t[-1] - t[start])
    progress = float(error[start] - final)
    max_speed = float(np.abs(state[window, 3]).max())
    if max_speed < HELD_SPEED and progress < HELD_PROGRESS:
        sigma = trajectory.sigma[:, k, :][ok][window]
        return "held", {"window_s": duration, "max_speed": max_speed,
                        "max_sigma": float(np.abs(sigma).max()) if sigma.size else None,
                        "holders": holders(scenario, trajectory.cars[ok][-1],
                                           trajectory.boids[ok][-1], k)}
    rate = progress / duration if duration > 0 else 0.0
    if rate > 0:
        return "slow", {"approach_rate": rate,
                        "estimated_more_s": max(final - tolerance, 0.0) / rate}
    return "wandering", {"window_s": duration, "max_speed": max_speed, "progress": progress}


def _passed(state: np.ndarray, target: np.ndarray, lateral: float) -> int | None:
    """The first sample at which the target went from ahead of the driving car to behind it
    (its along-heading offset from > 0 to <= 0 with v > 0) within `lateral` of its path, or
    at which the car was within `lateral` of the target and it ended outside; None if never."""
    heading = np.stack([np.cos(state[:, 2]), np.sin(state[:, 2])], axis=1)
    offset = target - state[:, :2]
    ahead = np.einsum("tc,tc->t", offset, heading)
    side = np.abs(offset[:, 0] * heading[:, 1] - offset[:, 1] * heading[:, 0])
    crossed = (ahead[:-1] > 0) & (ahead[1:] <= 0) & (state[1:, 3] > 0) & (side[1:] <= lateral)
    found = np.flatnonzero(crossed)
    return int(found[0]) + 1 if len(found) else None


def holders(scenario: Scenario, car_state: np.ndarray, boid_pos: np.ndarray,
            k: int) -> list[dict[str, Any]]:
    """The repulsive terms of car k's position gradient (f_k1, f_k2) at this state, exact
    mode's (the paper's car law has no boid terms: then none are listed): walls
    G_k tau_ks / WV_ks^2, cars (G_k varphi_k + G_l varphi_l) / M_kl^2 |p_k - p_l|, boids
    R_i sigma_i / S_ik^2 |b_i - p_k|. Each as {"name", "share", "clearance"}, share of their
    summed magnitudes, largest first (HOLDERS_LISTED at most); the attraction
    dx (1 + K_k) they balance is the last entry, named "target" (share: its magnitude over
    theirs)."""
    from ..lbcs.field import Controller

    controller = Controller(scenario)
    car = controller.car_terms(car_state)
    terms: list[tuple[str, float, float]] = []  # (name, magnitude, clearance)
    ratio = controller.tau[k] / (car.WV[k] * car.WV[k])
    for s, name in enumerate(WALLS):
        if math.isfinite(car.WV[k, s]) and controller.tau[k, s] > 0:
            terms.append((name, float(car.G[k] * ratio[s]), float(car.WV[k, s])))
    for j, name in enumerate(scenario.cars.names):
        if j != k and math.isfinite(car.M[k, j]):
            coef = (car.G[k] * controller.varphi[k] + car.G[j] * controller.varphi[j]) \
                / car.M[k, j] ** 2
            distance = float(np.hypot(*car.dp[k, j]))
            terms.append((f"car {name}", float(coef * distance),
                          distance - float(controller.rv[k] + controller.rv[j])))
    if controller.n and scenario.mode == "exact":
        boid = controller.boid_terms(car_state, boid_pos)
        distance = np.hypot(boid.dbc[:, k, 0], boid.dbc[:, k, 1])
        push = boid.car_coef[:, k] * distance
        swarms = scenario.boids.swarm_names
        for i in np.argsort(-push)[:HOLDERS_LISTED]:
            if np.isfinite(push[i]) and push[i] > 0:
                terms.append((f"boid {swarms[scenario.boids.swarm_index[i]]}/{i}",
                              float(push[i]),
                              float(distance[i] - controller.rb[i] - controller.rv[k])))
    total = sum(magnitude for _, magnitude, _ in terms)
    ranked = sorted(terms, key=lambda term: -term[1])[:HOLDERS_LISTED]
    listed = [{"name": name, "share": magnitude / total if total > 0 else None,
               "clearance": clearance} for name, magnitude, clearance in ranked]
    pull = float(np.hypot(*car.dpt[k]) * (1.0 + car.K[k]))
    listed.append({"name": "target", "share": pull / total if total > 0 else None,
                   "clearance": None})
    return listed


def describe(kind: str, detail: dict[str, Any]) -> str:
    """The console's words for a kind: `held by boid bees/3 (62 %), top wall (30 %)`."""
    if kind == "stopped":
        return f"stopped at t = {detail['time']:.2f}: {detail['reason']}"
    if kind == "overshoot":
        return (f"overshoot: drove past the target at t = {detail['passed_time']:.2f} at "
                f"|v|/v_max {detail['speed_ratio_there']:.2f}")
    if kind == "held":
        shown = [h for h in detail["holders"] if h["name"] != "target"][:HOLDERS_SHOWN]
        if not shown:
            return "held (no repulsive term: the attraction alone)"
        return "held by " + ", ".join(f"{h['name']} ({100 * h['share']:.0f} %, clearance "
                                      f"{h['clearance']:.2f})" for h in shown)
    if kind == "slow":
        return (f"slow: still approaching at {detail['approach_rate']:.3g} m/s, "
                f"~{detail['estimated_more_s']:.0f} s more")
    return f"wandering: moving (max |v| {detail['max_speed']:.2f}) but not toward the target"
