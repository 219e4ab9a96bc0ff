"""The ideal-ODE backend: Lyapunov decrease, dL/dt, bundled scenarios, divergence, determinism."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import CAR, make_scenario, run_cli, scenario_dict, scenario_params

from lbcs_mujoco.errors import DivergenceError
from lbcs_mujoco.integration import rk4 as integrate
from lbcs_mujoco.integration.rk4 import IdealStepper
from lbcs_mujoco.lbcs.field import Controller
from lbcs_mujoco.pipeline import simulate
from lbcs_mujoco.report.summary import build_report
from lbcs_mujoco.scenario.spec import load_scenario

# Two boids, one on the car's path: a lone boid would sit on its own centroid, R_i = 0, and
# every avoidance term of L (weighted by R_i) would vanish.
PARKED_BOID = {"name": "rock", "radius": 0.4, "positions": [[16, 10], [16, 18]],
               "gains": {"alpha": 1e-6, "sigma": 5}}


def test_exact_mode_L_never_increases_and_dLdt_matches_the_samples():
    scenario = make_scenario(time={"duration": 12, "dt": 0.01, "record_period": 0.01})
    result = simulate(scenario, "ode")
    tr = result.trajectory
    assert result.complete
    increments = np.diff(tr.L)
    assert increments.max() <= 1e-9 * tr.L[0]
    assert np.all(tr.dLdt < 0)
    # dL/dt in closed form against the central difference of the sampled L
    numeric = ((tr.L[2:] - tr.L[:-2]) / (tr.t[2:] - tr.t[:-2]))[50:]
    closed = tr.dLdt[1:-1][50:]  # after the first 0.5 s, where the swarm's spreading is fast
    assert np.max(np.abs(numeric - closed)) <= 2e-3 * np.max(np.abs(closed))


def test_paper_mode_lets_L_increase_where_exact_does_not():
    """docs/math.md: a car driving between two clusters of one swarm makes the true dL/dt
    positive in `paper` mode; `exact` mode stays negative on the same scenario."""
    clusters = {"name": "pair", "radius": 0.3, "gains": {"sigma": 20, "gamma": 0.01},
                "positions": [[18, 12.3], [18.8, 12.6], [19.5, 12.2], [18, 7.7], [18.8, 7.4],
                              [19.5, 7.8]]}
    paper = simulate(make_scenario(swarms=[clusters], controller={"mode": "paper"},
                                   time={"duration": 25, "dt": 0.01}), "ode")
    exact = simulate(make_scenario(swarms=[clusters], time={"duration": 25, "dt": 0.01}),
                     "ode")
    assert paper.monitor.lyapunov.max_dLdt > 0
    assert paper.monitor.lyapunov.positive_steps > 0
    assert exact.monitor.lyapunov.max_dLdt < 0


@pytest.mark.parametrize("path", scenario_params())
def test_bundled_scenario_passes_on_ode(path):
    report = build_report(simulate(load_scenario(path), "ode"))
    assert report["complete"] and report["passed"], report["failures"]
    for car in report["cars"]:
        assert car["reached"]
        assert car["min_clearance_walls"] > 0
        assert (car["min_clearance_boids"] or 1) > 0 and (car["min_clearance_cars"] or 1) > 0
        assert car["max_speed_ratio"] < 1 and car["max_yaw_rate_ratio"] < 1
    assert report["lyapunov"]["max_dLdt"] < 0


def test_paper_mode_leaves_avoidance_to_the_boid():
    """The paper's cars ignore boids: a boid that can hardly move (alpha ~ 0) on the path is
    approached to a far smaller clearance than under the exact law, which steers round it."""
    paper = simulate(make_scenario(swarms=[PARKED_BOID], controller={"mode": "paper"},
                                   time={"duration": 20, "dt": 0.01}), "ode")
    exact = simulate(make_scenario(swarms=[PARKED_BOID], time={"duration": 20, "dt": 0.01}),
                     "ode")
    assert paper.complete and exact.complete
    assert exact.monitor.min_clearance_boids[0] > 0.2
    assert 0 < paper.monitor.min_clearance_boids[0] < 0.1 * exact.monitor.min_clearance_boids[0]
    assert np.abs(paper.trajectory.cars[:, 0, 1] - 10).max() < 1e-9  # never left y = 10


# Two boids 0.02 apart: beta/Q^2 is huge and one plain RK4 step throws them apart
# through each other (the stiffness of issue 2).
CROWDED = {"name": "b", "radius": 0.3, "positions": [[20, 10], [20.62, 10], [20, 16]]}


def crowded_start():
    # the numpy engine: the negative control below patches integrate.MAX_SPLIT_DEPTH, which
    # the compiled kernels read only when they are compiled
    scenario = make_scenario(time={"duration": 1, "dt": 0.01}, swarms=[CROWDED],
                             controller={"engine": "numpy"}, integration={"method": "rk4"})
    cars = np.zeros((1, 5))
    cars[:, :3] = scenario.cars.start
    controller = Controller(scenario)
    boids = scenario.boids.start.copy()
    return scenario, controller, cars, boids, controller.evaluate(cars, boids)


def test_stiff_step_is_split_and_stays_in_the_domain():
    scenario, controller, cars, boids, ev = crowded_start()
    stepper = IdealStepper(controller)
    _, _new_boids, new_ev = stepper.step(0.0, cars, boids, ev, scenario.dt)
    assert new_ev.in_domain and new_ev.L < ev.L
    assert stepper.splits > 0


def test_unsplittable_step_stops_naming_the_term(monkeypatch):
    """Negative control of the previous test: without splitting the same step leaves the
    domain, and the run stops cleanly, naming the pair and keeping what it has."""
    monkeypatch.setattr(integrate, "MAX_SPLIT_DEPTH", 0)
    scenario, controller, cars, boids, ev = crowded_start()
    with pytest.raises(DivergenceError) as caught:
        IdealStepper(controller).step(0.25, cars, boids, ev, scenario.dt)
    assert caught.value.term == "boids 0-1 overlap" and caught.value.t == 0.25
    result = simulate(scenario, "ode")
    assert not result.complete and result.stop == {"time": 0.0, "reason": "boids 0-1 overlap"}
    assert len(result.trajectory.t) == 1
    report = build_report(result)
    assert not report["passed"] and report["complete"] is False


def test_same_scenario_same_numbers_in_process():
    scenario = make_scenario(time={"duration": 3, "dt": 0.01})
    a, b = simulate(scenario, "ode").trajectory, simulate(scenario, "ode").trajectory
    for name in ("t", "cars", "boids", "L", "dLdt", "sigma", "steer"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name


def test_cli_ode_run_writes_outputs_and_two_processes_agree(tmp_path, tmp_yaml):
    path = tmp_yaml(scenario_dict(time={"duration": 3, "dt": 0.01}))
    outputs = []
    for label in ("one", "two"):
        out = tmp_path / label
        result = run_cli("run", str(path), "--backend", "ode", "--no-video", "--out", str(out),
                         "--quiet")
        assert result.returncode == 1, result.stderr  # 3 s is too short to arrive
        assert "missed its target" in result.stdout
        outputs.append(out)
    first, second = (np.load(out / "trajectory.npz") for out in outputs)
    for name in first.files:
        assert np.array_equal(first[name], second[name]), name
    report = json.loads((outputs[0] / "report.json").read_text())
    for key in ("passed", "cars", "collisions", "lyapunov", "tracking", "timing"):
        assert key in report
    assert report["collisions"] is None and report["tracking"] is None
    assert report["cars"][0]["max_lateral_slip"] is None
    assert not list(outputs[0].glob("*.mp4"))
    assert set(np.load(outputs[0] / "trajectory.npz").files) >= {
        "t", "cars", "boids", "L", "dLdt", "sigma", "steer"}


def test_cli_failed_check_exits_1(tmp_path, tmp_yaml):
    """A run too short to arrive fails its target check: exit 1, report says why."""
    path = tmp_yaml(scenario_dict(time={"duration": 1, "dt": 0.01},
                                  cars=[{**CAR, "target": [32, 10, 0.0]}]))
    result = run_cli("run", str(path), "--backend", "ode", "--no-video", "--out",
                     str(tmp_path / "o"), "--quiet")
    assert result.returncode == 1
    report = json.loads((tmp_path / "o" / "report.json").read_text())
    assert not report["passed"] and "missed its target" in report["failures"][0]
