"""apf's sigma compiled (kernels.apf) against its numpy reference (policies.apf with the
tracking law): on the states of an apf run of two cars through a swarm (boid, car-car and
wall repulsion all active), on random states, and on a run of each engine; a policy with
another repulsion gain (a negative control) differs, so the states exercise the repulsion."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from conftest import make_scenario
from test_cbf_solver import CROWD, recorded

from lbcs_mujoco.kernels import apf as kernel
from lbcs_mujoco.policies import apf
from lbcs_mujoco.policies.apf import ApfPolicy
from lbcs_mujoco.simulation import Simulation

APF_CROWD = {**CROWD, "controller": {"kind": "apf"}}


def replay(policy: ApfPolicy, states: list[tuple]) -> np.ndarray:
    return np.array([policy.act(t, cars, boids) for t, cars, boids in states])


def policies(scenario, **params) -> tuple[ApfPolicy, ApfPolicy]:
    merged = {**dict(scenario.controller.params), **params}
    return (ApfPolicy(scenario, merged, engine="compiled"),
            ApfPolicy(scenario, merged, engine="numpy"))


def test_compiled_sigma_matches_numpy_on_a_run_through_a_swarm():
    scenario = make_scenario(**APF_CROWD)
    states = recorded(scenario)
    compiled, reference = policies(scenario)
    assert compiled._kernel is not None and reference._kernel is None
    sigma = replay(compiled, states)
    np.testing.assert_allclose(sigma, replay(reference, states), rtol=1e-12, atol=1e-12)
    # the repulsion acted on these states (boids within the influence distance)
    attraction_only = replay(policies(scenario, repulsion=0.0)[1], states)
    assert np.max(np.abs(attraction_only - sigma)) > 1e-3
    other = replay(policies(scenario, repulsion=dict(scenario.controller.params)["repulsion"]
                            * (1 + 1e-6))[1], states)
    assert np.max(np.abs(other - sigma)) > 1e-12  # negative control: the comparison can fail


def test_compiled_sigma_matches_numpy_on_random_states_near_walls_and_cars():
    scenario = make_scenario(**APF_CROWD)
    compiled, reference = policies(scenario, influence=3.0)
    rng = np.random.default_rng(7)
    for _ in range(50):
        cars = np.zeros((2, 5))
        cars[:, :2] = rng.uniform(0.2, [40 - 0.2, 20 - 0.2], (2, 2))
        cars[1, :2] = cars[0, :2] + rng.normal(0, 1.0, 2)  # often within influence
        cars[:, 2] = rng.uniform(-3, 3, 2)
        cars[:, 3:] = rng.normal(0, 0.5, (2, 2))
        boids = cars[0, :2] + rng.normal(0, 2.0, (scenario.boids.count, 2))
        np.testing.assert_allclose(compiled.act(0.0, cars, boids),
                                   reference.act(0.0, cars, boids), rtol=1e-12, atol=1e-12)


def test_a_run_is_the_same_on_both_engines():
    scenario = make_scenario(**APF_CROWD)
    runs = {}
    for engine in ("compiled", "numpy"):
        sim = Simulation(_with_engine(scenario, engine), "ode")
        while not sim.done:
            sim.step()
        runs[engine] = sim.car_state.copy()
    np.testing.assert_allclose(runs["compiled"], runs["numpy"], rtol=1e-8, atol=1e-8)


def _with_engine(scenario, engine: str):
    return replace(scenario, controller=replace(scenario.controller, engine=engine))


def test_the_floor_is_the_reference_floor():
    assert kernel.D_MIN == apf.D_MIN


@pytest.mark.parametrize("engine", ["compiled", "numpy"])
def test_without_boids_the_policy_still_acts(engine):
    scenario = make_scenario(**{**APF_CROWD, "swarms": []})
    sigma = ApfPolicy(scenario, dict(scenario.controller.params), engine=engine).act(
        0.0, np.array([[6, 9, 0, 0, 0], [6, 12.5, 0, 0, 0]], dtype=float), np.zeros((0, 2)))
    assert sigma.shape == (2, 2) and np.all(np.isfinite(sigma)) and sigma[0, 0] > 0
