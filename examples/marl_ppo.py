"""Shared-parameter PPO on crossing's two cars, against LbCS and the baselines on the same seeds.

    pip install -e ".[marl]" torch stable-baselines3      # torch and SB3: not in any extra
    python examples/marl_ppo.py --timesteps 200000 --seeds 20 --out OUT/marl_ppo.json

One policy drives every car (parameter sharing: supersuit turns the PettingZoo env into a
vector env with one slot per car, stable-baselines3's PPO trains on all of them). The policy
decides every REPEAT control periods (its action is held meanwhile); the reward is the
environment's default (progress to the target, +10 on arriving) minus COLLISION_PENALTY on
the step a car collides or stops the run (a step outside the domain of L, e.g. past its speed
bound, ends the simulation for every car). The safety cost is measured, not trained on.

Reproducible: one command gives the same policy (the sha256 of its parameters, `policy_sha256`
in the output) and the same evaluation rows, run after run on one machine (docs/python-and-rl.md,
"Reproducible"): torch on one thread with its deterministic algorithms, python's, numpy's and
torch's generators seeded from --seed, the training swarms drawn from --train-seed on.

Evaluation: the trained policy (deterministic), each controller kind's expert_action (lbcs,
cbf, orca, apf: what that controller commands, clipped to the action Box, every control
period) and the zero action, on the same seeds, each car its own episode. Per controller:
success (the car arrived without colliding), collisions, cost (control steps with a safety
cost, per car), time (to arrival, over the cars that arrived). Everything on the ode
backend unless --backend mujoco.
"""

from __future__ import annotations

import argparse
import copy
import hashlib
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from pettingzoo.utils.wrappers import BaseParallelWrapper

from lbcs_mujoco.envs.cost import COST_KINDS
from lbcs_mujoco.envs.multi import CarSwarmParallelEnv, default_reward
from lbcs_mujoco.resources import resolve_scenario
from lbcs_mujoco.scenario import load_scenario, scenario_from_dict

REPEAT = 10  # control periods per decision of the policy
COLLISION_PENALTY = 10.0
CONTROLLERS = ("lbcs", "cbf", "orca", "apf")
COSTS = ("cost", *(f"cost_{kind}" for kind in COST_KINDS))


def trained_reward(info: dict[str, Any]) -> float:
    """The default reward, less COLLISION_PENALTY on the step the car collides or ends the
    run by leaving the domain of L (its own bound or wall: the step costs it)."""
    ended_it = info["stop_reason"] is not None and info["cost"] > 0
    return default_reward(info) - COLLISION_PENALTY * (info["collided"] or ended_it)


class HeldEveryAgent(BaseParallelWrapper):
    """`env` for supersuit's vector env: every car stays an agent until the episode ends (a
    finished car gets zero observations and rewards, and ends with the others), and each step
    holds the actions for REPEAT control periods (rewards summed)."""

    def __init__(self, env: CarSwarmParallelEnv) -> None:
        super().__init__(env)
        self.possible_agents = env.possible_agents
        self.agents: list[str] = []

    def reset(self, seed: int | None = None, options: dict | None = None):
        observations, infos = self.env.reset(seed=seed, options=options)
        self.agents = self.possible_agents[:]
        return observations, infos

    def step(self, actions: dict):
        zero = np.zeros(self.observation_space(self.possible_agents[0]).shape, np.float32)
        observations = {agent: zero for agent in self.possible_agents}
        rewards = dict.fromkeys(self.possible_agents, 0.0)
        terminations = dict.fromkeys(self.possible_agents, False)
        truncations = dict.fromkeys(self.possible_agents, False)
        infos: dict[str, dict] = {agent: {} for agent in self.possible_agents}
        for _ in range(REPEAT):
            if not self.env.agents:
                break
            obs, rew, term, trunc, info = self.env.step(
                {agent: actions[agent] for agent in self.env.agents})
            for agent in rew:
                rewards[agent] += rew[agent]
                terminations[agent], truncations[agent] = term[agent], trunc[agent]
                infos[agent] = info[agent]
            observations.update(obs)
        if not self.env.agents:  # the episode is over: every slot ends
            for agent in self.possible_agents:
                if not terminations[agent]:
                    truncations[agent] = True
            self.agents = []
        return observations, rewards, terminations, truncations, infos


def with_kind(scenario, kind: str):
    raw = copy.deepcopy(scenario.raw)
    raw["controller"] = {**raw.get("controller", {}), "kind": kind}
    return scenario_from_dict(raw, scenario.source, scenario.name)


def evaluate(env: CarSwarmParallelEnv, seeds: list[int], act) -> dict[str, Any]:
    """`act(env, agent, observation) -> action` every control period, on every seed; the
    outcome of each car (one episode each) and its summary."""
    cars = []
    for seed in seeds:
        observations, _ = env.reset(seed=seed)
        cost = {agent: dict.fromkeys(COSTS, 0.0) for agent in env.possible_agents}
        outcome: dict[str, dict] = {}
        while env.agents:
            observations, _, terminations, truncations, infos = env.step(
                {agent: act(env, agent, observations[agent]) for agent in env.agents})
            for agent, info in infos.items():
                for key in COSTS:
                    cost[agent][key] += info[key]
                if terminations[agent] or truncations[agent]:
                    outcome[agent] = {"reached": info["reached"] and not info["collided"],
                                      "collided": info["collided"],
                                      "stop_reason": info["stop_reason"],
                                      "time": info["t"] if info["reached"] else None}
        cars += [{**outcome[agent], **cost[agent], "seed": seed, "car": env.car_names[agent]}
                 for agent in env.possible_agents]
    times = [car["time"] for car in cars if car["time"] is not None]
    return {"cars": len(cars), "success": sum(car["reached"] for car in cars) / len(cars),
            "collisions": sum(car["collided"] for car in cars),
            "mean_cost": float(np.mean([car["cost"] for car in cars])),
            "cars_with_cost": sum(car["cost"] > 0 for car in cars),
            "cost_steps_by_kind": {key: sum(car[key] for car in cars) for key in COSTS[1:]},
            "mean_time": float(np.mean(times)) if times else None,
            "stops": sorted({car["stop_reason"] for car in cars if car["stop_reason"]}),
            "per_car": cars}


