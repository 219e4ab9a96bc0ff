"""The PettingZoo environment (lbcs_mujoco.envs.multi) and the safety cost both environments
report: PettingZoo's own API and seed tests on every bundled multi-car scenario, both backends
(with a broken env each must refuse); the cost 0 on an LbCS run of the paper and positive on
the parked-boid collision; expert_action is the controller's sigma; finished agents leave;
the compiled kernel equals the numpy reference."""

from __future__ import annotations

import copy
import warnings

import numpy as np
import pytest
import yaml
from conftest import CAR, MULTI, REPO, make_scenario, scenario_dict
from test_envs import SOURCE, two_cars

pytest.importorskip("pettingzoo", reason="pettingzoo is not installed (the [marl] extra)")
from pettingzoo.test import api_test, parallel_api_test, parallel_seed_test

from lbcs_mujoco.envs import CarSwarmEnv
from lbcs_mujoco.envs.car_swarm import ACTION_SCALE, REACH_BONUS
from lbcs_mujoco.envs.cost import (
    COST_KEYS,
    COST_KINDS,
    DISTANCE,
    StepCost,
    collided_now,
    cost_info,
    cost_table,
    state_kinds,
)
from lbcs_mujoco.envs.multi import (
    CarSwarmParallelEnv,
    default_reward,
    env,
    parallel_env,
)
from lbcs_mujoco.envs.observation import CarObservations
from lbcs_mujoco.scenario import scenario_from_dict
from lbcs_mujoco.scenario.seeding import seeded_raw
from lbcs_mujoco.simulation import Simulation

HEAVY = {"large_swarm", "crowd_1000"}  # 1000 boids: their API runs are slow
MULTI_CAR = [path for path in sorted([*REPO.glob("scenarios/*.yaml"),
                                      *REPO.glob("scenarios/challenge/*.yaml")])
             if len(yaml.safe_load(path.read_text())["cars"]) > 1]
# The bundled collision negative control (tests/test_mujoco.py): a boid that never moves
# (alone on its centroid) and ignores the car (sigma 0) sits on the car's path.
PARKED = {"name": "rock", "radius": 0.4, "positions": [[18, 10]], "gains": {"sigma": 0}}
ROCK = dict(time={"duration": 15, "dt": 0.01}, cars=[{**CAR, "gains": {"delta": [12, 2]}}])


def shortened(path, duration: float = 1.0):
    raw = yaml.safe_load(path.read_text())
    raw["time"] = {"duration": duration, "dt": raw["time"]["dt"]}
    return scenario_from_dict(raw, str(path))


def expert_run(par: CarSwarmParallelEnv, seed: int) -> tuple[dict, dict]:
    """Every agent under expert_action to the end: (summed infos per agent, last step)."""
    par.reset(seed=seed)
    totals = {agent: dict.fromkeys(("cost", *(f"cost_{k}" for k in COST_KINDS)), 0.0)
              for agent in par.possible_agents}
    last = {}
    while par.agents:
        _, _, terminations, truncations, infos = par.step(
            {agent: par.expert_action(agent) for agent in par.agents})
        for agent, info in infos.items():
            for key in totals[agent]:
                totals[agent][key] += info[key]
            last[agent] = {**info, "terminated": terminations[agent],
                           "truncated": truncations[agent]}
    return totals, last


@pytest.mark.parametrize("backend", ["ode", "mujoco"])
@pytest.mark.parametrize("path", [pytest.param(p, id=p.stem, marks=[pytest.mark.slow]
                                               if p.stem in HEAVY else [])
                                  for p in MULTI_CAR])
def test_pettingzoo_api_and_seed_tests_pass(path, backend):
    """parallel_api_test, parallel_seed_test, and api_test on the AEC twin, every warning an
    error; 1 s of each scene (100 steps, the last truncating every agent)."""
    scenario = shortened(path)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        parallel_api_test(parallel_env(scenario, backend), num_cycles=120)
        parallel_seed_test(lambda: parallel_env(scenario, backend), num_cycles=120)
        api_test(env(scenario, backend), num_cycles=120)


