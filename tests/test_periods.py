"""Several MuJoCo periods of the plain LbCS loop in one compiled call (kernels/periods.py,
kernels/period_batch.py, `Simulation._advance_periods`): the same trajectory, final state,
monitor summary, collisions and physics checks as the loop that steps every period with its
own calls, bit for bit, on runs that batch every period, that end a batch early at a crash
into a wall (the period goes on from Python), at boids that overlap (the overlap scan is
Python's) and at a car that leaves the domain of L, and with contact gating (1000 boids).
Negative controls: a batch whose command is one ulp off, one that loses the Lyapunov
tracker's fold and one that skips the contact gate are seen. On a cold cache the run steps
period by period until the helper compiling the batch (at the lowest priority) is done, and
then batches, with the same numbers. cbf and orca batch with their decision inside the call
(kernels/decided_periods.py), bit for bit their per-period loop, across calls and through the
Python periods after a huddle; negative controls: a stale command handed back, orca's state
not carried back. And which runs batch: none with a fault between the controller and the
physics, apf, a caller's policy or the numpy engine."""

from __future__ import annotations

import inspect
import json
from dataclasses import replace
from typing import ClassVar

import numpy as np
import pytest
import yaml
from conftest import REPO, make_scenario

from lbcs_mujoco.kernels import compile_kernels, decided_periods, deferred, period_batch, periods
from lbcs_mujoco.kernels.periods import DONE, L_LAST, LOOK, PERIOD_COLLIDED
from lbcs_mujoco.policies import make_policy
from lbcs_mujoco.policies.orca import OrcaPolicy
from lbcs_mujoco.scenario import load_scenario
from lbcs_mujoco.scenario.spec import scenario_from_dict
from lbcs_mujoco.simulation import Simulation

# A car driven into the right wall (tau = 0, xi = 0, weak damping; as in test_mujoco).
WALL_CRASH = make_scenario(swarms=[], time={"duration": 12, "dt": 0.01, "record_period": 0.1},
                           cars=[{"name": "A", "start": [24, 10, 0.0],
                                  "target": [38.8, 10, 0.0],
                                  "gains": {"tau": 0, "xi": 0, "delta": [0.5, 2]}}])
# A car that rides its speed barrier: MuJoCo's held controls take it through v_max at
# t = 24.94 and the run stops there (test_ackermann's RIDE).
RIDE = make_scenario(swarms=[], workspace={"width": 40, "height": 20},
                     time={"duration": 26, "dt": 0.01, "record_period": 0.1},
                     cars=[{"name": "A", "start": [6, 10, 0.0], "target": [30, 10, 0.0],
                            "gains": {"delta": [13.5, 2]}}])
# Boids without their pair barrier (beta = 0) drawn to their centroid: they overlap.
HUDDLE_SCENE = {"time": {"duration": 4, "dt": 0.01, "record_period": 0.1},
                "swarms": [{"name": "bees", "radius": 0.3, "count": 6, "center": [20, 11],
                            "spread": 1.0, "seed": 1, "gains": {"beta": 0.0, "gamma": 2.0}}]}
HUDDLE = make_scenario(**HUDDLE_SCENE)


@pytest.fixture(autouse=True, scope="module")
def batch_kernels() -> None:
    """The batch's kernels compiled here, so a cold cache does not defer them to a helper."""
    compile_kernels("dopri5", "periods", "cbf", "cbf_periods", "orca", "orca_periods")


def compiled(scenario):
    return replace(scenario, controller=replace(scenario.controller, engine="compiled"))


