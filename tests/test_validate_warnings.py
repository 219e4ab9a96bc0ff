"""validate's warnings (issue 19): each on a scenario built for it (exit 0, one line naming the
key; exit 2 with --strict), and none on the bundled scenarios (the negative control)."""

from __future__ import annotations

import pytest
from conftest import CAR, run_cli, scenario_dict, write_yaml

from lbcs_mujoco.resources import bundled_scenarios
from lbcs_mujoco.scenario.spec import load_scenario
from lbcs_mujoco.scenario.warnings import scenario_warnings

# BASE's car has 24 units to go at v_max 1: delta_1 >= 24 / 0.8 = 30 keeps it below 0.8 v_max.
CALM = {**CAR, "gains": {"delta": [30, 10]}}
CASES = {
    "speed_barrier": (dict(swarms=[], cars=[{**CAR, "gains": {"delta": [10, 10]}}]),
                      "cars[0].gains.delta: 10 makes car A ride its speed barrier",
                      "delta >= 30 would not"),
    "heading": (dict(swarms=[], cars=[{**CALM, "start": [8, 10, 90]}]),
                "cars[0].start: heading 90 is outside [-2 pi, 2 pi]", "1.571"),
    "target_heading": (dict(swarms=[], cars=[{**CALM, "target": [32, 10, -7]}]),
                       "cars[0].target: heading -7 is outside", "radians"),
    "swarm_reach": (dict(cars=[CALM], swarms=[{"name": "bees", "radius": 0.3, "count": 4,
                                               "center": [12, 10], "spread": 1.5, "seed": 1}]),
                    "swarms[0].spread: 1.5 around [12.0, 10.0] reaches car A's start disk",
                    "some seeds"),
}
# The control: the same scenarios just inside each rule.
QUIET = [dict(swarms=[], cars=[CALM]),
         dict(swarms=[], cars=[{**CALM, "start": [8, 10, 6.2], "target": [32, 10, -6.2]}]),
         dict(cars=[CALM], swarms=[{"name": "bees", "radius": 0.3, "count": 4,
                                    "center": [20, 10], "spread": 2.0, "seed": 1}])]


@pytest.mark.parametrize("name", list(CASES))
def test_each_warning_names_its_key_and_exits_0_unless_strict(name, tmp_path):
    changes, key_message, hint = CASES[name]
    path = write_yaml(tmp_path / f"{name}.yaml", scenario_dict(**changes))
    lenient = run_cli("validate", str(path))
    assert lenient.returncode == 0, lenient.stderr
    warnings = [line for line in lenient.stderr.splitlines() if line.startswith("warning: ")]
    assert len(warnings) == 1, lenient.stderr
    assert warnings[0].startswith(f"warning: {path}: {key_message}") and hint in warnings[0]
    assert f"{path}: ok" in lenient.stdout
    strict = run_cli("validate", "--strict", str(path))
    assert strict.returncode == 2 and warnings[0] in strict.stderr


@pytest.mark.parametrize("changes", QUIET, ids=["delta", "headings", "swarm"])
def test_no_warning_just_inside_each_rule(changes, tmp_path):
    path = write_yaml(tmp_path / "quiet.yaml", scenario_dict(**changes))
    assert scenario_warnings(load_scenario(path)) == []
    assert run_cli("validate", "--strict", str(path)).returncode == 0


# The challenge set cruises at 0.8-1.1 v_max on purpose (docs/scenarios.md, "Warnings").
RIDING = {"challenge/crowd_1000", "challenge/dense_swarm", "challenge/narrow_gap",
          "challenge/weak_avoidance"}


@pytest.mark.parametrize("name", sorted(bundled_scenarios()))
def test_bundled_scenarios_warn_only_where_documented(name):
    found = scenario_warnings(load_scenario(bundled_scenarios()[name]))
    if name in RIDING:
        assert found and all("gains.delta" in line for line in found)
    else:
        assert found == []
