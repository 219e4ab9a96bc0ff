"""Interrupted runs (issue 7, item 2): SIGINT/SIGTERM stop within a second and save what was
computed (`complete: false`, exit 130/143); SIGKILL never leaves a truncated file under a
final name (every output is written to a temporary name and renamed)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import BASE, REPO, write_yaml

from lbcs_mujoco.outputs import MANIFEST_NAME

SINGLE_CAR = REPO / "scenarios" / "single_car.yaml"


def slow_single_car(folder: Path) -> Path:
    """single_car (12000 steps) on the numpy engine: > 5 s on either backend, so a signal
    2-3 s in lands in the loop (the compiled engine finishes an ode run in about a second)."""
    raw = yaml.safe_load(SINGLE_CAR.read_text(encoding="utf-8"))
    raw.setdefault("controller", {})["engine"] = "numpy"
    return write_yaml(folder / "single_car_numpy.yaml", raw)
STOP_WITHIN_S = 5.0  # the design says ~1 s; slack for a busy 2-core CI machine


def start_run(scenario: Path, out: Path, backend: str = "ode",
              extra: tuple[str, ...] = ("--no-plots",)) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "lbcs_mujoco", "run", str(scenario), "--backend", backend,
         "--no-video", "--quiet", *extra, "--out", str(out)],
        cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def wait_until_running(proc: subprocess.Popen, out: Path, timeout: float = 60) -> None:
    """The output folder appears just before the signal handlers go in and the loop starts."""
    deadline = time.monotonic() + timeout
    while not out.exists():
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "the run never started"
        time.sleep(0.05)


def interrupt(proc: subprocess.Popen, sig: int, after: float) -> tuple[float, str, str]:
    """Send `sig` `after` seconds into the run; (seconds from signal to exit, stdout, stderr)."""
    time.sleep(after)
    assert proc.poll() is None, "finished before the signal: use a longer scenario"
    sent = time.monotonic()
    proc.send_signal(sig)
    try:
        stdout, stderr = proc.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        proc.kill()
        raise
    took = time.monotonic() - sent
    print(f"signal {sig} -> exit {proc.returncode} in {took:.2f} s")
    return took, stdout, stderr


def check_partial_outputs(out: Path, signal_name: str, exact_end: bool = True) -> dict:
    report = json.loads((out / "report.json").read_text(encoding="utf-8"))
    assert report["complete"] is False and report["passed"] is False
    stop = report["stop"]
    assert signal_name in stop["reason"]
    assert 0 < stop["time"] < 120
    with np.load(out / "trajectory.npz") as data:
        t, cars, sigma = data["t"], data["cars"], data["sigma"]
        assert len(t) == len(cars) == len(sigma) == len(data["L"]) >= 2
    assert np.all(np.diff(t) > 0)
    assert np.all(np.isfinite(cars)) and np.all(np.isfinite(sigma))
    assert report["timing"]["steps"] == round(stop["time"] / 0.01)
    period = float(report_period(out))
    assert stop["time"] - period - 1e-9 <= t[-1] <= stop["time"] + 1e-9
    if exact_end:
        assert t[-1] == pytest.approx(stop["time"], abs=1e-9)  # the last sample is the stop
    return report


def report_period(out: Path) -> float:
    with np.load(out / "trajectory.npz") as data:
        return float(data["record_period"])


@pytest.mark.parametrize(("sig", "name", "status"), [(signal.SIGINT, "SIGINT", 130),
                                                      (signal.SIGTERM, "SIGTERM", 143)])
def test_signal_stops_the_ode_run_and_saves_it(tmp_path: Path, sig, name, status):
    out = tmp_path / "out"
    proc = start_run(slow_single_car(tmp_path), out)
    wait_until_running(proc, out)
    took, _, stderr = interrupt(proc, sig, after=2.0)
    assert proc.returncode == status, stderr
    assert "Traceback" not in stderr
    assert took < STOP_WITHIN_S, f"took {took:.2f} s to stop"
    check_partial_outputs(out, name)


def test_sigint_stops_the_mujoco_run_and_saves_it(tmp_path: Path):
    out = tmp_path / "out"
    proc = start_run(slow_single_car(tmp_path), out, backend="mujoco")
    wait_until_running(proc, out)
    took, _, stderr = interrupt(proc, signal.SIGINT, after=3.0)
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr
    assert took < STOP_WITHIN_S, f"took {took:.2f} s to stop"
    report = check_partial_outputs(out, "SIGINT", exact_end=False)
    assert report["backend"] == "mujoco"
    with np.load(out / "trajectory.npz") as data:  # MuJoCo-only series end at the stop too
        assert len(data["qpos"]) == len(data["t"])
        last = float(data["t"][-1])
    assert abs(last - report["stop"]["time"]) < 1e-9  # the state at the stop is saved


def _check_every_file_loads(out: Path) -> list[str]:
    """Every file under a final name is whole; temp files (`.*.tmp`, `.name.XXXX.png`) may be
    left by a kill and are never final names."""
    finals = []
    for path in sorted(out.iterdir()):
        if path.name.startswith(".") and path.name != MANIFEST_NAME:
            continue  # a temporary left by the kill
        finals.append(path.name)
        if path.suffix == ".json":
            json.loads(path.read_text(encoding="utf-8"))
        elif path.suffix == ".npz":
            with np.load(path) as data:
                for key in data.files:
                    data[key]
        elif path.suffix == ".png":
            from PIL import Image

            with Image.open(path) as image:
                image.load()
    manifest = out / MANIFEST_NAME
    if manifest.exists():
        listed = json.loads(manifest.read_text(encoding="utf-8"))
        assert isinstance(listed, list)
    return finals


def test_sigkill_never_leaves_a_truncated_file(tmp_path: Path):
    """Kill runs at several moments, including while they write outputs and plots."""
    scenario = write_yaml(tmp_path / "short.yaml",
                          {**BASE, "time": {"duration": 3, "dt": 0.01}})
    seen: set[str] = set()
    for k, delay in enumerate((0.0, 0.3, 0.8, 1.5, 3.0)):
        out = tmp_path / f"out{k}"
        proc = start_run(scenario, out, extra=())  # with plots: more files to catch
        wait_until_running(proc, out)
        time.sleep(delay)
        proc.send_signal(signal.SIGKILL)
        proc.communicate(timeout=60)
        seen.update(_check_every_file_loads(out))
    # One kill timed by the outputs themselves, not the clock (a loaded machine can take
    # longer than every delay above to reach its first write): right after the first file
    # under a final name appears.
    out = tmp_path / "while_writing"
    proc = start_run(scenario, out, extra=())
    wait_until_running(proc, out)
    while proc.poll() is None and not any(not p.name.startswith(".") for p in out.iterdir()):
        time.sleep(0.01)
    proc.send_signal(signal.SIGKILL)
    proc.communicate(timeout=60)
    seen.update(_check_every_file_loads(out))
    # A run into a folder that already holds a whole earlier run, killed: the earlier
    # files are still whole.
    out = tmp_path / "rerun"
    first = start_run(scenario, out, extra=())
    first.communicate(timeout=120)
    assert first.returncode in (0, 1)
    for delay in (0.5, 1.5):
        proc = start_run(scenario, out, extra=())
        wait_until_running(proc, out)
        time.sleep(delay)
        proc.send_signal(signal.SIGKILL)
        proc.communicate(timeout=60)
        assert "report.json" in _check_every_file_loads(out)
    assert seen  # at least one kill landed after some outputs existed


def test_temp_files_are_not_mistaken_for_outputs(tmp_path: Path):
    """A temp file a killed run left behind does not make the folder foreign, and a new run
    into that folder does not delete it (it is not under a name the tool claims)."""
    scenario = write_yaml(tmp_path / "short.yaml", {**BASE, "time": {"duration": 1, "dt": 0.01}})
    out = tmp_path / "out"
    out.mkdir()
    leftover = out / ".report.json.abc123.tmp"
    leftover.write_text("{trunc", encoding="utf-8")
    proc = start_run(scenario, out)
    _, stderr = proc.communicate(timeout=120)
    assert proc.returncode in (0, 1), stderr
    json.loads((out / "report.json").read_text(encoding="utf-8"))
    assert leftover.read_text(encoding="utf-8") == "{trunc"
    assert os.path.exists(out / "trajectory.npz")


# ---------------------------------------------------------------------------------------------
# Diverging physics (issue 7, item 3): a control period far too long for the car


def _strict_json(path: Path) -> dict:
    def no_constant(name: str):
        raise AssertionError(f"{path.name} holds {name}")

    return json.loads(path.read_text(encoding="utf-8"), parse_constant=no_constant)


def test_mujoco_past_a_barrier_stops_names_the_term_and_exits_1(tmp_path: Path):
    """dt = 0.5 holds each sigma for 0.5 s, so MuJoCo carries the car over v_max (t = 14 on
    the reference machine): the run must stop there, name the bound, keep every sigma sent to
    the actuators finite and write a NaN-free report."""
    scenario = write_yaml(tmp_path / "coarse.yaml",
                          {**BASE, "time": {"duration": 30, "dt": 0.5}, "mapping": "plain"})
    out = tmp_path / "out"
    proc = start_run(scenario, out, backend="mujoco")
    _, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 1, stderr
    assert "Traceback" not in stderr
    report = _strict_json(out / "report.json")
    assert report["complete"] is False and report["passed"] is False
    stop = report["stop"]
    assert "speed bound" in stop["reason"] or "wall" in stop["reason"], stop
    assert "car A" in stop["reason"]
    assert 0 < stop["time"] < 30
    assert any("stopped at" in failure for failure in report["failures"])
    with np.load(out / "trajectory.npz") as data:
        assert np.all(np.isfinite(data["sigma"]))  # nothing non-finite reached an actuator
        assert np.all(np.isfinite(data["cars"]))
        assert data["t"][-1] == pytest.approx(stop["time"])
        speed_ratio = np.abs(data["cars"][-1, 0, 3]) / 1.0
    assert speed_ratio > 1  # the last sample is the state that broke the bound


WINDOW_PROBE = """
import json, sys
from lbcs_mujoco import cli
seen = {}
prepare, enter = cli.OutputDir.prepare.__func__, cli.SignalFlag.__enter__
def probed_prepare(cls, *args, **kwargs):
    seen["prepare"] = set(sys.modules)
    return prepare(cls, *args, **kwargs)
