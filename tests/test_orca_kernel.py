"""orca's step compiled (kernels.orca around kernels.rvo2, our port of RVO2's ORCA) against the
reference (the numpy engine: pyrvo, `tracking`, `_near_boids`).

- The port's world, the four walls after RVO2's obstacle tree split their edges, is pyrvo's
  vertex for vertex.
- On the states of recorded orca runs (two cars crossing a swarm, two cars head on beside a
  swarm, a car along a wall into a corner) the compiled sigma is the pyrvo policy's within
  1e-4 relative (float32 both: on these states they agree bit for bit); a port without the
  walls' obstacle lines, or with one pass instead of PASSES, is caught (negative controls),
  so the states exercise the walls and the passes.
- On random crowds packed against the walls (agents overlapping, infeasible linear programs,
  so linearProgram3), one to three doSteps of the port are pyrvo's within 1e-4 relative,
  for the boids' velocities too; the port without the walls (negative control) is not.
- The compiled step's own boid velocity estimate is `BoidVelocityEstimate`'s, through a jump
  back in time (a restart) and a repeated instant; one that keeps its last estimate at a jump
  back (negative control) is not.
- Whole runs of those scenes under either give the same verdicts (arrived, collision-free)
  and minimum clearances within 2e-3.
- Around RVO2: the compiled inputs and tracking law are numpy's bit for bit, and the pyrvo
  calls once per step give the calls per pass bit for bit.
"""

from __future__ import annotations

import numpy as np
import pyrvo
import pytest
import yaml
from conftest import REPO, make_scenario
from test_cbf_solver import CROWD, recorded

from lbcs_mujoco.kernels import orca_inputs, rvo2, tracking_sigma
from lbcs_mujoco.policies import orca
from lbcs_mujoco.policies.orca import OrcaPolicy, _walls
from lbcs_mujoco.policies.tracking import centre_velocity
from lbcs_mujoco.report.summary import build_report
from lbcs_mujoco.scenario.spec import scenario_from_dict
from lbcs_mujoco.simulation import Simulation

ORCA_CROWD = {**CROWD, "time": {"duration": 5, "dt": 0.01}, "controller": {"kind": "orca"}}
# Two cars (radius 1.11) meet head on along the bottom wall, A 0.49 off it, B 1.0 above A:
# passing B pushes A towards the wall.
BY_A_WALL = {"workspace": {"width": 30, "height": 12}, "time": {"duration": 30, "dt": 0.01},
             "controller": {"kind": "orca"},
             "cars": [{"name": "A", "start": [4, 1.6, 0.0], "target": [26, 1.6, 0.0]},
                      {"name": "B", "start": [26, 2.6, 3.1416], "target": [4, 2.6, 3.1416]}],
             "swarms": [{"name": "rock", "radius": 0.3, "positions": [[15, 9]]}]}
RTOL = 1e-4  # the port against pyrvo: float32 round-off, relative to the run's largest sigma


def head_on(duration: float = 25.0):
    raw = yaml.safe_load((REPO / "scenarios" / "challenge" / "head_on.yaml").read_text())
    raw["time"]["duration"] = duration
    raw["controller"] = {"kind": "orca"}
    return scenario_from_dict(raw, "head_on.yaml")


SCENES = {"crowd": lambda: make_scenario(**ORCA_CROWD), "head_on": head_on,
          "by_a_wall": lambda: scenario_from_dict(BY_A_WALL, "wall.yaml")}


class PerPassOrca(OrcaPolicy):
    """RVO2 driven as the calls per pass: every pass sets each car's position and velocity
    and reads every car's velocity back (the plumbing `OrcaPolicy` replaces)."""

    def _velocity_step(self, t, car_state, boid_pos):
        sim, m = self.sim, self.m
        boid_vel = self.boid_velocity.update(t, boid_pos)
        p = car_state[:, :2]
        velocity = centre_velocity(car_state, self.half)
        preferred = self.law.attraction(car_state)
        near = self._near_boids(p, boid_pos)
        self._assign(near, boid_vel)
        near_pos = boid_pos[near].tolist()
        for k in range(m):
            sim.set_agent_pref_velocity(k, tuple(preferred[k]))
        for _ in range(self.passes):
            for k in range(m):
                sim.set_agent_position(k, tuple(p[k]))
                sim.set_agent_velocity(k, tuple(velocity[k]))
            for slot, xy in zip(self.slots, near_pos, strict=False):
                sim.set_agent_position(slot, tuple(xy))
            sim.do_step()
            chosen = [sim.get_agent_velocity(k) for k in range(m)]
            velocity = np.array([[v.x, v.y] for v in chosen])
        return self.law.sigma(car_state, velocity)


