"""Switched sub-goals for held cars (`controller.params.escape`, docs/math.md "Leaving
equilibria").

    escape = Escape(controller, dt, 3.0, scenario.cars.target_tolerance, (width, height))
    law = escape.update(car_state, boid_pos)    # the controller whose law drives the cars now

Each car is in one of two modes: aiming at its target (mode 0, the scenario's L) or at a
sub-goal (mode 1, the same L with that car's target replaced). A car in mode 0 that has been
held (|v| < 5 % of v_max, |w| < 5 % of w_max) for `dwell` seconds outside twice its target
tolerance switches to a sub-goal: AHEAD_RADII car radii ahead and SIDE_RADII to the side,
away from the nearby boids' centroid; it switches back once it is within its tolerance of the
sub-goal or has been held there for `dwell` seconds (then its next sub-goal is on the other
side). Within a mode the law is the exact gradient law of that mode's L, so that L does not
rise; every switch needs `dwell` seconds of holding first, so a run of length T switches at
most T / dwell times per car (no chattering). Across a switch the scenario's L may rise: the
guarantee is per mode.
"""

from __future__ import annotations

import numpy as np

HOLD_FRACTION = 0.05  # held: |v| and |w| below this fraction of v_max, w_max
AHEAD_RADII, SIDE_RADII = 4.0, 4.0  # the sub-goal's offset in car radii: forward, sideways
NEAR_RADII = 8.0  # boids within this many car radii choose the side


class Escape:
    """The mode of each car and the controller that drives them in those modes."""

    def __init__(self, controller, dt: float, dwell: float, tolerance: np.ndarray,
                 workspace: tuple[float, float]) -> None:
        self.controller, self.dt, self.dwell = controller, dt, dwell
        self.tolerance = np.asarray(tolerance, dtype=float)
        self.hold = HOLD_FRACTION * np.stack([controller.v_max, controller.w_max], axis=1)
        self.rv = controller.rv
        self.low = self.rv[:, None] * 1.5 + np.zeros((1, 2))
        self.high = np.array(workspace)[None, :] - self.low
        self.reset()

    def reset(self) -> None:
        self.goal = np.array(self.controller.target, dtype=float)
        self.escaping = np.zeros(len(self.goal), dtype=bool)
        self.held_for = np.zeros(len(self.goal))
        self.side = np.zeros(len(self.goal))  # 0: not chosen yet, else +1 / -1
        self.failed = np.zeros(len(self.goal), dtype=bool)  # the last sub-goal was not reached
        self.switches = 0
        self._law = self.controller

    def update(self, car_state: np.ndarray, boid_pos: np.ndarray):
        """Apply the switching rule at this state; the controller of the current modes."""
        target = self.controller.target
        p = car_state[:, :2]
        held = np.all(np.abs(car_state[:, 3:5]) < self.hold, axis=1)
        self.held_for = np.where(held, self.held_for + self.dt, 0.0)
        changed = False
        for k in range(len(p)):
            if not self.escaping[k]:
                far = np.hypot(*(p[k] - target[k, :2])) > 2.0 * self.tolerance[k]
                if far and self.held_for[k] >= self.dwell:
                    self.goal[k] = self._sub_goal(k, p[k], target[k], boid_pos)
                    self.escaping[k], changed = True, True
            elif (reached := np.hypot(*(p[k] - self.goal[k, :2])) <= self.tolerance[k]) \
                    or self.held_for[k] >= self.dwell:
                self.goal[k] = target[k]
                self.escaping[k], changed = False, True
                self.failed[k] = not reached
            if changed:
                self.held_for[k] = 0.0
        if changed:
            self.switches += 1
            self._law = self.controller.retargeted(self.goal.copy()) if self.escaping.any() \
                else self.controller
        return self._law

    def _sub_goal(self, k: int, p: np.ndarray, target: np.ndarray,
                  boid_pos: np.ndarray) -> np.ndarray:
        """(x, y, heading): AHEAD_RADII radii forward and SIDE_RADII to the side, away from the
        nearby boids (alternating on later switches), inside the walls; the heading faces the
        target."""
        ahead = target[:2] - p
        ahead = ahead / max(np.hypot(*ahead), 1e-12)
        normal = np.array([-ahead[1], ahead[0]])
        if self.side[k] == 0:
            near = boid_pos[np.hypot(*(boid_pos - p).T) < NEAR_RADII * self.rv[k]] \
                if len(boid_pos) else boid_pos
            lateral = float(np.dot(p - near.mean(axis=0), normal)) if len(near) else 1.0
            self.side[k] = 1.0 if lateral >= 0 else -1.0
        elif self.failed[k]:
            self.side[k] = -self.side[k]
        offset = self.rv[k] * (AHEAD_RADII * ahead + SIDE_RADII * self.side[k] * normal)
        xy = np.clip(p + offset, self.low[k], self.high[k])
        heading = np.arctan2(*(target[:2] - xy)[::-1])
        # the nearest angle to the car's own heading target (theta is not wrapped in G)
        heading += 2 * np.pi * np.round((target[2] - heading) / (2 * np.pi))
        return np.array([xy[0], xy[1], heading])
