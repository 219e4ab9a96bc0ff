"""What `validate` warns about: a valid scenario that will probably not run as meant
(docs/scenarios.md, "Warnings"). Each warning is one line naming the file and the key path.

    for line in scenario_warnings(scenario): print(f"warning: {line}")

- A car whose damping rides its speed barrier: far from its target the attraction asks for
  about distance / delta_k1 of speed, so with delta_k1 < distance / (RIDE_FRACTION v_max) the
  car is pinned just below v_max (U_k1) until it is almost on the target, then overshoots;
  in MuJoCo a transient then carries v across v_max and the run stops. The line gives the
  delta_k1 that would not.
- A heading (start or target theta) outside [-2 pi, 2 pi]: radians are meant, and 90 is
  almost surely degrees; the car would turn 14 times around to reach it.
- A swarm drawn around `center` with `spread` whose SPREAD_REACH-spread circle reaches a car's
  start disk: some seeds put a boid inside the disk (a start outside the domain of L, refused)
  or so close that the car starts on a barrier.
"""

from __future__ import annotations

import math

import numpy as np

from .spec import Scenario

RIDE_FRACTION = 0.8  # cruise below this fraction of v_max
HEADING_LIMIT = 2 * math.pi
SPREAD_REACH = 2.0  # spreads from the centre (a 2-D Gaussian puts 13.5 % of boids beyond)


def scenario_warnings(scenario: Scenario) -> list[str]:
    """One line per warning, `source: key path: message`, in file order."""
    lines = [*_speed_barrier(scenario), *_headings(scenario), *_swarm_reach(scenario)]
    return [f"{scenario.source}: {line}" for line in lines]


def _speed_barrier(scenario: Scenario) -> list[str]:
    cars, found = scenario.cars, []
    for k, name in enumerate(cars.names):
        distance = float(np.hypot(*(cars.target[k, :2] - cars.start[k, :2])))
        needed = distance / (RIDE_FRACTION * cars.v_max[k])
        if cars.delta[k, 0] < needed:
            found.append(f"cars[{k}].gains.delta: {cars.delta[k, 0]:g} makes car {name} ride "
                         f"its speed barrier over its {distance:.3g} to the target at v_max "
                         f"{cars.v_max[k]:g} (delta >= {math.ceil(needed * 10) / 10:g} would "
                         f"not: distance / ({RIDE_FRACTION:g} v_max))")
    return found


def _headings(scenario: Scenario) -> list[str]:
    cars, found = scenario.cars, []
    for key, poses in (("start", cars.start), ("target", cars.target)):
        for k in range(cars.count):
            theta = float(poses[k, 2])
            if abs(theta) > HEADING_LIMIT:
                found.append(f"cars[{k}].{key}: heading {theta:g} is outside [-2 pi, 2 pi] "
                             f"(radians; {theta:g} degrees would be {math.radians(theta):.4g})")
    return found


def _swarm_reach(scenario: Scenario) -> list[str]:
    raw_swarms = (scenario.raw or {}).get("swarms") or []
    cars, boids, found = scenario.cars, scenario.boids, []
    for s, swarm in enumerate(raw_swarms):
        if "spread" not in swarm or "center" not in swarm:
            continue  # listed positions: the validator already checked each against the cars
        spread, center = float(swarm["spread"]), np.asarray(swarm["center"], dtype=float)
        members = boids.swarm_index == s
        rb = float(boids.radius[members].max()) if members.any() else 0.0
        for k, name in enumerate(cars.names):
            gap = float(np.hypot(*(cars.start[k, :2] - center))) - cars.radius[k] - rb
            if gap < SPREAD_REACH * spread:
                found.append(f"swarms[{s}].spread: {spread:g} around {center.tolist()} reaches "
                             f"car {name}'s start disk ({gap:.3g} from it, under "
                             f"{SPREAD_REACH:g} spreads): some seeds put a boid inside it or "
                             "on its barrier")
    return found
