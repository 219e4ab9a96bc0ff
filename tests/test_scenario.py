"""Scenario validation: every class of bad input is refused naming the file and key (exit 2)."""

from __future__ import annotations

import numpy as np
import pytest
import yaml
from conftest import BASE, SCENARIOS, run_cli, scenario_dict

from lbcs_mujoco.errors import ScenarioError
from lbcs_mujoco.scenario import spec
from lbcs_mujoco.scenario.spec import (
    generate_swarm,
    load_scenario,
    load_yaml,
    parse_scenario,
    scenario_from_dict,
)

CAR = BASE["cars"][0]
SWARM = BASE["swarms"][0]

BAD_INPUTS = [
    # (changes, key path the message must name, words it must contain)
    ({"cars": None}, "cars", "expected a non-empty list"),
    ({"workspace": {"width": 40}}, "workspace.height", "missing"),
    ({"wrkspace": {}}, "wrkspace", "unknown key"),
    ({"cars": [{**CAR, "colour": "red"}]}, "cars[0].colour", "unknown key"),
    ({"cars": [{**CAR, "length": "long"}]}, "cars[0].length", "expected a number"),
    ({"cars": [{**CAR, "length": 0}]}, "cars[0].length", "> 0"),
    ({"cars": [{**CAR, "width": -1}]}, "cars[0].width", "> 0"),
    ({"swarms": [{**SWARM, "radius": 0}]}, "swarms[0].radius", "> 0"),
    ({"cars": [{**CAR, "gains": {"tau": -0.1}}]}, "cars[0].gains.tau", ">= 0"),
    ({"swarms": [{**SWARM, "gains": {"beta": -1}}]}, "swarms[0].gains.beta", ">= 0"),
    ({"cars": [{**CAR, "gains": {"delta": 0}}]}, "cars[0].gains.delta", "> 0"),
    ({"cars": [{**CAR, "gains": {"delta": [1, -1]}}]}, "cars[0].gains.delta[1]", "> 0"),
    ({"swarms": [{**SWARM, "gains": {"alpha": 0}}]}, "swarms[0].gains.alpha", "> 0"),
    ({"time": {"duration": 5, "dt": 0}}, "time.dt", "> 0"),
    ({"time": {"duration": -5, "dt": 0.01}}, "time.duration", "> 0"),
    ({"cars": [{**CAR, "phi_max": 1.6}]}, "cars[0].phi_max", "(0, pi/2)"),
    ({"cars": [{**CAR, "phi_max": 0}]}, "cars[0].phi_max", "(0, pi/2)"),
    ({"cars": [{**CAR, "start": [0.5, 10, 0]}]}, "cars[0].start", "left wall"),
    ({"cars": [{**CAR, "target": [45, 10, 0]}]}, "cars[0].target", "outside the workspace"),
    ({"cars": [{**CAR, "start": [8, 19.5, 0]}]}, "cars[0].start", "top wall"),
    ({"cars": [{**CAR, "start": [8, 10]}]}, "cars[0].start", "list of 3"),
    ({"cars": [CAR, {**CAR, "name": "B", "start": [9, 10.5, 0]}]}, "cars[1].start",
     "overlaps the start of cars[0]"),
    ({"cars": [CAR, {**CAR}]}, "cars[1].name", "duplicate"),
    ({"swarms": [{"name": "s", "radius": 0.3, "positions": [[8.5, 10.5]]}]},
     "swarms[0].positions[0]", "overlaps the start of cars[0]"),
    ({"swarms": [{"name": "s", "radius": 0.3, "positions": [[20, 10], [20.2, 10]]}]},
     "swarms[0].positions[1]", "overlaps swarms[0].positions[0]"),
    ({"swarms": [{"name": "s", "radius": 0.3, "positions": [[20, 19.9]]}]},
     "swarms[0].positions[0]", "top wall"),
    ({"swarms": [{**SWARM, "count": 0}]}, "swarms[0].count", "must be in"),
    ({"swarms": [{**SWARM, "count": 2.5}]}, "swarms[0].count", "integer"),
    ({"swarms": [{k: v for k, v in SWARM.items() if k != "seed"}]}, "swarms[0].seed", "missing"),
    ({"swarms": [{**SWARM, "positions": [[1, 2]]}]}, "swarms[0].center", "not both"),
    ({"swarms": [{**SWARM, "count": 500, "spread": 0.2}]}, "swarms[0].count", "cannot place"),
    ({"controller": {"mode": "fancy"}}, "controller.mode", "exact, paper"),
    ({"mapping": "magic"}, "mapping", "plain, inverse-dynamics"),
    ({"name": "../../etc"}, "name", "letters"),
    ({"cars": [{**CAR, "mass": float("nan")}]}, "cars[0].mass", "finite"),
    ({"cars": [{**CAR, "v_max": True}]}, "cars[0].v_max", "expected a number"),
    ({"time": {"duration": 1e6, "dt": 1e-4}}, "time", "exceeds the limit"),
    ({"controller": {"interaction_width": 0.5}}, "controller.interaction_width",
     "needs controller.interaction_radius"),
    ({"controller": {"interaction_radius": 2.0, "interaction_width": 1.4}},
     "controller.interaction_width", "must be below interaction_radius"),
    ({"controller": {"interaction_radius": 2.0, "interaction_width": -0.1}},
     "controller.interaction_width", "must be >= 0"),
    ({"time": {"duration": 5, "dt": 0.005}, "physics": {"timestep": 0.002}},
     "physics.timestep", "must divide time.dt"),
    ({"physics": {"timestep": 0.003}}, "physics.timestep", "must divide time.dt"),
    ({"integration": {"method": "euler"}}, "integration.method", "dopri5, rk4"),
    ({"integration": {"rtol": 0.5}}, "integration.rtol", "[1e-13, 0.1)"),
    ({"integration": {"atol": 0}}, "integration.atol", "> 0"),
    ({"integration": {"order": 5}}, "integration.order", "unknown key"),
]