class FewerPasses(PerPassOrca):
    passes = orca.PASSES - 1


class OnePassPort(OrcaPolicy):
    """Negative control: the port with one pass instead of PASSES."""

    passes = 1


class WallessPort(OrcaPolicy):
    """Negative control: the port without the walls (no obstacle ORCA lines)."""

    def _compile(self, n):
        super()._compile(n)
        self._world = rvo2.obstacle_world([])


def replay(policy: OrcaPolicy, states: list[tuple]) -> np.ndarray:
    return np.array([policy.act(t, cars, boids) for t, cars, boids in states])


@pytest.fixture(scope="module")
def runs():
    """Each scene's states along its own (compiled) orca run, and the pyrvo policy's sigma."""
    out = {}
    for name, make in SCENES.items():
        scenario = make()
        states = recorded(scenario, every=1)
        params = dict(scenario.controller.params)
        out[name] = scenario, states, replay(OrcaPolicy(scenario, params, "numpy"), states)
    return out


def far_off(sigma: np.ndarray, reference: np.ndarray) -> float:
    """The largest difference relative to the run's largest |sigma|."""
    return float(np.max(np.abs(sigma - reference)) / np.max(np.abs(reference)))


def test_the_ported_world_is_pyrvos_split_walls():
    for size in ((40, 20), (30, 12), (12.5, 7)):
        geometry, links, tree = rvo2.obstacle_world(_walls(*size))
        sim = pyrvo.RVOSimulator(0.01, 5, 32, 2, 2, 0.5, 1.0)
        for wall in _walls(*size):
            sim.add_obstacle(wall)
        sim.process_obstacles()
        count = sim.get_num_obstacle_vertices()
        assert count == len(geometry) > 16 == 4 * 4  # the tree split edges
        vertices = [sim.get_obstacle_vertex(i) for i in range(count)]
        assert np.array_equal(geometry[:, :2], np.array([[v.x, v.y] for v in vertices],
                                                        dtype=np.float32))
        assert links[:, rvo2.NEXT].tolist() == [sim.get_next_obstacle_vertex(i)
                                                for i in range(count)]
        assert links[:, rvo2.PREVIOUS].tolist() == [sim.get_prev_obstacle_vertex(i)
                                                    for i in range(count)]
        assert sorted(tree[:, rvo2.VERTEX].tolist()) == list(range(count))  # each edge once
    moved = rvo2.obstacle_world(_walls(40, 21))[0]  # negative control: another arena
    assert not np.array_equal(moved, rvo2.obstacle_world(_walls(40, 20))[0])


@pytest.mark.parametrize("scene", SCENES)
def test_the_port_gives_pyrvos_sigma_and_misses_without_walls_or_passes(runs, scene):
    scenario, states, reference = runs[scene]
    params = dict(scenario.controller.params)
    port = OrcaPolicy(scenario, params, "compiled")
    assert port.compiled and port.describe()["rvo2"]["implementation"] == orca.RVO2_PORT
    sigma = replay(port, states)
    assert far_off(sigma, reference) <= RTOL
    one_pass = far_off(replay(OnePassPort(scenario, params, "compiled"), states), reference)
    walless = far_off(replay(WallessPort(scenario, params, "compiled"), states), reference)
    if scene == "by_a_wall":
        assert walless > 100 * RTOL  # negative control: the walls' lines matter here
    else:
        assert one_pass > 100 * RTOL  # negative control: the passes matter here
    if scene != "by_a_wall":
        assert port.max_near >= 6  # boids were RVO2 agents


class StaleAtRestart(OrcaPolicy):
    """Negative control: a jump back in time keeps the last estimate instead of restarting."""

    def _elapsed(self, t):
        if self._seen_t is not None and t < self._seen_t:
            self._seen_t = t
            return 0.0
        return super()._elapsed(t)


