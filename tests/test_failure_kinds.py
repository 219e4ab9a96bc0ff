"""Why a car missed its target (issue 19): each failure kind on a small ode scenario built for
it, in report.json (`cars[k].failure_kind`, `failure_detail`), the failures list and the
console summary; an arriving car has none (the negative control of every kind)."""

from __future__ import annotations

import pytest
from conftest import make_scenario

from lbcs_mujoco.pipeline import simulate
from lbcs_mujoco.report.failure_kinds import HELD_SPEED, HOLD_WINDOW_S, KINDS
from lbcs_mujoco.report.summary import build_report, format_summary

# 24 units to go at v_max 1, and 3 s to do it in: still approaching at the end.
SLOW = dict(swarms=[], time={"duration": 3, "dt": 0.01})
# Five nearly still boids (alpha 0.001) around the target: L has a minimum short of it.
HELD = dict(time={"duration": 60, "dt": 0.02},
            swarms=[{"name": "bees", "radius": 0.4, "gains": {"alpha": 0.001},
                     "positions": [[33.5, 10], [31, 12.5], [31, 7.5], [34, 12], [34, 8]]}])
# Little damping and a high speed bound: the car swings through its target 4 units ahead.
OVERSHOOT = dict(swarms=[], time={"duration": 3, "dt": 0.01},
                 cars=[{"name": "A", "start": [8, 10, 0.0], "target": [12, 10, 0.0],
                        "v_max": 10, "gains": {"delta": [0.3, 2]}}])
# A 0.5 s actuation delay: the held command drives the car through its speed barrier.
STOPPED = dict(swarms=[], time={"duration": 20, "dt": 0.05},
               physics={"faults": {"actuation_delay": 0.5}})
# The same car, given the time: it arrives.
ARRIVES = dict(swarms=[], time={"duration": 40, "dt": 0.02},
               cars=[{"name": "A", "start": [8, 10, 0.0], "target": [20, 10, 0.0]}])


def report_of(**changes: object) -> dict:
    return build_report(simulate(make_scenario(**changes), "ode"))


@pytest.mark.parametrize(("case", "kind"), [(SLOW, "slow"), (HELD, "held"),
                                            (OVERSHOOT, "overshoot"), (STOPPED, "stopped")],
                         ids=["slow", "held", "overshoot", "stopped"])
def test_each_failure_kind_on_a_scenario_built_for_it(case, kind):
    report = report_of(**case)
    car = report["cars"][0]
    assert not car["reached"] and car["failure_kind"] == kind
    assert kind in KINDS
    assert f"car A missed its target (error {car['final_position_error']:.3f}): {kind}" \
        in report["failures"]
    summary = format_summary(report)
    assert "car A missed: " in summary
    detail = car["failure_detail"]
    if kind == "slow":
        assert detail["approach_rate"] > 0.5  # it drives at ~v_max = 1
        assert detail["estimated_more_s"] == pytest.approx(
            (car["final_position_error"] - 0.5) / detail["approach_rate"])
    if kind == "held":
        assert detail["max_speed"] < HELD_SPEED and detail["window_s"] == HOLD_WINDOW_S
        holders = [h for h in detail["holders"] if h["name"] != "target"]
        assert sum(h["share"] for h in holders) == pytest.approx(1.0, abs=0.02)
        # the two boids beside the approach line hold it, in equal parts (symmetric scene)
        assert {holders[0]["name"], holders[1]["name"]} == {"boid bees/1", "boid bees/2"}
        assert holders[0]["share"] == pytest.approx(holders[1]["share"], rel=1e-6)
        assert "held by boid bees/" in summary
    if kind == "overshoot":
        assert detail["passed_distance"] < 0.5 and detail["passed_time"] < 3
    if kind == "stopped":
        assert report["stop"] is not None
        assert detail["reason"] == report["stop"]["reason"]
        assert "speed bound" in detail["reason"]  # the barrier it crossed


def test_an_arriving_car_has_no_failure_kind():
    report = report_of(**ARRIVES)
    car = report["cars"][0]
    assert car["reached"] and car["failure_kind"] is None and car["failure_detail"] is None
    assert "missed" not in format_summary(report)
