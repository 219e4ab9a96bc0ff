"""Shared helpers: small scenarios built from dicts, the repo paths, running the CLI."""

from __future__ import annotations

import copy
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from lbcs_mujoco.physics.gl import configure_gl
from lbcs_mujoco.scenario.spec import Scenario, scenario_from_dict
from lbcs_mujoco.threads import usable_cores

configure_gl()  # before a test module imports mujoco itself (MuJoCo reads MUJOCO_GL once)

MAX_WORKERS = 4  # each worker compiles or loads the kernels and many tests start processes


def pytest_xdist_auto_num_workers(config: pytest.Config) -> int:
    """`-n auto` (pyproject's addopts): one worker per core, at most MAX_WORKERS."""
    return max(1, min(MAX_WORKERS, usable_cores()))


def pytest_configure(config: pytest.Config) -> None:
    """Under pytest-xdist the controller compiles (or loads) every kernel group once, in a
    process of its own, before the workers start: on a cold cache each worker, and each run
    it starts, would otherwise compile the same kernels at once. `-n 0` leaves it to the
    first test that needs them."""
    if hasattr(config, "workerinput") or not getattr(config.option, "numprocesses", None):
        return
    subprocess.run([sys.executable, "-c",
                    "from lbcs_mujoco.kernels import compile_kernels; compile_kernels()"],
                   check=True)


REPO = Path(__file__).resolve().parents[1]
SCENARIOS = sorted((REPO / "scenarios").glob("*.yaml"))
LONG_SCENARIOS = {"paper", "large_swarm"}  # minutes each: their full runs are marked slow


def scenario_params() -> list:
    """Every bundled scenario as a pytest param, the long ones marked slow."""
    return [pytest.param(path, id=path.stem,
                         marks=[pytest.mark.slow] if path.stem in LONG_SCENARIOS else [])
            for path in SCENARIOS]

CAR = {"name": "A", "start": [8, 10, 0.0], "target": [32, 10, 0.0]}

BASE = {
    "name": "base",
    "workspace": {"width": 40, "height": 20},
    "time": {"duration": 5, "dt": 0.01},
    "cars": [CAR],
    "swarms": [{"name": "bees", "radius": 0.3, "count": 6, "center": [20, 11], "spread": 1.0,
                "seed": 1}],
}


def scenario_dict(**changes: object) -> dict:
    """A deep copy of BASE with top-level keys replaced."""
    raw = copy.deepcopy(BASE)
    raw.update(copy.deepcopy(changes))
    return raw


def make_scenario(**changes: object) -> Scenario:
    return scenario_from_dict(scenario_dict(**changes), "test.yaml")


def write_yaml(path: Path, raw: dict) -> Path:
    path.write_text(yaml.safe_dump(raw, sort_keys=False), encoding="utf-8")
    return path


def run_cli(*args: str, cwd: Path | None = None, timeout: float = 600,
            env: dict | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "lbcs_mujoco", *args], cwd=cwd or REPO,
                          capture_output=True, text=True, timeout=timeout, env=env)


@pytest.fixture
def tmp_yaml(tmp_path: Path):
    def write(raw: dict, name: str = "case.yaml") -> Path:
        return write_yaml(tmp_path / name, raw)
    return write


# Three cars, two swarms of different radii, per-agent gains: every term of docs/math.md.
MULTI = dict(
    workspace={"width": 30, "height": 30},
    cars=[
        {"name": "A", "start": [6, 6, 0.3], "target": [24, 24, 0.5],
         "gains": {"tau": [0.05, 0.07, 0.09, 0.11], "varphi": 0.3, "xi": [0.02, 0.03],
                   "delta": [10, 12]}},
        {"name": "B", "start": [24, 6, 2.0], "target": [6, 24, 1.0],
         "gains": {"tau": 0.2, "varphi": 0.5, "xi": 0.05, "delta": 5}},
        {"name": "C", "start": [15, 26, -1.0], "target": [15, 4, -1.5],
         "gains": {"tau": 0.1, "varphi": 0.2, "xi": 0.01, "delta": 8}},
    ],
    swarms=[
        {"name": "bees", "radius": 0.3, "count": 7, "center": [12, 15], "spread": 1.5,
         "seed": 4, "gains": {"gamma": 0.05, "eta": [0.1, 0.2, 0.3, 0.4], "beta": 0.2,
                              "sigma": 5, "alpha": [1.0, 2.0]}},
        {"name": "wasps", "radius": 0.5, "count": 5, "center": [18, 15], "spread": 1.5,
         "seed": 5, "gains": {"gamma": 0.02, "eta": 0.3, "beta": 0.4, "sigma": 8,
                              "alpha": 0.5}},
    ],
)