def test_the_multi_car_scenes_are_the_bundled_ones():
    assert {"crossing", "crossing4", "head_on"} <= {path.stem for path in MULTI_CAR}


class KeepsFinishedAgents(CarSwarmParallelEnv):
    """Breaks the API: an agent truncated at the end of time stays in `agents`."""

    def step(self, actions):
        agents = self.agents[:]
        out = super().step(actions)
        self.agents = agents
        return out


class Float64Observations(CarSwarmParallelEnv):
    """Breaks the API: float64 observations in a float32 Box."""

    def step(self, actions):
        obs, *rest = super().step(actions)
        return ({agent: row.astype(np.float64) for agent, row in obs.items()}, *rest)


class IgnoresTheSeed(CarSwarmParallelEnv):
    """Breaks seeding: every reset draws its swarms from fresh entropy."""

    def reset(self, seed=None, options=None):
        return super().reset(seed=int(np.random.default_rng().integers(2**31)), options=options)


def test_pettingzoo_tests_refuse_broken_envs():
    """Negative controls: each of PettingZoo's tests fails an env that breaks what it checks."""
    scenario = shortened(REPO / "scenarios" / "crossing.yaml", duration=0.2)
    with pytest.raises(AssertionError):
        parallel_api_test(KeepsFinishedAgents(scenario, "ode"), num_cycles=40)
    from pettingzoo.utils.conversions import parallel_to_aec

    with pytest.raises(AssertionError, match="Out of bounds observation"):
        api_test(parallel_to_aec(Float64Observations(scenario, "ode")), num_cycles=40)
    with pytest.raises(AssertionError, match="Incorrect observations"):
        parallel_seed_test(lambda: IgnoresTheSeed(scenario, "ode"), num_cycles=40)


def test_a_seed_gives_sweeps_swarms_and_the_same_episode():
    """PettingZoo's parallel seed test compares one step only; here whole episodes."""
    path = REPO / "scenarios" / "crossing.yaml"
    scenario = shortened(path, duration=0.6)
    par = parallel_env(scenario, "ode")
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, size=(60, 2, 2)).astype(np.float32)

    def episode(seed):
        obs, _ = par.reset(seed=seed)
        seen = [obs["car_0"], obs["car_1"]]
        for step in actions:
            if not par.agents:
                break
            obs, rewards, *_ = par.step({a: step[k] for k, a in enumerate(par.agents)})
            seen += [*obs.values(), np.array(list(rewards.values()))]
        return seen

    first = episode(7)
    swept, _ = seeded_raw(scenario.raw, 7, 0.0, str(path))
    assert np.array_equal(scenario_from_dict(swept, str(path)).boids.start,
                          par.sim.scenario.boids.start)
    again = episode(7)
    assert len(first) == len(again) > 100
    assert all(np.array_equal(a, b) for a, b in zip(first, again, strict=True))
    other = episode(8)
    assert not np.array_equal(first[0], other[0])  # negative control: other swarms
    # reset() without a seed draws the next swarm seed from the env's own generator
    par.reset(seed=3)
    drawn, drawn_next = par.reset()[0]["car_0"], par.reset()[0]["car_0"]
    par.reset(seed=3)
    assert np.array_equal(drawn, par.reset()[0]["car_0"])
    assert not np.array_equal(drawn, drawn_next)


@pytest.mark.parametrize("backend", ["ode", pytest.param("mujoco", marks=pytest.mark.slow)])
def test_cost_is_zero_on_an_lbcs_run_of_the_paper(backend):
    """The paper under expert_action (LbCS) arrives without a step of cost. The same check
    fails on the parked-boid collision (next test), and the car's own arrival is asserted."""
    par = parallel_env("paper", backend)
    totals, last = expert_run(par, seed=0)
    assert last["car_0"]["terminated"] and last["car_0"]["reached"]
    assert totals["car_0"] == dict.fromkeys(totals["car_0"], 0.0)


