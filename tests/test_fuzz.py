"""Fuzzing the scenario loader (issue 7, item 1).

Every input, however mangled, must end in a `Scenario` or a `ScenarioError` whose text is one
line starting with the source name: never another exception, never a hang. The examples are
derandomized and use no example database, so CI sees the same cases every run.
"""

from __future__ import annotations

import copy
import math
from pathlib import Path

import pytest
import yaml
from conftest import BASE, SCENARIOS, run_cli, write_yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from lbcs_mujoco.errors import ScenarioError
from lbcs_mujoco.scenario.spec import (
    MAX_BOIDS,
    MAX_STEPS,
    Scenario,
    load_scenario,
    parse_scenario,
    scenario_from_dict,
)

SOURCE = "fuzz.yaml"
FUZZ = settings(max_examples=150, deadline=2000, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
FEW = settings(FUZZ, max_examples=60)

VALID = [copy.deepcopy(BASE)] + [yaml.safe_load(p.read_text(encoding="utf-8")) for p in SCENARIOS]


def check(call, source: str = SOURCE) -> Scenario | ScenarioError:
    """Run the validator; anything but a Scenario or a one-line ScenarioError fails the test."""
    try:
        result = call()
    except ScenarioError as err:
        text = str(err)
        assert text.startswith(f"{source}: "), text
        assert "\n" not in text and "\r" not in text, text
        assert len(text) < 2500, text[:200]
        return err
    assert isinstance(result, Scenario)
    return result


# ---------------------------------------------------------------------------------------------
# Strategies


WEIRD_SCALARS = st.one_of(
    st.none(), st.booleans(), st.text(max_size=20), st.integers(),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([float("nan"), float("inf"), -float("inf"), 0, -1, 1e308, -1e308, 5e-324,
                     10 ** 9, 10 ** 30, 10 ** 400, -(10 ** 400), 2 ** 63, "1.0", "", "🐝",
                     "名前", "a\nb", "\x00"]),
)
ANY_VALUE = st.recursive(WEIRD_SCALARS,
                         lambda inner: st.lists(inner, max_size=4)
                         | st.dictionaries(st.text(max_size=8), inner, max_size=4),
                         max_leaves=12)
KEYS = st.one_of(st.text(max_size=12), st.sampled_from(["名前", "🐝", "a.b", "[0]", "", " "]),
                 st.integers(), st.none(), st.booleans())


def _paths(node, prefix=()):
    """Every key path (tuple of dict keys / list indices) inside a parsed scenario."""
    yield prefix
    if isinstance(node, dict):
        for key, value in node.items():
            yield from _paths(value, (*prefix, key))
    elif isinstance(node, list):
        for index, value in enumerate(node):
            yield from _paths(value, (*prefix, index))


def _get_parent(root, path):
    node = root
    for part in path[:-1]:
        node = node[part]
    return node


@st.composite
def mutated(draw):
    """A bundled or base scenario with 1-4 mutations at random key paths."""
    raw = copy.deepcopy(draw(st.sampled_from(VALID)))
    for _ in range(draw(st.integers(1, 4))):
        paths = [p for p in _paths(raw) if p]
        if not paths or not isinstance(raw, dict):
            break
        path = draw(st.sampled_from(paths))
        parent = _get_parent(raw, path)
        leaf = path[-1]
        old = parent[leaf]
        action = draw(st.sampled_from(["drop", "swap", "scale", "special", "nest", "key",
                                       "count", "duplicate"]))
        if action == "drop":
            del parent[leaf]
        elif action == "swap":
            parent[leaf] = draw(ANY_VALUE)
        elif action == "scale" and isinstance(old, (int, float)) and not isinstance(old, bool):
            factor = draw(st.sampled_from([-1, 0, 1e-12, 1e-3, 10, 1e6, 1e300]))
            parent[leaf] = old * factor if math.isfinite(old * factor) else old
        elif action == "special":
            parent[leaf] = draw(st.sampled_from([float("nan"), float("inf"), -float("inf"),
                                                 10 ** 9, -(10 ** 9), 10 ** 400, 0, -0.0]))
        elif action == "nest":
            value = old
            for _ in range(draw(st.integers(1, 200))):
                value = draw(st.sampled_from([[value], {"x": value}]))
            parent[leaf] = value
        elif action == "key" and isinstance(parent, dict):
            parent[draw(KEYS)] = parent.pop(leaf)
        elif action == "count":
            parent[leaf] = draw(st.sampled_from([10 ** 9, MAX_BOIDS + 1, 5000, 0, -3, 2.5]))
        elif action == "duplicate" and isinstance(parent, list):
            parent.extend([copy.deepcopy(old)] * draw(st.integers(1, 3)))
    return raw


YAML_FRAGMENTS = st.sampled_from([
    "workspace: {width: 40, height: 20}\n", "time: {duration: 5, dt: 0.01}\n",
    "cars: [{start: [8, 10, 0], target: [32, 10, 0]}]\n", "cars:\n  - name: A\n", "  start: [",
    "- ", ": ", "{", "}", "[", "]", "&a ", "*a ", "*b", "!!python/object:os.system {}\n",
    "!!python/object/apply:os.system ['true']\n", "!!binary ZZZ\n", "!!float x\n", "!!int y\n",
    "!!timestamp q\n", "2001-13-45\n", "? [a, b]\n: c\n", "<<: *a\n", "%YAML 1.1\n---\n", "---\n",
    "...\n", "\t", "'", '"', "#", "\\u0000", ".nan", ".inf", "-.inf", "0x1F", "0o17", "1_0",
    "190:20:30", "~", "null", "yes", "no", "\ufeff", "名前: 🐝\n", "9" * 5000, "\x85", "|\n  x\n",
])
YAML_TEXT = st.one_of(
    st.text(max_size=200),
    st.lists(YAML_FRAGMENTS | st.text(max_size=5), max_size=25).map("".join),
    st.builds(lambda base, extra: base + extra,
              st.sampled_from([yaml.safe_dump(v, sort_keys=False) for v in VALID]),
              st.lists(YAML_FRAGMENTS, max_size=4).map("".join)),
)


# ---------------------------------------------------------------------------------------------
# In-process fuzzing


@FUZZ
@given(mutated())
def test_mutated_scenarios_load_or_fail_in_one_line(raw):
    check(lambda: scenario_from_dict(raw, SOURCE))


@FUZZ
@given(YAML_TEXT)
def test_arbitrary_yaml_text_loads_or_fails_in_one_line(text):
    check(lambda: parse_scenario(text, SOURCE))


@FEW
@given(ANY_VALUE)
def test_any_value_as_a_whole_scenario(raw):
    check(lambda: scenario_from_dict(raw, SOURCE))


@FEW
@given(st.sampled_from(VALID), st.integers(1, 3000), st.floats(1e-6, 1e3),
       st.floats(0.01, 2.0), st.integers(0, 2 ** 63 - 1))
def test_generated_swarm_sizes_stay_bounded(raw, count, spread, radius, seed):
    raw = copy.deepcopy(raw)
    raw["swarms"] = [{"name": "s", "radius": radius, "count": count, "spread": spread,
                      "center": [raw["workspace"]["width"] / 2, raw["workspace"]["height"] / 2],
                      "seed": seed}]
    check(lambda: scenario_from_dict(raw, SOURCE))


@FEW
@given(st.text(min_size=1, max_size=70))
def test_unicode_and_odd_names(name):
    raw = copy.deepcopy(BASE)
    raw["name"] = name
    result = check(lambda: scenario_from_dict(raw, SOURCE))
    if isinstance(result, Scenario):  # only plain names that cannot steer a path
        assert result.name == name and "/" not in name and not name.startswith(".")


def test_deep_nesting_from_python_and_yaml():
    deep: list = []
    node = deep
    for _ in range(100_000):
        node.append([])
        node = node[0]
    raw = copy.deepcopy(BASE)
    raw["mapping"] = deep
    assert isinstance(check(lambda: scenario_from_dict(raw, SOURCE)), ScenarioError)
    for text in ("[" * 20000 + "]" * 20000, "a:\n" + "".join(" " * i + "- \n"
                                                            for i in range(1, 3000))):
        assert isinstance(check(lambda t=text: parse_scenario(t, SOURCE)), ScenarioError)


def test_yaml_alias_bomb_is_cheap():
    """Billion laughs: aliases share objects; nothing may expand them (e.g. by repr)."""
    levels = ["&l0 [1, 1, 1, 1, 1, 1, 1, 1, 1, 1]"]
    levels += [f"&l{k} [" + ", ".join([f"*l{k - 1}"] * 10) + "]" for k in range(1, 9)]
    text = (yaml.safe_dump(BASE, sort_keys=False)
            + "mapping: [" + ", ".join(levels) + "]\n")
    err = check(lambda: parse_scenario(text, SOURCE))
    assert isinstance(err, ScenarioError) and err.key_path == "mapping"


# ---------------------------------------------------------------------------------------------
# Known failures found by this file (regressions; see the issue 7 note)


@pytest.mark.parametrize("text", [
    "2001-13-45\n",                       # ValueError from PyYAML's date constructor
    "a: !!float abc\n",                   # ValueError
    "a: !!int abc\n",                     # ValueError
    "a: !!timestamp abc\n",               # AttributeError
    "a: " + "9" * 5000 + "\n",            # ValueError: int of > 4300 digits
])
def test_yaml_constructor_errors_are_scenario_errors(text):
    err = check(lambda: parse_scenario(text, SOURCE))
    assert isinstance(err, ScenarioError) and "YAML" in str(err)


@pytest.mark.parametrize(("changes", "key_path"), [
    ({"workspace": {"width": 10 ** 400, "height": 20}}, "workspace.width"),  # OverflowError
    ({"a\nb": 1}, "'a\\nb'"),                                             # two-line message
    ({"mapping": list(range(10))}, "mapping"),
    ({"swarms": [{**BASE["swarms"][0], "seed": -(10 ** 5000)}]}, "swarms[0].seed"),
    ({"physics": {"timestep": 1e-12}}, "physics.timestep"),               # 1e10 substeps
])
def test_found_bugs_stay_fixed(changes, key_path):
    raw = {**copy.deepcopy(BASE), **changes}
    err = check(lambda: scenario_from_dict(raw, SOURCE))
    assert isinstance(err, ScenarioError) and err.key_path == key_path


def test_default_name_cannot_steer_a_path():
    text = yaml.safe_dump({k: v for k, v in BASE.items() if k != "name"})
    for stem in ("..", ".", "", "a/b", "x" * 100):
        assert parse_scenario(text, SOURCE, default_name=stem).name == "scenario"


# ---------------------------------------------------------------------------------------------
# Absurd sizes are refused before any work, with the estimate


def test_a_million_boids_is_refused_with_the_number():
    raw = copy.deepcopy(BASE)
    raw["swarms"][0]["count"] = 10 ** 6
    err = check(lambda: scenario_from_dict(raw, SOURCE))
    assert isinstance(err, ScenarioError)
    assert "1000000" in err.message and str(MAX_BOIDS) in err.message
    raw["swarms"][0]["count"] = 10 ** 9
    err = check(lambda: scenario_from_dict(raw, SOURCE))
    assert isinstance(err, ScenarioError) and "1000000000" in err.message


def test_a_run_of_days_is_refused_with_the_step_estimate():
    raw = copy.deepcopy(BASE)
    raw["time"] = {"duration": 1e9, "dt": 1e-3}
    err = check(lambda: scenario_from_dict(raw, SOURCE))
    assert isinstance(err, ScenarioError) and err.key_path == "time"
    assert "1e+12 steps" in err.message and f"{MAX_STEPS:.0e}" in err.message


def test_many_explicit_positions_are_refused_before_parsing_them():
    raw = copy.deepcopy(BASE)
    raw["swarms"] = [{"name": "s", "radius": 0.3, "positions": [[1, 1]] * (MAX_BOIDS + 1)}]
    err = check(lambda: scenario_from_dict(raw, SOURCE))
    assert isinstance(err, ScenarioError) and str(MAX_BOIDS + 1) in err.message


# ---------------------------------------------------------------------------------------------
# End to end through the CLI


def _one_clean_line(result) -> str:
    assert "Traceback" not in result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) <= 1, result.stderr
    return lines[0] if lines else ""


