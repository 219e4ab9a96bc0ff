"""Per-control-step safety checks shared by both backends (docs/outputs.md, "report.json").

    monitor = Monitor(scenario)
    for each control step:
        ev = controller.evaluate(car_state, boid_pos)
        monitor.update(t, car_state, boid_pos, steer, ev)   # every step
        monitor.sample(boid_pos)                            # at the record times
    monitor.car_summary(final_car_state)                    # per-car report fields

Every quantity is updated at every control step (not only at the decimated record times), so
a minimum clearance or a bound ratio cannot hide between two samples. Clearance is between
protective disks, `|p_k - b_i| - (rv_k + rb_i)` (docs/outputs.md, "Clearance and collisions");
the wall clearance is min WV_ks. Boid-boid and boid-wall clearances are the geometric checks
that stand in for contacts, because MuJoCo's mocap boids never collide with each other or
with the world.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from ..lbcs.field import Evaluation
from ..scenario.spec import Scenario

# |v| below which a car stands still for bound ii: atan(P w / v) no longer says how the wheels
# are turned (any w, however small, reads as a full lock as v -> 0), so these steps count for
# neither max_steer_ratio nor the bound_ii fractions, and bounds.png leaves them out.
STANDSTILL_SPEED = 0.01
# Relative: |phi| / phi_max beyond 1 + this breaks bound ii. MuJoCo's soft contacts let an
# ackermann car held on the steering limit creep ~1e-4 past it (single_car: 1.00009).
STEER_TOLERANCE = 1e-3
DISCOMFORT_CLEARANCE = 0.2  # closer than this to a boid or another car is "too close" (CrowdNav)
STALL_SPEED = 0.05  # |v| below this away from the target counts as stalled
# On MuJoCo the cars are not integrated at integration.rtol (only the boids are), so a rise of
# L there is judged at this relative resolution, or at rtol where that is coarser
# (`rise_tolerance`).
PHYSICS_RISE_RESOLUTION = 1e-6


def pair_clearance(a_xy: np.ndarray, a_r: np.ndarray, b_xy: np.ndarray,
                   b_r: np.ndarray) -> np.ndarray:
    """(..., len(a), len(b)) clearances |a_i - b_j| - (r_i + r_j) between disks, over any
    leading axes the centres (..., len, 2) share (e.g. the samples of a run)."""
    diff = a_xy[..., :, None, :] - b_xy[..., None, :, :]
    return np.sqrt(np.einsum("...ijc,...ijc->...ij", diff, diff)) - (a_r[:, None] + b_r[None, :])


def wall_clearance(xy: np.ndarray, radius: np.ndarray, width: float, height: float) -> np.ndarray:
    """(len(xy),) min over the four walls of WV (or WB): the disk's distance to the nearest wall."""
    x, y = xy[:, 0], xy[:, 1]
    return np.min(np.stack([x - radius, y - radius, width - x - radius, height - y - radius]),
                  axis=0)


