"""orca's work around RVO2: its inputs and tracking law compiled (kernels.orca) against the
numpy reference (tracking, `_near_boids`), and its pyrvo calls (each car's velocity set once
per step, read once) against the calls per pass they replace. On the states of an orca run of
two cars through a swarm, both give the same sigma bit for bit; a policy with another
neighbour distance or one pass fewer (negative controls) does not, so the states exercise the
near boids and the passes."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import make_scenario
from test_cbf_solver import CROWD, recorded

from lbcs_mujoco.policies import orca
from lbcs_mujoco.policies.orca import OrcaPolicy
from lbcs_mujoco.policies.tracking import centre_velocity
from lbcs_mujoco.simulation import Simulation

ORCA_CROWD = {**CROWD, "time": {"duration": 5, "dt": 0.01}, "controller": {"kind": "orca"}}


class PerPassOrca(OrcaPolicy):
    """RVO2 driven as the calls per pass: every pass sets each car's position and velocity
    and reads every car's velocity back (the plumbing `OrcaPolicy` replaces)."""

    passes = orca.PASSES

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


def replay(policy: OrcaPolicy, states: list[tuple]) -> np.ndarray:
    return np.array([policy.act(t, cars, boids) for t, cars, boids in states])


@pytest.fixture(scope="module")
def crowd():
    scenario = make_scenario(**ORCA_CROWD)
    return scenario, recorded(scenario, every=1)


def test_compiled_inputs_and_law_match_numpy_bit_for_bit(crowd):
    scenario, states = crowd
    params = dict(scenario.controller.params)
    compiled = OrcaPolicy(scenario, params, engine="compiled")
    reference = OrcaPolicy(scenario, params, engine="numpy")
    assert compiled._inputs != reference._inputs  # two paths are compared
    assert np.array_equal(replay(compiled, states), replay(reference, states))
    assert compiled.max_near > 10  # near boids were RVO2 agents
    other = OrcaPolicy(scenario, {**params, "neighbor_dist": params["neighbor_dist"] * 0.5},
                       engine="numpy")
    assert not np.array_equal(replay(compiled, states), replay(other, states))  # negative


def test_calls_once_per_step_give_the_calls_per_pass_bit_for_bit(crowd):
    scenario, states = crowd
    params = dict(scenario.controller.params)
    sigma = replay(OrcaPolicy(scenario, params), states)
    assert np.array_equal(sigma, replay(PerPassOrca(scenario, params, engine="numpy"), states))
    fewer = replay(FewerPasses(scenario, params, engine="numpy"), states)
    assert np.max(np.abs(fewer - sigma)) > 1e-6  # negative control: the passes matter here


def test_compiled_near_boids_are_numpys_and_empty_when_none_is_near():
    scenario = make_scenario(**ORCA_CROWD)
    params = dict(scenario.controller.params)
    compiled = OrcaPolicy(scenario, params, engine="compiled")
    reference = OrcaPolicy(scenario, params, engine="numpy")
    rng = np.random.default_rng(5)
    for _ in range(50):
        cars = np.column_stack([rng.uniform(0, 40, 2), rng.uniform(0, 20, 2),
                                rng.uniform(-np.pi, np.pi, 2), rng.uniform(-1, 1, 2),
                                rng.uniform(-1, 1, 2)])
        boids = np.column_stack([rng.uniform(0, 40, 40), rng.uniform(0, 20, 40)])
        got = compiled._compiled_inputs(cars, boids)
        want = reference._numpy_inputs(cars, boids)
        for mine, theirs in zip(got, want, strict=True):
            assert np.array_equal(mine, theirs)
    far = np.full((40, 2), 1e3)
    assert len(compiled._compiled_inputs(cars, far)[2]) == 0


def test_a_compiled_run_is_the_numpy_run_bit_for_bit():
    scenario = make_scenario(**ORCA_CROWD)
    params = dict(scenario.controller.params)
    trajectories = []
    for engine in ("compiled", "numpy"):
        sim = Simulation(scenario, "ode", policy=OrcaPolicy(scenario, params, engine=engine))
        while not sim.done:
            sim.step(n=500)
        trajectories.append(sim.result(compute_reference=False).trajectory)
    assert np.array_equal(trajectories[0].cars, trajectories[1].cars)
    assert np.array_equal(trajectories[0].boids, trajectories[1].boids)
