"""Per-control-step safety checks shared by both backends (architecture.md, report fields).

    monitor = Monitor(scenario)
    for each control step:
        monitor.update(t, car_state, boid_pos, steer)
    monitor.car_summary(final_car_state)   # per-car report fields

Every quantity is updated at every control step (not only at the decimated record times), so
a minimum clearance or a bound ratio cannot hide between two samples. Clearance is between
protective disks, `|p_k - b_i| - (rv_k + rb_i)` (architecture.md); the wall clearance is
min WV_ks. Boid-boid and boid-wall clearances are the geometric checks that stand in for
contacts, because MuJoCo's mocap boids never collide with each other or with the world.
"""

from __future__ import annotations

import math

import numpy as np

from .scenario import Scenario

STEER_HOLD_SPEED = 1e-3  # |v| below which the steering angle is held at 0 (mujoco-notes.md)


def steering_angle(car_state: np.ndarray, wheelbase: np.ndarray) -> np.ndarray:
    """phi = atan(P w / v), the angle a real car's front wheels need (lbcs-math.md); held at 0
    where |v| < STEER_HOLD_SPEED, since it flips by 90 degrees as v changes sign."""
    v, w = car_state[:, 3], car_state[:, 4]
    moving = np.abs(v) >= STEER_HOLD_SPEED
    safe_v = np.where(moving, v, 1.0)
    return np.where(moving, np.arctan(wheelbase * w / safe_v), 0.0)


def pair_clearance(a_xy: np.ndarray, a_r: np.ndarray, b_xy: np.ndarray,
                   b_r: np.ndarray) -> np.ndarray:
    """(len(a), len(b)) clearances |a_i - b_j| - (r_i + r_j) between disks."""
    diff = a_xy[:, None, :] - b_xy[None, :, :]
    return np.sqrt(np.einsum("ijc,ijc->ij", diff, diff)) - (a_r[:, None] + b_r[None, :])


def wall_clearance(xy: np.ndarray, radius: np.ndarray, width: float, height: float) -> np.ndarray:
    """(len(xy),) min over the four walls of WV (or WB): the disk's distance to the nearest wall."""
    x, y = xy[:, 0], xy[:, 1]
    return np.min(np.stack([x - radius, y - radius, width - x - radius, height - y - radius]),
                  axis=0)


