"""The Gymnasium environment for RL (issue 19): `normalize_actions=True` gives a [-1, 1] Box
that round-trips to the raw Box's sigma; stable-baselines3's check_env passes it without a
warning (skipped without SB3: it needs torch); a PPO smoke run (slow)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium", reason="gymnasium is not installed (the [gym] extra)")

from test_envs import SOURCE, two_cars  # noqa: E402

from lbcs_mujoco.envs import CarSwarmEnv  # noqa: E402
from lbcs_mujoco.envs.car_swarm import ACTION_SCALE  # noqa: E402
from lbcs_mujoco.scenario.spec import scenario_from_dict  # noqa: E402


def _env(normalize: bool, **changes: object) -> CarSwarmEnv:
    return CarSwarmEnv(scenario_from_dict(two_cars(**changes), SOURCE), backend="ode",
                       normalize_actions=normalize)


def test_the_normalised_box_round_trips_to_the_raw_sigma():
    raw, unit = _env(False), _env(True)
    assert np.array_equal(unit.action_space.low, [-1, -1])
    assert np.array_equal(unit.action_space.high, [1, 1])
    bound = ACTION_SCALE * np.array([raw.base_scenario.cars.v_max[0],
                                     raw.base_scenario.cars.w_max[0]])
    assert np.allclose(raw.action_space.high, bound)
    obs_raw, _ = raw.reset(seed=4)
    obs_unit, _ = unit.reset(seed=4)
    actions = np.random.default_rng(0).uniform(-0.99, 0.99, size=(20, 2))
    for action in actions:
        obs_raw, _, _, _, info_raw = raw.step(action * bound)
        obs_unit, _, _, _, info_unit = unit.step(action)
        assert np.array_equal(info_unit["sigma"], info_raw["sigma"])
        assert np.array_equal(obs_unit, obs_raw)
    # negative control: a raw-scaled action in the unit Box is clipped, not the same sigma
    _, _, _, _, info = unit.step(np.array([0.9, -0.9]) * bound)
    assert np.array_equal(info["sigma"], [bound[0], -bound[1]])
    assert not np.allclose(info["sigma"], np.array([0.9, -0.9]) * bound)


def _sb3_check(env: CarSwarmEnv) -> list[str]:
    env_checker = pytest.importorskip("stable_baselines3.common.env_checker",
                                      reason="stable-baselines3 is not installed (needs torch)")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        env_checker.check_env(env, warn=True)
    return [str(w.message) for w in caught]


def test_sb3_check_env_passes_the_normalised_env_without_warnings():
    assert _sb3_check(_env(True, time={"duration": 2, "dt": 0.01})) == []


def test_sb3_check_env_warns_on_the_raw_box():
    """Negative control: the raw Box is neither symmetric in [-1, 1] nor normalised."""
    found = _sb3_check(_env(False, time={"duration": 2, "dt": 0.01}))
    assert any("action space" in message.lower() for message in found), found


@pytest.mark.slow
def test_ppo_runs_2048_steps_on_the_normalised_env():
    ppo = pytest.importorskip("stable_baselines3", reason="stable-baselines3 is not installed")
    env = _env(True, time={"duration": 5, "dt": 0.01})
    model = ppo.PPO("MlpPolicy", env, n_steps=512, batch_size=64, n_epochs=1, seed=0,
                    device="cpu", verbose=0)
    model.learn(total_timesteps=2048)
    assert model.num_timesteps >= 2048
    action, _ = model.predict(env.reset(seed=0)[0], deterministic=True)
    assert env.action_space.contains(action.astype(np.float32))
