"""controller.engine (issue 11): the compiled kernels drive whole runs like the numpy
reference (1e-9 on ode, 1e-6 on MuJoCo), bit for bit alike across processes; a bad engine
exits 2 naming the key."""

from __future__ import annotations

import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from conftest import REPO, run_cli, scenario_dict

from lbcs_mujoco.pipeline import simulate

sys.path.insert(0, str(Path(__file__).resolve().parent / "fixtures"))
from make_fixtures import SCENARIOS, fixture_scenario

TOLERANCE = {"ode": 1e-9, "mujoco": 1e-6}


def _with_engine(scenario, engine: str):
    return replace(scenario, controller=replace(scenario.controller, engine=engine))


@pytest.mark.parametrize("backend", ["ode", "mujoco"])
@pytest.mark.parametrize("name", SCENARIOS)
def test_compiled_whole_runs_agree_with_numpy(name: str, backend: str) -> None:
    base = fixture_scenario(name)
    numpy_run = simulate(_with_engine(base, "numpy"), backend, with_reference=False)
    compiled = simulate(_with_engine(base, "compiled"), backend, with_reference=False)
    assert compiled.integration["engine"] == "compiled"
    for key in ("cars", "boids"):
        a, b = getattr(numpy_run.trajectory, key), getattr(compiled.trajectory, key)
        assert a.shape == b.shape
        assert np.abs(a - b).max() <= TOLERANCE[backend], key
    np.testing.assert_allclose(compiled.trajectory.L, numpy_run.trajectory.L, rtol=1e-9)


def test_the_comparison_can_fail() -> None:
    """Negative control: the same check between two different scenarios fails."""
    base = fixture_scenario("crossing")
    other = replace(base, cars=replace(base.cars, delta=base.cars.delta * 1.01))
    a = simulate(_with_engine(base, "numpy"), "ode").trajectory.cars
    b = simulate(_with_engine(other, "compiled"), "ode").trajectory.cars
    assert np.abs(a - b).max() > TOLERANCE["ode"]


SCRIPT = """
import sys
from dataclasses import replace
sys.path.insert(0, {fixtures!r})
from make_fixtures import fixture_scenario
from lbcs_mujoco.pipeline import simulate
base = fixture_scenario("paper")
scenario = replace(base, controller=replace(base.controller, engine="compiled"))
tr = simulate(scenario, "mujoco", with_reference=False).trajectory
sys.stdout.buffer.write(tr.cars.tobytes() + tr.boids.tobytes())
"""


def test_compiled_engine_is_bit_identical_across_processes() -> None:
    code = SCRIPT.format(fixtures=str(REPO / "tests" / "fixtures"))
    outputs = [subprocess.run([sys.executable, "-c", code], capture_output=True, check=True,
                              timeout=300).stdout for _ in range(2)]
    assert len(outputs[0]) > 0 and outputs[0] == outputs[1]


def test_steering_limit_runs_on_the_compiled_engine() -> None:
    """steering_limit: clip is in the kernels (issue 22): such a run stays compiled and says
    so, and its states agree with the numpy engine's (to 1e-6: the limit's branch is picked
    on round-off, tests/test_steering_kernels.py)."""
    runs = {}
    for engine in ("compiled", "numpy"):
        base = _with_engine(fixture_scenario("crossing"), engine)
        result = simulate(replace(base.with_steering_limit("clip"), duration=0.5), "ode")
        assert result.integration["engine"] == engine
        runs[engine] = result.trajectory.cars
    np.testing.assert_allclose(runs["compiled"], runs["numpy"], rtol=0, atol=1e-6)


def test_bad_engine_exits_2_naming_the_key(tmp_yaml) -> None:
    path = tmp_yaml(scenario_dict(controller={"engine": "cuda"}))
    proc = run_cli("validate", str(path))
    assert proc.returncode == 2
    assert "controller.engine: expected one of numpy, compiled" in proc.stderr