@pytest.mark.parametrize("backend", ["ode", "mujoco"])
def test_cost_is_positive_on_the_parked_boid_collision(backend):
    """Negative control of the paper's 0: LbCS driving at a boid that ignores it collides;
    the cost says so (an overlap of the disks, and on MuJoCo the chassis' contact), the agent
    is terminated as collided. The same boid 3.5 m off the path costs nothing."""
    totals, last = expert_run(parallel_env(make_scenario(swarms=[PARKED], **ROCK), backend), 0)
    assert last["car_0"]["terminated"] and last["car_0"]["collided"]
    assert totals["car_0"]["cost"] >= 1 and totals["car_0"]["cost_overlap"] >= 1
    assert totals["car_0"]["cost_contact"] == (1 if backend == "mujoco" else 0)
    assert totals["car_0"]["cost_wall"] == totals["car_0"]["cost_bound_i"] == 0
    off_path = {**PARKED, "positions": [[18, 13.5]]}
    totals, last = expert_run(parallel_env(make_scenario(swarms=[off_path], **ROCK), backend), 0)
    assert last["car_0"]["truncated"] and totals["car_0"]["cost"] == 0


def test_each_cost_kind_is_counted_on_its_own():
    """bound_i: full acceleration stops the run on the speed bound (ode: the stop's term);
    bound_ii: turning hard while slow; wall: a car without its wall barrier driven into the
    right wall (its disk crosses it; on MuJoCo the chassis then touches it)."""
    away = two_cars(cars=[{"name": "A", "start": [34, 10, 0.0], "target": [8, 10, 0.0]}])
    par = parallel_env(scenario_from_dict(away, SOURCE), "ode")
    par.reset(seed=0)
    while par.agents:
        _, _, term, _, infos = par.step({"car_0": np.array([1.0, 0.0], np.float32)})
    assert "car A speed bound" in infos["car_0"]["stop_reason"] and term["car_0"]
    assert infos["car_0"]["cost"] == infos["car_0"]["cost_bound_i"] == 1
    assert infos["car_0"]["cost_overlap"] == infos["car_0"]["cost_wall"] == 0
    par = parallel_env(scenario_from_dict(two_cars(), SOURCE), "ode")
    par.reset(seed=0)
    seen = []
    while "car_0" in par.agents:
        _, _, _, _, infos = par.step({a: np.array([0.02, 1.0], np.float32) for a in par.agents})
        seen.append(infos["car_0"]["cost_bound_ii"])
    assert seen[0] == 0 and max(seen) == 1 and infos["car_0"]["cost_bound_i"] == 0
    for backend in ("ode", "mujoco"):
        crash = [{**CAR, "start": [35, 10, 0.0], "target": [8, 10, 0.0],
                  "gains": {"tau": 0, "xi": 0}}]  # no wall barrier, no speed bound
        par = parallel_env(make_scenario(swarms=[], cars=crash,
                                         time={"duration": 15, "dt": 0.01}), backend)
        par.reset(seed=0)
        totals = dict.fromkeys(("cost_wall", "cost_contact"), 0.0)
        while par.agents:
            ahead = np.array([0.2 if par.sim.t < 1 else 0.0, 0.0], np.float32)
            _, _, term, _, infos = par.step({"car_0": ahead})
            for key in totals:
                totals[key] += infos["car_0"][key]
        assert term["car_0"] and infos["car_0"]["collided"] and totals["cost_wall"] >= 1
        assert totals["cost_contact"] == (1 if backend == "mujoco" else 0)