class Monitor:
    """Running minima and maxima over a run, updated every control step.

    The pair terms come from the controller's evaluation at the same state (`Evaluation.S_raw`,
    `M_raw`, `min_Q_raw`): clearance = sqrt(2 S + (r_a + r_b)^2) - (r_a + r_b), so no pair
    distance is computed twice. Boid-boid overlaps are detected every step from min Q; the
    boid-boid minimum clearance is sampled at the record times (`sample`), from each boid's
    nearest neighbours."""

    def __init__(self, scenario: Scenario, rise_tolerance: float | None = None) -> None:
        """`rise_tolerance`: what a rise of L is judged at (`rise_tolerance()`); None: the
        ideal run's, integration.rtol."""
        cars, boids = scenario.cars, scenario.boids
        self.scenario = scenario
        m = cars.count
        self.min_clearance_boids = np.full(m, np.inf)
        self.min_clearance_cars = np.full(m, np.inf)
        self.min_clearance_walls = np.full(m, np.inf)
        self.max_speed_ratio = np.zeros(m)
        self.max_yaw_rate_ratio = np.zeros(m)
        self.max_steer_ratio = np.zeros(m)
        self.inside_since = np.full(m, math.nan)  # since when the car is within tolerance
        self.boid_min_clearance_boids = math.inf
        self.boid_min_clearance_walls = math.inf
        self.boid_overlaps: list[dict] = []  # geometric boid-boid / boid-wall overlaps
        self._overlapping: set[tuple[str, str]] = set()
        self._boid_car_rsum = boids.radius[:, None] + cars.radius[None, :]
        self._car_rsum = cars.radius[:, None] + cars.radius[None, :]
        self.lyapunov = LyapunovTracker(scenario.integration.rtol if rise_tolerance is None
                                        else rise_tolerance)
        self.speeds = SpeedTracker(scenario.dt)
        self.steering = SteeringTracker(cars.phi_max)
        self.motion = MotionTracker(m)

    def track_speeds(self, t: float, cars_before: np.ndarray, cars_after: np.ndarray,
                     boids_before: np.ndarray, boids_after: np.ndarray) -> None:
        """The period ending at t into `speeds` (the compiled monitor: one kernel call)."""
        self.speeds.update(t, *largest_moves(cars_before, cars_after, boids_before,
                                             boids_after))

    def update(self, t: float, car_state: np.ndarray, boid_pos: np.ndarray, steer: np.ndarray,
               ev: Evaluation) -> None:
        """Fold one control step's state (and the controller's evaluation there) in."""
        cars, boids, sc = self.scenario.cars, self.scenario.boids, self.scenario
        p = car_state[:, :2]
        nearest = np.full(cars.count, np.inf)  # clearance to the nearest boid or other car
        if boids.count:
            nearest = _clearance(ev.S_raw, self._boid_car_rsum).min(axis=0)
            np.minimum(self.min_clearance_boids, nearest, out=self.min_clearance_boids)
        if cars.count > 1:
            to_cars = _clearance(ev.M_raw, self._car_rsum).min(axis=1)
            np.minimum(self.min_clearance_cars, to_cars, out=self.min_clearance_cars)
            nearest = np.minimum(nearest, to_cars)
        np.minimum(self.min_clearance_walls, wall_clearance(p, cars.radius, sc.width, sc.height),
                   out=self.min_clearance_walls)
        np.maximum(self.max_speed_ratio, np.abs(car_state[:, 3]) / cars.v_max,
                   out=self.max_speed_ratio)
        np.maximum(self.max_yaw_rate_ratio, np.abs(car_state[:, 4]) / cars.w_max,
                   out=self.max_yaw_rate_ratio)
        moving = np.abs(car_state[:, 3]) >= STANDSTILL_SPEED
        ratio = np.where(moving, np.abs(steer) / cars.phi_max, 0.0)
        np.maximum(self.max_steer_ratio, ratio, out=self.max_steer_ratio)
        self.steering.update(ratio)
        error = np.linalg.norm(p - cars.target[:, :2], axis=1)
        outside = error > cars.target_tolerance
        self.inside_since[outside] = math.nan
        self.inside_since[~outside & np.isnan(self.inside_since)] = t
        self.motion.update(t, car_state, nearest, outside)
        if boids.count:
            self._update_boids(t, boid_pos, ev.min_Q_raw)

    def _update_boids(self, t: float, boid_pos: np.ndarray, min_Q: float) -> None:
        boids, sc = self.scenario.boids, self.scenario
        walls = wall_clearance(boid_pos, boids.radius, sc.width, sc.height)
        self.boid_min_clearance_walls = min(self.boid_min_clearance_walls, float(walls.min()))
        touching = {(f"boid{i}", "wall"): float(-walls[i]) for i in np.flatnonzero(walls <= 0)}
        if not min_Q > 0:
            for i, j, depth in _overlapping_boid_pairs(boid_pos, boids.radius):
                touching[(f"boid{i}", f"boid{j}")] = depth
        for pair, depth in touching.items():
            if pair not in self._overlapping:  # a new overlap episode
                self.boid_overlaps.append({"time": t, "body1": pair[0], "body2": pair[1],
                                           "depth": depth, "source": "geometric"})
        self._overlapping = set(touching)

    def sample(self, boid_pos: np.ndarray) -> None:
        """Boid-boid minimum clearance at a record time (nearest neighbours, KD-tree)."""
        boids = self.scenario.boids
        if boids.count < 2 or not np.all(np.isfinite(boid_pos)):
            return
        k = min(boids.count, 9)
        distance, index = cKDTree(boid_pos).query(boid_pos, k=k)
        clearance = distance[:, 1:] - (boids.radius[:, None] + boids.radius[index[:, 1:]])
        self.boid_min_clearance_boids = min(self.boid_min_clearance_boids,
                                            float(clearance.min()))

    def car_summary(self, final_car_state: np.ndarray) -> list[dict]:
        """Per-car report fields (docs/outputs.md, report.json) but the MuJoCo-only lateral slip."""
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


def rise_tolerance(scenario: Scenario, backend: str) -> float:
    """The relative tolerance a rise of L is judged at (docs/numerics.md, "Theorem 2, judged on
    L itself"): on the ode backend the integration's rtol, the error it lets through, refined
    with it; on MuJoCo, whose physics rtol does not control, PHYSICS_RISE_RESOLUTION or rtol
    where that is coarser, so a refined run is judged by the same claim."""
    rtol = scenario.integration.rtol
    return rtol if backend == "ode" else max(rtol, PHYSICS_RISE_RESOLUTION)


