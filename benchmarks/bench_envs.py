"""Steps per second of the Gymnasium environment (one raw env and a SyncVectorEnv of two, on
both backends, under random actions in the normalised Box, normalize_actions=True) and of the
PettingZoo environment against the bare `Simulation.step` it wraps.

    python benchmarks/bench_envs.py          # writes benchmarks/results/envs.json

Each Gymnasium measurement steps for a fixed number of steps after a warm-up (the kernels
compiled or loaded, the first episode reset); episodes that end are reset, as an agent's loop
does. The multi-agent measurement replays one recorded sequence of actions (LbCS's sigma,
normalised and clipped, as float32: what expert_action gives) through the env and, as the
sigma the env applies, through a bare Simulation of the same scene: both follow the same
states bit for bit, in alternating blocks of MULTI_BLOCK steps so that the machine's load
changes hit both alike; the overhead is env time / bare time - 1. A third Simulation, in the
same alternation, runs the floor of any PettingZoo wrapper of Simulation.step (`_floor_step`:
each agent's action looked up, one array of sigma, the step, and the five per-agent dicts a
ParallelEnv returns, the infos with the env's keys): its overhead, floor time / bare time - 1,
is what the PettingZoo API costs here before the env computes anything. The floor's five
dicts are also timed alone, in a warm loop of their own (`floor_dicts_alone_us`): what they
cost away from the physics.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
if str(HERE) not in sys.path:
    sys.path.insert(0, str(HERE))

from lbcs_mujoco.threads import limit_threads  # noqa: E402 - first: before numpy loads

limit_threads()
import gymnasium  # noqa: E402
import numpy as np  # noqa: E402
from common import machine, write_results  # noqa: E402

from lbcs_mujoco.envs import CarSwarmEnv  # noqa: E402
from lbcs_mujoco.envs.cost import COST_KEYS  # noqa: E402
from lbcs_mujoco.envs.multi import CarSwarmParallelEnv  # noqa: E402
from lbcs_mujoco.simulation import Simulation  # noqa: E402

RESULTS = HERE / "results" / "envs.json"
SCENARIO = "single_car"
STEPS = 2000
MULTI_SCENARIOS = ("crossing", "challenge/crossing4")
MULTI_STEPS, MULTI_BLOCK, MULTI_REPEATS = 2000, 250, 3
INFO_KEYS = ("t", "distance", "progress", "reached", "collided", "stop_reason", "sigma",
             *COST_KEYS)


def _raw(backend: str) -> float:
    env = CarSwarmEnv(SCENARIO, backend=backend, normalize_actions=True)
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    for _ in range(50):
        env.step(rng.uniform(-1, 1, 2).astype(np.float32))
    started = time.perf_counter()
    for _ in range(STEPS):
        _, _, terminated, truncated, _ = env.step(rng.uniform(-1, 1, 2).astype(np.float32))
        if terminated or truncated:
            env.reset()
    return STEPS / (time.perf_counter() - started)


def _vector(backend: str, count: int) -> float:
    envs = gymnasium.vector.SyncVectorEnv(
        [lambda: CarSwarmEnv(SCENARIO, backend=backend, normalize_actions=True)] * count)
    rng = np.random.default_rng(0)
    envs.reset(seed=0)
    for _ in range(50):
        envs.step(rng.uniform(-1, 1, (count, 2)).astype(np.float32))
    started = time.perf_counter()
    for _ in range(STEPS // count):
        envs.step(rng.uniform(-1, 1, (count, 2)).astype(np.float32))  # autoreset inside
    return (STEPS // count) * count / (time.perf_counter() - started)


def _floor_step(sim: Simulation, agents: list[str], actions: dict, scale: np.ndarray,
                rows: np.ndarray) -> tuple[dict, ...]:
    """The least a ParallelEnv over `sim` does per step (module docstring): the agents'
    actions into one sigma, the step, and a dict per agent of observations (views of `rows`),
    rewards, terminations, truncations and infos (the env's keys, the same values)."""
    sigma = np.array([actions[agent] for agent in agents], dtype=float) * scale
    sim.step(sigma=sigma)
    t, reason, done = sim.t, sim.stop_reason, sim.done
    infos = {agent: dict.fromkeys(INFO_KEYS, t) for agent in agents}
    rewards = {agent: infos[agent]["progress"] for agent in agents}
    return ({agent: rows[k] for k, agent in enumerate(agents)}, rewards,
            dict.fromkeys(agents, reason is not None), dict.fromkeys(agents, done), infos)


def _floor_dicts(agents: list[str], rows: np.ndarray, t: float) -> tuple[dict, ...]:
    """`_floor_step`'s five dicts alone."""
    infos = {agent: dict.fromkeys(INFO_KEYS, t) for agent in agents}
    rewards = {agent: infos[agent]["progress"] for agent in agents}
    return ({agent: rows[k] for k, agent in enumerate(agents)}, rewards,
            dict.fromkeys(agents, False), dict.fromkeys(agents, False), infos)


def _dicts_alone_us(agents: list[str], rows: np.ndarray, calls: int = 20000) -> float:
    """Microseconds per `_floor_dicts` call in a warm loop, the best of five."""
    best = float("inf")
    for _ in range(5):
        began = time.perf_counter()
        for _ in range(calls):
            _floor_dicts(agents, rows, 0.5)
        best = min(best, time.perf_counter() - began)
    return 1e6 * best / calls


def _multi(scenario: str, backend: str) -> dict:
    """The PettingZoo env's steps per second, the bare Simulation's and the floor's (module
    docstring)."""
    env = CarSwarmParallelEnv(scenario, backend)
    env.reset(seed=0)
    bare = Simulation(env.sim.scenario, backend)
    floor = Simulation(env.sim.scenario, backend)
    rows = np.zeros((len(env.possible_agents), env.observation_space("car_0").shape[0]),
                    dtype=np.float32)
    scale = env.sigma_scale
    actions, sigmas = [], []
    for _ in range(MULTI_STEPS):  # the recorded sequence, through the bare simulation
        action = np.clip(bare.command / scale, -1, 1).astype(np.float32)
        actions.append({agent: action[k] for k, agent in enumerate(env.possible_agents)})
        sigmas.append(action.astype(float) * scale)
        bare.step(sigma=sigmas[-1])
    env_s = bare_s = floor_s = 0.0
    agents = env.possible_agents
    load = os.getloadavg()[0]
    for _ in range(MULTI_REPEATS):
        env.reset(seed=0)
        bare.reset()
        floor.reset()
        for start in range(0, MULTI_STEPS, MULTI_BLOCK):
            began = time.perf_counter()
            for sigma in sigmas[start:start + MULTI_BLOCK]:
                bare.step(sigma=sigma)
            bare_end = time.perf_counter()
            for action in actions[start:start + MULTI_BLOCK]:
                env.step(action)
            env_end = time.perf_counter()
            for action in actions[start:start + MULTI_BLOCK]:
                _floor_step(floor, agents, action, scale, rows)
            floor_s += time.perf_counter() - env_end
            env_s += env_end - bare_end
            bare_s += bare_end - began
        assert np.array_equal(env.sim.car_state, bare.car_state)  # the same states
        assert np.array_equal(floor.car_state, bare.car_state)
    steps = MULTI_STEPS * MULTI_REPEATS
    return {"scenario": scenario, "backend": backend, "cars": len(env.possible_agents),
            "env_steps_per_s": steps / env_s, "bare_steps_per_s": steps / bare_s,
            "floor_steps_per_s": steps / floor_s, "overhead": env_s / bare_s - 1,
            "floor_overhead": floor_s / bare_s - 1,
            "env_us_over_bare": 1e6 * (env_s - bare_s) / steps,
            "floor_us_over_bare": 1e6 * (floor_s - bare_s) / steps,
            "floor_dicts_alone_us": _dicts_alone_us(agents, rows), "load_1min_before": load}


def main() -> None:
    write_results(RESULTS, _measure)


def _measure() -> dict:
    rows = []
    for backend in ("ode", "mujoco"):
        load = os.getloadavg()[0]
        rows.append({"backend": backend, "raw_steps_per_s": _raw(backend),
                     "sync_vector_x2_steps_per_s": _vector(backend, 2),
                     "load_1min_before": load})
        print(f"{backend}: raw {rows[-1]['raw_steps_per_s']:.0f} steps/s, SyncVectorEnv x2 "
              f"{rows[-1]['sync_vector_x2_steps_per_s']:.0f} env steps/s (load {load:.1f})")
    multi = []
    for scenario in MULTI_SCENARIOS:
        for backend in ("ode", "mujoco"):
            multi.append(_multi(scenario, backend))
            row = multi[-1]
            print(f"{scenario} {backend}: PettingZoo env {row['env_steps_per_s']:.0f} steps/s, "
                  f"bare Simulation.step {row['bare_steps_per_s']:.0f} steps/s, overhead "
                  f"{100 * row['overhead']:.0f} % ({row['env_us_over_bare']:.1f} us; the "
                  f"API's floor {100 * row['floor_overhead']:.0f} %, "
                  f"{row['floor_us_over_bare']:.1f} us, its dicts alone "
                  f"{row['floor_dicts_alone_us']:.1f} us) (load {row['load_1min_before']:.1f})")
    return {"scenario": SCENARIO, "steps": STEPS, "rows": rows, "multi_steps": MULTI_STEPS,
            "multi_repeats": MULTI_REPEATS, "multi": multi, "machine": machine()}


if __name__ == "__main__":
    main()