def probed_enter(self):
    seen["enter"] = set(sys.modules)
    return enter(self)
cli.OutputDir.prepare = classmethod(probed_prepare)
cli.SignalFlag.__enter__ = probed_enter
if sys.argv[1] == "import-in-window":  # the negative control: a module loaded in the window
    earlier = cli.OutputDir.earlier_source
    def importing(self):
        import colorsys  # noqa: F401
        return earlier(self)
    cli.OutputDir.earlier_source = importing
cli.main(["run", sys.argv[2], "--backend", "ode", "--no-video", "--no-plots", "--quiet",
          "--out", sys.argv[3]])
print(json.dumps(sorted(name for name in seen["enter"] - seen["prepare"] if "." not in name)))
"""


@pytest.mark.parametrize("variant", ["as-is", "import-in-window"])
def test_no_module_loads_between_the_folder_and_the_signal_handlers(tmp_path: Path, variant):
    """From the moment the output folder exists (what a user's Ctrl-C, and the tests above,
    wait for) to the signal handlers going in, `run` loads no module: a signal in a slow import
    there would end in a traceback, not in the saved partial run. Negative control: a module
    imported in that window is seen."""
    short = yaml.safe_load(SINGLE_CAR.read_text(encoding="utf-8"))
    short["time"] = {**short.get("time", {}), "duration": 0.2}
    scenario = write_yaml(tmp_path / "short.yaml", short)
    done = subprocess.run([sys.executable, "-c", WINDOW_PROBE, variant, str(scenario),
                           str(tmp_path / "out")], cwd=REPO, capture_output=True, text=True)
    assert done.returncode in (0, 1), done.stderr[-2000:]
    loaded = json.loads(done.stdout.strip().splitlines()[-1])
    assert loaded == ([] if variant == "as-is" else ["colorsys"])


# A process under SignalFlag(end_within_s=1): a stop that hangs after its signal (a thread
# that never ends, joined), one that ends at once, and one whose 1.5 s of work after the
# signal is held (deadline_held); only the first is ended, with its stacks.
HANGING_STOP = """
import sys, threading, time
from lbcs_mujoco.signals import SignalFlag, deadline_held
with SignalFlag(end_within_s=1.0) as flag:
    print("ready", flush=True)
    while flag.reason() is None:
        time.sleep(0.01)