@pytest.mark.parametrize(("dt", "timestep", "expected"), [
    (0.01, None, 0.002), (0.005, None, 0.005 / 3), (0.001, None, 0.001), (0.01, 0.001, 0.001),
    (0.005, 0.0025, 0.0025)])
def test_physics_timestep_divides_dt(dt, timestep, expected):
    """The default is the largest step <= 0.002 that divides dt; a given one must divide it
    (the negative controls are in BAD_INPUTS)."""
    physics = {} if timestep is None else {"timestep": timestep}
    scenario = scenario_from_dict(scenario_dict(time={"duration": 1, "dt": dt},
                                                physics=physics), "ok.yaml")
    assert scenario.physics.timestep == pytest.approx(expected, rel=1e-12)
    substeps = scenario.dt / scenario.physics.timestep
    assert abs(substeps - round(substeps)) < 1e-9


def test_cli_validate_names_a_timestep_that_does_not_divide_dt(tmp_yaml):
    path = tmp_yaml(scenario_dict(time={"duration": 5, "dt": 0.005},
                                  physics={"timestep": 0.002}))
    result = run_cli("validate", str(path))
    assert result.returncode == 2 and "physics.timestep: must divide time.dt" in result.stderr
    assert "Traceback" not in result.stderr


@pytest.mark.parametrize(("changes", "key_path", "words"), BAD_INPUTS,
                         ids=[case[1] + ":" + case[2] for case in BAD_INPUTS])
def test_bad_input_names_the_key(changes, key_path, words):
    with pytest.raises(ScenarioError) as caught:
        scenario_from_dict(scenario_dict(**changes), "bad.yaml")
    assert caught.value.key_path == key_path
    assert words in caught.value.message
    assert str(caught.value).startswith(f"bad.yaml: {key_path}: ")
    assert "\n" not in str(caught.value)


def test_an_exponent_yaml_reads_as_text_is_named_with_its_spelling(tmp_yaml):
    """PyYAML (YAML 1.1) loads 1e9 as a string: the error says so and how to write it, and the
    spelling it gives loads as that number; text that is no number gets no hint (the
    control)."""
    path = tmp_yaml(scenario_dict(time={"duration": "1e9", "dt": 0.01}))
    result = run_cli("validate", str(path))
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert ("time.duration: expected a number, got the string '1e9' (YAML reads 1e9 as text: "
            "write it as 1.000000e+09)") in result.stderr
    assert yaml.safe_load("x: 1.000000e+09")["x"] == 1e9
    with pytest.raises(ScenarioError) as caught:
        scenario_from_dict(scenario_dict(time={"duration": "ten", "dt": 0.01}), "bad.yaml")
    assert caught.value.message == "expected a number, got the string 'ten'"


def test_the_base_scenario_is_valid():
    """Negative control for the table above: unchanged, the base loads."""
    scenario = scenario_from_dict(scenario_dict(), "ok.yaml")
    assert scenario.cars.count == 1 and scenario.boids.count == 6


@pytest.mark.parametrize(("text", "words"), [
    ("", "empty scenario"),
    ("# only a comment\n", "empty scenario"),
    ("workspace: {width: 40\ntime: [1, 2\n", "YAML syntax error at line"),
    ("cars:\n  - name: A\n   start: [1, 2, 3]\n", "YAML syntax error at line 3"),
    ("- just\n- a list\n", "expected a mapping"),
    ("!!python/object:os.system {}\n", "YAML"),
])
def test_bad_yaml_text(text, words):
    with pytest.raises(ScenarioError) as caught:
        parse_scenario(text, "text.yaml")
    assert words in str(caught.value)


ODD_YAML = ["a: &x {b: [1, 2.5e3, .inf, -.nan, 0x1f, 0o17, ~, yes, no]}\nc: *x\n",
            "base: &b {k: 1}\nmore:\n  <<: *b\n  j: 2\n", "t: 2001-12-14\nu: 'it''s'\n",
            "s: |\n  two\n  lines\nf: >\n  folded\n  text\n", "? long key\n: pair\n"]


