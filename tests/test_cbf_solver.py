"""cbf's QP: solved by the compiled dual active-set solver (kernels/qp.py, the compiled
engine's), by daqp called directly and through qpsolvers, and its rows built by the compiled
kernel (kernels.cbf) and by numpy. On the states of a cbf run through a swarm (boid rows, two
cars sharing a QP, car-car rows) and of a ring that needs the slack, the solvers give the same
sigma and both engines the same rows and sigma; a policy without the boid rows (a negative
control) does not, so the states exercise those rows. The compiled solver meets daqp on those
QPs and on random ones (degenerate rows, infeasible ones), and one that drops a row does not."""

from __future__ import annotations

import daqp
import numpy as np
import pytest
from conftest import make_scenario
from test_baselines import ring_scenario

from lbcs_mujoco.kernels import cbf as cbf_kernels
from lbcs_mujoco.kernels import compile_kernels
from lbcs_mujoco.kernels import qp as qp_kernels
from lbcs_mujoco.policies import cbf as cbf_policy
from lbcs_mujoco.policies.cbf import CbfPolicy
from lbcs_mujoco.policies.tracking import BoidVelocityEstimate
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
    direct = CbfPolicy(scenario, params, solver="daqp")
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


def test_the_compiled_solver_needs_the_compiled_engine_and_is_its_default():
    scenario = make_scenario(**CROWD)
    params = dict(scenario.controller.params)
    with pytest.raises(ValueError, match="compiled engine"):
        CbfPolicy(scenario, params, solver="compiled", engine="numpy")
    assert CbfPolicy(scenario, params).solver == "compiled"
    assert CbfPolicy(scenario, params, engine="numpy").solver == "daqp"
    assert CbfPolicy(scenario, params).describe()["qp"]["solver"] == \
        "goldfarb-idnani (compiled)"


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


def run_with(scenario, **options):
    """The scenario's ode run under a CbfPolicy made with `options`."""
    sim = Simulation(scenario, "ode",
                     policy=CbfPolicy(scenario, dict(scenario.controller.params), **options))
    while not sim.done:
        sim.step(n=500)
    return sim.result(compute_reference=False)


COUNTERS = ("solves", "failed", "slack_active", "max_rows")


def test_a_compiled_run_is_the_numpy_run_bit_for_bit_and_the_compiled_solver_within_round_off():
    """A cbf run through the swarm with the compiled problem and daqp is the numpy run bit for
    bit, with the same QP counters; with the compiled solver (the compiled engine's default)
    it stays within 1e-12 (measured: 4e-15) with the same counters. The run without boid rows
    (a negative control) is not within that."""
    scenario = make_scenario(**CROWD)
    compiled = run_with(scenario, engine="compiled", solver="daqp")
    reference = run_with(scenario, engine="numpy")
    assert np.array_equal(compiled.trajectory.cars, reference.trajectory.cars)
    assert np.array_equal(compiled.trajectory.boids, reference.trajectory.boids)
    assert all(compiled.controller["qp"][k] == reference.controller["qp"][k] for k in COUNTERS)
    assert compiled.controller["qp"]["max_rows"] > 4 * scenario.cars.count  # boid rows in
    solved = run_with(scenario)
    assert solved.controller["qp"]["solver"] == "goldfarb-idnani (compiled)"
    assert np.max(np.abs(solved.trajectory.cars - reference.trajectory.cars)) <= 1e-12
    assert np.max(np.abs(solved.trajectory.boids - reference.trajectory.boids)) <= 1e-12
    assert all(solved.controller["qp"][k] == reference.controller["qp"][k] for k in COUNTERS)
    blind = run_with(scenario, avoid_boids=False)
    assert np.max(np.abs(blind.trajectory.cars - reference.trajectory.cars)) > 1e-3


# ---------------------------------------------------------------------------------------------
# The compiled solver (kernels/qp.py) against daqp


