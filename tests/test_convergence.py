"""`--convergence` (issue 18): a verdict is reported with whether finer numerics move it.

The smooth base scenario is converged; dense_swarm on MuJoCo under fixed-step RK4 is not (its
boids jump at ~1000 units/s with the cars held, L rises; at dt/2 neither happens), and the
console says so loudly. Each run is short: 5-10 simulated seconds.
"""

from __future__ import annotations

import json

import pytest
import yaml
from conftest import REPO, run_cli, scenario_dict

from lbcs_mujoco.pipeline import simulate
from lbcs_mujoco.record.monitor import PHYSICS_RISE_RESOLUTION, rise_tolerance
from lbcs_mujoco.report.numerics import refined_scenario
from lbcs_mujoco.report.summary import build_report
from lbcs_mujoco.scenario.spec import load_scenario, scenario_from_dict
from lbcs_mujoco.simulation import Simulation


def test_smooth_scenario_is_converged(tmp_path, tmp_yaml):
    path = tmp_yaml(scenario_dict(time={"duration": 5, "dt": 0.01}))
    result = run_cli("run", str(path), "--backend", "ode", "--no-video", "--no-plots",
                     "--convergence", "--quiet", "--out", str(tmp_path / "out"))
    assert result.returncode == 1, result.stderr  # 5 s is too short to arrive: a timeout
    report = json.loads((tmp_path / "out" / "report.json").read_text())
    check = report["numerics"]["convergence"]
    assert check["converged"] is True and check["outcome"] == check["refined_outcome"]
    assert check["refined"] == "rtol 1e-08, atol 1e-10"
    assert check["max_car_difference"] < 1e-5
    assert "converged: outcome and claims unchanged" in result.stdout
    assert "NOT CONVERGED" not in result.stdout


def test_rk4_on_dense_swarm_is_not_converged(tmp_path):
    raw = yaml.safe_load((REPO / "scenarios" / "challenge" / "dense_swarm.yaml").read_text())
    raw["time"]["duration"] = 10
    raw["integration"] = {"method": "rk4"}
    path = tmp_path / "dense_rk4.yaml"
    path.write_text(yaml.safe_dump(raw))
    result = run_cli("run", str(path), "--no-video", "--no-plots", "--convergence", "--quiet",
                     "--out", str(tmp_path / "out"))
    report = json.loads((tmp_path / "out" / "report.json").read_text())
    check = report["numerics"]["convergence"]
    assert check["converged"] is False and "theorem2" in check["changed_claims"]
    assert check["refined"] == "time.dt 0.005, physics.timestep 0.001"
    assert report["numerics"]["max_boid_speed"] > 100  # the jumps the refined run does not have
    assert "NOT CONVERGED" in result.stdout
    # the same file under dopri5 (the default) is converged
    raw["integration"] = {"method": "dopri5"}
    path.write_text(yaml.safe_dump(raw))
    result = run_cli("run", str(path), "--no-video", "--no-plots", "--convergence", "--quiet",
                     "--out", str(tmp_path / "out5"))
    report = json.loads((tmp_path / "out5" / "report.json").read_text())
    assert report["numerics"]["convergence"]["converged"] is True, result.stdout
    assert report["numerics"]["max_boid_speed"] < 20


def test_refined_scenario_halves_what_each_method_has():
    scenario = load_scenario(REPO / "scenarios" / "crossing.yaml")
    finer = refined_scenario(scenario, "mujoco")
    assert finer.integration.rtol == scenario.integration.rtol / 100
    assert finer.dt == scenario.dt and finer.physics.timestep == scenario.physics.timestep / 2
    rk4 = refined_scenario(scenario.with_integration(method="rk4"), "ode")
    assert rk4.dt == scenario.dt / 2 and rk4.physics.timestep == scenario.physics.timestep


def test_a_refined_mujoco_run_is_judged_by_the_same_claim():
    """On MuJoCo rtol integrates the boids only: a refined run's rises of L (the scenario's
    and, under escape, each mode's) are judged at the nominal resolution, or at rtol where that
    is coarser; on ode (the negative control) the tolerance follows rtol down."""
    raw = yaml.safe_load((REPO / "scenarios" / "challenge" / "crossing4.yaml").read_text())
    raw["controller"]["params"] = {"preset": "robust"}  # escape: rises judged per mode too
    base = scenario_from_dict(raw, "crossing4.yaml")
    for backend, expected in (("mujoco", PHYSICS_RISE_RESOLUTION), ("ode", 1e-8)):
        sim = Simulation(refined_scenario(base, backend), backend)
        assert sim.monitor.lyapunov.count.tolerance == expected
        assert sim.policy.modes.tolerance == expected
    coarse = base.with_integration(rtol=1e-4, atol=1e-6)
    assert rise_tolerance(coarse, "mujoco") == rise_tolerance(coarse, "ode") == 1e-4
    assert base.integration.rtol == PHYSICS_RISE_RESOLUTION  # the default: nominal runs agree


@pytest.mark.slow
def test_theorem2_on_large_swarm_old_truncation_false_switch_true():
    """The old shifted truncation (interaction_width 0) lets L rise on large_swarm: theorem2,
    judged on L, is false with the time of the first rise (18.7 s under rk4 at dt 0.01); the
    smooth switch (the default width) keeps it (the negative control of each other)."""
    raw = yaml.safe_load((REPO / "scenarios" / "large_swarm.yaml").read_text())
    raw["time"]["duration"] = 20
    raw["integration"] = {"method": "rk4"}
    verdicts = {}
    for width in (0, None):
        case = {**raw, "controller": dict(raw["controller"])}
        if width is not None:
            case["controller"]["interaction_width"] = width
        report = build_report(simulate(scenario_from_dict(case, "large_swarm.yaml"), "ode"))
        verdicts[width] = {c["id"]: c for c in report["claims"]}["theorem2"]
    assert verdicts[0]["held"] is False and verdicts[0]["evidence"]["first_rise_time"] > 0
    assert verdicts[None]["held"] is True and verdicts[None]["evidence"]["rises"] == 0