class RiseCount:
    """Rises of a Lyapunov function from one sample to the next (docs/numerics.md, "Theorem 2,
    judged on L"): a rise is an increase beyond `tolerance` max(1, |L_before|); with the largest
    increase and its time, and the first rise's time."""

    def __init__(self, tolerance: float) -> None:
        self.tolerance = tolerance
        self.rises = 0
        self.max_increase = 0.0
        self.max_increase_time: float | None = None
        self.first_rise_time: float | None = None

    def fold(self, t: float, before: float, after: float) -> None:
        """One sample's step from `before` to `after`, ending at t."""
        rise = after - before
        if rise > self.max_increase:
            self.max_increase, self.max_increase_time = rise, t
        if rise > self.tolerance * max(1.0, abs(before)):
            self.rises += 1
            if self.first_rise_time is None:
                self.first_rise_time = t

    def summary(self) -> dict[str, Any]:
        return {"max_increase": self.max_increase, "max_increase_time": self.max_increase_time,
                "rise_tolerance": self.tolerance, "rises": self.rises,
                "first_rise_time": self.first_rise_time}


class LyapunovTracker:
    """L and dL/dt over a run (docs/numerics.md, "Theorem 2 on L"): a rise (`RiseCount`) is a
    control step whose L exceeds the previous step's by more than `tolerance`
    max(1, |L_previous|) (the run's integration.rtol, so an error-controlled integration cannot
    trip it); the sampled dL/dt is kept as evidence."""

    def __init__(self, tolerance: float) -> None:
        self.count = RiseCount(tolerance)
        self.max_dLdt = -math.inf
        self.positive_steps = 0
        self.steps = 0
        self.first_positive_time: float | None = None
        self.L_first: float | None = None
        self.L_last: float | None = None

    def update(self, t: float, L: float, dLdt: float) -> None:
        if self.L_last is not None:
            self.count.fold(t, self.L_last, L)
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
            **self.count.summary(),
            "positive_dLdt_fraction": self.positive_steps / self.steps if self.steps else None,
            "first_positive_dLdt_time": self.first_positive_time,
        }


class SpeedTracker:
    """The largest speed of any boid and of any car centre seen over the run, measured as the
    displacement over one control period divided by dt (what the integration produced, not
    the law's value): a boid that jumps through its neighbours shows here. Fed by
    `Monitor.track_speeds` with one period's largest squared displacements."""

    def __init__(self, dt: float) -> None:
        self.dt = dt
        self.max_boid_speed, self.max_car_speed = 0.0, 0.0
        self.boid: int | None = None
        self.boid_time: float | None = None
        self.car_time: float | None = None

    def update(self, t: float, boid_sq: float, boid: int, car_sq: float) -> None:
        """Fold in one period ending at t: the largest squared displacement of a boid (and
        which, -1 for none) and of a car centre."""
        if boid >= 0 and boid_sq > (self.max_boid_speed * self.dt) ** 2:
            self.max_boid_speed, self.boid, self.boid_time = math.sqrt(boid_sq) / self.dt, \
                int(boid), t
        if car_sq > (self.max_car_speed * self.dt) ** 2:
            self.max_car_speed, self.car_time = math.sqrt(car_sq) / self.dt, t

    def summary(self) -> dict:
        return {"max_boid_speed": self.max_boid_speed, "max_boid_speed_boid": self.boid,
                "max_boid_speed_time": self.boid_time, "max_car_speed": self.max_car_speed,
                "max_car_speed_time": self.car_time}


def largest_moves(cars_before: np.ndarray, cars_after: np.ndarray, boids_before: np.ndarray,
                  boids_after: np.ndarray) -> tuple[float, int, float]:
    """(largest squared boid displacement, its boid (-1 without boids), largest squared car
    centre displacement) over one period."""
    step = boids_after - boids_before
    moved = np.einsum("ic,ic->i", step, step)
    boid = int(np.argmax(moved)) if len(moved) else -1
    cars = cars_after[:, :2] - cars_before[:, :2]
    car = float(np.einsum("kc,kc->k", cars, cars).max()) if len(cars) else 0.0
    return (float(moved[boid]) if boid >= 0 else 0.0), boid, car