@pytest.mark.skipif(spec._LIBYAML_LOADER is None, reason="PyYAML was built without libyaml")
def test_yaml_read_by_libyaml_is_what_pyyaml_reads_and_its_errors_are_pyyamls(monkeypatch):
    texts = [path.read_text(encoding="utf-8") for path in SCENARIOS] + ODD_YAML
    for text in texts:
        assert load_yaml(text) == yaml.safe_load(text) or "nan" in text
    assert repr(load_yaml(ODD_YAML[0])) == repr(yaml.safe_load(ODD_YAML[0]))  # nan != nan
    bad = ["workspace: {width: 40\ntime: [1, 2\n", "cars:\n  - name: A\n   start: [1, 2]\n",
           "!!python/object:os.system {}\n", "a: !!float abc\n"]
    with_libyaml = [_error(text) for text in bad]
    monkeypatch.setattr(spec, "_LIBYAML_LOADER", None)
    assert with_libyaml == [_error(text) for text in bad]  # PyYAML's own messages
    # Control: the two parsers differ where PyYAML refuses a tab after a colon, and libyaml's
    # own message for a syntax error is not PyYAML's (so the messages above are PyYAML's).
    assert yaml.load("a: \t b\n", Loader=yaml.CSafeLoader) == {"a": "b"}
    with pytest.raises(yaml.YAMLError):
        yaml.safe_load("a: \t b\n")
    with pytest.raises(yaml.MarkedYAMLError) as caught:
        yaml.load(bad[0], Loader=yaml.CSafeLoader)
    assert caught.value.problem not in with_libyaml[0]


def _error(text: str) -> str:
    with pytest.raises(ScenarioError) as caught:
        parse_scenario(text, "text.yaml")
    return str(caught.value)


def test_zero_gains_are_allowed():
    scenario = scenario_from_dict(scenario_dict(
        cars=[{**CAR, "gains": {"tau": 0, "varphi": 0, "xi": 0}}],
        swarms=[{**SWARM, "gains": {"sigma": 0, "beta": 0, "eta": 0, "gamma": 0}}]), "ok.yaml")
    assert np.all(scenario.cars.tau == 0) and np.all(scenario.boids.sigma == 0)


def test_generated_swarm_is_deterministic_and_non_overlapping():
    a = generate_swarm(80, [20, 10], 3.0, 0.3, 5, 40, 20)
    b = generate_swarm(80, [20, 10], 3.0, 0.3, 5, 40, 20)
    c = generate_swarm(80, [20, 10], 3.0, 0.3, 6, 40, 20)
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    gaps = np.linalg.norm(a[:, None] - a[None], axis=2) + np.eye(80) * 1e9
    assert gaps.min() >= 0.9  # centres at least three radii apart


def test_generated_swarm_ignores_key_order():
    forward = scenario_from_dict(scenario_dict(), "a.yaml")
    reordered = scenario_dict()
    reordered["swarms"] = [dict(reversed(list(SWARM.items())))]
    backward = scenario_from_dict(dict(reversed(list(reordered.items()))), "b.yaml")
    assert np.array_equal(forward.boids.start, backward.boids.start)


def test_arrays_are_read_only():
    scenario = scenario_from_dict(scenario_dict(), "ok.yaml")
    with pytest.raises(ValueError):
        scenario.cars.start[0, 0] = 1.0


@pytest.mark.parametrize("path", SCENARIOS, ids=[p.stem for p in SCENARIOS])
def test_bundled_scenarios_load(path):
    scenario = load_scenario(path)
    assert scenario.description


def test_cli_bad_input_exits_2_with_one_line_and_writes_nothing(tmp_path, tmp_yaml):
    path = tmp_yaml(scenario_dict(cars=[{**CAR, "start": [0.5, 10, 0]}]))
    out = tmp_path / "out"
    result = run_cli("run", str(path), "--backend", "ode", "--no-video", "--out", str(out))
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "cars[0].start" in lines[0] and str(path) in lines[0]
    assert "Traceback" not in result.stderr
    assert not out.exists()


def test_cli_missing_file_and_yaml_error(tmp_path):
    missing = run_cli("validate", str(tmp_path / "nope.yaml"))
    assert missing.returncode == 2 and "no such file" in missing.stderr
    folder = run_cli("validate", str(tmp_path))
    assert folder.returncode == 2 and folder.stderr.strip() == \
        f"error: {tmp_path}: is a folder: expected a scenario file (.yaml)"
    broken = tmp_path / "broken.yaml"
    broken.write_text("workspace: {width: 40\n")
    result = run_cli("validate", str(broken))
    assert result.returncode == 2 and "line" in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1


def test_cli_validate_and_list():
    result = run_cli("validate", *map(str, SCENARIOS))
    assert result.returncode == 0, result.stderr
    assert result.stdout.count(": ok") == len(SCENARIOS)
    listing = run_cli("list")
    assert listing.returncode == 0
    for path in SCENARIOS:
        assert path.name in listing.stdout


@pytest.mark.parametrize("command", [[], ["run"], ["validate"], ["list"], ["model"], ["bench"],
                                     ["sweep"]])
def test_cli_help(command):
    result = run_cli(*command, "--help")
    assert result.returncode == 0 and "usage" in result.stdout
