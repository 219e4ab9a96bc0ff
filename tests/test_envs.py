"""The Gymnasium environment (issue 10): it passes check_env; a seed gives the swarms `sweep`
gives it and the same episode every time; the residual action 0 drives the car as `run` does;
bad actions raise; reaching, leaving the domain and the clock end an episode as documented."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from conftest import REPO, scenario_dict

gymnasium = pytest.importorskip("gymnasium", reason="gymnasium is not installed (the [gym] extra)")
from gymnasium.utils.env_checker import check_env  # noqa: E402

from lbcs_mujoco.envs import ENV_ID, CarSwarmEnv  # noqa: E402
from lbcs_mujoco.envs.car_swarm import COLLISION_PENALTY, EXIT_PENALTY, REACH_BONUS  # noqa: E402
from lbcs_mujoco.pipeline import simulate  # noqa: E402
from lbcs_mujoco.scenario.seeding import seeded_raw  # noqa: E402
from lbcs_mujoco.scenario.spec import scenario_from_dict  # noqa: E402

SOURCE = "envs.yaml"


def two_cars(**changes: object) -> dict:
    """Car A drives 6 m to its target (tolerance 2.5), car B crosses; a generated swarm."""
    raw = scenario_dict(
        name="envs", time={"duration": 15, "dt": 0.01, "record_period": 0.01},
        cars=[{"name": "A", "start": [8, 10, 0.0], "target": [14, 10, 0.0],
               "target_tolerance": 2.5},
              {"name": "B", "start": [30, 5, 3.1], "target": [24, 15, 1.0]}])
    raw.update(changes)
    return raw


def episode(env: CarSwarmEnv, seed: int, actions: np.ndarray) -> list[np.ndarray]:
    obs, _ = env.reset(seed=seed)
    seen = [obs]
    for action in actions:
        obs, _, terminated, truncated, _ = env.step(action)
        seen.append(obs)
        if terminated or truncated:
            break
    return seen


@pytest.mark.parametrize("backend", ["ode", "mujoco"])
def test_check_env_passes(backend):
    short = two_cars(time={"duration": 2, "dt": 0.01})
    env = gymnasium.make(ENV_ID, scenario=scenario_from_dict(short, SOURCE), backend=backend)
    check_env(env.unwrapped)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (6 + 5 * 8 + 6,) and obs.dtype == np.float32
    env.close()


def test_check_env_fails_an_env_that_breaks_the_api():
    """Negative control: float64 observations in a float32 Box are refused."""

    class Float64Env(CarSwarmEnv):
        def _observation(self) -> np.ndarray:
            return super()._observation().astype(np.float64)

    env = Float64Env(scenario_from_dict(two_cars(), SOURCE), backend="ode")
    with pytest.raises(AssertionError, match="observation"):
        check_env(env)


def test_a_seed_gives_sweeps_swarms_and_the_same_episode():
    raw = two_cars()
    env = CarSwarmEnv(scenario_from_dict(raw, SOURCE), backend="ode")
    actions = np.random.default_rng(0).uniform(env.action_space.low, env.action_space.high,
                                               size=(40, 2)).astype(np.float32)
    first = episode(env, 7, actions)
    swept, _ = seeded_raw(raw, 7, 0.0, SOURCE)
    assert np.array_equal(scenario_from_dict(swept, SOURCE).boids.start,
                          env.sim.scenario.boids.start)
    again = episode(env, 7, actions)
    assert len(first) == len(again) == 41
    for a, b in zip(first, again, strict=True):
        assert np.array_equal(a, b)
    other = episode(env, 8, actions)
    assert not np.array_equal(first[0], other[0])  # other boids from the start
    assert not np.array_equal(env.sim.scenario.boids.start,
                              scenario_from_dict(swept, SOURCE).boids.start)
    # reset() without a seed draws the next swarm seed from np_random, reproducibly
    env.reset(seed=3)
    drawn, drawn_next = env.reset()[0], env.reset()[0]
    env.reset(seed=3)
    assert np.array_equal(drawn, env.reset()[0])
    assert not np.array_equal(drawn, drawn_next)


@pytest.mark.parametrize("backend", ["mujoco", "ode"])
def test_residual_zero_drives_the_car_as_run_does(backend):
    raw = two_cars()
    env = CarSwarmEnv(scenario_from_dict(raw, SOURCE), backend=backend, residual=True)
    env.reset(seed=4)
    rewards, steps = [], 0
    while True:
        _, reward, terminated, truncated, info = env.step(np.zeros(2, np.float32))
        rewards.append(reward)
        steps += 1
        if terminated or truncated:
            break
    assert terminated and not truncated and info["reached"] and not info["collided"]
    assert rewards[-1] > REACH_BONUS - 1  # progress + the bonus on the last step
    seeded, _ = seeded_raw(raw, 4, 0.0, SOURCE)
    result = simulate(scenario_from_dict(seeded, SOURCE), backend, with_reference=False)
    tr = result.trajectory  # recorded every period: row `steps` is the env's last state
    assert tr.t[steps] == pytest.approx(env.sim.t)
    assert result.monitor.car_summary(result.final_car_state)[0]["reached"]
    if backend == "mujoco":
        np.testing.assert_array_equal(tr.cars[steps], env.sim.car_state)
        np.testing.assert_array_equal(tr.boids[steps], env.sim.boid_pos)
    else:  # sigma held over each period against RK4 stages: close, not equal
        np.testing.assert_allclose(tr.cars[steps], env.sim.car_state, atol=0.02)
    # Negative control: a small residual drives it elsewhere.
    env.reset(seed=4)
    for _ in range(steps):
        env.step(np.array([0.0, 0.05], np.float32))
    assert np.abs(tr.cars[steps, 0, :3] - env.sim.car_state[0, :3]).max() > 0.05


def test_leaving_the_domain_terminates_with_the_penalty():
    """Full acceleration breaks the speed bound (a barrier of L) before the clock ends."""
    raw = two_cars(cars=[{"name": "A", "start": [34, 10, 0.0], "target": [8, 10, 0.0]}])
    env = CarSwarmEnv(scenario_from_dict(raw, SOURCE), backend="ode", boids_observed=3)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (6 + 5 * 3,)  # no other car
    full = env.action_space.high * np.array([1, 0], np.float32)
    for _ in range(env.sim.scenario.steps):
        _, reward, terminated, truncated, info = env.step(full)
        if terminated or truncated:
            break
    assert terminated and not truncated and not info["reached"]
    assert "car A speed bound" in info["stop_reason"]
    assert reward < -EXIT_PENALTY + 1


def test_truncated_at_the_duration():
    raw = two_cars(time={"duration": 0.5, "dt": 0.01})
    env = CarSwarmEnv(scenario_from_dict(raw, SOURCE), backend="ode", residual=True)
    env.reset(seed=0)
    flags = [env.step(np.zeros(2, np.float32))[2:4] for _ in range(50)]
    assert flags[-1] == (False, True) and all(f == (False, False) for f in flags[:-1])


@pytest.mark.parametrize("action, message", [
    (np.zeros(3), r"expected shape \(2,\).*got \(3,\)"),
    (np.zeros((1, 2)), r"expected shape \(2,\).*got \(1, 2\)"),
    (0.0, r"expected shape \(2,\).*got \(\)"),
    (np.array([0.0, np.nan]), r"action\[1\] is not finite"),
])
def test_bad_actions_raise(action, message):
    env = CarSwarmEnv(scenario_from_dict(two_cars(), SOURCE), backend="ode")
    env.reset(seed=0)
    with pytest.raises(ValueError, match=message):
        env.step(action)
    env.step(np.zeros(2, np.float32))  # negative control: the right shape steps


def test_out_of_range_actions_are_clipped_and_bad_arguments_refused():
    env = CarSwarmEnv(scenario_from_dict(two_cars(), SOURCE), backend="ode")
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([100.0, -100.0], np.float32))
    assert np.array_equal(info["sigma"], [env.action_space.high[0], env.action_space.low[1]])
    with pytest.raises(ValueError, match=r"car: expected a car index in \[0, 2\)"):
        CarSwarmEnv(scenario_from_dict(two_cars(), SOURCE), car=2)


def test_render_shows_the_controlled_car():
    from lbcs_mujoco.physics.gl import check_rendering

    check_rendering()
    env = CarSwarmEnv(scenario_from_dict(two_cars(), SOURCE), backend="mujoco",
                      render_mode="rgb_array")
    env.reset(seed=0)
    image = env.render()
    assert image.shape == (480, 640, 3) and image.dtype == np.uint8 and image.std() > 10
    env.close()
    env.close()  # twice is allowed


def test_importing_lbcs_mujoco_does_not_import_gymnasium():
    code = ("import sys, lbcs_mujoco, lbcs_mujoco.cli; assert 'gymnasium' not in sys.modules; "
            "import lbcs_mujoco.envs; assert 'gymnasium' in sys.modules; print('ok')")
    done = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 0 and done.stdout.strip() == "ok", done.stderr


@pytest.mark.parametrize("backend", ["ode", "mujoco"])
def test_driving_into_a_blind_swarm_is_a_collision(backend):
    """Boids with the car term switched off (sigma 0) leave L's domain intact when hit: the
    collision is MuJoCo's contact, or on ode the protective disk's clearance <= 0."""
    blind = {"name": "blind", "radius": 0.3, "count": 4, "center": [10.8, 10], "spread": 0.4,
             "seed": 1, "gains": {"sigma": 0.0}}
    raw = two_cars(cars=[{"name": "A", "start": [8, 10, 0.0], "target": [30, 10, 0.0]}],
                   swarms=[blind])
    env = CarSwarmEnv(scenario_from_dict(raw, SOURCE), backend=backend)
    env.reset(seed=0)
    ahead = np.array([0.25, 0.0], np.float32)  # into the swarm, below v_max
    for _ in range(env.sim.scenario.steps):
        _, reward, terminated, truncated, info = env.step(ahead)
        if terminated or truncated:
            break
    assert terminated and info["collided"] and info["stop_reason"] is None
    assert reward < -COLLISION_PENALTY + 1
    if backend == "mujoco":
        assert env.sim.collisions[-1]["body1"] == "A/chassis"