def test_the_single_car_env_reports_the_same_cost():
    """CarSwarmEnv's info carries the cost of the same function: the parked-boid hit costs,
    the off-path boid does not."""
    for positions, expected in (([[18, 10]], True), ([[18, 13.5]], False)):
        car_env = CarSwarmEnv(make_scenario(swarms=[{**PARKED, "positions": positions}], **ROCK),
                              backend="mujoco", residual=True)
        car_env.reset(seed=0)
        total = {key: 0.0 for key in ("cost", *(f"cost_{k}" for k in COST_KINDS))}
        while True:
            _, _, terminated, truncated, info = car_env.step(np.zeros(2, np.float32))
            for key in total:
                total[key] += info[key]
            if terminated or truncated:
                break
        assert (total["cost"] > 0) is expected and (total["cost_contact"] == 1) is expected
        assert info["collided"] is expected


@pytest.mark.parametrize("kind", ["lbcs", "apf"])
def test_expert_action_is_the_controllers_sigma(kind):
    """On MuJoCo, with every agent under expert_action: a Simulation of the same scene fed
    the sigma the env applies stays on the env's states bit for bit, and its controller's
    command, normalised and clipped, is the expert action exactly, every step. Under LbCS a
    run by its own controller (sim.step()) stays close: it differs by the float32 rounding of
    the actions and the clip (LbCS asks car A for 1.04 of the Box at the start of crossing;
    the baselines' tracking law asks 2.4 for 17 steps, so apf's own run goes elsewhere).
    Negative control: the other kind's expert is far from it."""
    raw = yaml.safe_load((REPO / "scenarios" / "crossing.yaml").read_text())
    raw["time"] = {"duration": 4, "dt": 0.01}

    def scene(controller):
        return scenario_from_dict({**copy.deepcopy(raw), "controller": {
            **raw["controller"], "kind": controller}}, "crossing.yaml")

    par = parallel_env(scene(kind), "mujoco")
    par.reset(seed=0)
    fed, closed = (Simulation(par.sim.scenario, "mujoco") for _ in range(2))
    other = parallel_env(scene("apf" if kind == "lbcs" else "lbcs"), "mujoco")
    other.reset(seed=0)
    scale = ACTION_SCALE * np.column_stack([par.sim.scenario.cars.v_max,
                                            par.sim.scenario.cars.w_max])
    drift, apart = 0.0, 0.0
    first = np.array([par.expert_action(agent) for agent in par.possible_agents])
    assert np.abs(first).max() == 1.0  # both ask beyond the Box at the start: the clip
    while par.agents and not closed.done:
        expert = np.array([par.expert_action(agent) for agent in par.possible_agents])
        np.testing.assert_array_equal(expert,
                                      np.clip(fed.command / scale, -1, 1).astype(np.float32))
        np.testing.assert_array_equal(par.sim.car_state, fed.car_state)
        drift = max(drift, float(np.abs(par.sim.car_state - closed.car_state).max()))
        apart = max(apart, float(np.abs(np.array([other.expert_action(a) for a in
                                                  other.possible_agents]) - expert).max()))
        par.step({agent: expert[k] for k, agent in enumerate(par.agents)})
        fed.step(sigma=expert.astype(float) * scale)
        closed.step()
    assert closed.steps == 400 and 0 < drift and (drift < 5e-3 or kind == "apf")
    assert apart > 1e-2