def test_the_compiled_estimate_is_boid_velocity_estimates_through_restarts(runs):
    scenario, states, _ = runs["crowd"]
    order = states[:60] + states[20:40] + [states[39]] * 2 + states[40:80]
    params = dict(scenario.controller.params)
    reference = replay(OrcaPolicy(scenario, params, "numpy"), order)
    assert far_off(replay(OrcaPolicy(scenario, params, "compiled"), order), reference) <= RTOL
    stale = replay(StaleAtRestart(scenario, params, "compiled"), order)
    assert far_off(stale, reference) > 100 * RTOL  # negative control


def random_crowd(rng, width: float = 12.0, height: float = 8.0) -> dict:
    """Cars and boids packed near the bottom-left corner with random velocities (some of
    them overlapping), as orca's RVO2 agents: the rows `rvo2.AGENT_COLUMNS` and the states."""
    m, n = int(rng.integers(1, 4)), int(rng.integers(0, 25))
    agents = np.zeros((m + n, rvo2.AGENT_COLUMNS), dtype=np.float32)
    agents[:, rvo2.NEIGHBOR_DIST], agents[:, rvo2.TIME_HORIZON] = 5.0, 2.0
    agents[:m, rvo2.RADIUS] = rng.uniform(0.4, 1.2, m)
    agents[:m, rvo2.MAX_SPEED] = rng.uniform(0.5, 2.0, m)
    agents[:m, rvo2.MAX_NEIGHBORS], agents[:m, rvo2.TIME_HORIZON_OBST] = orca.MAX_NEIGHBORS, 2.0
    agents[m:, rvo2.RADIUS] = rng.uniform(0.1, 0.4, n)
    agents[m:, rvo2.MAX_SPEED] = orca.BOID_MAX_SPEED
    agents[m:, rvo2.TIME_HORIZON_OBST] = orca.BOID_OBSTACLE_HORIZON
    pos = np.column_stack([rng.uniform(0.2, 5.0, m + n), rng.uniform(0.2, 4.0, m + n)])
    vel = rng.normal(0, 1.5, (m + n, 2))
    pref = np.vstack([rng.normal(0, 1.5, (m, 2)), vel[m:]])
    return {"size": (width, height), "m": m, "agents": agents,
            "pos": pos.astype(np.float32), "vel": vel.astype(np.float32),
            "pref": pref.astype(np.float32)}


def pyrvo_passes(crowd: dict, passes: int) -> np.ndarray:
    """The crowd's velocities after `passes` pyrvo doSteps from the same positions."""
    agents, m = crowd["agents"], crowd["m"]
    sim = pyrvo.RVOSimulator(0.01, 5.0, orca.MAX_NEIGHBORS, 2.0, 2.0, 1.0, 1.0)
    for wall in _walls(*crowd["size"]):
        sim.add_obstacle(wall)
    sim.process_obstacles()
    for k, row in enumerate(agents):
        sim.add_agent(tuple(map(float, crowd["pos"][k])))
        sim.set_agent_radius(k, float(row[rvo2.RADIUS]))
        sim.set_agent_max_speed(k, float(row[rvo2.MAX_SPEED]))
        if k >= m:
            sim.set_agent_max_neighbors(k, 0)
            sim.set_agent_time_horizon_obst(k, float(row[rvo2.TIME_HORIZON_OBST]))
        sim.set_agent_velocity(k, tuple(map(float, crowd["vel"][k])))
        sim.set_agent_pref_velocity(k, tuple(map(float, crowd["pref"][k])))
    for _ in range(passes):
        for k in range(len(agents)):
            sim.set_agent_position(k, tuple(map(float, crowd["pos"][k])))
        sim.do_step()
    return np.array([[v.x, v.y] for v in map(sim.get_agent_velocity, range(len(agents)))])


def port_passes(crowd: dict, passes: int, world=None) -> np.ndarray:
    vel = crowd["vel"].copy()
    world = world or rvo2.obstacle_world(_walls(*crowd["size"]))
    rvo2.rvo_passes(*world, crowd["agents"], crowd["pos"], vel, crowd["pref"],
                    len(vel), np.float32(0.01), passes)
    return vel


def test_the_port_is_pyrvo_on_random_crowds_against_the_walls():
    rng = np.random.default_rng(28)
    walless_misses = 0
    for case in range(60):
        crowd = random_crowd(rng)
        passes = 1 + case % 3
        want = pyrvo_passes(crowd, passes)
        got = port_passes(crowd, passes)
        scale = max(1.0, float(np.max(np.abs(want[:crowd["m"]]))))
        assert np.max(np.abs(got - want)) <= RTOL * scale, case
        walless = port_passes(crowd, passes, rvo2.obstacle_world([]))
        walless_misses += np.max(np.abs(walless - want)) > 100 * RTOL * scale
    assert walless_misses > 10  # negative control: the walls' lines matter in these crowds


