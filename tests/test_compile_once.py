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
import yaml
from conftest import REPO, scenario_dict, write_yaml

from lbcs_mujoco.kernels.jit import COMPILE_NOTICE
from lbcs_mujoco.threads import usable_cores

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
@pytest.mark.skipif(usable_cores() < 2, reason="the reference runs in-process on 1 core")
def test_cold_run_compiles_once_on_its_own_line(tmp_path: Path) -> None:
    cold = _run(tmp_path, tmp_path / "cache", "FIXED", "cold")
    assert cold.stderr.count(COMPILE_NOTICE) == 1, cold.stderr  # not two glued on one line
    lines = _notice_lines(cold.stderr)
    assert len(lines) == 1 and lines[0].startswith(COMPILE_NOTICE), cold.stderr
    assert lines[0][len(COMPILE_NOTICE):].strip().endswith(" s")  # the time, on its line
    warm = _run(tmp_path, tmp_path / "cache", "FIXED", "warm")
    assert COMPILE_NOTICE not in warm.stderr  # the count is no constant: cached, no notice


@pytest.mark.slow
@pytest.mark.skipif(usable_cores() < 2, reason="the reference runs in-process on 1 core")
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
    assert "orca" in kernel_groups(make_scenario(controller={"kind": "orca"}))
    assert "orca" not in kernel_groups(make_scenario(controller={"kind": "cbf"}))


# In a fresh process: build and step a Simulation, then say which steppers' kernels exist.
GROUPS_SCRIPT = """
import json, sys
from lbcs_mujoco.scenario.spec import load_scenario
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


# ---------------------------------------------------------------------------------------------
# On a cold cache with two cores a helper process compiles the ideal stepper meanwhile


# In a fresh process: ensure_compiled of two tiny kernels with a stand-in helper holding the
# second; prints what was asked of the helper, and the kernels' results.
RECORDER_SCRIPT = """
import sys
sys.path.insert(0, sys.argv[1])
from numba import types
from lbcs_mujoco.kernels.jit import ensure_compiled
import tiny
entries = [(tiny.twice, (types.float64,)), (tiny.thrice, (types.float64,))]
class Recorder:
    entries, calls = entries[1:], []
    def start(self):
        self.calls.append("start")
        return True
    def wait(self):
        self.calls.append("wait")
        return True
    def stop(self):
        self.calls.append("stop")
helper = Recorder()
ensure_compiled(entries, helper)
print(",".join(helper.calls) or "-", tiny.twice(2.0), tiny.thrice(2.0))
"""


def test_a_cold_cache_starts_the_helper_and_a_warm_one_does_not(tmp_path: Path) -> None:
    (tmp_path / "tiny.py").write_text(
        "from numba import njit\n\n\n@njit(cache=True)\ndef twice(x):\n    return 2 * x\n"
        "\n\n@njit(cache=True)\ndef thrice(x):\n    return 3 * x\n", encoding="utf-8")
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}

    def run() -> str:
        done = subprocess.run([sys.executable, "-c", RECORDER_SCRIPT, str(tmp_path)], cwd=REPO,
                              env=env, capture_output=True, text=True, timeout=300)
        assert done.returncode == 0, done.stderr
        return done.stdout.split()

    assert run() == ["start,wait", "4.0", "6.0"]  # cold: started, waited for, then loaded
    assert run() == ["-", "4.0", "6.0"]  # warm: no helper


def test_the_helper_needs_a_second_core_and_a_group(monkeypatch) -> None:
    from lbcs_mujoco.kernels import background, engine

    assert engine.helper_entries(["dopri5"]) == [engine.KERNEL_GROUPS["core"][0],
                                                 engine.KERNEL_GROUPS["dopri5"][0]]
    monkeypatch.setattr(background, "usable_cores", lambda: 1)
    assert background.CompileHelper(["dopri5"], []).start() is False
    monkeypatch.setattr(background, "usable_cores", lambda: 2)
    assert background.CompileHelper([], []).start() is False


# A cold compile of the paper run's groups in a fresh process, the helper as it is (HELPER),
# never started (SERIAL) or failing at once (BROKEN: its command exits 1); then a short ode
# run whose final state is saved, and the cache misses of the compile.
HELPER_SCRIPT = """
import json, subprocess, sys
import numpy as np
from lbcs_mujoco.kernels import background, engine
if sys.argv[1] == "SERIAL":
    background.CompileHelper.start = lambda self: False