def run(scenario, steps: int, batched: bool, calls: int = 1) -> tuple[Simulation, dict]:
    """`steps` periods in `calls` calls of `step`, batched or period by period; what they
    recorded and left."""
    sim = Simulation(compiled(scenario), "mujoco")
    assert sim._batch is not None
    if not batched:
        sim._batch, sim._batch_possible = None, False
    for _ in range(calls):
        sim.step(n=steps // calls)
    assert (sim._batch is not None) == batched  # the reference stepped every period itself
    result = sim.result(compute_reference=False)
    physics, trajectory = sim._physics, result.trajectory
    rows = len(trajectory.t)
    return sim, {
        **{key: getattr(trajectory, key) for key in ("t", "cars", "boids", "L", "dLdt", "sigma",
                                                     "steer")},
        "final": sim.car_state.copy(), "final_boids": sim.boid_pos.copy(),
        "qpos": physics.qpos_series[:rows].copy(), "slip": physics.slip_series[:rows].copy(),
        "max_slip": physics.max_slip.copy(), "max_residual": physics.max_residual.copy(),
        "error_sq": physics.accel.error_sq.copy(), "command_sq": physics.accel.command_sq.copy(),
        "monitor": monitor_summary(sim),
        "stop": sim.stop_reason, "steps": sim.steps,
        "collisions": json.dumps(sim.collisions, sort_keys=True, default=str),
        "overlaps": json.dumps(sim.monitor.boid_overlaps, sort_keys=True, default=str),
        "policy": json.dumps({key: value for key, value in sim.policy.describe().items()
                              if key != "act"}, sort_keys=True, default=str),
        "seen_t": getattr(sim.policy, "_seen_t", None),  # orca's last instant
        "gate": None if physics.gate is None else
        (json.dumps(physics.gate.summary()), physics.gate.on.tolist(),
         physics.model.geom_conaffinity.tolist())}


def monitor_summary(sim: Simulation) -> str:
    """Everything the monitor reports, as one JSON string."""
    monitor = sim.monitor
    parts = {"cars": monitor.car_summary(sim.car_state), "boids": monitor.boid_summary(),
             **{name: getattr(monitor, name).summary()
                for name in ("lyapunov", "speeds", "steering", "motion")}}
    return json.dumps(parts, sort_keys=True, default=str)


def assert_same(got: dict, expected: dict) -> None:
    """Every entry equal, bit for bit; the first that is not is named (no diff of the
    values: the gate's lists run to thousands of entries)."""
    for key, value in expected.items():
        if isinstance(value, np.ndarray):
            np.testing.assert_array_equal(got[key], value, err_msg=key)
        elif got[key] != value:
            raise AssertionError(f"{key} differs")


@pytest.fixture
def outcomes(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    """The outcome of every batch the runs make."""
    seen: list[int] = []
    real = period_batch.PeriodBatch.run

    def counted(self, *args):
        result = real(self, *args)
        seen.append(result[1])
        return result

    monkeypatch.setattr(period_batch.PeriodBatch, "run", counted)
    return seen


@pytest.mark.parametrize(("scenario", "steps", "ends"), [
    (load_scenario(REPO / "scenarios" / "crossing.yaml"), 800, {DONE}),
    (WALL_CRASH, 1200, {PERIOD_COLLIDED}),
    (HUDDLE, 400, {LOOK}),
    (RIDE, 2600, {LOOK}),
    (load_scenario(REPO / "scenarios" / "large_swarm.yaml"), 300, {DONE}),
], ids=["crossing", "wall_crash", "huddle", "ride", "large_swarm_gated"])
def test_batched_periods_are_the_per_period_loop_bit_for_bit(scenario, steps, ends, outcomes):
    sim, batched = run(scenario, steps, batched=True)
    assert ends <= set(outcomes)  # batches ran, and ended as the scene makes them
    assert len(outcomes) < sim.steps / 2  # most batches held several periods
    _, reference = run(scenario, steps, batched=False)
    assert_same(batched, reference)
    if scenario is WALL_CRASH:
        assert "wall_right" in batched["collisions"]
    if scenario is HUDDLE:
        assert json.loads(batched["overlaps"])
    if scenario is RIDE:
        assert batched["stop"] == "physics left the controller's domain: car A speed bound"
    if scenario.boids.count > 100:  # contact gating decided in the batch, as per period
        assert sim._physics.gate is not None and json.loads(batched["gate"][0])["steps"] == 300


def named(args: tuple) -> dict:
    """run_periods' arguments by name."""
    names = inspect.signature(periods.run_periods.py_func).parameters
    return dict(zip(names, args, strict=True))


def test_negative_control_a_command_one_ulp_off_is_seen(monkeypatch):
    _, expected = run(load_scenario(REPO / "scenarios" / "crossing.yaml"), 200, batched=False)
    real = period_batch.KERNELS["periods"]

    def nudged(*args):
        bound = named(args)
        bound["sigma_in"] = np.nextafter(bound["sigma_in"], np.inf)  # one ulp up
        return real(*bound.values())

    monkeypatch.setitem(period_batch.KERNELS, "periods", nudged)
    _, got = run(load_scenario(REPO / "scenarios" / "crossing.yaml"), 200, batched=True)
    with pytest.raises(AssertionError):
        assert_same(got, expected)


def test_negative_control_a_lost_lyapunov_fold_is_seen(monkeypatch):
    _, expected = run(load_scenario(REPO / "scenarios" / "crossing.yaml"), 200, batched=False)
    real = period_batch.KERNELS["periods"]

    def forgetful(*args):
        trackers = named(args)["trackers"]
        before = float(trackers[L_LAST])
        result = real(*args)
        trackers[L_LAST] = before  # the tracker's last L as before the call
        return result

    monkeypatch.setitem(period_batch.KERNELS, "periods", forgetful)
    _, got = run(load_scenario(REPO / "scenarios" / "crossing.yaml"), 200, batched=True)
    with pytest.raises(AssertionError, match="monitor"):
        assert_same(got, expected)


def test_negative_control_a_batch_that_skips_the_gate_is_seen(monkeypatch):
    scenario = load_scenario(REPO / "scenarios" / "large_swarm.yaml")
    _, expected = run(scenario, 100, batched=False)
    real = period_batch.KERNELS["periods"]

    def ungated(*args):
        bound = named(args)
        bound["gated"] = False
        return real(*bound.values())

    monkeypatch.setitem(period_batch.KERNELS, "periods", ungated)
    _, got = run(scenario, 100, batched=True)
    with pytest.raises(AssertionError, match="gate"):
        assert_same(got, expected)


@pytest.mark.parametrize("change", [
    {"physics": {"faults": {"actuation_noise": 0.01}}},
    {"physics": {"barrier_guard": 0.01}},
    {"controller": {"params": {"preset": "robust"}}},
    {"controller": {"kind": "apf"}},
    {"controller": {"engine": "numpy"}},
    {"controller": {"kind": "cbf", "engine": "numpy"}},
    {"controller": {"kind": "orca", "engine": "numpy"}},
], ids=["actuation_noise", "barrier_guard", "robust", "apf", "numpy", "cbf_numpy", "orca_numpy"])
def test_what_is_not_the_plain_loop_is_not_batched(change):
    scenario = make_scenario(**change)
    if "engine" not in change.get("controller", {}):
        scenario = compiled(scenario)
    assert Simulation(scenario, "mujoco")._batch is None
    assert Simulation(compiled(make_scenario()), "mujoco")._batch is not None  # the plain one


def crossing_under(kind: str):
    """The bundled crossing under controller `kind`."""
    raw = yaml.safe_load((REPO / "scenarios" / "crossing.yaml").read_text(encoding="utf-8"))
    raw["controller"] = {**raw.get("controller", {}), "kind": kind}
    return scenario_from_dict(raw, "crossing.yaml")


@pytest.mark.parametrize("kind", ["cbf", "orca"])
@pytest.mark.parametrize("scene", ["crossing", "huddle"])
def test_a_baselines_batched_periods_are_its_loop_bit_for_bit(kind, scene, outcomes):
    """cbf and orca decide inside the call (decided_periods.py): the same trajectory, final
    state, monitor, physics checks and policy counters as their per-period loop; in the
    huddle the batch ends at the boids' overlap and the periods after it are Python's, the
    policy going on from the state the batch left in its arrays."""
    scenario = crossing_under(kind) if scene == "crossing" else \
        make_scenario(**HUDDLE_SCENE, controller={"kind": kind})
    steps = 800 if scene == "crossing" else 400
    sim, batched = run(scenario, steps, batched=True, calls=4)  # each call from the last's
    assert sim._batch.decision.group == f"{kind}_periods"
    assert set(outcomes) == ({DONE} if scene == "crossing" else {LOOK})
    _, reference = run(scenario, steps, batched=False, calls=4)
    assert_same(batched, reference)


def test_negative_control_a_stale_baseline_command_is_seen(monkeypatch):
    """A cbf batch that hands back the command it started with, not the last decision."""
    scenario = crossing_under("cbf")
    _, expected = run(scenario, 200, batched=False, calls=4)
    real = period_batch.KERNELS["cbf_periods"]
    names = inspect.signature(decided_periods.run_cbf_periods.py_func).parameters

    def stale(*args):
        bound = dict(zip(names, args, strict=True))
        result = real(*args)
        bound["command"][:] = bound["sigma_in"]
        return result

    monkeypatch.setitem(period_batch.KERNELS, "cbf_periods", stale)
    _, got = run(scenario, 200, batched=True, calls=4)
    with pytest.raises(AssertionError):
        assert_same(got, expected)


def test_negative_control_orcas_state_not_carried_back_is_seen(monkeypatch):
    """An orca batch whose last instant and near-boid count are not carried back to the
    policy (its next act from Python would take the wrong interval for the boids' velocity
    estimate)."""
    scenario = crossing_under("orca")
    _, expected = run(scenario, 400, batched=False, calls=4)
    real = OrcaPolicy.period_decision
    monkeypatch.setattr(OrcaPolicy, "period_decision",
                        lambda self: replace(real(self), after=None))
    _, got = run(scenario, 400, batched=True, calls=4)
    with pytest.raises(AssertionError):
        assert_same(got, expected)


def test_a_callers_policy_is_not_batched():
    scenario = compiled(make_scenario())
    plain = Simulation(scenario, "mujoco")
    assert Simulation(scenario, "mujoco", policy=make_policy(scenario, plain.field))._batch \
        is None


class _SlowHelper:
    """A compile helper that works until `done` is set (no process)."""

    started: ClassVar[list[_SlowHelper]] = []

    def __init__(self, groups, entries, nice: int = 0) -> None:
        self.groups, self.nice, self.done = groups, nice, False

    def start(self) -> bool:
        _SlowHelper.started.append(self)
        return True

    def running(self) -> bool:
        return not self.done


def test_on_a_cold_cache_the_run_steps_per_period_until_the_helper_is_done(monkeypatch):
    scenario = load_scenario(REPO / "scenarios" / "crossing.yaml")
    _, expected = run(scenario, 600, batched=True)
    monkeypatch.setattr(deferred, "in_cache", lambda dispatcher, signature: False)
    monkeypatch.setattr(deferred, "CompileHelper", _SlowHelper)
    _SlowHelper.started.clear()
    sim = Simulation(compiled(scenario), "mujoco")
    sim.step(n=300)
    assert sim._batch is None  # the helper still compiles: every period from Python
    (helper,) = _SlowHelper.started
    assert helper.groups == ["periods"] and helper.nice == deferred.LOWEST_PRIORITY
    helper.done = True
    sim.step(n=300)
    assert sim._batch is not None  # loaded once the helper is done
    result = sim.result(compute_reference=False)
    for key in ("t", "cars", "boids", "L", "sigma"):
        np.testing.assert_array_equal(getattr(result.trajectory, key), expected[key],
                                      err_msg=key)
    assert monitor_summary(sim) == expected["monitor"]