if sys.argv[1] == "hangs":
    never = threading.Thread(target=time.sleep, args=(3600,), name="never-ends")
    never.start()
    never.join()
if sys.argv[1] == "held":
    with deadline_held():
        time.sleep(1.5)
if sys.argv[1] == "floods":  # blocks once the unread stderr pipe is full, holding its lock
    sys.stderr.write("x" * 10_000_000)
sys.exit(7)
"""


@pytest.mark.parametrize("case", ["hangs", "ends", "held"])
def test_a_stop_that_hangs_is_ended_with_its_stacks(case: str) -> None:
    proc = subprocess.Popen([sys.executable, "-c", HANGING_STOP, case],
                            cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "ready"
    started = time.monotonic()
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=30)
    if case == "hangs":
        assert proc.returncode == 143, err
        assert "still running 1 s after SIGTERM" in err
        # every thread's stack: the main one (in join), never-ends, the watcher and its writer
        assert err.lower().count("thread 0x") == 4 and " in join\n" in err
        assert time.monotonic() - started < 1.0 + STOP_WITHIN_S
    else:
        assert proc.returncode == 7, err
        assert "still running" not in err


def test_a_stop_blocked_on_a_full_stderr_pipe_is_ended_too() -> None:
    """The main thread stuck writing to stderr that nobody reads: the end still comes (the
    stacks go to the full pipe as far as they can)."""
    proc = subprocess.Popen([sys.executable, "-c", HANGING_STOP, "floods"], cwd=REPO,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "ready"
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=30) == 143  # stderr unread until the process is gone
    proc.stderr.close()
    proc.stdout.close()
