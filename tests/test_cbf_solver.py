"""cbf's QP (issue 22): called through daqp directly (the default) and through qpsolvers, and
its rows built by the compiled kernel (kernels.cbf) and by numpy. On the states of a cbf run
through a swarm (boid rows, two cars sharing a QP, car-car rows) and of a ring that needs the
slack, both solvers give the same sigma and both engines the same rows and sigma; a policy
without the boid rows (a negative control) does not, so the states exercise those rows."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import make_scenario
from test_baselines import ring_scenario

from lbcs_mujoco.policies.cbf import CbfPolicy
from lbcs_mujoco.scenario.spec import scenario_from_dict
from lbcs_mujoco.simulation import Simulation

CROWD = dict(
    workspace={"width": 40, "height": 20}, time={"duration": 8, "dt": 0.01},
    controller={"kind": "cbf"},
    cars=[{"name": "A", "start": [6, 9, 0.0], "target": [34, 9, 0.0]},
          {"name": "B", "start": [6, 12.5, 0.0], "target": [34, 12.5, 0.0]}],
    swarms=[{"name": "crowd", "radius": 0.15, "count": 40, "center": [14, 11], "spread": 2.0,
             "seed": 3, "gains": {"gamma": 0.05, "sigma": 0.5, "alpha": 0.05}}],
)


def recorded(scenario, every: int = 4) -> list[tuple]:
    """(t, cars, boids) every `every` steps of the scenario's own ode run."""
    sim = Simulation(scenario, "ode")
    states = []
    while not sim.done:
        if sim.steps % every == 0:
            states.append((sim.t, sim.car_state.copy(), sim.boid_pos.copy()))
        sim.step()
    return states


def case_scenario(case: str):
    """The crowd above, or a ring of boids that needs the slack (test_baselines)."""
    return make_scenario(**CROWD) if case == "crowd" else \
        scenario_from_dict(ring_scenario(1.43), "ring.yaml")


def replay(policy: CbfPolicy, states: list[tuple]) -> np.ndarray:
    return np.array([policy.act(t, cars, boids) for t, cars, boids in states])


@pytest.mark.parametrize("case", ["crowd", "ring"])
def test_direct_daqp_gives_the_qpsolvers_sigma(case):
    scenario = case_scenario(case)
    states = recorded(scenario)
    params = dict(scenario.controller.params)
    direct = CbfPolicy(scenario, params)
    through = CbfPolicy(scenario, params, solver="qpsolvers")
    sigma = replay(direct, states)
    np.testing.assert_allclose(sigma, replay(through, states), rtol=1e-12, atol=1e-12)
    assert direct.describe()["qp"]["max_rows"] > 4 * scenario.cars.count  # boid rows were in
    for name in ("solves", "failed", "slack_active", "max_rows"):
        assert direct.describe()["qp"][name] == through.describe()["qp"][name]
    if case == "ring":
        assert direct.slack_active > 0  # the slack's path is compared too
    blind = replay(CbfPolicy(scenario, params, avoid_boids=False), states)
    assert np.max(np.abs(blind - sigma)) > 1e-3  # negative control


def test_unknown_solver_is_refused():
    with pytest.raises(ValueError, match="solver"):
        scenario = make_scenario(**CROWD)
        CbfPolicy(scenario, dict(scenario.controller.params), solver="osqp")


def row_mismatch(a: CbfPolicy, b: CbfPolicy, states: list[tuple]) -> tuple[float, int]:
    """max |G_a - G_b|, |h_a - h_b| relative to max(1, |h_b|) over the states, and the most
    rows; inf where the row counts differ."""
    worst, most = 0.0, 0
    for t, cars, boids in states:
        vel = a.boid_velocity.update(t, boids)
        (G, h), (G_ref, h_ref) = a.rows(cars, boids, vel), b.rows(cars, boids, vel)
        if G.shape != G_ref.shape:
            return np.inf, most
        scale = max(1.0, float(np.max(np.abs(h_ref))))
        worst = max(worst, float(np.max(np.abs(G - G_ref))),
                    float(np.max(np.abs(h - h_ref))) / scale)
        most = max(most, len(h))
    return worst, most