def policy_actor(model):
    """The trained policy, deciding every REPEAT control periods from the episode's start
    (as in training) and held in between."""
    held: dict[str, np.ndarray] = {}

    def act(env, agent, observation):
        if env.sim.steps % REPEAT == 0:
            held[agent], _ = model.predict(observation, deterministic=True)
        return held[agent]

    return act


def parameters_sha256(model) -> str:
    """The sha256 of the policy's parameters: each state_dict entry's name, dtype, shape and
    bytes, in the state_dict's order."""
    digest = hashlib.sha256()
    for name, tensor in model.policy.state_dict().items():
        array = tensor.detach().cpu().contiguous().numpy()
        digest.update(f"{name} {array.dtype} {array.shape}".encode())
        digest.update(array.tobytes())
    return digest.hexdigest()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="crossing")
    parser.add_argument("--backend", default="ode", choices=("ode", "mujoco"))
    parser.add_argument("--timesteps", type=int, default=200_000,
                        help="PPO's budget in agent decisions (each REPEAT control periods)")
    parser.add_argument("--seeds", type=int, default=20, help="evaluation seeds 0..N-1")
    parser.add_argument("--train-seed", type=int, default=1000,
                        help="training episodes draw their swarms from this seed on")
    parser.add_argument("--seed", type=int, default=0,
                        help="seeds python's, numpy's and torch's generators (PPO's sampling)")
    parser.add_argument("--out", type=Path, default=Path("marl_ppo.json"))
    args = parser.parse_args()

    import supersuit
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.utils import set_random_seed

    torch.set_num_threads(1)  # one thread: the same reduction order every run
    torch.use_deterministic_algorithms(True)
    scenario = load_scenario(resolve_scenario(args.scenario))
    train = HeldEveryAgent(CarSwarmParallelEnv(scenario, args.backend, reward=trained_reward))
    vector = supersuit.concat_vec_envs_v1(supersuit.pettingzoo_env_to_vec_env_v1(train), 1,
                                          num_cpus=0, base_class="stable_baselines3")
    # concat_vec_envs trains on a copy of `train` (cloudpickle), so the seed goes through the
    # vector env (SB3's wrapper has no seed to pass on): later resets draw their swarm seeds
    # from this one's generator.
    vector.venv.reset(seed=args.train_seed)
    started = time.perf_counter()
    # python's, numpy's and torch's generators (torch.manual_seed): what PPO samples from.
    # PPO(seed=...) would also call the vector env's seed(), which supersuit's lacks; the
    # env's own seeds are the reset above.
    set_random_seed(args.seed)
    model = PPO("MlpPolicy", vector, n_steps=1024, batch_size=256, learning_rate=3e-4,
                gamma=0.995, device="cpu", verbose=0)
    model.learn(total_timesteps=args.timesteps)
    train_s = time.perf_counter() - started
    policy_sha256 = parameters_sha256(model)
    print(f"trained {model.num_timesteps} agent decisions in {train_s:.0f} s; parameters "
          f"sha256 {policy_sha256}", file=sys.stderr)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    model.save(args.out.with_suffix(".zip"))  # the policy, beside the results

    seeds = list(range(args.seeds))
    results = {"scenario": args.scenario, "backend": args.backend, "seeds": seeds,
               "timesteps": model.num_timesteps, "repeat": REPEAT, "train_s": train_s,
               "seed": args.seed, "train_seed": args.train_seed,
               "policy_sha256": policy_sha256,
               "command": " ".join(sys.argv), "controllers": {}}
    evaluations = {"ppo": (CarSwarmParallelEnv(scenario, args.backend), policy_actor(model)),
                   "zero": (CarSwarmParallelEnv(scenario, args.backend),
                            lambda env, agent, obs: np.zeros(2, np.float32))}
    for kind in CONTROLLERS:
        evaluations[f"{kind} (expert_action)"] = (
            CarSwarmParallelEnv(with_kind(scenario, kind), args.backend),
            lambda env, agent, obs: env.expert_action(agent))
    for name, (env, act) in evaluations.items():
        started = time.perf_counter()
        results["controllers"][name] = evaluate(env, seeds, act)
        row = results["controllers"][name]
        print(f"{name:22s} success {row['success']:.2f}  collisions {row['collisions']}  "
              f"cost/car {row['mean_cost']:.1f} ({row['cars_with_cost']} cars)  time "
              f"{row['mean_time'] if row['mean_time'] is None else round(row['mean_time'], 1)}"
              f"  [{time.perf_counter() - started:.0f} s]", file=sys.stderr)
    args.out.write_text(json.dumps(results, indent=1) + "\n")


if __name__ == "__main__":
    main()