def test_finished_agents_leave_and_are_driven_by_the_controller():
    """Car A arrives first and is removed; B goes on, sees A with flag 0; A stays in the
    physics under LbCS (its state keeps changing) and an action for it is refused."""
    par = parallel_env(scenario_from_dict(two_cars(), SOURCE), "ode")
    par.reset(seed=4)
    while "car_0" in par.agents:
        _, rewards, terminations, _, infos = par.step(
            {a: par.expert_action(a) for a in par.agents})
    assert terminations["car_0"] and infos["car_0"]["reached"] and par.agents == ["car_1"]
    assert rewards["car_0"] > REACH_BONUS - 1
    before = par.sim.car_state[0].copy()
    obs, rewards, terminations, _, infos = par.step(
        {"car_1": par.expert_action("car_1")})
    assert set(obs) == set(rewards) == set(terminations) == set(infos) == {"car_1"}
    flag = 6 + 5 * 8 + 6  # the other car's "still an agent" entry
    assert obs["car_1"][flag] == 0.0
    assert not np.array_equal(before, par.sim.car_state[0])
    np.testing.assert_array_equal(par.sim.command[0], par.sim.evaluation.sigma[0])
    with pytest.raises(ValueError, match="car_0 not in play"):
        par.step({"car_0": np.zeros(2, np.float32), "car_1": np.zeros(2, np.float32)})


@pytest.mark.parametrize("actions, message", [
    ({"car_0": np.zeros(2, np.float32)}, "no action for car_1"),
    ({"car_0": np.zeros(3), "car_1": np.zeros(2)}, r"expected shape \(2,\).*got \(3,\)"),
    ({"car_0": [0.0, np.nan], "car_1": np.zeros(2)}, r"actions\['car_0'\]\[1\] is not finite"),
    ({"car_0": np.zeros(2), "car_1": np.zeros(2), "car_9": np.zeros(2)}, "car_9 not in play"),
    ([np.zeros(2), np.zeros(2)], "expected a dict"),
])
def test_bad_actions_raise(actions, message):
    par = parallel_env(scenario_from_dict(two_cars(), SOURCE), "ode")
    par.reset(seed=0)
    with pytest.raises(ValueError, match=message):
        par.step(actions)
    par.step({"car_0": [0.0, 0.0], "car_1": (0.0, 0.0)})  # negative control: these step


def test_actions_are_scaled_and_clipped_as_the_single_car_env():
    par = parallel_env(scenario_from_dict(two_cars(), SOURCE), "ode")
    single = CarSwarmEnv(scenario_from_dict(two_cars(), SOURCE), backend="ode",
                         normalize_actions=True)
    par.reset(seed=0)
    single.reset(seed=0)
    _, _, _, _, infos = par.step({"car_0": np.array([0.3, -7.0], np.float32),
                                  "car_1": np.zeros(2, np.float32)})
    _, _, _, _, info = single.step(np.array([0.3, -7.0], np.float32))
    np.testing.assert_array_equal(infos["car_0"]["sigma"], info["sigma"])


def test_reward_is_progress_and_bonus_or_the_callable():
    par = parallel_env(scenario_from_dict(two_cars(), SOURCE), "ode")
    par.reset(seed=0)
    _, rewards, _, _, infos = par.step({a: par.expert_action(a) for a in par.agents})
    assert rewards["car_0"] == pytest.approx(infos["car_0"]["progress"]) != 0
    assert rewards["car_0"] == default_reward(infos["car_0"])
    penalised = parallel_env(scenario_from_dict(two_cars(), SOURCE), "ode",
                             reward=lambda info: -5.0 * info["cost"] - 1.0)
    penalised.reset(seed=0)
    _, rewards, _, _, _ = penalised.step({a: np.zeros(2, np.float32) for a in penalised.agents})
    assert rewards == {"car_0": -1.0, "car_1": -1.0}
    with pytest.raises(ValueError, match="reward: expected None or a callable"):
        parallel_env(scenario_from_dict(two_cars(), SOURCE), "ode", reward=3.0)


