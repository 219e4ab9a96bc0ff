"""A cold MuJoCo run compiles the kernels once (issue 19): the parent compiles before the ode
reference's process starts, which then loads them from the cache; one notice, on its own line.

Each test compiles from an empty NUMBA_CACHE_DIR in a subprocess (tens of seconds): slow.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import REPO, scenario_dict, write_yaml

from lbcs_mujoco.kernels.jit import COMPILE_NOTICE

# The run of `python -m lbcs_mujoco run`, with the ode reference in a second process however
# short the run (PARALLEL_REFERENCE_STEPS 0); SKIP_PARENT_COMPILE undoes the fix (control).
SCRIPT = """
import sys
from lbcs_mujoco import pipeline
pipeline.PARALLEL_REFERENCE_STEPS = 0
if sys.argv[1] == "SKIP_PARENT_COMPILE":
    pipeline.prepare_engine = lambda scenario: None
from lbcs_mujoco.__main__ import entry
sys.argv = ["lbcs-mujoco", "run", *sys.argv[2:], "--no-video", "--no-plots", "--quiet"]
sys.exit(entry())
"""


def _run(tmp_path: Path, cache: Path, mode: str, out: str) -> subprocess.CompletedProcess:
    scenario = write_yaml(tmp_path / "short.yaml", scenario_dict(time={"duration": 1,
                                                                         "dt": 0.01}))
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache)}
    done = subprocess.run([sys.executable, "-c", SCRIPT, mode, str(scenario), "--out",
                           str(tmp_path / out)], cwd=REPO, env=env, capture_output=True,
                          text=True, timeout=900)
    assert done.returncode in (0, 1), done.stderr
    report = json.loads((tmp_path / out / "report.json").read_text())
    assert report["tracking"] is not None  # the reference ran (in its own process)
    return done


def _notice_lines(stderr: str) -> list[str]:
    return [line for line in stderr.splitlines() if COMPILE_NOTICE in line]


@pytest.mark.slow
@pytest.mark.skipif((os.cpu_count() or 1) < 2, reason="the reference runs in-process on 1 core")
def test_cold_run_compiles_once_on_its_own_line(tmp_path: Path) -> None:
    cold = _run(tmp_path, tmp_path / "cache", "FIXED", "cold")
    assert cold.stderr.count(COMPILE_NOTICE) == 1, cold.stderr  # not two glued on one line
    lines = _notice_lines(cold.stderr)
    assert len(lines) == 1 and lines[0].startswith(COMPILE_NOTICE), cold.stderr
    assert lines[0][len(COMPILE_NOTICE):].strip().endswith(" s")  # the time, on its line
    warm = _run(tmp_path, tmp_path / "cache", "FIXED", "warm")
    assert COMPILE_NOTICE not in warm.stderr  # the count is no constant: cached, no notice


@pytest.mark.slow
@pytest.mark.skipif((os.cpu_count() or 1) < 2, reason="the reference runs in-process on 1 core")
def test_without_the_parent_compile_both_processes_compile(tmp_path: Path) -> None:
    """Negative control: the same cold run without the parent's compile announces it twice
    (parent and reference process compile the same kernels at the same time)."""
    cold = _run(tmp_path, tmp_path / "cache", "SKIP_PARENT_COMPILE", "cold")
    assert cold.stderr.count(COMPILE_NOTICE) == 2, cold.stderr


# ---------------------------------------------------------------------------------------------
# A run compiles only the kernel groups its scenario calls


def test_kernel_groups_follow_the_scenario() -> None:
    from conftest import make_scenario

    from lbcs_mujoco.kernels import kernel_groups

    assert kernel_groups(make_scenario()) == ("core", "dopri5")
    assert kernel_groups(make_scenario(integration={"method": "rk4"})) == ("core", "rk4")
    assert "ackermann" in kernel_groups(make_scenario(mapping="ackermann"))
    assert "cbf" in kernel_groups(make_scenario(controller={"kind": "cbf"}))
    assert "cbf" not in kernel_groups(make_scenario(controller={"kind": "apf"}))


# In a fresh process: build and step a Simulation, then say which steppers' kernels exist.
GROUPS_SCRIPT = """
import json, sys
from lbcs_mujoco.scenario import load_scenario
from lbcs_mujoco.simulation import Simulation
from lbcs_mujoco.kernels import adaptive, cbf, stepping
sim = Simulation(load_scenario(sys.argv[1]), sys.argv[2])
sim.step(n=3)
print(json.dumps({name: bool(kernel.overloads) for name, kernel in (
    ("rk4", stepping.ideal_step), ("dopri5", adaptive.ideal_period), ("cbf", cbf.cbf_rows))}))
"""


def _loaded(tmp_path: Path, backend: str, **changes: object) -> dict:
    scenario = write_yaml(tmp_path / "case.yaml", scenario_dict(
        time={"duration": 1, "dt": 0.01}, **changes))
    done = subprocess.run([sys.executable, "-c", GROUPS_SCRIPT, str(scenario), backend],
                          cwd=REPO, capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_a_dopri5_run_loads_no_rk4_kernel(tmp_path: Path) -> None:
    assert _loaded(tmp_path, "ode") == {"rk4": False, "dopri5": True, "cbf": False}
    # controls: the kernels a scenario does call are there
    assert _loaded(tmp_path, "mujoco", integration={"method": "rk4"},
                   controller={"kind": "cbf"}) == {"rk4": True, "dopri5": False, "cbf": True}