def test_cli_refuses_python_tags_without_running_them(tmp_path: Path):
    marker = tmp_path / "pwned"
    path = tmp_path / "evil.yaml"
    path.write_text(f'!!python/object/apply:os.system ["touch {marker}"]\n', encoding="utf-8")
    evil2 = tmp_path / "evil2.yaml"
    evil2.write_text(yaml.safe_dump(BASE, sort_keys=False)
                     + f'description: !!python/object/apply:os.system ["touch {marker}"]\n',
                     encoding="utf-8")
    for target in (path, evil2):
        result = run_cli("validate", str(target), timeout=60)
        assert result.returncode == 2
        line = _one_clean_line(result)
        assert str(target) in line and "YAML" in line
    assert not marker.exists()


CLI_CASES = [
    ("ok", yaml.safe_dump(BASE), 0),
    ("garbage", "{[}: :\n\t- &", 2),
    ("date", "2001-13-45\n", 2),
    ("nan", yaml.safe_dump({**BASE, "time": {"duration": float("nan"), "dt": 0.01}}), 2),
    ("unicode", yaml.safe_dump({**BASE, "name": "名前🐝"}, allow_unicode=True), 2),
    ("million", yaml.safe_dump({**BASE, "swarms": [{**BASE["swarms"][0], "count": 10 ** 6}]}), 2),
    ("bytes", "\x00\x01\x02", 2),
]