@pytest.mark.parametrize("observed", [0, 3, 12, 14])
def test_the_compiled_kernel_equals_the_numpy_reference(observed):
    """Observation rows, the cost table of the state's kinds and the target distances, the
    compiled kernel against CarObservations and cost.cost_table(cost.state_kinds) along a run
    with random actions (3 cars, 12 boids: k = 14 pads two rows). Negative control: the
    reference one step behind differs."""
    from lbcs_mujoco.envs.compiled import CompiledJudge

    scenario = scenario_from_dict(scenario_dict(**MULTI, time={"duration": 3, "dt": 0.01}),
                                  "multi.yaml")
    sim = Simulation(scenario, "ode")
    observe = CarObservations(scenario, observed)
    compiled = CompiledJudge(scenario, observe)
    rng = np.random.default_rng(1)
    active = np.array([True, False, True])
    target = scenario.cars.target
    behind = None
    for _ in range(120):
        rows, table = compiled(sim, active)
        reference = observe(sim, active)
        np.testing.assert_allclose(rows, reference, rtol=0, atol=2e-7)
        np.testing.assert_array_equal(table[:, :DISTANCE], cost_table(state_kinds(sim)))
        np.testing.assert_allclose(table[:, DISTANCE], np.hypot(*(sim.car_state[:, :2]
                                                        - target[:, :2]).T), rtol=1e-15)
        assert np.all(rows >= observe.low) and np.all(rows <= observe.high)
        if behind is not None:
            assert np.abs(rows - behind).max() > 1e-6
        behind = reference
        sim.step(sigma=rng.uniform(-0.2, 0.2, (3, 2)))
    if observed == 14:
        assert np.all(rows[:, 6 + 5 * 12:6 + 5 * 14] == 0)  # the padding


def test_bad_arguments_are_refused():
    scenario = scenario_from_dict(two_cars(), SOURCE)
    with pytest.raises(ValueError, match="boids_observed: expected an integer >= 0"):
        CarSwarmParallelEnv(scenario, "ode", boids_observed=-1)
    with pytest.raises(ValueError, match="backend: expected one of"):
        CarSwarmParallelEnv(scenario, "bullet")
    with pytest.raises(ValueError, match="render_mode"):
        CarSwarmParallelEnv(scenario, "ode", render_mode="human")
    par = CarSwarmParallelEnv(scenario, "ode")
    with pytest.raises(ValueError, match="agent: expected one of car_0, car_1"):
        par.expert_action("car_7")


def test_the_cost_table_is_cost_info_of_the_kinds():
    """cost_table and StepCost.fold_into give, row by row, cost_info of StepCost.step's kinds
    (the stop's term included: ode, full acceleration ends on car A's speed bound). Negative
    control: without fold_into the stop's bound_i is missing."""
    away = two_cars(cars=[{"name": "A", "start": [34, 10, 0.0], "target": [8, 10, 0.0]}])
    sim = Simulation(scenario_from_dict(away, SOURCE), "ode")
    folded, stepped = StepCost(sim), StepCost(sim)
    rng = np.random.default_rng(2)
    kinds = np.zeros((1, len(COST_KINDS)), dtype=bool)
    while not sim.done:
        sim.step(sigma=np.array([[3.0, rng.uniform(-0.1, 0.1)]]))
        table = cost_table(state_kinds(sim))
        unfolded = table.copy()
        folded.fold_into(table)
        kinds = stepped.step()
        assert table.tolist() == [list(cost_info(row).values()) for row in kinds]
        assert list(cost_info(kinds[0])) == list(COST_KEYS)
    assert "car A speed bound" in sim.stop_reason and kinds[0, COST_KINDS.index("bound_i")]
    assert unfolded[0, 1 + COST_KINDS.index("bound_i")] == 0.0 != table[0, 0]


