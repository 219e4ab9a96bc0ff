"""A PettingZoo environment: every car of a scenario is an agent (the `[marl]` extra).

    from lbcs_mujoco.envs.multi import env, parallel_env
    par = parallel_env(scenario="crossing", backend="ode")     # a ParallelEnv
    observations, infos = par.reset(seed=3)                    # the swarms `sweep --seeds 3` runs
    actions = {agent: par.expert_action(agent) for agent in par.agents}    # what LbCS asks
    observations, rewards, terminations, truncations, infos = par.step(actions)
    aec = env(scenario="crossing", backend="mujoco")           # its AEC twin (parallel_to_aec)

Agents are `car_0`, `car_1`, ... in scenario order (`par.car_names[agent]` is the scenario's
name). One step is one control period `time.dt` of the scenario's `Simulation`.

- Action: a Box [-1, 1]^2 (float32) per agent; a means the car's (sigma1, sigma2) =
  a * ACTION_SCALE (v_max, w_max), as CarSwarmEnv's `normalize_actions=True`. Clipped to the
  Box; a wrong shape, a non-finite entry, a missing action for an agent in play or one for an
  agent out of play raises ValueError.
- Observation: observation.CarObservations (shape 6 + 5 k + 7 (m - 1) + 1, bounds in [-1, 1]).
- Reward (`reward=None`): PROGRESS_WEIGHT per metre closer to the target this step, plus
  REACH_BONUS on arriving; `reward=` a callable of the agent's info dict for the step
  (`default_reward` is this one) replaces it, e.g. `lambda info: default_reward(info) - 10 *
  info["cost"]`.
- `infos[agent]`: t, distance, progress, reached, collided, stop_reason, sigma, and the
  safety cost `cost` with its kinds `cost_contact`, `cost_overlap`, `cost_wall`,
  `cost_bound_i`, `cost_bound_ii` (cost.StepCost).
- Terminated: arrived (within `target_tolerance`), collided (cost.collided_now: a MuJoCo
  contact, on ode an overlap or a wall crossing of the disk), or the run left the domain of L
  (every agent then: the simulation cannot go on). Truncated: the scenario's duration is over.
  A finished agent is removed from `agents` after that step, as PettingZoo expects.
- A removed car stays in the physics, driven by the scenario's controller (`controller.kind`;
  LbCS holds an arrived car at its target): the others still meet it, see it (flag 0 in
  their observation) and are judged against it. The episode ends when no agent is left.
- `expert_action(agent)`: the controller's sigma for the car now (`sim.command`), in the
  normalised action space, clipped to the Box (the controller may ask for more than the Box
  holds; `sim.command` keeps the unclipped sigma).
- `reset(seed=s)` regenerates every generated swarm (and fault noise) exactly as `sweep
  --seeds s` does; `reset()` without a seed draws the next such seed from the environment's
  own generator (seeded by the last `reset(seed=...)`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import Any, ClassVar, NoReturn

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from pettingzoo import ParallelEnv
from pettingzoo.utils.conversions import parallel_to_aec

from ..scenario import Scenario, load_scenario
from ..simulation import Simulation
from .car_swarm import (
    ACTION_SCALE,
    BOIDS_OBSERVED,
    PROGRESS_WEIGHT,
    REACH_BONUS,
    SEED_RANGE,
    seeded_scenario,
)
from .cost import (
    CONTACT,
    COST_KEYS,
    DISTANCE,
    OVERLAP,
    WALL,
    StepCost,
    cost_table,
    state_kinds,
)
from .observation import CarObservations

Reward = Callable[[dict[str, Any]], float]


def default_reward(info: dict[str, Any]) -> float:
    """PROGRESS_WEIGHT per metre the car came closer to its target this step, plus
    REACH_BONUS on the step it arrives."""
    return PROGRESS_WEIGHT * info["progress"] + REACH_BONUS * info["reached"]


class CarSwarmParallelEnv(ParallelEnv):
    """Every car of a scenario an agent, both backends (module docstring).

    `scenario`: a Scenario, a YAML path or a bundled scenario's name; `backend`: mujoco or
    ode; `boids_observed`: the k nearest boids in each observation; `reward`: None (the
    default reward) or a callable of an agent's step info."""

    metadata: ClassVar[dict[str, Any]] = {"name": "lbcs_car_swarm_v0", "render_modes": [],
                                          "is_parallelizable": True}

    def __init__(self, scenario: Scenario | str | Path, backend: str = "mujoco",
                 boids_observed: int = BOIDS_OBSERVED, reward: Reward | None = None,
                 render_mode: str | None = None) -> None:
        if not isinstance(scenario, Scenario):
            from ..resources import resolve_scenario

            scenario = load_scenario(resolve_scenario(scenario))
        if isinstance(boids_observed, bool) or not isinstance(boids_observed, int) \
                or boids_observed < 0:
            raise ValueError(f"boids_observed: expected an integer >= 0, got {boids_observed!r}")
        if reward is not None and not callable(reward):
            raise ValueError(f"reward: expected None or a callable of the info dict, "
                             f"got {reward!r}")
        if render_mode is not None:
            raise ValueError(f"render_mode: this environment does not render "
                             f"(got {render_mode!r}); CarSwarmEnv does")
        self.render_mode = None
        self.base_scenario = scenario
        self.sim = Simulation(scenario, backend)
        cars = scenario.cars
        self.possible_agents = [f"car_{k}" for k in range(cars.count)]
        self.agents: list[str] = []
        self.car_names = dict(zip(self.possible_agents, cars.names, strict=True))
        self._index = {agent: k for k, agent in enumerate(self.possible_agents)}
        self._reward = reward or default_reward
        # sigma = action * sigma_scale[k], per car: CarSwarmEnv's normalised Box
        self.sigma_scale = ACTION_SCALE * np.column_stack([cars.v_max, cars.w_max])
        self.sigma_scale.setflags(write=False)
        observe = CarObservations(scenario, boids_observed)
        self._judge = _make_judge(scenario, observe)
        self._action_spaces = {agent: spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
                               for agent in self.possible_agents}
        self._observation_spaces = {
            agent: spaces.Box(observe.low, observe.high, dtype=np.float32)
            for agent in self.possible_agents}
        self._np_random: np.random.Generator | None = None
        self._swarm_seed: int | None = None
        self._cost = StepCost(self.sim)
        self._active = np.zeros(cars.count, dtype=bool)
        self._tolerance = cars.target_tolerance.tolist()
        self._scale = self.sigma_scale.tolist()
        # the cost table's columns of a collision (cost.collided_now): a MuJoCo contact, on
        # ode an overlap or a wall crossing of the disk
        self._collision_columns = (1 + CONTACT, 1 + CONTACT) if backend == "mujoco" \
            else (1 + OVERLAP, 1 + WALL)
        self._contacts = backend == "mujoco"  # a step's contacts fold into its cost table
        self._sigma = np.zeros((cars.count, 2))  # the step's sigma (`_sigmas`)
        self._playing: list[tuple[str, int]] = []  # (agent, car index) of the agents in play

    # -- the PettingZoo API -----------------------------------------------------------------

    def observation_space(self, agent: str) -> spaces.Box:
        return self._observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Box:
        return self._action_spaces[agent]

    def reset(self, seed: int | None = None, options: dict | None = None
              ) -> tuple[dict[str, np.ndarray], dict[str, dict]]:
        if seed is not None or self._np_random is None:
            self._np_random, _ = seeding.np_random(seed)
        swarm_seed = seed if seed is not None else int(self._np_random.integers(SEED_RANGE))
        if swarm_seed == self._swarm_seed:
            self.sim.reset()  # the same swarms: no new model to build
        else:
            self.sim.reset(scenario=seeded_scenario(self.base_scenario, swarm_seed))
            self._swarm_seed = swarm_seed
        self._cost = StepCost(self.sim)
        self._active[:] = True
        self._play(self.possible_agents[:])
        rows, table = self._judge(self.sim, self._active)
        self._distance = table[:, DISTANCE].tolist()
        infos = {agent: self._reset_info(k) for k, agent in enumerate(self.agents)}
        return {agent: rows[k] for k, agent in enumerate(self.agents)}, infos

    def step(self, actions: dict[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        agents = self.agents
        if not agents:
            raise RuntimeError("no agent is left in play: call reset()")
        sim = self.sim
        sigma, sigmas = self._sigmas(actions)
        sim.step(sigma=sigma)
        rows, table = self._judge(sim, self._active)
        t, reason, out_of_time = sim.t, sim.stop_reason, sim.done
        if reason is not None or self._contacts:
            self._cost.fold_into(table)
        costs = table.tolist()
        distances = [c[DISTANCE] for c in costs]
        before, self._distance = self._distance, distances
        tolerance, reward = self._tolerance, self._reward
        first, second = self._collision_columns
        stopped = reason is not None
        rewards, terminations, truncations, infos = {}, {}, {}, {}
        finished = []
        playing = self._playing
        for agent, k in playing:
            c = costs[k]
            reached = distances[k] <= tolerance[k]
            collided = c[first] > 0.0 or c[second] > 0.0
            info = {"t": t, "distance": distances[k], "progress": before[k] - distances[k],
                    "reached": reached, "collided": collided, "stop_reason": reason,
                    "sigma": sigmas[k], "cost": c[0], "cost_contact": c[1],
                    "cost_overlap": c[2], "cost_wall": c[3], "cost_bound_i": c[4],
                    "cost_bound_ii": c[5]}
            terminated = reached or collided or stopped
            rewards[agent] = float(reward(info))
            terminations[agent] = terminated
            truncations[agent] = out_of_time and not terminated
            infos[agent] = info
            if terminated or out_of_time:
                finished.append(agent)
        if finished:  # their flag in the others' rows
            for agent in finished:
                self._active[self._index[agent]] = False
            rows = self._judge(sim, self._active)[0]
            self._play([agent for agent in agents if agent not in finished])
        observations = {agent: rows[k] for agent, k in playing}
        return observations, rewards, terminations, truncations, infos

    def close(self) -> None:
        """Nothing to release (no renderer)."""

    def expert_action(self, agent: str) -> np.ndarray:
        """The scenario controller's sigma for `agent`'s car at the current state, in the
        normalised action space (sigma / (ACTION_SCALE (v_max, w_max))), clipped to the Box."""
        if agent not in self._index:
            raise ValueError(f"agent: expected one of {', '.join(self.possible_agents)}, "
                             f"got {agent!r}")
        k = self._index[agent]
        return np.clip(self.sim.command[k] / self.sigma_scale[k], -1.0, 1.0).astype(np.float32)

    # -- internals --------------------------------------------------------------------------

    def _sigmas(self, actions: Any) -> tuple[np.ndarray, list[list[float]]]:
        """The sigma (m, 2) of every car for this step, each agent's action clipped to the
        Box and scaled by sigma_scale, the controller's command for a car out of play (in a
        buffer the next step overwrites), and each car's as a list (the agents' infos).
        ValueError names what is wrong with `actions` (`_refuse`, `_checked_action`)."""
        playing, scale, sigma = self._playing, self._scale, self._sigma
        if type(actions) is not dict or len(actions) != len(playing):
            self._refuse(actions)
        if len(playing) < len(scale):
            sigma[:] = self.sim.command
        sigmas = [[]] * len(scale)
        for agent, k in playing:
            action = actions[agent] if agent in actions else self._refuse(actions)
            a1, a2 = action.tolist() if type(action) is np.ndarray and action.shape == (2,) \
                else self._checked_action(agent, action)
            if not (-1.0 <= a1 <= 1.0 and -1.0 <= a2 <= 1.0):  # NaN fails it too
                a1, a2 = self._clipped(agent, action, a1, a2)
            s1, s2 = scale[k]
            sigma[k, 0], sigma[k, 1] = s1, s2 = a1 * s1, a2 * s2
            sigmas[k] = [s1, s2]
        return sigma, sigmas

    def _play(self, agents: list[str]) -> None:
        """`agents` are those in play from now."""
        self.agents = agents
        self._playing = [(agent, self._index[agent]) for agent in agents]

    def _clipped(self, agent: str, action: Any, a1: float, a2: float) -> tuple[float, float]:
        """The entries clipped to [-1, 1]; ValueError naming a non-finite one."""
        if not (math.isfinite(a1) and math.isfinite(a2)):
            self._checked_action(agent, action)  # raises
        return min(max(a1, -1.0), 1.0), min(max(a2, -1.0), 1.0)

    def _refuse(self, actions: Any) -> NoReturn:
        """Raise ValueError saying what is wrong with an `actions` that is not one action
        for each agent in play."""
        if not isinstance(actions, dict):
            raise ValueError(f"actions: expected a dict of agent -> action, got "
                             f"{type(actions).__name__}")
        missing = [agent for agent in self.agents if agent not in actions]
        if missing:
            raise ValueError(f"actions: no action for {', '.join(missing)} (in play)")
        extra = sorted(str(agent) for agent in actions if agent not in self.agents)
        raise ValueError(f"actions: {', '.join(extra)} not in play (agents: "
                         f"{', '.join(self.agents)})")

    def _checked_action(self, agent: str, action: Any) -> tuple[float, float]:
        """The action's two entries (clipped by the caller); ValueError for a wrong shape or
        a non-finite entry."""
        array = np.asarray(action, dtype=float)
        if array.shape != (2,):
            raise ValueError(f"actions[{agent!r}]: expected shape (2,) (sigma1, sigma2 of car "
                             f"{self.car_names[agent]}), got {array.shape}")
        a1, a2 = array.tolist()
        for c, value in enumerate((a1, a2)):
            if not math.isfinite(value):
                raise ValueError(f"actions[{agent!r}][{c}] is not finite ({value!r})")
        return a1, a2

    def _reset_info(self, k: int) -> dict[str, Any]:
        return {"t": self.sim.t, "distance": self._distance[k], "progress": 0.0,
                "reached": False, "collided": False, "stop_reason": None,
                **dict.fromkeys(COST_KEYS, 0.0)}


def _make_judge(scenario: Scenario, observe: CarObservations
                ) -> Callable[[Simulation, np.ndarray], tuple[np.ndarray, np.ndarray]]:
    """(sim, active) -> (observation rows, the judge table (m, 7): the cost table of the
    state's kinds, then the distance to the target in column cost.DISTANCE): the compiled
    kernel under the compiled engine, else the numpy references (`observe`, cost.cost_table
    of cost.state_kinds)."""
    if scenario.controller.engine == "compiled":
        from .compiled import CompiledJudge

        return CompiledJudge(scenario, observe)
    def judge(sim: Simulation, active: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        state, target = sim.car_state, sim.scenario.cars.target
        distance = np.hypot(state[:, 0] - target[:, 0], state[:, 1] - target[:, 1])
        return observe(sim, active), np.column_stack([cost_table(state_kinds(sim)), distance])

    return judge


def parallel_env(scenario: Scenario | str | Path = "crossing", backend: str = "mujoco",
                 **options: Any) -> CarSwarmParallelEnv:
    """The ParallelEnv of `scenario` (CarSwarmParallelEnv's arguments as `options`)."""
    return CarSwarmParallelEnv(scenario, backend, **options)


def env(scenario: Scenario | str | Path = "crossing", backend: str = "mujoco",
        **options: Any):
    """The AEC twin of `parallel_env(...)` (pettingzoo's parallel_to_aec)."""
    return parallel_to_aec(parallel_env(scenario, backend, **options))