class SteeringTracker:
    """The paper's bound ii, |w| <= |v| tan(phi_max) / P, i.e. |phi| <= phi_max for the
    steering angle phi = atan(P w / v) (`steering_angle`), over the control steps: the fraction
    of steps beyond phi_max (the time fraction, dt being fixed) and the fraction at or beyond
    it (where `steering_limit: clip` is active), both within STEER_TOLERANCE. Steps where a car
    stands still (|v| < STANDSTILL_SPEED) count as within the bound: its ratio is given as 0."""

    def __init__(self, phi_max: np.ndarray) -> None:
        self.phi_max = np.asarray(phi_max, dtype=float)
        self.steps = 0
        self.violated = np.zeros(len(self.phi_max), dtype=int)
        self.at_limit = np.zeros(len(self.phi_max), dtype=int)

    def update(self, ratio: np.ndarray) -> None:
        """Fold in one step's |phi| / phi_max per car (0 at standstill)."""
        self.steps += 1
        self.violated += ratio > 1 + STEER_TOLERANCE
        self.at_limit += ratio >= 1 - STEER_TOLERANCE

    def summary(self) -> dict:
        steps = max(self.steps, 1)
        return {"violated_fraction": (self.violated / steps).tolist(),
                "at_limit_fraction": (self.at_limit / steps).tolist(), "steps": self.steps}


class MotionTracker:
    """How each car moved, over the control steps (CrowdNav's metrics and a few more):

    - path_length: sum of |p(t) - p(t - dt)| of the disk centre;
    - discomfort: the fraction of steps whose clearance to the nearest boid or other car is
      below DISCOMFORT_CLEARANCE (CrowdNav's discomfort frequency);
    - stall_time: the time with |v| < STALL_SPEED while outside target_tolerance (deadlock);
    - control_effort: the integral of |(v', w')|^2 dt, v' and w' the finite differences of
      the measured v and w over each step. Under a sigma held over the step (the ideal
      backend, every kind but lbcs) that is exactly the integral of |sigma|^2; under lbcs on
      the ideal backend it is the period average of its continuous sigma; on MuJoCo it is the
      acceleration the actuators delivered.
    """

    def __init__(self, m: int) -> None:
        self.steps = 0
        self.path_length = np.zeros(m)
        self.close_steps = np.zeros(m, dtype=int)
        self.stall_time = np.zeros(m)
        self.effort = np.zeros(m)
        self._t: float | None = None
        self._state: np.ndarray | None = None

    def update(self, t: float, car_state: np.ndarray, nearest: np.ndarray,
               outside: np.ndarray) -> None:
        """One step: cars (m, 5), clearance to the nearest boid or car (m,), whether each
        car is outside its target tolerance (m,)."""
        if self._t is not None and t > self._t:
            dt = t - self._t
            step = car_state[:, :2] - self._state[:, :2]
            self.path_length += np.hypot(step[:, 0], step[:, 1])
            rate = (car_state[:, 3:5] - self._state[:, 3:5]) / dt
            self.effort += (rate[:, 0] ** 2 + rate[:, 1] ** 2) * dt
            self.stall_time += dt * ((np.abs(car_state[:, 3]) < STALL_SPEED) & outside)
        self.steps += 1
        self.close_steps += nearest < DISCOMFORT_CLEARANCE
        self._t, self._state = t, np.array(car_state, dtype=float)

    def summary(self) -> list[dict]:
        """Per car: path_length, discomfort, stall_time, control_effort."""
        steps = max(self.steps, 1)
        return [{"path_length": float(self.path_length[k]),
                 "discomfort": float(self.close_steps[k] / steps),
                 "stall_time": float(self.stall_time[k]),
                 "control_effort": float(self.effort[k])} for k in range(len(self.effort))]


def _clearance(half_gap: np.ndarray, radius_sum: np.ndarray) -> np.ndarray:
    """Disk clearance from a pair potential (|a - b|^2 - r^2) / 2 (docs/math.md's M, Q, S)."""
    return np.sqrt(np.maximum(2.0 * half_gap + radius_sum * radius_sum, 0.0)) - radius_sum


def _overlapping_boid_pairs(boid_pos: np.ndarray,
                            radius: np.ndarray) -> list[tuple[int, int, float]]:
    """(i, j, depth) for every pair of boid disks that overlap (KD-tree, slow path)."""
    tree = cKDTree(boid_pos)
    pairs = tree.query_pairs(2.0 * float(radius.max()), output_type="ndarray")
    depth = (radius[pairs[:, 0]] + radius[pairs[:, 1]]
             - np.linalg.norm(boid_pos[pairs[:, 0]] - boid_pos[pairs[:, 1]], axis=1))
    return [(int(i), int(j), float(d)) for (i, j), d in zip(pairs, depth, strict=True) if d >= 0]


def _finite_or_none(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None