def daqp_solution(cost, q, G, upper, lower) -> np.ndarray | None:
    """daqp's x at a primal tolerance of 1e-12 (its default, 1e-6, lets a row stay violated by
    up to that), None where it does not solve."""
    x, _, exitflag, _ = daqp.solve(np.diag(cost), q, G, upper, lower,
                                   np.zeros(len(upper), dtype=np.intc), primal_tol=1e-12)
    return x if exitflag > 0 else None


def compiled_solution(cost, q, G, upper, lower) -> np.ndarray | None:
    x = np.empty(len(q))
    status = qp_kernels.qp_solve(cost, q, np.ascontiguousarray(G), len(G), upper, lower, x)
    return x if status == qp_kernels.OPTIMAL else None


def recorded_problems(case: str) -> tuple[np.ndarray, list[tuple]]:
    """The cost's diagonal and the QPs (q, G, upper, lower) along the case's run."""
    scenario = case_scenario(case)
    policy = CbfPolicy(scenario, dict(scenario.controller.params), engine="numpy")
    problems = []
    for t, cars, boids in recorded(scenario):
        vel = policy.boid_velocity.update(t, boids)
        problems.append(tuple(np.array(a) for a in policy.problem(cars, boids, vel)))
    return np.diag(policy.P).copy(), problems


def relative_gap(x: np.ndarray, y: np.ndarray) -> float:
    return float(np.max(np.abs(x - y))) / max(1.0, float(np.max(np.abs(y))))


def active_row(G, upper, size, x) -> int | None:
    """A row of G x <= h that holds with equality at x (within 1e-9), None if none does."""
    tight = np.nonzero(np.abs(G @ x - upper[size:]) <= 1e-9)[0]
    return int(tight[0]) if len(tight) else None


@pytest.mark.parametrize("case", ["crowd", "ring"])
def test_the_compiled_solver_gives_daqps_solution_on_the_qps_of_recorded_runs(case):
    """Every QP along the run: both solve, x within 1e-9 (measured: 6e-15 crowd, 3e-12 ring).
    Negative control: the same QPs with a row active at the solution dropped are caught."""
    compile_kernels("cbf")
    cost, problems = recorded_problems(case)
    worst, dropped, constrained = 0.0, [], 0
    for q, G, upper, lower in problems:
        want, got = daqp_solution(cost, q, G, upper, lower), \
            compiled_solution(cost, q, G, upper, lower)
        assert want is not None and got is not None
        worst = max(worst, relative_gap(got, want))
        row = active_row(G, upper, len(q), want)
        if row is not None:
            constrained += 1
            keep = np.delete(np.arange(len(G)), row)
            without = compiled_solution(cost, q, G[keep], np.delete(upper, len(q) + row),
                                        np.delete(lower, len(q) + row))
            dropped.append(relative_gap(without, want))
    assert worst <= 1e-9
    assert constrained > len(problems) // 10  # the rows shape the solutions
    assert max(dropped) > 1e-3  # negative control: a solver that drops a row is caught
    if case == "ring":
        assert max(x[-1] for x in (compiled_solution(cost, *p) for p in problems)) > 0.1


def random_problem(rng, trial: int) -> tuple:
    """A QP of the policy's form (m cars, the slack last with -1 in every row), some with
    duplicate and parallel rows, an equality box, or a bounded slack (then maybe infeasible)."""
    m = int(rng.integers(1, 5))
    size, rows = 2 * m + 1, int(rng.integers(0, 40))
    cost = np.concatenate([rng.uniform(0.1, 3, size - 1), [2e4]])
    q = np.concatenate([rng.normal(0, 3, size - 1), [1e3]])
    G = rng.normal(0, 1, (rows, size))
    G[:, -1] = -1.0
    h = rng.normal(0, 2, rows)
    if rows > 3 and trial % 3 == 0:  # a duplicate and a parallel row
        G[1], G[2], h[1], h[2] = G[0], 2 * G[0], h[0], 2 * h[0]
    cap = rng.uniform(0.1, 3, size - 1)
    lower = np.concatenate([-cap * rng.uniform(0.5, 1.5, size - 1), [0.0],
                            np.full(rows, cbf_policy.NO_LOWER)])
    upper = np.concatenate([cap, [np.inf], h])
    if trial % 5 == 0:
        upper[size - 1] = rng.uniform(0, 0.5)  # a bounded slack: the rows may be infeasible
    if trial % 7 == 0:
        lower[0] = upper[0]  # an equality
    return cost, q, G, upper, lower