def verdict(scenario, engine: str) -> dict:
    policy = OrcaPolicy(scenario, dict(scenario.controller.params), engine)
    sim = Simulation(scenario, "ode", policy=policy)
    while not sim.done:
        sim.step(n=500)
    report = build_report(sim.result(compute_reference=False))
    return {"complete": report["complete"], "stop": report["stop"],
            "reached": [car["reached"] for car in report["cars"]],
            "clearance": np.array([[car["min_clearance_boids"], car["min_clearance_walls"]]
                                   for car in report["cars"]])}


@pytest.mark.parametrize("scene", SCENES)
def test_whole_runs_under_the_port_and_pyrvo_give_the_same_verdicts(scene):
    scenario = SCENES[scene]()
    port, reference = verdict(scenario, "compiled"), verdict(scenario, "numpy")
    for key in ("complete", "stop", "reached"):
        assert port[key] == reference[key]
    np.testing.assert_allclose(port["clearance"], reference["clearance"], atol=2e-3)
    if scene != "crowd":  # the crowd run is cut before the cars arrive
        assert all(reference["reached"])


def test_compiled_inputs_and_law_match_numpy_bit_for_bit(runs):
    scenario, states, _ = runs["crowd"]
    policy = OrcaPolicy(scenario, dict(scenario.controller.params), "compiled")
    m, n = scenario.cars.count, scenario.boids.count
    velocity, preferred, near = np.empty((m, 2)), np.empty((m, 2)), np.empty(n, dtype=np.int64)
    other_near = np.empty(n, dtype=np.int64)
    differs = 0
    for _, cars, boids in states:
        count = orca_inputs(policy._cars_p, policy._near_sq, cars, boids, velocity,
                            preferred, near)
        want = policy._numpy_inputs(cars, boids)
        assert np.array_equal(velocity, want[0]) and np.array_equal(preferred, want[1])
        assert np.array_equal(near[:count], want[2])
        u = np.sin(cars[:, :2] + cars[:, 2:4])  # any desired centre velocities
        out = np.empty((m, 2))
        tracking_sigma(policy._cars_p, cars, u, out)
        assert np.array_equal(out, policy.law.sigma(cars, u))
        half = orca_inputs(policy._cars_p, policy._near_sq / 4, cars, boids, velocity,
                           preferred, other_near)
        differs += half != count  # negative control: another neighbour distance
    assert differs > 0


def test_compiled_near_boids_are_numpys_and_empty_when_none_is_near():
    scenario = make_scenario(**ORCA_CROWD)
    policy = OrcaPolicy(scenario, dict(scenario.controller.params), "compiled")
    velocity, preferred, near = np.empty((2, 2)), np.empty((2, 2)), np.empty(40, dtype=np.int64)
    rng = np.random.default_rng(5)
    for _ in range(50):
        cars = np.column_stack([rng.uniform(0, 40, 2), rng.uniform(0, 20, 2),
                                rng.uniform(-np.pi, np.pi, 2), rng.uniform(-1, 1, 2),
                                rng.uniform(-1, 1, 2)])
        boids = np.column_stack([rng.uniform(0, 40, 40), rng.uniform(0, 20, 40)])
        count = orca_inputs(policy._cars_p, policy._near_sq, cars, boids, velocity,
                            preferred, near)
        assert np.array_equal(near[:count], policy._near_boids(cars[:, :2], boids))
    far = np.full((40, 2), 1e3)
    assert orca_inputs(policy._cars_p, policy._near_sq, cars, far, velocity, preferred,
                       near) == 0


def test_calls_once_per_step_give_the_calls_per_pass_bit_for_bit(runs):
    scenario, states, reference = runs["crowd"]
    params = dict(scenario.controller.params)
    assert np.array_equal(reference, replay(PerPassOrca(scenario, params, "numpy"), states))
    fewer = replay(FewerPasses(scenario, params, "numpy"), states)
    assert np.max(np.abs(fewer - reference)) > 1e-6  # negative control: the passes matter
