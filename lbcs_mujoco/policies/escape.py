"""Switched sub-goals for held cars (`controller.params.escape`, docs/math.md "Leaving
equilibria").

    escape = Escape(controller, dt, 3.0, scenario.cars.target_tolerance, (width, height))
    law = escape.update(t, car_state, boid_pos, scenario_L)  # the law of the cars' modes now
    escape.describe()        # per car: its switches and sub-goals; the log of every switch

Each car is in one of two modes: aiming at its target (mode 0, the scenario's L) or at a
sub-goal (mode 1, the same L with that car's target replaced). A car in mode 0 that has been
held (|v| < 5 % of v_max, |w| < 5 % of w_max) for `dwell` seconds (counted in whole control
periods, ceil(dwell / dt)) outside twice its target tolerance switches to a sub-goal:
AHEAD_RADII car radii ahead and SIDE_RADII to the side, away from the nearby boids' centroid;
it switches back once it is within its tolerance of the sub-goal or has been held there for
`dwell` seconds (then its next sub-goal is on the other side). Each car has its own hold
timer, reset by its own switches only. A car leaves for a sub-goal at most SUB_GOALS_PER_CAR
times (the switch budget): after its last return it stays in mode 0, so every car switches
at most 2 SUB_GOALS_PER_CAR times, and at most 2 floor(t / dwell) times by time t (each
departure needs `dwell` seconds of holding since the car's last switch; a return can come
sooner, on reaching the sub-goal). Within a mode the law is the exact gradient law of that
mode's L; across a switch the scenario's L may rise: the guarantee is per mode, and the log
gives the scenario's L at each switch.

With `around` a > 0 (`controller.params.escape_around`, docs/math.md "Leaving equilibria") a
car also leaves as soon as its straight path to the target is blocked, not only once held: by
a boid `on_path` within LOOK_RADII car radii whose swarm stands on the path (`on_the_path`:
its centroid in the car's sweep), or by another car coming towards it or standing within
CAR_LOOK times that. (A stray of a swarm centred beside the path is drawn off it; a car that
left returns only on a path clear of every boid, whatever its swarm.) Its sub-goal goes
beside what blocks it (`blocking_cluster`), `a` clear of the cluster's outermost member,
level with its median member along the path, on the right (traffic's rule, so two cars
meeting head on pass each other): always beside cars, beside boids where the right is clear
of them. It returns on coming within max(tolerance, rv) of the sub-goal, once held there for
`dwell` seconds, or, when it left on a block, once its path is clear with CLEAR_WIDENING
times the margin. The budget is the same, so every car still switches at most
2 SUB_GOALS_PER_CAR times; a departure on a block needs no holding, so the 2 floor(t / dwell)
bound is the held rule's.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

HOLD_FRACTION = 0.05  # held: |v| and |w| below this fraction of v_max, w_max
AHEAD_RADII, SIDE_RADII = 4.0, 4.0  # the sub-goal's offset in car radii: forward, sideways
NEAR_RADII = 8.0  # boids within this many car radii choose the side
SUB_GOALS_PER_CAR = 4  # the switch budget: departures to a sub-goal per car and run
LOOK_RADII = 8.0  # under `around`: a boid on the path this many car radii ahead blocks it
CLEAR_WIDENING = 2.0  # a path is clear (to return) with twice the margin that blocks it
CAR_LOOK = 2.0  # an oncoming car closes at up to twice a car's speed: seen twice as far
ONCOMING_COS = 0.5  # a car moving within 60 degrees of head on along the path can block it


class Escape:
    """The mode of each car and the controller that drives them in those modes."""

    def __init__(self, controller, dt: float, dwell: float, tolerance: np.ndarray,
                 workspace: tuple[float, float], boid_radius: np.ndarray | None = None,
                 around: float = 0.0, swarm_index: np.ndarray | None = None) -> None:
        """`around` a > 0: a car also leaves on a blocked path, for a sub-goal beside what
        blocks it, a clear of it (module docstring; `boid_radius` (n,) the boids' radii,
        `swarm_index` (n,) their swarms, all one swarm if not given); 0: the held rule alone,
        with the fixed offset."""
        if around > 0 and boid_radius is None:
            raise ValueError("escape around a cluster needs the boids' radii")
        self.controller, self.dt, self.dwell = controller, dt, dwell
        self.around = around
        self.boid_radius = np.zeros(0) if boid_radius is None \
            else np.asarray(boid_radius, dtype=float)
        self.swarm_index = np.zeros(len(self.boid_radius), dtype=int) if swarm_index is None \
            else np.asarray(swarm_index, dtype=int)
        self.dwell_periods = max(1, int(np.ceil(dwell / dt - 1e-9)))
        self.tolerance = np.asarray(tolerance, dtype=float)
        self.hold = HOLD_FRACTION * np.stack([controller.v_max, controller.w_max], axis=1)
        self.rv = controller.rv
        # within this of its sub-goal a car has reached it: its tolerance, under `around` at
        # least its radius (a waypoint to pass, not a pose to stop at)
        self.reach = np.maximum(self.tolerance, self.rv) if around > 0 else self.tolerance
        self.names = list(controller.car_names)
        self.low = self.rv[:, None] * 1.5 + np.zeros((1, 2))
        self.high = np.array(workspace)[None, :] - self.low
        self.reset()

    def reset(self) -> None:
        m = len(self.controller.target)
        self.goal = np.array(self.controller.target, dtype=float)
        self.escaping = np.zeros(m, dtype=bool)
        self.held_periods = np.zeros(m, dtype=int)  # whole control periods held, per car
        self.side = np.zeros(m)  # 0: not chosen yet, else +1 / -1
        self.failed = np.zeros(m, dtype=bool)  # the last sub-goal was not reached
        self.departures = np.zeros(m, dtype=int)  # switches 0 -> 1, per car
        self.switches = np.zeros(m, dtype=int)  # switches either way, per car
        self.left_blocked = np.zeros(m, dtype=bool)  # under `around`: left on a block
        self._motion = np.zeros((m, 2))  # per car sign(v) (cos, sin) at the instant
        self._standing = np.zeros(m, dtype=bool)  # ... and whether it stands
        self.log: list[dict[str, Any]] = []
        self._law = self.controller

    @property
    def law(self):
        """The controller of the cars' current modes (the scenario's while none escapes)."""
        return self._law

    def update(self, t: float, car_state: np.ndarray, boid_pos: np.ndarray,
               scenario_L: Callable[[], float]):
        """Apply the switching rule at this sample instant; the controller of the modes now.
        `scenario_L` gives the scenario's L at this state (called only when a car switches,
        for the log)."""
        target = self.controller.target
        p = car_state[:, :2]
        if self.around > 0 and len(car_state) > 1:  # a lone car has no car in its way
            self._can_block_at(car_state)
        held = np.all(np.abs(car_state[:, 3:5]) < self.hold, axis=1)
        self.held_periods = np.where(held, self.held_periods + 1, 0)
        switched: list[tuple[int, int, int, str]] = []  # car, from, to, why
        for k in range(len(p)):
            timed_out = self.held_periods[k] >= self.dwell_periods
            if not self.escaping[k]:
                far = np.hypot(*(p[k] - target[k, :2])) > 2.0 * self.tolerance[k]
                if not far or self.departures[k] >= SUB_GOALS_PER_CAR:
                    continue
                blocked = not timed_out and self.around > 0 \
                    and self._blocked(k, car_state, target[k], boid_pos)
                if timed_out or blocked:
                    self.goal[k] = self._sub_goal(k, car_state, target[k], boid_pos)
                    self.escaping[k] = True
                    self.departures[k] += 1
                    self.left_blocked[k] = blocked
                    switched.append((k, 0, 1, "blocked" if blocked else "held"))
                continue
            reached = np.hypot(*(p[k] - self.goal[k, :2])) <= self.reach[k]
            clear = not (reached or timed_out) and self.left_blocked[k] \
                and not self._blocked(k, car_state, target[k], boid_pos, widen=CLEAR_WIDENING,
                                      clear=True)
            if reached or timed_out or clear:
                self.goal[k] = target[k]
                self.escaping[k] = False
                self.failed[k] = timed_out and not reached
                switched.append((k, 1, 0, "reached the sub-goal" if reached else
                                 "path clear" if clear else "held"))
        if switched:
            L = float(scenario_L())
            for k, before, after, why in switched:
                self.held_periods[k] = 0  # this car's timer only
                self.switches[k] += 1
                self.log.append({"t": t, "car": self.names[k], "from": before, "to": after,
                                 "why": why, "scenario_L": L,
                                 "sub_goal": self.goal[k].tolist() if after else None})
            self._law = self.controller.retargeted(self.goal.copy()) if self.escaping.any() \
                else self.controller
        return self._law

    def describe(self) -> dict[str, Any]:
        """The report's view: the rule's constants, per car its switches and sub-goals and the
        scenario's L at each exit from mode 0 and each re-entry, and the whole log."""
        per_car = {}
        for k, name in enumerate(self.names):
            own = [entry for entry in self.log if entry["car"] == name]
            per_car[name] = {
                "switches": int(self.switches[k]), "sub_goals": int(self.departures[k]),
                "L_at_exit": [e["scenario_L"] for e in own if e["to"] == 1],
                "L_at_reentry": [e["scenario_L"] for e in own if e["to"] == 0]}
        return {"dwell_s": self.dwell, "dwell_periods": self.dwell_periods,
                "sub_goals_per_car": SUB_GOALS_PER_CAR, "around": self.around,
                "switches": int(self.switches.sum()),
                "per_car": per_car, "log": self.log}

    def _blocked(self, k: int, car_state: np.ndarray, target: np.ndarray,
                 boid_pos: np.ndarray, widen: float = 1.0, clear: bool = False) -> bool:
        """Whether car k's straight path to `target` is blocked (the margin `around` times
        `widen`): by a boid `on_path` within LOOK_RADII radii whose swarm stands on the path
        (`on_the_path`; with `clear`, the test for returning, by any boid on it), or by
        another car that can block it (`_blocking_cars`) within CAR_LOOK times that
        (`path_blocked`)."""
        p, rv = car_state[k, :2], self.rv[k]
        ahead, distance = towards(p, target)
        margin = widen * self.around
        look = min(distance, LOOK_RADII * rv)
        if self._boids_in_the_way(boid_pos - p, rv, margin, ahead, look, look,
                                  any_swarm=clear).any():
            return True
        return self._cars_in_the_way(k, car_state, ahead, distance, margin) is not None

    def _boids_in_the_way(self, relative: np.ndarray, rv: float, margin: float,
                          ahead: np.ndarray, length: float, look: float,
                          any_swarm: bool = False) -> np.ndarray:
        """(n,) bool: the boids `on_path` within `length` whose swarm stands on the path
        within `look` (`on_the_path`); with `any_swarm`, every boid on the path."""
        hit = on_path(relative, self.boid_radius, rv, margin, ahead, length)
        if not any_swarm and hit.any():
            hit &= on_the_path(relative, self.boid_radius, self.swarm_index, rv, margin, ahead,
                               look)
        return hit

    def _cars_in_the_way(self, k: int, car_state: np.ndarray, ahead: np.ndarray,
                         distance: float, margin: float
                         ) -> tuple[np.ndarray, np.ndarray] | None:
        """The cars that can block car k (`_blocking_cars`) and their radii, where one of them
        is on its path (`path_blocked`, `margin`) within CAR_LOOK LOOK_RADII radii; else
        None."""
        p, rv = car_state[k, :2], self.rv[k]
        cars, radii = self._blocking_cars(k, car_state, ahead)
        if path_blocked(cars - p, radii, rv, margin, ahead,
                        min(distance, CAR_LOOK * LOOK_RADII * rv)):
            return cars, radii
        return None

    def _can_block_at(self, car_state: np.ndarray) -> None:
        """Each car's direction of motion sign(v) (cos theta, sin theta) and whether it stands
        (|v| below the hold speed) at this sample instant, for `_blocking_cars`."""
        v, theta = car_state[:, 3], car_state[:, 2]
        self._motion = np.sign(v)[:, None] * np.column_stack([np.cos(theta), np.sin(theta)])
        self._standing = np.abs(v) < self.hold[:, 0]

    def _blocking_cars(self, k: int, car_state: np.ndarray,
                       ahead: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The positions and radii of the cars that can block car k on its path along the
        unit `ahead`: every other car coming towards it (moving within 60 degrees of head on)
        or standing (|v| below the hold speed); a car crossing or going its way clears the
        path by itself. The cars' motion is that of the instant `_can_block_at` was last
        given (`update` gives it each instant first)."""
        if len(car_state) == 1:
            return car_state[:0, :2], self.rv[:0]
        can_block = self._standing | (self._motion @ ahead <= -ONCOMING_COS)
        can_block[k] = False
        return car_state[can_block, :2], self.rv[can_block]

    def _sub_goal(self, k: int, car_state: np.ndarray, target: np.ndarray,
                  boid_pos: np.ndarray) -> np.ndarray:
        """(x, y, heading): beside what blocks car k under `around` (`_around`), else
        AHEAD_RADII radii forward and SIDE_RADII to the side, away from the nearby boids
        (alternating on later switches); inside the walls; the heading faces the target."""
        p = car_state[k, :2]
        ahead, distance = towards(p, target)
        normal = np.array([-ahead[1], ahead[0]])
        xy = self._around(k, car_state, ahead, normal, distance, boid_pos) \
            if self.around > 0 else None
        if xy is None:
            xy = self._beside(k, p, ahead, normal, boid_pos)
        heading = np.arctan2(*(target[:2] - xy)[::-1])
        # the nearest angle to the car's own heading target (theta is not wrapped in G)
        heading += 2 * np.pi * np.round((target[2] - heading) / (2 * np.pi))
        return np.array([xy[0], xy[1], heading])

    def _around(self, k: int, car_state: np.ndarray, ahead: np.ndarray, normal: np.ndarray,
                distance: float, boid_pos: np.ndarray) -> np.ndarray | None:
        """The sub-goal beside what blocks car k (module docstring): where a car blocks its
        path, on the right of the cluster of blocking cars (the left after a missed
        sub-goal); else beside the cluster of boids that blocks it, on the right where that
        point is clear of the cluster (else the left; after a missed sub-goal the other side
        than the last). None where nothing blocks the path (no car, no boid of a swarm
        standing on it: `on_the_path`)."""
        p, rv = car_state[k, :2], self.rv[k]
        in_the_way = self._cars_in_the_way(k, car_state, ahead, distance, self.around)
        if in_the_way is not None:
            cars, radii = in_the_way
            relative = cars - p
            member = blocking_cluster(relative, radii, rv, self.around,
                                      on_path(relative, radii, rv, self.around, ahead, distance))
            points, _ = self._beside_cluster(k, p, ahead, normal, distance, cars[member],
                                             radii[member])
            self.side[k] = 1.0 if self.failed[k] else -1.0
            return points[self.side[k]]
        relative = boid_pos - p
        seeds = self._boids_in_the_way(relative, rv, self.around, ahead, distance,
                                       min(distance, LOOK_RADII * rv))
        member = blocking_cluster(relative, self.boid_radius, rv, self.around, seeds)
        if not member.any():
            return None
        points, clear = self._beside_cluster(k, p, ahead, normal, distance, boid_pos[member],
                                             self.boid_radius[member])
        if self.failed[k]:
            self.side[k] = -self.side[k]
        else:
            self.side[k] = -1.0 if clear[-1.0] or not clear[1.0] else 1.0
        return points[self.side[k]]

    def _beside_cluster(self, k: int, p: np.ndarray, ahead: np.ndarray, normal: np.ndarray,
                        distance: float, members: np.ndarray, radii: np.ndarray
                        ) -> tuple[dict[float, np.ndarray], dict[float, bool]]:
        """Per side s (+1 left, -1 right) the point `around` + rv beyond max_i (s l_i + r_i)
        over the cluster's `members` (l_i their lateral offsets from the path, r_i their
        radii), level with their median along the path (at least 2 rv ahead, at most the
        target's distance), clipped to the walls; and whether it is clear of them (every
        disk clearance above rv)."""
        rv = self.rv[k]
        relative = members - p
        along, lateral = relative @ ahead, relative @ normal
        level = float(np.clip(np.median(along), 2.0 * rv, distance))
        points, clear = {}, {}
        for side in (1.0, -1.0):
            offset = max(float(np.max(side * lateral + radii)), 0.0) + rv + self.around
            points[side] = np.clip(p + level * ahead + side * offset * normal, self.low[k],
                                   self.high[k])
            clear[side] = bool(np.all(np.hypot(*(members - points[side]).T) - radii > rv))
        return points, clear

    def _beside(self, k: int, p: np.ndarray, ahead: np.ndarray, normal: np.ndarray,
                boid_pos: np.ndarray) -> np.ndarray:
        """AHEAD_RADII radii forward and SIDE_RADII to the side, away from the nearby boids'
        centroid (alternating on later switches), inside the walls."""
        if self.side[k] == 0:
            near = boid_pos[np.hypot(*(boid_pos - p).T) < NEAR_RADII * self.rv[k]] \
                if len(boid_pos) else boid_pos
            lateral = float(np.dot(p - near.mean(axis=0), normal)) if len(near) else 1.0
            self.side[k] = 1.0 if lateral >= 0 else -1.0
        elif self.failed[k]:
            self.side[k] = -self.side[k]
        offset = self.rv[k] * (AHEAD_RADII * ahead + SIDE_RADII * self.side[k] * normal)
        return np.clip(p + offset, self.low[k], self.high[k])


def towards(p: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, float]:
    """The unit vector from `p` to `target`'s position and the distance (at least 1e-12)."""
    ahead = target[:2] - p
    distance = max(float(np.hypot(*ahead)), 1e-12)
    return ahead / distance, distance


