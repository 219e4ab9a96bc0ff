"""Shared helpers: small scenarios built from dicts, the repo paths, running the CLI."""

from __future__ import annotations

import copy
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from lbcs_mujoco.scenario import Scenario, scenario_from_dict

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