def test_the_compiled_solver_agrees_with_daqp_on_random_degenerate_and_infeasible_qps():
    """2000 random QPs: where daqp solves, so does the compiled solver, within 1e-9 (measured
    over 20000: 3e-13); where daqp finds none (infeasible), neither does it."""
    compile_kernels("cbf")
    rng = np.random.default_rng(1)
    worst, infeasible = 0.0, 0
    for trial in range(2000):
        problem = random_problem(rng, trial)
        want, got = daqp_solution(*problem), compiled_solution(*problem)
        assert (want is None) == (got is None), trial
        if want is None:
            infeasible += 1
        else:
            worst = max(worst, relative_gap(got, want))
    assert worst <= 1e-9 and infeasible > 100


def test_the_compiled_solver_reports_infeasible_and_not_finite_problems():
    compile_kernels("cbf")
    cost, q = np.array([2.0, 2.0]), np.array([-1.0, 0.0])
    G, upper, lower = np.array([[1.0, 0.0], [-1.0, 0.0]]), np.array([9, 9, 1.0, -2.0]), \
        np.array([-9, -9, cbf_policy.NO_LOWER, cbf_policy.NO_LOWER])
    x = np.empty(2)
    assert qp_kernels.qp_solve(cost, q, G, 2, upper, lower, x) == qp_kernels.INFEASIBLE
    assert qp_kernels.qp_solve(cost, q, G, 1, upper[[0, 1, 2]], lower[[0, 1, 2]], x) == \
        qp_kernels.OPTIMAL and np.allclose(x, [0.5, 0.0])  # one row alone: solved
    assert qp_kernels.qp_solve(cost, q, G, 1, np.array([9, 9, 0.25]), lower[:3], x) == \
        qp_kernels.OPTIMAL and np.isclose(x[0], 0.25, rtol=0, atol=1e-15)  # on the row
    assert qp_kernels.qp_solve(cost, q, G, 1, np.array([0.25, 9, 1.0]), lower[:3], x) == \
        qp_kernels.OPTIMAL and x[0] == 0.25  # an active bound of x holds exactly
    for broken in ("q", "G", "h"):
        args = [cost, q.copy(), G.copy(), upper.copy(), lower]
        args[{"q": 1, "G": 2, "h": 3}[broken]].flat[2 if broken == "h" else 0] = np.nan
        assert qp_kernels.qp_solve(args[0], args[1], args[2], 1, args[3], args[4], x) == \
            qp_kernels.NOT_FINITE, broken


# ---------------------------------------------------------------------------------------------
# The compiled control period: the velocity estimate, the fallback, the counters


def test_the_compiled_velocity_estimate_is_the_numpy_one_bit_for_bit():
    """cbf_act's boid velocities (its memory) against tracking.BoidVelocityEstimate along
    steps, a repeated time, a jump back (a restart: zero) and a step after it. Negative
    control: the estimate of positions one step behind differs."""
    scenario = make_scenario(**CROWD)
    policy = CbfPolicy(scenario, dict(scenario.controller.params))
    estimate, behind = BoidVelocityEstimate(), BoidVelocityEstimate()
    n = scenario.boids.count
    states = recorded(scenario, every=1)[:6]
    times = [0.0, 0.01, 0.01, 0.02, 0.005, 0.015]
    start = cbf_kernels.VELOCITY_STATE + 2 * n
    for index, (time, (_, cars, boids)) in enumerate(zip(times, states, strict=True)):
        policy.act(time, cars, boids)
        compiled = policy._memory[start:start + 2 * n].reshape(n, 2)
        reference = estimate.update(time, boids)
        assert np.array_equal(compiled, reference), index
        assert np.any(compiled) == (index not in (0, 4)), index  # zero at a (re)start
        other = behind.update(time, states[max(index - 1, 0)][2])
        if index in (1, 3, 5):
            assert not np.array_equal(compiled, other), index  # negative control


