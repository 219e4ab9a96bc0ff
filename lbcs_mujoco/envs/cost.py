"""The safety cost of one control step, per car, Safety-Gymnasium style (docs/python-and-rl.md,
"Safety cost"): what both environments put in `info["cost"]`.

    cost = StepCost(sim)             # after every sim.reset(...)
    sim.step(sigma=...)
    kinds = cost.step()              # (m, 5) bool: the kinds below, per car, for this step
    kinds.any(axis=1)                # the cost: 1 for a step with any of them
    info.update(cost_info(kinds[k]))  # "cost" and "cost_<kind>" of car k
    table = cost_table(state_kinds(sim))   # (m, 6) float: the same entries, COST_KEYS order
    cost.fold_into(table)            # with this step's contacts and stop, in place

The kinds (COST_KINDS), each judged on the state the step ended in, as the report's checks
judge every control step (monitor.Monitor, report.claims):

- contact: MuJoCo recorded a new contact of one of the car's bodies with a boid, another car
  or a wall during the step (never on ode, which has no contacts);
- overlap: the car's protective disk overlaps a boid's or another car's: clearance
  |p_k - b_i| - (rv_k + rb_i) <= 0 (from the evaluation's S and M, as the monitor has it);
- wall: the protective disk crosses a wall, min WV_ks <= 0;
- bound_i: |v| >= v_max (the paper's bound i, the report's bound_i claim);
- bound_ii: the steering angle atan(P w / v) beyond phi_max by more than
  monitor.STEER_TOLERANCE while |v| >= monitor.STANDSTILL_SPEED (the report's bound_ii), or
  |w| >= w_max (the paper's bound ii ends in |w| < v_max / rho_min).

A step that stops the run because the state left the domain of L keeps the last valid state,
so the stop's term says what it would have broken: `car A right wall` is a wall for A, `car A
speed bound` bound_i, `car A yaw-rate bound` bound_ii, `cars A-B overlap` and `boid 3 - car A
overlap` an overlap for the cars named. A stop on the noisy measured state alone (sensor
faults) costs nothing: the true state is inside.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..lbcs.kinematics import steering_angle
from ..record.monitor import STANDSTILL_SPEED, STEER_TOLERANCE, wall_clearance
from ..simulation import Simulation

COST_KINDS = ("contact", "overlap", "wall", "bound_i", "bound_ii")
CONTACT, OVERLAP, WALL, BOUND_I, BOUND_II = range(len(COST_KINDS))
COST_KEYS = ("cost", *(f"cost_{kind}" for kind in COST_KINDS))  # an info's cost entries
DISTANCE = len(COST_KEYS)  # the environments' judge tables: COST_KEYS, then the distance
WALL_NAMES = ("left", "bottom", "right", "top")  # controller.domain_violation's order
SENSOR_STOP = "sensor noise"  # the stop reason of a measured state outside the domain


class StepCost:
    """The cost kinds of each control step of `sim` (module docstring). Make one after each
    `sim.reset(...)`: it counts MuJoCo's contact events from there."""

    def __init__(self, sim: Simulation) -> None:
        self.sim = sim
        scenario = sim.scenario
        cars = scenario.cars
        self._prefixes = tuple(f"{name}/" for name in cars.names)
        self._stop_terms = _stop_terms(cars.names)
        self._boid_overlaps = {f"car {name} overlap": k for k, name in enumerate(cars.names)}
        self._events_seen = 0

    def step(self, from_state: np.ndarray | None = None) -> np.ndarray:
        """(m, 5) bool: the kinds of each car for the step just taken. `from_state`: the
        state's kinds if already computed, else `state_kinds`."""
        kinds = state_kinds(self.sim) if from_state is None else from_state
        for k, kind in self._step_events():
            kinds[k, kind] = True
        return kinds

    def fold_into(self, table: np.ndarray) -> None:
        """Add the step's contact and stop kinds to `table` (m, 6 or more), a `cost_table`
        of the state's kinds in its first columns: the kind's column and the cost column
        become 1.0."""
        for k, kind in self._step_events():
            table[k, 1 + kind] = table[k, 0] = 1.0

    def _step_events(self) -> list[tuple[int, int]]:
        """The (car, kind) pairs the step just taken adds to the state's kinds: MuJoCo's new
        contacts, and the term of a stop on the domain of L (module docstring)."""
        sim = self.sim
        found: list[tuple[int, int]] = []
        collisions = sim.collisions
        if collisions is not None and len(collisions) > self._events_seen:
            for event in collisions[self._events_seen:]:
                for k, prefix in enumerate(self._prefixes):
                    if event["body1"].startswith(prefix) or event["body2"].startswith(prefix):
                        found.append((k, CONTACT))
            self._events_seen = len(collisions)
        reason = sim.stop_reason
        if reason is not None and not reason.startswith(SENSOR_STOP):
            found += self._stop_kinds(reason.rpartition(": ")[2])
        return found

    def _stop_kinds(self, term: str) -> list[tuple[int, int]]:
        """The (car, kind) pairs a domain term costs (module docstring)."""
        found = self._stop_terms.get(term)
        if found is not None:
            return found
        head, separator, tail = term.partition(" - ")  # boid 3 - car A overlap
        if separator and head.startswith("boid ") and head[5:].isdigit() \
                and tail in self._boid_overlaps:
            return [(self._boid_overlaps[tail], OVERLAP)]
        return []


