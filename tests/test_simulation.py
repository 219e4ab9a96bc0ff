"""The stepping Simulation (issue 10): stepped by hand it is the run; sigma from outside; bad
input; reset, interrupt and the read-only views."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import make_scenario, run_cli, scenario_dict

from lbcs_mujoco.pipeline import simulate
from lbcs_mujoco.simulation import Simulation

SHORT = {"time": {"duration": 3, "dt": 0.01}}
ARRAYS = ("t", "cars", "boids", "L", "dLdt", "sigma", "steer")


def _trajectories_equal(a, b) -> bool:
    return all(np.array_equal(getattr(a, k), getattr(b, k), equal_nan=True) for k in ARRAYS)


@pytest.mark.parametrize("backend", ["ode", "mujoco"])
def test_stepping_by_hand_equals_the_run_bit_for_bit(backend):
    scenario = make_scenario(**SHORT)
    sim = Simulation(scenario, backend)
    while not sim.done:
        sim.step()
    by_hand = sim.result(compute_reference=False)
    run = simulate(scenario, backend, with_reference=False)
    assert _trajectories_equal(by_hand.trajectory, run.trajectory)
    np.testing.assert_array_equal(by_hand.final_car_state, run.final_car_state)
    assert by_hand.steps == run.steps == scenario.steps


def test_mujoco_step_with_the_controllers_own_sigma_equals_step():
    scenario = make_scenario(**SHORT)
    plain, given = Simulation(scenario, "mujoco"), Simulation(scenario, "mujoco")
    while not plain.done:
        plain.step()
        given.step(sigma=given.command)
    assert _trajectories_equal(plain.result(compute_reference=False).trajectory,
                               given.result(compute_reference=False).trajectory)


def test_ode_step_with_sigma_holds_it_over_the_period():
    """On ode, step() integrates the LbCS law at every RK4 stage while step(sigma=) holds
    sigma: the two agree to the sample-and-hold error (O(dt) over a run), and differ."""
    scenario = make_scenario(**SHORT)
    law, held = Simulation(scenario, "ode"), Simulation(scenario, "ode")
    while not law.done:
        law.step()
        held.step(sigma=held.command)
    difference = np.abs(law.car_state - held.car_state).max()
    assert 0 < difference < 0.02


def test_step_with_zero_sigma_coasts_at_rest():
    """A car given sigma = 0 from rest stays where it is (eq. 1), on both backends."""
    for backend in ("ode", "mujoco"):
        sim = Simulation(make_scenario(swarms=[], **SHORT), backend)
        start = sim.car_state.copy()
        for _ in range(50):
            sim.step(sigma=np.zeros((1, 2)))
        assert np.abs(sim.car_state[:, :2] - start[:, :2]).max() < 1e-3, backend
        assert sim.t == pytest.approx(0.5)


@pytest.mark.parametrize("sigma, message", [
    (np.zeros((2, 2)), r"expected shape \(1, 2\)"),
    (np.zeros(2), r"expected shape \(1, 2\)"),
    (np.array([[0.0, np.nan]]), r"sigma\[0, 1\] is not finite"),
    (np.array([[np.inf, 0.0]]), r"sigma\[0, 0\] is not finite"),
])
def test_bad_sigma_is_refused_naming_the_shape_or_entry(sigma, message):
    sim = Simulation(make_scenario(**SHORT), "ode")
    with pytest.raises(ValueError, match=message):
        sim.step(sigma=sigma)
    assert sim.steps == 0  # nothing happened


def test_finite_sigma_whose_sum_overflows_is_taken():
    """The finiteness check's fast path sums the entries; a sum that overflows on finite
    entries falls back to the entry-wise check and takes the sigma (the same one given)."""
    sim = Simulation(make_scenario(**SHORT), "ode")
    huge = np.array([[1e308, 1e308]])
    with np.errstate(over="ignore"):  # the sum's overflow is the case under test
        assert not np.isfinite(huge.sum())
        assert np.array_equal(sim._checked_sigma(huge), huge)
        assert sim._checked_sigma(huge) is not huge  # a copy: the caller's array stays its own
    with pytest.raises(ValueError, match=r"sigma\[0, 1\] is not finite"):
        sim._checked_sigma(np.array([[1e308, np.inf]]))


def test_unknown_backend_is_refused():
    with pytest.raises(ValueError, match="backend: expected one of mujoco, ode"):
        Simulation(make_scenario(**SHORT), "bullet")


def test_views_are_read_only_and_step_after_the_end_raises():
    sim = Simulation(make_scenario(time={"duration": 0.05, "dt": 0.01}), "ode")
    with pytest.raises(ValueError):
        sim.car_state[0, 0] = 1.0
    with pytest.raises(ValueError):
        sim.boid_pos[0, 0] = 1.0
    sim.step(n=100)  # stops early at the end
    assert sim.done and sim.steps == 5 and sim.stop_reason is None
    with pytest.raises(RuntimeError, match="done"):
        sim.step()
    with pytest.raises(AttributeError, match="mujoco backend only"):
        _ = sim.model


def test_reset_repeats_the_run_and_interrupt_keeps_the_state():
    scenario = make_scenario(**SHORT)
    sim = Simulation(scenario, "mujoco")
    sim.step(n=40)
    first = sim.car_state.copy()
    sim.interrupt("test")
    assert sim.done and sim.stop_reason == "interrupted by test"
    result = sim.result()
    assert result.stop == {"time": pytest.approx(0.4), "reason": "interrupted by test"}
    assert result.trajectory.t[-1] == pytest.approx(0.4)  # the state at the stop is kept
    assert result.physics["tracking"] is None  # no reference for an interrupted run
    sim.reset()
    assert sim.t == 0 and not sim.done
    sim.step(n=40)
    np.testing.assert_array_equal(sim.car_state, first)
    assert sim.data.time == pytest.approx(0.4)


def test_reset_with_another_scenario_of_the_same_shape():
    moved = scenario_dict(**SHORT)
    moved["swarms"][0]["seed"] = 2
    sim = Simulation(make_scenario(**SHORT), "ode")
    before = sim.boid_pos.copy()
    from lbcs_mujoco.scenario.spec import scenario_from_dict

    sim.reset(scenario=scenario_from_dict(moved, "moved.yaml"))
    assert not np.array_equal(sim.boid_pos, before)
    np.testing.assert_array_equal(sim.boid_pos, sim.scenario.boids.start)


def test_a_diverging_step_stops_with_the_reason_and_keeps_the_last_state():
    """dt 0.5 with the plain mapping carries the car past v_max (issue 7's divergence)."""
    scenario = make_scenario(time={"duration": 30, "dt": 0.5}, mapping="plain",
                             physics={"timestep": 0.002})
    sim = Simulation(scenario, "mujoco")
    while not sim.done:
        sim.step()
    assert sim.stop_reason is not None and "left the controller's domain" in sim.stop_reason
    result = sim.result(compute_reference=False)
    assert not result.complete and np.all(np.isfinite(result.trajectory.sigma[:-1]))


def test_unknown_controller_kind_exits_2_naming_the_key(tmp_yaml):
    path = tmp_yaml(scenario_dict(controller={"kind": "mpc"}))
    proc = run_cli("validate", str(path))
    assert proc.returncode == 2
    assert "controller.kind: expected one of" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and "Traceback" not in proc.stderr


def test_unknown_controller_parameter_exits_2_naming_the_key(tmp_yaml):
    path = tmp_yaml(scenario_dict(controller={"kind": "lbcs", "params": {"gain": 1}}))
    proc = run_cli("validate", str(path))
    assert proc.returncode == 2
    assert "controller.params.gain: unknown key" in proc.stderr


def test_dLdt_under_another_sigma_is_the_chain_rule_along_it():
    """dL/dt under the law's own sigma is the evaluation's dLdt; under sigma = 0 it loses the
    cars' sigma terms, leaving grad L . x' with v' = w' = 0 (checked by a finite difference
    of L along that motion)."""
    sim = Simulation(make_scenario(**SHORT), "ode")
    sim.step(n=50)  # moving, so every term is non-zero
    field, ev = sim.field, sim.evaluation
    car, boids = sim.car_state.copy(), sim.boid_pos.copy()
    assert field.dLdt_under(car, ev, ev.sigma.copy()) == pytest.approx(ev.dLdt, rel=1e-12)
    zero = np.zeros_like(ev.sigma)
    along = field.dLdt_under(car, ev, zero)
    h = 1e-6
    xdot = field.car_motion(car, zero)
    ahead = field.lyapunov(car + h * xdot, boids + h * ev.boid_vel)
    behind = field.lyapunov(car - h * xdot, boids - h * ev.boid_vel)
    assert along == pytest.approx((ahead - behind) / (2 * h), rel=1e-5)
    assert along != pytest.approx(ev.dLdt, rel=1e-3)  # the sigma terms mattered


def test_reset_with_another_scenario_rebuilds_the_controller_of_its_kind():
    """A policy made from the scenario follows the new scenario (its targets); one the caller
    gave is kept."""
    from lbcs_mujoco.policies.lbcs import LbcsPolicy

    moved = scenario_dict(**SHORT)
    moved["cars"][0]["target"] = [30, 12, 0.0]
    from lbcs_mujoco.scenario.spec import scenario_from_dict

    sim = Simulation(make_scenario(**SHORT), "ode")
    sim.reset(scenario=scenario_from_dict(moved, "moved.yaml"))
    assert sim.policy.controller is sim.field
    np.testing.assert_array_equal(sim.scenario.cars.target[0], [30, 12, 0.0])
    assert sim.command[0, 0] != Simulation(make_scenario(**SHORT), "ode").command[0, 0]
    mine = LbcsPolicy(sim.field)
    kept = Simulation(make_scenario(**SHORT), "ode", policy=mine)
    kept.reset(scenario=scenario_from_dict(moved, "moved.yaml"))
    assert kept.policy is mine