class Monitor:
    """Running minima and maxima over a run, updated every control step."""

    def __init__(self, scenario: Scenario) -> None:
        cars, boids = scenario.cars, scenario.boids
        self.scenario = scenario
        m, n = cars.count, boids.count
        self.min_clearance_boids = np.full(m, np.inf)
        self.min_clearance_cars = np.full(m, np.inf)
        self.min_clearance_walls = np.full(m, np.inf)
        self.max_speed_ratio = np.zeros(m)
        self.max_yaw_rate_ratio = np.zeros(m)
        self.max_steer_ratio = np.zeros(m)
        self.last_outside = np.full(m, -math.inf)  # last time the car was outside tolerance
        self.inside_since = np.full(m, math.nan)
        self.boid_min_clearance_boids = math.inf
        self.boid_min_clearance_walls = math.inf
        self.boid_overlaps: list[dict] = []  # geometric boid-boid / boid-wall overlaps
        self._boid_overlap_seen: set[tuple] = set()
        self._pair_mask = ~np.eye(m, dtype=bool)
        self._boid_upper = np.triu(np.ones((n, n), dtype=bool), k=1) if n <= 4000 else None
        self.t_last = 0.0
        self.lyapunov = LyapunovTracker()

    def update(self, t: float, car_state: np.ndarray, boid_pos: np.ndarray,
               steer: np.ndarray) -> None:
        """Fold one control step's state into the running extremes."""
        cars, boids, sc = self.scenario.cars, self.scenario.boids, self.scenario
        p = car_state[:, :2]
        if boids.count:
            np.minimum(self.min_clearance_boids,
                       pair_clearance(p, cars.radius, boid_pos, boids.radius).min(axis=1),
                       out=self.min_clearance_boids)
        if cars.count > 1:
            cc = pair_clearance(p, cars.radius, p, cars.radius)
            cc[~self._pair_mask] = np.inf
            np.minimum(self.min_clearance_cars, cc.min(axis=1), out=self.min_clearance_cars)
        np.minimum(self.min_clearance_walls, wall_clearance(p, cars.radius, sc.width, sc.height),
                   out=self.min_clearance_walls)
        np.maximum(self.max_speed_ratio, np.abs(car_state[:, 3]) / cars.v_max,
                   out=self.max_speed_ratio)
        np.maximum(self.max_yaw_rate_ratio, np.abs(car_state[:, 4]) / cars.w_max,
                   out=self.max_yaw_rate_ratio)
        np.maximum(self.max_steer_ratio, np.abs(steer) / cars.phi_max, out=self.max_steer_ratio)
        error = np.linalg.norm(p - cars.target[:, :2], axis=1)
        outside = error > cars.target_tolerance
        self.last_outside[outside] = t
        self.inside_since[outside] = math.nan
        entering = ~outside & np.isnan(self.inside_since)
        self.inside_since[entering] = t
        self.t_last = t
        if boids.count:
            self._update_boids(t, boid_pos)

    def _update_boids(self, t: float, boid_pos: np.ndarray) -> None:
        boids, sc = self.scenario.boids, self.scenario
        walls = wall_clearance(boid_pos, boids.radius, sc.width, sc.height)
        self.boid_min_clearance_walls = min(self.boid_min_clearance_walls, float(walls.min()))
        for i in np.flatnonzero(walls <= 0):
            self._record_boid_overlap(t, f"boid{i}", "wall", float(-walls[i]))
        if boids.count > 1:
            bb = pair_clearance(boid_pos, boids.radius, boid_pos, boids.radius)
            if self._boid_upper is not None:
                bb = np.where(self._boid_upper, bb, np.inf)
            else:
                np.fill_diagonal(bb, np.inf)
            self.boid_min_clearance_boids = min(self.boid_min_clearance_boids, float(bb.min()))
            for i, j in np.argwhere(bb <= 0):
                if i < j:
                    self._record_boid_overlap(t, f"boid{i}", f"boid{j}", float(-bb[i, j]))

    def _record_boid_overlap(self, t: float, a: str, b: str, depth: float) -> None:
        """Record the first time each pair overlaps (a new entry each time it starts again)."""
        key = (a, b)
        if key in self._boid_overlap_seen:
            return
        self._boid_overlap_seen.add(key)
        self.boid_overlaps.append({"time": t, "body1": a, "body2": b, "depth": depth,
                                   "source": "geometric"})

    def car_summary(self, final_car_state: np.ndarray) -> list[dict]:
        """Per-car report fields (architecture.md) except the MuJoCo-only lateral slip."""
        cars = self.scenario.cars
        position_error = np.linalg.norm(final_car_state[:, :2] - cars.target[:, :2], axis=1)
        heading_error = final_car_state[:, 2] - cars.target[:, 2]
        rows = []
        for k, name in enumerate(cars.names):
            reached = bool(position_error[k] <= cars.target_tolerance[k])
            rows.append({
                "name": name,
                "reached": reached,
                "final_position_error": float(position_error[k]),
                "final_heading_error": float(heading_error[k]),
                "time_to_target": float(self.inside_since[k]) if reached else None,
                "min_clearance_boids": _finite_or_none(self.min_clearance_boids[k]),
                "min_clearance_cars": _finite_or_none(self.min_clearance_cars[k]),
                "min_clearance_walls": float(self.min_clearance_walls[k]),
                "max_speed_ratio": float(self.max_speed_ratio[k]),
                "max_yaw_rate_ratio": float(self.max_yaw_rate_ratio[k]),
                "max_steer_ratio": float(self.max_steer_ratio[k]),
                "max_lateral_slip": None,
            })
        return rows

    def boid_summary(self) -> dict:
        return {"min_clearance_boids": _finite_or_none(self.boid_min_clearance_boids),
                "min_clearance_walls": _finite_or_none(self.boid_min_clearance_walls),
                "overlaps": len(self.boid_overlaps)}


class LyapunovTracker:
    """dL/dt and the step-to-step change of L over a run (lbcs-math.md, Theorem 2 check)."""

    def __init__(self) -> None:
        self.max_dLdt = -math.inf
        self.max_increase = 0.0
        self.positive_steps = 0
        self.steps = 0
        self.first_positive_time: float | None = None
        self.L_first: float | None = None
        self.L_last: float | None = None

    def update(self, t: float, L: float, dLdt: float) -> None:
        if self.L_last is not None:
            self.max_increase = max(self.max_increase, L - self.L_last)
        else:
            self.L_first = L
        self.L_last = L
        self.max_dLdt = max(self.max_dLdt, dLdt)
        self.steps += 1
        if dLdt > 0:
            self.positive_steps += 1
            if self.first_positive_time is None:
                self.first_positive_time = t

    def summary(self) -> dict:
        return {
            "L_initial": self.L_first,
            "L_final": self.L_last,
            "max_dLdt": _finite_or_none(self.max_dLdt),
            "max_increase": self.max_increase,
            "positive_dLdt_fraction": self.positive_steps / self.steps if self.steps else None,
            "first_positive_dLdt_time": self.first_positive_time,
        }


def _finite_or_none(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None