def state_kinds(sim: Simulation) -> np.ndarray:
    """(m, 5) bool: the overlap, wall, bound_i and bound_ii kinds the simulation's current
    state shows (module docstring); contact is left False."""
    scenario, state, ev = sim.scenario, sim.car_state, sim.evaluation
    cars = scenario.cars
    kinds = np.zeros((cars.count, len(COST_KINDS)), dtype=bool)
    if scenario.boids.count:  # S_ik <= 0: clearance sqrt(2 S + r^2) - r <= 0
        kinds[:, OVERLAP] = (ev.S_raw <= 0).any(axis=0)
    if cars.count > 1:
        kinds[:, OVERLAP] |= (ev.M_raw <= 0).any(axis=1)
    kinds[:, WALL] = wall_clearance(state[:, :2], cars.radius, scenario.width,
                                    scenario.height) <= 0
    v, w = state[:, 3], state[:, 4]
    kinds[:, BOUND_I] = np.abs(v) >= cars.v_max
    steer = np.abs(steering_angle(state, cars.wheelbase)) / cars.phi_max
    kinds[:, BOUND_II] = ((np.abs(v) >= STANDSTILL_SPEED) & (steer > 1 + STEER_TOLERANCE)) \
        | (np.abs(w) >= cars.w_max)
    return kinds


def cost_table(kinds: np.ndarray) -> np.ndarray:
    """(m, 6) float: each car's info entries COST_KEYS for its kinds (m, 5): `cost` (1.0 where
    any kind is set) and each kind's 1.0 or 0.0, as `cost_info` gives them."""
    table = np.zeros((len(kinds), len(COST_KEYS)))
    table[:, 1:] = kinds
    table[:, 0] = kinds.any(axis=1)
    return table


def _stop_terms(names: tuple[str, ...]) -> dict[str, list[tuple[int, int]]]:
    """The domain terms (controller.domain_violation's wording) of the cars' own barriers,
    each with the (car, kind) pairs it costs."""
    terms: dict[str, list[tuple[int, int]]] = {}
    for k, name in enumerate(names):
        for wall in WALL_NAMES:
            terms[f"car {name} {wall} wall"] = [(k, WALL)]
        terms[f"car {name} speed bound"] = [(k, BOUND_I)]
        terms[f"car {name} yaw-rate bound"] = [(k, BOUND_II)]
        for l, other in enumerate(names):
            if l != k:
                terms[f"cars {name}-{other} overlap"] = [(k, OVERLAP), (l, OVERLAP)]
    return terms


def collided_now(kinds: Sequence[bool], backend: str) -> bool:
    """Whether a car with these kinds (5, a row of StepCost.step) collided: a MuJoCo contact
    on mujoco; on ode, which has no contacts, an overlap or a wall crossing of its disk."""
    if backend == "mujoco":
        return bool(kinds[CONTACT])
    return bool(kinds[OVERLAP] or kinds[WALL])


def cost_info(kinds: Sequence[bool]) -> dict[str, float]:
    """The info entries of one car's step, as Safety-Gymnasium names them: `cost` (1.0 for a
    step with any kind, else 0.0) and `cost_<kind>` for each kind (1.0 or 0.0)."""
    contact, overlap, wall, bound_i, bound_ii = kinds
    return {"cost": 1.0 if contact or overlap or wall or bound_i or bound_ii else 0.0,
            "cost_contact": float(contact), "cost_overlap": float(overlap),
            "cost_wall": float(wall), "cost_bound_i": float(bound_i),
            "cost_bound_ii": float(bound_ii)}