def nan_then_near(kind: str) -> list[tuple]:
    """A car at rest and a boid 3 from it, seen at t = 0 as NaN (no row: its distance is NaN)
    and at t = 0.01 where it is: its velocity estimate is NaN, so is its row's bound, and
    `kind` "finite" sees it at t = 0 too (the negative control)."""
    car = np.array([[5.0, 6.0, 0.0, 0.4, 0.1]])
    near = np.array([[8.0, 6.2]])
    first = near + 0.001 if kind == "finite" else np.full((1, 2), np.nan)
    return [(0.0, car, first), (0.01, car, near)]


def parked_scenario():
    from test_baselines import parked_boid

    return scenario_from_dict(parked_boid("cbf"), "parked.yaml")


@pytest.mark.parametrize("engine", ["compiled", "numpy"])
def test_a_problem_with_a_nan_brakes_and_counts_as_failed_under_both_engines(engine):
    """daqp alone would skip a row with a NaN bound (it never counts as violated) and drive on;
    both engines call such a problem a failure and brake, gain (0 - (v, w)). Negative control:
    the boid seen at a finite place first is no failure."""
    scenario = parked_scenario()
    params = dict(scenario.controller.params)
    braking = np.array([[params["gain_v"] * -0.4, params["gain_w"] * -0.1]])
    for kind, failed in (("nan", 1), ("finite", 0)):
        policy = CbfPolicy(scenario, params, engine=engine)
        sigma = [policy.act(t, car, boid) for t, car, boid in nan_then_near(kind)][-1]
        assert policy.failed == failed and policy.solves == 2, kind
        assert np.array_equal(sigma, braking) == (kind == "nan"), kind
    probe = CbfPolicy(scenario, params, engine="numpy")
    (t0, car, first), (t1, _, near) = nan_then_near("nan")
    probe.boid_velocity.update(t0, first)
    q, G, upper, lower = probe.problem(car, near, probe.boid_velocity.update(t1, near))
    assert np.isnan(upper[len(q):]).any()
    x, _, exitflag, _ = daqp.solve(probe.P, q, G, upper, lower,
                                   np.zeros(len(upper), dtype=np.intc))
    assert exitflag > 0 and np.all(np.isfinite(x))  # what the check guards against


def test_the_kernels_constants_are_the_policys():
    assert cbf_kernels.SLACK_LINEAR == cbf_policy.SLACK_LINEAR
    assert cbf_kernels.SLACK_ACTIVE == cbf_policy.SLACK_ACTIVE
    assert cbf_kernels.NO_LOWER == cbf_policy.NO_LOWER == -qp_kernels.ABSENT
    assert (cbf_kernels.SOLVES, cbf_kernels.FAILED, cbf_kernels.SLACKED,
            cbf_kernels.MAX_ROWS) == (cbf_policy.SOLVES, cbf_policy.FAILED,
                                      cbf_policy.SLACKED, cbf_policy.MAX_ROWS)
    assert cbf_kernels.MAX_SLACK == cbf_policy.MAX_SLACK


def test_a_wrong_shape_is_a_value_error_under_the_compiled_engine():
    scenario = make_scenario(**CROWD)
    policy = CbfPolicy(scenario, dict(scenario.controller.params))
    cars, boids = recorded(scenario)[0][1:]
    policy.act(0.0, cars, boids)  # the right shapes
    with pytest.raises(ValueError, match="boid_pos"):
        policy.act(0.01, cars, boids[:-1])