if sys.argv[1] == "BROKEN":
    def broken(self):
        self._process = subprocess.Popen([sys.executable, "-c", "raise SystemExit(1)"])
        return True
    background.CompileHelper.start = broken
engine.compile_kernels("core", "dopri5")
misses = sum(sum(d.stats.cache_misses.values()) for d, _ in engine.ENTRY_POINTS)
from lbcs_mujoco.scenario.spec import load_scenario
from lbcs_mujoco.simulation import Simulation
sim = Simulation(load_scenario(sys.argv[2]), "ode")
while not sim.done:
    sim.step()
np.save(sys.argv[3], np.concatenate([sim.car_state.ravel(), sim.boid_pos.ravel()]))
print(json.dumps({"misses": misses}))
"""


def _compile_and_run(tmp_path: Path, cache: Path, mode: str, name: str) -> tuple[dict, str]:
    import numpy as np

    scenario = write_yaml(tmp_path / "dense.yaml", {
        **yaml.safe_load((REPO / "scenarios" / "challenge" / "dense_swarm.yaml")
                         .read_text(encoding="utf-8")),
        "time": {"duration": 3, "dt": 0.01}})
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache)}
    done = subprocess.run([sys.executable, "-c", HELPER_SCRIPT, mode, str(scenario),
                           str(tmp_path / f"{name}.npy")], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr
    return ({**json.loads(done.stdout.strip().splitlines()[-1]),
             "state": np.load(tmp_path / f"{name}.npy")}, done.stderr)


@pytest.mark.slow
@pytest.mark.skipif(usable_cores() < 2, reason="the helper needs a second core")
def test_the_helper_caches_what_a_serial_compile_builds(tmp_path: Path) -> None:
    import numpy as np

    helped, stderr = _compile_and_run(tmp_path, tmp_path / "helped", "HELPER", "helped")
    assert stderr.count(COMPILE_NOTICE) == 1, stderr  # one line, the helper is silent
    serial, _ = _compile_and_run(tmp_path, tmp_path / "serial", "SERIAL", "serial")
    # the helper compiled the ideal stepper: one miss fewer here than compiling it all
    assert helped["misses"] == serial["misses"] - 1
    assert np.array_equal(helped["state"], serial["state"])  # bit for bit
    warm, stderr = _compile_and_run(tmp_path, tmp_path / "helped", "HELPER", "warm")
    assert warm["misses"] == 0 and COMPILE_NOTICE not in stderr  # its cache is complete
    # negative control: a helper that fails at once leaves its kernel to this process
    broken, _ = _compile_and_run(tmp_path, tmp_path / "broken", "BROKEN", "broken")
    assert broken["misses"] == serial["misses"]
    assert np.array_equal(broken["state"], serial["state"])


def test_a_study_compiles_the_union_of_its_runs_groups_once(monkeypatch) -> None:
    import lbcs_mujoco.kernels as kernels
    from lbcs_mujoco.study.batch import _prepare_kernels
    from lbcs_mujoco.study.engines import LocalEngine, RayEngine

    asked: list[tuple] = []
    monkeypatch.setattr(kernels, "compile_kernels", lambda *groups: asked.append(groups))
    lbcs, cbf = scenario_dict(), scenario_dict(controller={"kind": "cbf"})
    bad = scenario_dict(controller={"kind": "cbf"}, integration={"method": "rk4"},
                        time={"duration": -1})
    tasks = [{"raw": lbcs, "seed": 0}, {"raw": lbcs, "seed": 1}, {"raw": cbf, "seed": 0},
             {"raw": bad, "seed": 0}]
    _prepare_kernels(tasks, LocalEngine(workers=2))
    assert asked == [("core", "dopri5", "cbf")]  # the invalid run adds nothing (no rk4)
    _prepare_kernels(tasks, RayEngine())
    _prepare_kernels(tasks, LocalEngine(workers=1))  # one worker compiles them itself
    numpy_only = scenario_dict(controller={"engine": "numpy"})
    _prepare_kernels([{"raw": numpy_only, "seed": 0}], LocalEngine(workers=2))
    assert asked == [("core", "dopri5", "cbf")]  # nothing for Ray, one worker or numpy runs


def test_no_helper_when_only_other_kernels_are_missing(tmp_path: Path) -> None:
    """The helper's own kernel cached, another not: this process compiles that one alone."""
    (tmp_path / "tiny.py").write_text(
        "from numba import njit\n\n\n@njit(cache=True)\ndef twice(x):\n    return 2 * x\n"
        "\n\n@njit(cache=True)\ndef thrice(x):\n    return 3 * x\n", encoding="utf-8")
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}
    warm_thrice = ("import sys; sys.path.insert(0, sys.argv[1]); import tiny; "
                   "print(tiny.thrice(1.0))")
    subprocess.run([sys.executable, "-c", warm_thrice, str(tmp_path)], env=env, check=True,
                   timeout=300, capture_output=True)
    done = subprocess.run([sys.executable, "-c", RECORDER_SCRIPT, str(tmp_path)], cwd=REPO,
                          env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["-", "4.0", "6.0"]  # twice compiled here, no helper


class _FakeProcess:
    """A helper process that runs until `finish`."""

    def __init__(self, command: list[str], **_: object) -> None:
        self.command, self.returncode = command, None

    def poll(self) -> int | None:
        return self.returncode

    def finish(self) -> None:
        self.returncode = 0


def test_one_helper_per_groups_runs_at_a_time_in_a_process(monkeypatch) -> None:
    """Each MuJoCo run asks for the deferred batch's kernels: while a helper of the same groups
    still runs, a second request shares it; once it has ended, or for other groups, a new one
    starts (the control: without the sharing each request started its own)."""
    from lbcs_mujoco.kernels import background

    started: list[_FakeProcess] = []

    def popen(command: list[str], **options: object) -> _FakeProcess:
        started.append(_FakeProcess(command, **options))
        return started[-1]

    monkeypatch.setattr(background, "usable_cores", lambda: 2)
    monkeypatch.setattr(background, "_STARTED", {})
    monkeypatch.setattr(background.subprocess, "Popen", popen)
    first, second = (background.CompileHelper(["periods"], []) for _ in range(2))
    assert first.start() and second.start()
    assert len(started) == 1 and second.running()
    assert background.CompileHelper(["cbf_periods"], []).start()
    assert len(started) == 2
    started[0].finish()
    assert not second.running()
    assert background.CompileHelper(["periods"], []).start()
    assert len(started) == 3


# Waits for the helpers' lock on argv[1], saying when it waits and when it has it.
LOCK_SCRIPT = """
import sys
from pathlib import Path
from lbcs_mujoco.kernels.compile_helper import one_at_a_time
print("waiting", flush=True)
with one_at_a_time(Path(sys.argv[1])):
    print("got it", flush=True)
"""


@pytest.mark.skipif(sys.platform == "win32", reason="fcntl locks are POSIX")
def test_helpers_in_other_processes_wait_for_each_other(tmp_path: Path) -> None:
    """A helper holding the lock keeps another process's helper of the same groups waiting
    until it lets go; with the lock free the same script goes straight through (the
    control)."""
    import fcntl
    import time

    lock = tmp_path / "cache" / "compiling-periods.lock"
    lock.parent.mkdir()

    def waiter() -> subprocess.Popen:
        process = subprocess.Popen([sys.executable, "-c", LOCK_SCRIPT, str(lock)], cwd=REPO,
                                   stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        assert process.stdout.readline().strip() == "waiting"
        return process

    def rest(process: subprocess.Popen) -> str:
        """What the process printed after "waiting" (read from the same buffered stream)."""
        assert process.wait(timeout=60) == 0, process.stderr.read()
        return process.stdout.read().strip()

    with lock.open("a") as held:
        fcntl.flock(held, fcntl.LOCK_EX)
        blocked = waiter()
        time.sleep(1.0)
        assert blocked.poll() is None  # still waiting for the lock
    assert rest(blocked) == "got it"
    assert rest(waiter()) == "got it"