def on_path(relative: np.ndarray, radius: np.ndarray, rv: float, margin: float,
            ahead: np.ndarray, distance: float) -> np.ndarray:
    """(n,) bool: the boids on the straight path of a car at the origin of `relative` (boid
    positions minus the car's), `distance` along the unit `ahead`: ahead of the car, short of
    `distance` + rv, laterally within rv + rb_i + margin / 2 (the car's sweep with half the
    clearance `margin`: a lane the car passes with less than that is not blocked)."""
    along = relative @ ahead
    lateral = relative @ np.array([-ahead[1], ahead[0]])
    return (along > 0) & (along < distance + rv) & \
        (np.abs(lateral) < rv + radius + 0.5 * margin)


def path_blocked(relative: np.ndarray, radius: np.ndarray, rv: float, margin: float,
                 ahead: np.ndarray, distance: float) -> bool:
    """Whether any boid is `on_path`."""
    return bool(len(relative)) and bool(on_path(relative, radius, rv, margin, ahead,
                                                distance).any())


def on_the_path(relative: np.ndarray, radius: np.ndarray, swarm: np.ndarray, rv: float,
                margin: float, ahead: np.ndarray, look: float) -> np.ndarray:
    """(n,) bool: the boids whose swarm stands on the straight path (docs/math.md, "Leaving
    equilibria"): the swarm's centroid c_s (`swarm` gives each boid's) within the car's sweep
    as `on_path` takes a boid of the swarm's largest radius, laterally within
    rv + max rb_s + margin / 2, and ahead between -R_s and look + rv + R_s (R_s its members'
    RMS distance from c_s: a swarm whose body reaches the look-ahead). Each boid is drawn to
    its swarm's centroid (eq. 3), so one on the path of a swarm centred off it is drawn off
    the path as the car comes; a swarm centred on the path is not."""
    count = np.maximum(np.bincount(swarm), 1)
    centroid = np.column_stack([np.bincount(swarm, relative[:, 0]),
                                np.bincount(swarm, relative[:, 1])]) / count[:, None]
    spread = np.sqrt(np.bincount(swarm, np.sum((relative - centroid[swarm]) ** 2, axis=1))
                     / count)
    largest = np.zeros(len(count))
    np.maximum.at(largest, swarm, radius)
    along = centroid @ ahead
    lateral = centroid @ np.array([-ahead[1], ahead[0]])
    standing = (along > -spread) & (along < look + rv + spread) \
        & (np.abs(lateral) < rv + largest + 0.5 * margin)
    return standing[swarm]


def blocking_cluster(relative: np.ndarray, radius: np.ndarray, rv: float, margin: float,
                     seeds: np.ndarray) -> np.ndarray:
    """(n,) bool: the disks (boids, cars) that block a car at the origin of `relative`: the
    `seeds` (those on its path that block it) and every disk linked to them by a gap narrower
    than the car's disk with `margin` on each side, 2 (rv + margin)."""
    if not len(relative):
        return np.zeros(0, dtype=bool)
    member = seeds.copy()
    gaps = np.hypot(*(relative[:, None, :] - relative[None, :, :]).transpose(2, 0, 1)) \
        - radius[:, None] - radius[None, :]
    linked = gaps < 2.0 * (rv + margin)
    frontier = member.copy()
    while frontier.any():
        frontier = linked[frontier].any(axis=0) & ~member
        member |= frontier
    return member