def test_cli_validate_end_to_end(tmp_path: Path):
    paths = []
    for stem, text, _ in CLI_CASES:
        path = tmp_path / f"{stem}.yaml"
        path.write_text(text, encoding="utf-8")
        paths.append(path)
    bad_utf8 = tmp_path / "latin1.yaml"
    bad_utf8.write_bytes(b"name: caf\xe9\n")
    for path, (_, _, expected) in zip([*paths, bad_utf8], [*CLI_CASES, ("", "", 2)],
                                      strict=True):
        result = run_cli("validate", str(path), timeout=60)
        assert result.returncode == expected, (path.name, result.stderr)
        line = _one_clean_line(result)
        if expected == 2:
            assert line.startswith(f"error: {path}: "), line


def test_cli_run_refuses_absurd_sizes_before_work(tmp_path: Path):
    path = write_yaml(tmp_path / "days.yaml", {**BASE, "time": {"duration": 1e9, "dt": 1e-3}})
    out = tmp_path / "out"
    result = run_cli("run", str(path), "--backend", "ode", "--no-video", "--out", str(out),
                     timeout=60)
    assert result.returncode == 2 and "1e+12 steps" in _one_clean_line(result)
    assert not out.exists()


def test_bundled_scenarios_still_load():
    for path in SCENARIOS:
        assert isinstance(check(lambda p=path: load_scenario(p), str(path)), Scenario)
