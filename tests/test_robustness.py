"""The robustness study (issue 14): one fault at a time over levels, controllers and seeds;
the break point; resumable; bad options exit 2."""

from __future__ import annotations

import csv
import json

from conftest import run_cli, scenario_dict

from lbcs_mujoco.study.robustness import BREAK_SUCCESS, Plan, summarize

SHORT = {"time": {"duration": 4, "dt": 0.01}}


def _args(path, out, *extra: str) -> list[str]:
    return ["study", "robustness", str(path), "--seeds", "0:2", "--backend", "ode",
            "--faults", "actuation_delay=0,0.3", "--out", str(out), "--workers", "1",
            "--quiet", "--keep-runs", "none", *extra]


def test_robustness_study_runs_and_finds_the_delay_that_breaks_the_car(tmp_yaml, tmp_path):
    """A 4 s single-car run reaches no target (a timeout at every level), but a delay of
    0.3 s carries it past v_max (diverged): the rates tell the two apart."""
    path = tmp_yaml(scenario_dict(**SHORT))
    out = tmp_path / "rb"
    proc = run_cli(*_args(path, out))
    assert proc.returncode == 0, proc.stderr
    rows = list(csv.DictReader((out / "robustness.csv").open()))
    assert [(r["fault"], r["level"], r["seed"]) for r in rows] == [
        ("(none)", "0.0", "0"), ("(none)", "0.0", "1"),
        ("actuation_delay", "0.3", "0"), ("actuation_delay", "0.3", "1")]
    summary = json.loads((out / "summary.json").read_text())
    curve = summary["faults"][0]["controllers"][0]
    on_time, late = curve["levels"]
    assert on_time["timeout_rate"] == 1.0 and on_time["diverged_rate"] == 0.0
    assert late["diverged_rate"] == 1.0
    assert curve["break_level"] == 0.0  # nothing reaches in 4 s: success < 90 % at once
    assert (out / "robustness_actuation_delay.png").stat().st_size > 0
    assert "| 0.3 | lbcs |" in (out / "summary.md").read_text()
    again = run_cli(*_args(path, out))  # resumes: nothing left to run, same rows
    assert again.returncode == 0
    assert list(csv.DictReader((out / "robustness.csv").open())) == rows


def test_break_level_is_the_first_level_below_ninety_percent():
    plan = Plan(source="x", name="x", backend="ode", mapping=None, faults=[], controllers=(),
                seeds=range(10), car_names=["A"])
    from lbcs_mujoco.study.robustness import FaultLevels

    plan.faults = [FaultLevels("mass_error", (0.0, 0.2, 0.5))]
    plan.controllers = ("lbcs",)
    passes = {0.0: 10, 0.2: 9, 0.5: 3}  # 9/10 is not below 90 %: the break is at 0.5
    rows = {("(none)" if level == 0 else "mass_error", level, "lbcs", seed):
            {"passed": "true" if seed < k else "false", "complete": "true", "collisions": "0",
             "min_clearance": "1", "A.reached": "false"}
            for level, k in passes.items() for seed in range(10)}
    curve = summarize(plan, rows)["faults"][0]["controllers"][0]
    assert BREAK_SUCCESS == 0.9 and curve["break_level"] == 0.5
    rows[("mass_error", 0.2, "lbcs", 0)]["passed"] = "false"  # negative control: 8/10
    assert summarize(plan, rows)["faults"][0]["controllers"][0]["break_level"] == 0.2


def test_bad_robustness_options_exit_2(tmp_yaml, tmp_path):
    path = tmp_yaml(scenario_dict(**SHORT))
    for extra, message in ((["--faults", "gremlins=1"], "--faults 'gremlins=1'"),
                           (["--faults", "mass_error=a"], "the levels must be numbers"),
                           (["--controllers", "mpc"], "--controllers: unknown kind 'mpc'"),
                           (["--faults", "actuation_noise=0", "--faults", "mass_error=-2"],
                            "physics.faults.mass_error: must be > -1")):
        proc = run_cli(*_args(path, tmp_path / "bad", *extra))
        assert proc.returncode == 2, (extra, proc.stderr)
        assert message in proc.stderr and "Traceback" not in proc.stderr


def test_the_fault_free_runs_are_shared_by_every_fault(tmp_yaml, tmp_path):
    """Two faults with a neutral level each (0, and 1 for boid_speed_factor): the fault-free
    runs run once per seed and count for both."""
    path = tmp_yaml(scenario_dict(time={"duration": 1, "dt": 0.01}))
    from lbcs_mujoco.study.grid import parse_seeds
    from lbcs_mujoco.study.robustness import build_plan, parse_faults

    plan = build_plan(path, parse_seeds("0:3"), [parse_faults("actuation_delay=0,0.3"),
                                                 parse_faults("boid_speed_factor=1,2")],
                      ["lbcs"], "ode")
    assert [t["fault"] for t in plan.tasks].count("(none)") == 3
    assert len(plan.tasks) == 9


def test_a_stop_on_a_cars_disk_is_a_collision_but_a_noisy_view_is_not():
    from lbcs_mujoco.study.stats import outcome

    row = {"passed": "false", "complete": "false", "collisions": "", "min_clearance": "0.1",
           "A.reached": "false"}
    assert outcome({**row, "failure": "stopped at t = 3.0000: boid 3 - car A overlap"}) \
        == "collision"
    assert outcome({**row, "failure": "stopped at t = 3.0000: car A speed bound"}) == "diverged"
    assert outcome({**row, "failure": "stopped at t = 3.0000: sensor noise put the measured "
                           "state outside the controller's domain: boid 3 - car A overlap"}) \
        == "diverged"
