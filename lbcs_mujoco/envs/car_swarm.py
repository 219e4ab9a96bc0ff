"""A Gymnasium environment: one car of a scenario driven by the agent, the rest by LbCS.

    env = CarSwarmEnv("single_car", backend="ode", car=0, residual=True)
    obs, info = env.reset(seed=3)             # the swarms `sweep --seeds 3` runs
    obs, reward, terminated, truncated, info = env.step(np.zeros(2, np.float32))

One step is one control period `time.dt` of the scenario's `Simulation`: the controlled car
gets the action as its (sigma1, sigma2) (with `residual=True`: LbCS's own sigma plus the
action), every other car gets the sigma the scenario's controller asks for (`sim.command`),
and the boids keep their law. Actions beyond the Box are clipped to it; an action of another
shape, or with a non-finite entry, raises ValueError.

The action Box is +-ACTION_SCALE (v_max, w_max) of the car, in sigma's units. With
`normalize_actions=True` (recommended for RL: stable-baselines3 and most agents expect a
symmetric Box in [-1, 1]) it is [-1, 1] x [-1, 1] instead, and an action a means the sigma
a * ACTION_SCALE (v_max, w_max): the same sigma the raw Box gives for that scaled action.

Observation (float32, in the car's frame: x ahead, y to its left):
- the target: its position relative to the car (2), sin and cos of the heading error (2);
- the car's v and w (2);
- the k nearest boids (k = `boids_observed`, nearest first): relative position (2), velocity
  relative to the car's centre (2), 1 (a boid) or, padding when fewer exist, all 0 (5 each);
- each other car, in scenario order: relative position (2), sin and cos of its heading
  relative to the car's (2), its v and w (2) (6 each).

Reward, per step: `PROGRESS_WEIGHT` per metre the car came closer to its target position;
`REACH_BONUS` when it reaches it (within `target_tolerance`); `-COLLISION_PENALTY` when it
collides; `-EXIT_PENALTY` when the run leaves the domain of L (a car past a wall or a
barrier: the simulation stops).

Terminated: reached, collided (cost.collided_now: on MuJoCo a contact of the car's bodies
with a boid, a car or a wall, from the physics; on ode a clearance <= 0 between its protective
disk and a boid, a car or a wall, or a stop of the run on such an overlap naming the car) or
left the domain of L. Truncated: the scenario's duration is over.

Info: t, distance, reached, collided, stop_reason, sigma, and the step's safety cost as
Safety-Gymnasium names it, `cost` and `cost_<kind>` (cost.StepCost, shared with the
multi-agent environment).

`reset(seed=s)` regenerates every generated swarm exactly as `sweep --seeds s` does
(`scenario.seeding.seeded_raw` on the scenario's raw mapping); `reset()` without a seed draws the
next such seed from `self.np_random`. Swarms given by `positions` never change.

Things to trip on:
- With `residual=True` and action 0 the car follows LbCS: on MuJoCo bit for bit the run
  `run` makes; on ode sigma is held over each period (`Simulation.step(sigma=...)`) where
  `run` re-evaluates it at every integrator stage, so the runs agree only to that difference.
- A reset with a seed builds the scenario's MuJoCo model anew (its swarms changed).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, ClassVar

import gymnasium
import numpy as np
from gymnasium import spaces

from ..scenario.seeding import seeded_raw
from ..scenario.spec import Scenario, load_scenario, scenario_from_dict
from ..simulation import Simulation
from .cost import COST_KINDS, StepCost, collided_now, cost_info

ACTION_SCALE = 2.0  # the action Box: +-ACTION_SCALE (v_max, w_max) per second of the car
PROGRESS_WEIGHT = 1.0  # reward per metre closer to the target
REACH_BONUS = 10.0
COLLISION_PENALTY = 10.0
EXIT_PENALTY = 10.0
BOIDS_OBSERVED = 8
SEED_RANGE = 2**31  # reset() without a seed draws a sweep seed in [0, SEED_RANGE)
RENDER_SIZE = (640, 480)


class CarSwarmEnv(gymnasium.Env):
    """One car of a scenario under the agent's sigma, the others under LbCS (module docstring).

    `scenario`: a Scenario, a YAML path or a bundled scenario's name; `backend`: mujoco or
    ode; `car`: the index of the controlled car; `residual`: the action is added to LbCS's
    sigma; `boids_observed`: the k nearest boids in the observation; `render_mode`: None or
    "rgb_array" (the top view of the video, RENDER_SIZE); `normalize_actions`: the action Box
    is [-1, 1]^2, scaled to the raw bounds (module docstring).
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 30}

    def __init__(self, scenario: Scenario | str | Path, backend: str = "mujoco", car: int = 0,
                 residual: bool = False, boids_observed: int = BOIDS_OBSERVED,
                 render_mode: str | None = None, normalize_actions: bool = False) -> None:
        if not isinstance(scenario, Scenario):
            from ..resources import resolve_scenario

            scenario = load_scenario(resolve_scenario(scenario))
        m = scenario.cars.count
        if isinstance(car, bool) or not isinstance(car, (int, np.integer)) or not 0 <= car < m:
            raise ValueError(f"car: expected a car index in [0, {m}), got {car!r}")
        if isinstance(boids_observed, bool) or not isinstance(boids_observed, int) \
                or boids_observed < 0:
            raise ValueError(f"boids_observed: expected an integer >= 0, got {boids_observed!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode: expected None or one of "
                             f"{', '.join(self.metadata['render_modes'])}, got {render_mode!r}")
        self.base_scenario = scenario
        self.car, self.residual, self.k = int(car), bool(residual), boids_observed
        self.render_mode = render_mode
        self.sim = Simulation(scenario, backend)
        cars = scenario.cars
        # sigma = action * action_scale: the raw bounds, or 1 with the raw Box
        self.sigma_bound = ACTION_SCALE * np.array([cars.v_max[self.car], cars.w_max[self.car]])
        self.normalize_actions = bool(normalize_actions)
        self.action_scale = self.sigma_bound if self.normalize_actions else np.ones(2)
        bound = (np.ones(2) if self.normalize_actions else self.sigma_bound).astype(np.float32)
        self.action_space = spaces.Box(-bound, bound, dtype=np.float32)
        size = 6 + 5 * self.k + 6 * (m - 1)
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(size,), dtype=np.float32)
        self._renderer = None
        self._cost = StepCost(self.sim)
        self._kinds = np.zeros(len(COST_KINDS), dtype=bool)
        self._distance = self._target_distance()

    # -- the Gymnasium API ------------------------------------------------------------------

    def reset(self, *, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        swarm_seed = seed if seed is not None else int(self.np_random.integers(SEED_RANGE))
        self.sim.reset(scenario=seeded_scenario(self.base_scenario, swarm_seed))
        self._cost = StepCost(self.sim)
        self._kinds = np.zeros(len(COST_KINDS), dtype=bool)
        self._distance = self._target_distance()
        return self._observation(), self._info(False, False, self.sim.command[self.car])

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        sim, k = self.sim, self.car
        own = self._checked_action(action)
        sigma = np.array(sim.command, dtype=float)  # (m, 2): LbCS for every car
        sigma[k] = sigma[k] + own if self.residual else own
        sim.step(sigma=sigma)
        self._kinds = self._cost.step()[k]
        distance = self._target_distance()
        reached = bool(distance <= sim.scenario.cars.target_tolerance[k])
        collided = collided_now(self._kinds, sim.backend)
        left_domain = sim.stop_reason is not None
        reward = PROGRESS_WEIGHT * (self._distance - distance) + REACH_BONUS * reached \
            - COLLISION_PENALTY * collided - EXIT_PENALTY * left_domain
        self._distance = distance
        terminated = reached or collided or left_domain
        truncated = sim.done and not terminated
        return (self._observation(), float(reward), terminated, truncated,
                self._info(reached, collided, sigma[k]))

    def render(self) -> np.ndarray | None:
        """The top view of the video (targets, cars, boids), (H, W, 3) uint8; None unless
        render_mode is "rgb_array"."""
        if self.render_mode is None:
            return None
        from ..physics._mujoco import mujoco
        from ..report.scene_markers import (
            add_targets,
            arrow_z,
            car_colours,
            fit_distance,
            pose_scene,
        )

        sim = self.sim
        if self._renderer is None:
            from ..physics.scene import build_scene

            scene = build_scene(sim.scenario)
            model = scene.model
            width, height = RENDER_SIZE
            model.vis.global_.offwidth = max(int(model.vis.global_.offwidth), width)
            model.vis.global_.offheight = max(int(model.vis.global_.offheight), height)
            camera = mujoco.MjvCamera()
            camera.type = mujoco.mjtCamera.mjCAMERA_FREE
            camera.lookat[:] = [sim.scenario.width / 2, sim.scenario.height / 2, 0.0]
            camera.distance = fit_distance(sim.scenario, float(model.vis.global_.fovy),
                                           width, height)
            camera.azimuth, camera.elevation = 90.0, -90.0
            self._renderer = (scene, mujoco.MjData(model), camera, car_colours(scene),
                              mujoco.Renderer(model, height, width))
        scene, data, camera, colours, renderer = self._renderer
        if sim.backend == "mujoco":
            pose_scene(scene, data, sim.boid_pos, qpos=sim.data.qpos)
        else:
            pose_scene(scene, data, sim.boid_pos, car_state=sim.car_state)
        renderer.update_scene(data, camera)
        add_targets(renderer.scene, sim.scenario, colours, arrow_z(scene))
        return renderer.render().copy()

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer[-1].close()
            self._renderer = None

    # -- internals --------------------------------------------------------------------------

    def _checked_action(self, action: np.ndarray) -> np.ndarray:
        array = np.asarray(action, dtype=float)
        if array.shape != (2,):
            raise ValueError(f"action: expected shape (2,) (sigma1, sigma2 of car "
                             f"{self.base_scenario.cars.names[self.car]}), got {array.shape}")
        bad = np.flatnonzero(~np.isfinite(array))
        if len(bad):
            raise ValueError(f"action[{bad[0]}] is not finite ({array[bad[0]]!r})")
        clipped = np.clip(array, self.action_space.low, self.action_space.high)
        return clipped * self.action_scale  # the car's sigma

    def _target_distance(self) -> float:
        k = self.car
        return float(np.linalg.norm(self.sim.car_state[k, :2]
                                    - self.sim.scenario.cars.target[k, :2]))

    def _observation(self) -> np.ndarray:
        sim, k = self.sim, self.car
        cars, state = sim.scenario.cars, sim.car_state  # (m, 5)
        theta, v, w = state[k, 2:]
        cos, sin = np.cos(theta), np.sin(theta)

        def to_car(vectors: np.ndarray) -> np.ndarray:  # (N, 2) world -> the car's frame
            return np.column_stack([cos * vectors[:, 0] + sin * vectors[:, 1],
                                    -sin * vectors[:, 0] + cos * vectors[:, 1]])

        target = cars.target[k]
        heading_error = target[2] - theta
        parts = [to_car((target[:2] - state[k, :2])[None])[0],
                 [np.sin(heading_error), np.cos(heading_error), v, w]]
        boids = np.zeros((self.k, 5))
        if self.k and sim.scenario.boids.count:
            offset = sim.boid_pos - state[k, :2]  # (n, 2)
            order = np.argsort(np.einsum("ic,ic->i", offset, offset), kind="stable")[:self.k]
            half = cars.length[k] / 2
            centre_vel = np.array([v * cos - half * w * sin, v * sin + half * w * cos])
            boids[:len(order), 0:2] = to_car(offset[order])
            boids[:len(order), 2:4] = to_car(sim.evaluation.boid_vel[order] - centre_vel)
            boids[:len(order), 4] = 1.0
        others = np.delete(np.arange(cars.count), k)
        relative = state[others]
        heading = relative[:, 2] - theta
        cars_part = np.column_stack([to_car(relative[:, :2] - state[k, :2]), np.sin(heading),
                                     np.cos(heading), relative[:, 3], relative[:, 4]])
        parts += [boids.ravel(), cars_part.ravel()]
        return np.concatenate(parts).astype(np.float32)

    def _info(self, reached: bool, collided: bool, sigma: np.ndarray) -> dict[str, Any]:
        sim = self.sim
        return {"t": sim.t, "distance": self._distance, "reached": reached,
                "collided": collided, "stop_reason": sim.stop_reason,
                "sigma": np.array(sigma, dtype=float), **cost_info(self._kinds)}


def seeded_scenario(base: Scenario, seed: int) -> Scenario:
    """`base` with its generated swarms (and fault noise) drawn as `sweep --seeds seed` draws
    them (`study.grid.seeded_raw`); `base` itself when it was not made from a mapping."""
    if not isinstance(base.raw, dict):
        return base
    raw, _ = seeded_raw(base.raw, seed, 0.0, base.source)
    return scenario_from_dict(raw, base.source, base.name)