@pytest.mark.parametrize("case", ["crowd", "ring"])
def test_compiled_rows_match_numpy(case):
    scenario = case_scenario(case)
    states = recorded(scenario)
    params = dict(scenario.controller.params)
    compiled = CbfPolicy(scenario, params, engine="compiled")
    reference = CbfPolicy(scenario, params, engine="numpy")
    worst, most = row_mismatch(compiled, reference, states)
    assert worst <= 1e-12 and most > 4 * scenario.cars.count + 1
    np.testing.assert_allclose(replay(compiled, states), replay(reference, states),
                               rtol=1e-9, atol=1e-9)
    if case == "crowd":  # the two cars come within sensing range: car-car rows were in
        assert any(np.sum((c[0, :2] - c[1, :2]) ** 2) < compiled.car_reach_sq[0, 1]
                   for _, c, _ in states)


def test_negative_control_other_gains_fail_the_row_comparison():
    scenario = make_scenario(**CROWD)
    states = recorded(scenario)[::10]
    params = dict(scenario.controller.params)
    compiled = CbfPolicy(scenario, params, engine="compiled")
    other = CbfPolicy(scenario, {**params, "decay": params["decay"] * (1 + 1e-6)},
                      engine="numpy")
    assert row_mismatch(compiled, other, states)[0] > 1e-9


def problem_mismatch(a: CbfPolicy, b: CbfPolicy, states: list[tuple]) -> tuple[float, int]:
    """max |difference| of daqp's problem (q, G, upper, lower) built by `a` and by `b` over
    the states (q and the bounds relative to max(1, |b's|)), and the most rows; inf where
    the shapes differ."""
    worst, most = 0.0, 0
    for t, cars, boids in states:
        vel = a.boid_velocity.update(t, boids)
        mine = [np.array(part) for part in a.problem(cars, boids, vel)]
        theirs = b.problem(cars, boids, vel)
        for got, want in zip(mine, theirs, strict=True):
            if got.shape != want.shape:
                return np.inf, most
            finite = np.isfinite(want)
            assert np.array_equal(finite, np.isfinite(got)) and np.array_equal(
                got[~finite], want[~finite])  # the slack's +inf bound
            scale = max(1.0, float(np.max(np.abs(want[finite]))))
            worst = max(worst, float(np.max(np.abs(got[finite] - want[finite]))) / scale)
        most = max(most, len(mine[1]))
    return worst, most


@pytest.mark.parametrize("case", ["crowd", "ring"])
def test_compiled_problem_matches_numpy(case):
    """The whole problem in one kernels.cbf call (the nominal sigma in q, the speed box, the
    rows) against the numpy assembly, on a run through a swarm and on the ring."""
    scenario = case_scenario(case)
    states = recorded(scenario)
    params = dict(scenario.controller.params)
    compiled = CbfPolicy(scenario, params, engine="compiled")
    reference = CbfPolicy(scenario, params, engine="numpy")
    assert compiled._problem is not None and reference._problem is None
    worst, most = problem_mismatch(compiled, reference, states)
    assert worst <= 1e-12 and most > 4 * scenario.cars.count + 1


@pytest.mark.parametrize("changed", ["gain_v", "gain_w", "speed_decay"])
def test_negative_control_other_nominal_or_speed_gains_fail_the_problem_comparison(changed):
    """The comparison sees the nominal sigma (gain_v, gain_w) and the speed rows: one of
    their gains changed by a relative 1e-6 is caught."""
    scenario = make_scenario(**CROWD)
    states = recorded(scenario)[::10]
    params = dict(scenario.controller.params)
    compiled = CbfPolicy(scenario, params, engine="compiled")
    other = CbfPolicy(scenario, {**params, changed: params[changed] * (1 + 1e-6)},
                      engine="numpy")
    assert problem_mismatch(compiled, other, states)[0] > 1e-9


def test_a_compiled_run_is_the_numpy_run_bit_for_bit():
    """A cbf run through the swarm under the compiled problem and under numpy's: the same
    trajectory, bit for bit, and the same QP counters."""
    scenario = make_scenario(**CROWD)
    params = dict(scenario.controller.params)
    results = []
    for engine in ("compiled", "numpy"):
        sim = Simulation(scenario, "ode", policy=CbfPolicy(scenario, params, engine=engine))
        while not sim.done:
            sim.step(n=500)
        results.append(sim.result(compute_reference=False))
    compiled, reference = results
    assert np.array_equal(compiled.trajectory.cars, reference.trajectory.cars)
    assert np.array_equal(compiled.trajectory.boids, reference.trajectory.boids)
    counters = ("solves", "failed", "slack_active", "max_rows")
    assert all(compiled.controller["qp"][k] == reference.controller["qp"][k] for k in counters)
    assert compiled.controller["qp"]["max_rows"] > 4 * scenario.cars.count  # boid rows in