def reference_episode(scenario, seed: int, clip: bool = True) -> list:
    """The documented step, car by car, on a Simulation of its own: each agent's action
    clipped to the Box and scaled (`clip`), the controller's command for a car out of play,
    then the observation rows (the compiled kernel's: it equals CarObservations, tested
    above), StepCost's kinds (cost.state_kinds, numpy) with cost_info, collided_now and
    default_reward per agent; car A under LbCS's normalised sigma, car B under random actions
    beyond the Box."""
    from lbcs_mujoco.envs.compiled import CompiledJudge

    par = parallel_env(scenario, "ode")  # only for its seeded scenario and its scale
    par.reset(seed=seed)
    sim = Simulation(par.sim.scenario, "ode")
    judge, cost = CompiledJudge(sim.scenario, CarObservations(sim.scenario, 8)), StepCost(sim)
    names, scale = par.possible_agents, par.sigma_scale
    target, tolerance = sim.scenario.cars.target, sim.scenario.cars.target_tolerance
    active = np.ones(len(names), dtype=bool)
    agents, rng, out = names[:], np.random.default_rng(seed), []

    def distance(k):
        return float(np.hypot(*(sim.car_state[k, :2] - target[k, :2])))

    before = [distance(k) for k in range(len(names))]
    out.append({agent: judge(sim, active)[0][k] for k, agent in enumerate(names)})
    while agents:
        actions = {agent: (np.clip(sim.command[0] / scale[0], -1, 1).astype(np.float32)
                           if agent == "car_0" else rng.uniform(-1.5, 1.5, 2).astype(np.float32))
                   for agent in agents}
        sigma = sim.command.tolist()
        for agent in agents:
            k = names.index(agent)
            action = np.asarray(actions[agent], dtype=float)
            sigma[k] = ((np.clip(action, -1, 1) if clip else action) * scale[k]).tolist()
        sim.step(sigma=np.array(sigma))
        kinds = cost.step()
        rewards, terminations, truncations, infos = {}, {}, {}, {}
        for agent in agents:
            k = names.index(agent)
            now = distance(k)
            info = {"t": sim.t, "distance": now, "progress": before[k] - now,
                    "reached": now <= float(tolerance[k]),
                    "collided": collided_now(kinds[k], "ode"), "stop_reason": sim.stop_reason,
                    "sigma": sigma[k], **cost_info(kinds[k])}
            before[k] = now
            terminations[agent] = info["reached"] or info["collided"] or sim.stop_reason is not None
            truncations[agent] = sim.done and not terminations[agent]
            rewards[agent], infos[agent] = default_reward(info), info
        gone = [agent for agent in agents if terminations[agent] or truncations[agent]]
        for agent in gone:
            active[names.index(agent)] = False
        rows = judge(sim, active)[0]
        out.append(({agent: rows[names.index(agent)] for agent in agents}, rewards,
                    terminations, truncations, infos, actions))
        agents = [agent for agent in agents if agent not in gone]
    return out


def test_a_step_equals_the_per_agent_reference():
    """Every return of every step equals reference_episode's, car by car, bit for bit,
    through car A's arrival (it leaves, the controller drives it) to the end (car B's wall).
    Negative control: the reference without the clip departs from it."""
    scenario = scenario_from_dict(two_cars(), SOURCE)
    reference = reference_episode(scenario, seed=4)
    par = parallel_env(scenario, "ode")
    observations, _ = par.reset(seed=4)
    got = [observations]
    for *_, actions in reference[1:]:
        got.append((*par.step(actions), actions))
    assert not par.agents and len(got) == len(reference) > 300

    def same(a, b):
        if isinstance(a, np.ndarray):
            return a.dtype == b.dtype and np.array_equal(a, b)
        if isinstance(a, dict):
            return list(a) == list(b) and all(same(a[key], b[key]) for key in a)
        if isinstance(a, (list, tuple)):
            return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b, strict=True))
        return type(a) is type(b) and a == b

    assert all(same(a, b) for a, b in zip(got, reference, strict=True))
    left = [k for k, step in enumerate(reference[1:]) if "car_0" in step[2]
            and step[2]["car_0"]]
    assert left and "car_0" not in reference[left[0] + 2][0]  # car A arrived and left
    assert max(np.abs(step[5]["car_1"]).max() for step in got[1:] if "car_1" in step[5]) > 1
    assert not same(got, reference_episode(scenario, seed=4, clip=False))
