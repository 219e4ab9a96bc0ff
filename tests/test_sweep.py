"""Monte-Carlo sweeps (issue 6): grid x seeds, identical rows whatever the engine, resume."""

from __future__ import annotations

import contextlib
import csv
import importlib.util
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import REPO, write_yaml

from lbcs_mujoco.cli import main as cli_main
from lbcs_mujoco.errors import ScenarioError
from lbcs_mujoco.scenario import seeding
from lbcs_mujoco.study import grid, stats
from lbcs_mujoco.study.engines import make_engine
from lbcs_mujoco.study.errors import StudyError
from lbcs_mujoco.study.store import RowStore
from lbcs_mujoco.threads import usable_cores

# One car 4 units from its target (tolerance 2): with damping delta = 3 it arrives at about
# t = 2.6 s, with delta = 10 it is too slow for a 3 s run, so the grid holds passes and fails.
TINY = {
    "name": "tiny",
    "workspace": {"width": 40, "height": 20},
    "time": {"duration": 3, "dt": 0.01},
    "cars": [{"name": "A", "start": [8, 10, 0.0], "target": [12, 10, 0.0],
              "target_tolerance": 2.0}],
    "swarms": [{"name": "bees", "radius": 0.3, "count": 4, "center": [10, 13], "spread": 1.0,
                "seed": 1}],
}
GRID = ["--vary", "cars[0].gains.delta=3,10"]


def _write(tmp_path: Path, raw: dict = TINY, name: str = "tiny.yaml") -> Path:
    return write_yaml(tmp_path / name, raw)


def _sweep(*args: str) -> int:
    """The sweep command, keeping no run's folder (tests/test_pages.py checks those)."""
    return cli_main(["sweep", *args, "--quiet", "--keep-runs", "none"])


def _rows(out: Path) -> list[dict[str, str]]:
    with open(out / "sweep.csv", encoding="utf-8", newline="") as handle:
        return list(csv.DictReader(handle))


def _comparable(out: Path) -> list[list[str]]:
    """Every column but the last (wall_s), in file order."""
    with open(out / "sweep.csv", encoding="utf-8", newline="") as handle:
        table = list(csv.reader(handle))
    assert table[0][-1] == "wall_s"
    return [row[:-1] for row in table]


# ---------------------------------------------------------------------------------------------
# Key paths, values, seeds


def test_key_path_edits_create_missing_mappings() -> None:
    raw = {"cars": [{"name": "A"}], "time": {"duration": 5}}
    grid.set_key_path(raw, grid.parse_key_path("cars[0].gains.delta"), 25, "f.yaml")
    grid.set_key_path(raw, grid.parse_key_path("time.duration"), 2, "f.yaml")
    assert raw == {"cars": [{"name": "A", "gains": {"delta": 25}}], "time": {"duration": 2}}
    with pytest.raises(ScenarioError) as err:
        grid.set_key_path(raw, grid.parse_key_path("cars[1].mass"), 2, "f.yaml")
    assert str(err.value) == "f.yaml: cars[1]: no such index (cars has 1 entry)"
    with pytest.raises(ScenarioError, match=r"^f\.yaml: time\.duration: expected a mapping"):
        grid.set_key_path(raw, grid.parse_key_path("time.duration.x"), 2, "f.yaml")
    for bad in ("cars[0", "cars..x", "[0].x", "cars[0]x", "", "a.b."):
        with pytest.raises(StudyError):
            grid.parse_key_path(bad)


def test_vary_values_are_yaml() -> None:
    vary = grid.parse_vary("cars[0].start=[8,10,0],[9,10,0.5]")
    assert (vary.key, vary.tokens) == ("cars[0].start", ("cars", 0, "start"))
    assert vary.values == ([8, 10, 0], [9, 10, 0.5])
    assert grid.parse_vary("controller.mode=exact, paper").values == ("exact", "paper")
    assert grid.parse_vary("time.duration=20").values == (20,)
    assert grid.value_text(grid.parse_vary("x=2001-01-01").values[0]) == '"2001-01-01"'
    for bad in ("time.duration", "time.duration=", "x=1,1", "x=[1,", "x=2001-13-45",
                "x=!!python/object:os.system echo"):
        with pytest.raises(StudyError):
            grid.parse_vary(bad)


def test_grid_points_are_the_full_product() -> None:
    varies = [grid.parse_vary("time.duration=2,3"), grid.parse_vary("cars[0].gains.delta=5")]
    points = list(grid.grid_points({"cars": [{}]}, varies, "f.yaml", "tiny"))
    assert [values for values, _ in points] == [
        {"time.duration": "2", "cars[0].gains.delta": "5"},
        {"time.duration": "3", "cars[0].gains.delta": "5"}]
    assert points[1][1] == {"cars": [{"gains": {"delta": 5}}], "time": {"duration": 3},
                            "name": "tiny"}
    with pytest.raises(StudyError, match="given twice"):
        list(grid.grid_points({}, [varies[0], varies[0]], "f.yaml", "tiny"))


def test_seed_regenerates_swarms_deterministically() -> None:
    raw = {"cars": [{"start": [8.0, 10.0, 0.0]}, {"start": [20.0, 5.0, 1.0]}],
           "swarms": [{"seed": 7, "count": 3}, {"positions": [[1, 2]]}, {"seed": 7}]}
    a, b = seeding.apply_seed(raw, 3), seeding.apply_seed(raw, 3)
    assert a == b and raw["swarms"][0]["seed"] == 7  # pure: the input is not touched
    expected = int(np.random.SeedSequence([3, 0, 7]).generate_state(1)[0])
    assert a["swarms"][0]["seed"] == expected
    assert a["swarms"][1] == raw["swarms"][1]  # explicit positions stay
    assert a["swarms"][2]["seed"] != a["swarms"][0]["seed"]  # the swarm index counts
    assert seeding.apply_seed(raw, 4)["swarms"][0]["seed"] != expected
    assert a["cars"] == raw["cars"]  # no jitter unless asked
    moved = [seeding.apply_seed(raw, s, jitter=0.5)["cars"] for s in range(50)]
    offsets = [math.dist(cars[k]["start"][:2], raw["cars"][k]["start"][:2])
               for cars in moved for k in (0, 1)]
    assert max(offsets) <= 0.5 and min(offsets) >= 0 and len(set(offsets)) == 100
    assert all(cars[1]["start"][2] == 1.0 for cars in moved)  # heading is kept


def test_wilson_interval_known_values() -> None:
    low, high = stats.wilson_interval(8, 10)
    assert (round(low, 4), round(high, 4)) == (0.4902, 0.9433)
    low, high = stats.wilson_interval(0, 10)
    assert low == 0 and high == pytest.approx(0.2775, abs=1e-4)
    assert stats.wilson_interval(10, 10)[1] == 1.0  # exactly: error bars must not go negative
    assert stats.wilson_interval(0, 0) is None
    assert stats.outcome_rates([])["success_rate"] is None
    assert stats.outcome_rates([])["wilson_95"] is None
    for n in range(1, 120):
        for k in range(n + 1):
            low, high = stats.wilson_interval(k, n)
            assert 0.0 <= low <= k / n <= high <= 1.0, (k, n)
            assert isinstance(low, float) and isinstance(high, float)  # JSON-ready


@pytest.mark.parametrize("confidence", [0.8, 0.95, 0.99])
def test_wilson_interval_is_scipys(confidence: float) -> None:
    """The closed form against scipy's binomtest over every k of n = 1..60; a continuity-
    corrected interval (another method, close to it) is the negative control."""
    from scipy.stats import binomtest

    worst = corrected = 0.0
    for n in range(1, 61):
        for k in range(n + 1):
            ours = stats.wilson_interval(k, n, confidence)
            test = binomtest(k, n)
            theirs = test.proportion_ci(confidence_level=confidence, method="wilson")
            other = test.proportion_ci(confidence_level=confidence, method="wilsoncc")
            worst = max(worst, abs(ours[0] - theirs.low), abs(ours[1] - theirs.high))
            corrected = max(corrected, abs(ours[0] - other.low), abs(ours[1] - other.high))
    assert worst < 1e-14
    assert corrected > 1e-3


# ---------------------------------------------------------------------------------------------
# Whole sweeps


def _sweep_with_one_and_two_workers(tmp_path: Path, backend: str) -> list[Path]:
    """The 6-run grid sweep with 1 and then 2 workers; the two output folders."""
    scenario = _write(tmp_path)
    outs = []
    for workers in ("1", "2"):
        out = tmp_path / f"{backend}{workers}"
        assert _sweep(str(scenario), "--seeds", "0:3", *GRID, "--backend", backend,
                      "--workers", workers, "--out", str(out)) == 0
        outs.append(out)
    return outs


def test_rows_identical_with_one_and_two_workers(tmp_path: Path) -> None:
    outs = _sweep_with_one_and_two_workers(tmp_path, "ode")
    rows = _rows(outs[0])
    assert [(r["point"], r["seed"], r["cars[0].gains.delta"]) for r in rows] == [
        ("0", "0", "3"), ("0", "1", "3"), ("0", "2", "3"),
        ("1", "0", "10"), ("1", "1", "10"), ("1", "2", "10")]
    assert [r["passed"] for r in rows] == ["true"] * 3 + ["false"] * 3
    assert len({r["min_clearance"] for r in rows[:3]}) == 3  # each seed moved the swarm
    assert _comparable(outs[0]) == _comparable(outs[1])
    summary = json.loads((outs[0] / "summary.json").read_text())
    assert [p["success_rate"] for p in summary["points"]] == [1.0, 0.0]
    assert summary["points"][0]["wilson_95"] == pytest.approx(list(stats.wilson_interval(3, 3)))
    assert summary["points"][0]["time_to_target"]["A"]["q0.5"] == pytest.approx(
        float(np.median([float(r["A.time_to_target"]) for r in rows[:3]])))
    for name in ("summary.json", "sweep.json", "success_cars_0.gains.delta.png",
                 "min_clearance_hist.png"):
        assert (outs[0] / name).stat().st_size > 0


def test_rows_identical_on_mujoco(tmp_path: Path) -> None:
    outs = _sweep_with_one_and_two_workers(tmp_path, "mujoco")
    rows = _rows(outs[0])
    assert all(r["collisions"] == "0" and r["tracking_error"] != "" for r in rows)
    assert _comparable(outs[0]) == _comparable(outs[1])
    summary = json.loads((outs[0] / "summary.json").read_text())
    assert summary["points"][0]["collision_rate"] == 0.0


@pytest.mark.skipif(importlib.util.find_spec("ray") is None,
                    reason="ray is not installed (pip install lbcs_mujoco[ray])")
def test_rows_identical_on_ray(tmp_path: Path) -> None:
    scenario = _write(tmp_path)
    local, remote = tmp_path / "local", tmp_path / "ray"
    args = [str(scenario), "--seeds", "0:3", *GRID, "--backend", "ode"]
    assert _sweep(*args, "--workers", "2", "--out", str(local)) == 0
    env = {key: value for key, value in os.environ.items() if key != "RAY_ADDRESS"}
    # `--workers 2` with no address starts a local Ray with ray.init(num_cpus=2)
    done = subprocess.run([sys.executable, "-m", "lbcs_mujoco", "sweep", *args, "--engine", "ray",
                           "--workers", "2", "--out", str(remote), "--quiet"], cwd=REPO,
                          env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert _comparable(local) == _comparable(remote)


def test_ray_engine_missing_is_bad_input(tmp_path: Path, monkeypatch, capsys) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` raises ImportError
    out = tmp_path / "out"
    assert _sweep(str(_write(tmp_path)), "--seeds", "0:2", "--engine", "ray",
                  "--out", str(out)) == 2
    assert capsys.readouterr().err == (
        "error: the ray engine needs `pip install lbcs_mujoco[ray]`\n")
    assert not out.exists()


def _children(pid: int) -> list[int]:
    """The live child processes of `pid` (Linux /proc; empty elsewhere)."""
    found = []
    for entry in Path("/proc").glob("[0-9]*"):
        try:
            fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if fields[1] == str(pid):
            found.append(int(entry.name))
    return found


SLOW_RAW = {**TINY, "time": {"duration": 6, "dt": 0.01}}  # about 0.5 s a run
SLOW_ARGS = ["--seeds", "0:3", *GRID, "--backend", "ode", "--workers", "1"]


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("whole")
    out = folder / "out"
    assert _sweep(str(_write(folder, SLOW_RAW)), *SLOW_ARGS, "--out", str(out)) == 0
    return out


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM], ids=["SIGKILL", "SIGTERM"])
def test_interrupted_sweep_resumes_to_the_same_csv(tmp_path: Path, sig: signal.Signals,
                                                   uninterrupted: Path) -> None:
    args = [str(_write(tmp_path, SLOW_RAW)), *SLOW_ARGS]
    cut = tmp_path / "cut"
    proc = subprocess.Popen([sys.executable, "-m", "lbcs_mujoco", "sweep", *args,
                             "--out", str(cut), "--quiet"], cwd=REPO,
                            env={**os.environ, "PYTHONFAULTHANDLER": "1"},
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 120
    seen = 0
    while time.monotonic() < deadline and proc.poll() is None:
        if (cut / "sweep.csv").exists():
            seen = len(_rows(cut))
            if seen >= 1:
                break
        time.sleep(0.02)
    workers = _children(proc.pid)
    assert workers or not sys.platform.startswith("linux"), "no worker processes seen"
    proc.send_signal(sig)
    code = _wait_or_show_stacks(proc, timeout=60)
    stderr = proc.stderr.read().decode()
    assert 1 <= seen < 6, f"the sweep was not caught mid-way ({seen} rows): {stderr}"
    if sig == signal.SIGTERM:
        assert code == 143, stderr
        assert "rerun the same command to resume" in stderr
        assert "still running" not in stderr, stderr  # ended by the stop's own deadline
    partial = len(_rows(cut))
    assert 1 <= partial < 6
    assert not (cut / "summary.json").exists()
    # the workers do not outlive the sweep, even after SIGKILL
    deadline = time.monotonic() + 15
    while time.monotonic() < deadline and any(Path(f"/proc/{p}").exists() and
                                              _zombie_or_alive(p) for p in workers):
        time.sleep(0.1)
    assert not [p for p in workers if _zombie_or_alive(p)], "sweep workers outlived the sweep"

    assert _sweep(*args, "--out", str(cut)) == 0
    summary = json.loads((cut / "summary.json").read_text())
    assert summary["timing"]["kept"] == partial and summary["timing"]["ran"] == 6 - partial
    assert _comparable(cut) == _comparable(uninterrupted)
    assert len(_rows(cut)) == 6


def _wait_or_show_stacks(proc: subprocess.Popen, timeout: float) -> int:
    """`proc`'s exit status; if it is still alive after `timeout`, fail with where each of its
    threads and its workers' threads stand (faulthandler's dump on SIGABRT) and the processes
    then alive."""
    try:
        return proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        pass
    pids = [*_children(proc.pid), proc.pid]
    tree = subprocess.run(["ps", "-o", "pid,ppid,stat,etime,args", "-p", ",".join(map(str, pids))],
                          capture_output=True, text=True).stdout
    for pid in pids:
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signal.SIGABRT)
    proc.wait(timeout=30)
    stacks = proc.stderr.read().decode(errors="replace")
    pytest.fail(f"still running {timeout} s after the signal\n{tree}\n{stacks[-20000:]}")


def _zombie_or_alive(pid: int) -> bool:
    """True while `pid` is a live process (reaped zombies of init do not count)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def test_rerun_resumes_and_extends(tmp_path: Path) -> None:
    scenario = _write(tmp_path)
    out = tmp_path / "out"
    assert _sweep(str(scenario), "--seeds", "0:2", "--backend", "ode", "--out", str(out)) == 0
    first = _comparable(out)
    assert _sweep(str(scenario), "--seeds", "0:2", "--backend", "ode", "--out", str(out)) == 0
    assert json.loads((out / "summary.json").read_text())["timing"]["ran"] == 0
    assert _sweep(str(scenario), "--seeds", "0:3", "--backend", "ode", "--out", str(out)) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert (summary["timing"]["kept"], summary["timing"]["ran"]) == (2, 1)
    assert _comparable(out)[:3] == first


def test_a_different_sweep_in_the_same_folder_is_refused(tmp_path: Path, capsys) -> None:
    scenario = _write(tmp_path)
    out = tmp_path / "out"
    assert _sweep(str(scenario), "--seeds", "0:2", *GRID, "--backend", "ode",
                  "--out", str(out)) == 0
    before = (out / "sweep.csv").read_text()
    capsys.readouterr()
    other = ["--vary", "cars[0].gains.delta=3,11"]
    assert _sweep(str(scenario), "--seeds", "0:2", *other, "--backend", "ode",
                  "--out", str(out)) == 2
    assert "holds a different sweep" in capsys.readouterr().err
    assert (out / "sweep.csv").read_text() == before
    assert _sweep(str(scenario), "--seeds", "0:2", *other, "--backend", "ode",
                  "--out", str(out), "--force") == 0
    assert {r["cars[0].gains.delta"] for r in _rows(out)} == {"3", "11"}


def test_runs_that_all_fail_report_success_zero(tmp_path: Path) -> None:
    # 1 s is far too short to cover 4 units at v_max = 1 from rest: every run misses
    raw = {**TINY, "time": {"duration": 1, "dt": 0.01}}
    out = tmp_path / "out"
    assert _sweep(str(_write(tmp_path, raw)), "--seeds", "0:4", "--backend", "ode",
                  "--jitter", "0.5", "--out", str(out)) == 0
    rows = _rows(out)
    assert len(rows) == 4 and all(r["passed"] == "false" for r in rows)
    assert all(r["failure"].startswith("car A missed its target") for r in rows)
    assert len({r["A.min_clearance_walls"] for r in rows}) == 4  # the jitter moved the car
    summary = json.loads((out / "summary.json").read_text())
    point = summary["points"][0]
    assert point["success_rate"] == 0.0 and point["passed"] == 0
    assert point["wilson_95"] == pytest.approx(list(stats.wilson_interval(0, 4)))
    assert point["time_to_target"]["A"] is None
    assert point["failures"] == {"car A missed its target (error #): slow": 4}
    # grouped by why (issue 19): every car was still approaching when its second ran out
    assert {r["A.failure_kind"] for r in rows} == {"slow"}
    assert point["missed_target"] == {"slow": 4}
    assert (out / "success.png").exists()


@pytest.mark.parametrize(("vary", "message"), [
    ("cars[3].gains.delta=1", "tiny.yaml: cars[3]: no such index (cars has 1 entry)"),
    ("cars[0].gainz.delta=1", "tiny.yaml: cars[0].gainz: unknown key (allowed: "),
    ("cars[0].gains.delta=5,-1", "tiny.yaml: cars[0].gains.delta: must be > 0, got -1"),
    ("time.duration=abc", "tiny.yaml: time.duration: expected a number, got the string 'abc'"),
    ("swarms[0].count=2,100000",
     "tiny.yaml: swarms[0].count: must be in [1, 20000], got 100000"),
    ("cars[0.x=1", "--vary 'cars[0.x': not a key path"),
    ("time.duration=", "--vary 'time.duration=': no values"),
])
def test_invalid_vary_is_refused_before_anything_runs(tmp_path: Path, capsys, vary: str,
                                                      message: str) -> None:
    out = tmp_path / "out"
    code = _sweep(str(_write(tmp_path)), "--seeds", "0:3", "--vary", vary, "--backend", "ode",
                  "--out", str(out))
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and err.startswith("error: ") and message in err, err
    assert "Traceback" not in err
    assert not out.exists()


def test_validate_and_sweep_give_the_same_message(tmp_path: Path, capsys) -> None:
    """A --vary value is refused with exactly the line `validate` prints for that file."""
    bad = {**TINY, "cars": [{**TINY["cars"][0], "gains": {"delta": -1}}]}
    (tmp_path / "bad").mkdir()
    (tmp_path / "good").mkdir()
    bad_path = write_yaml(tmp_path / "bad" / "tiny.yaml", bad)
    good_path = write_yaml(tmp_path / "good" / "tiny.yaml", TINY)
    assert cli_main(["validate", str(bad_path)]) == 2
    expected = capsys.readouterr().err
    assert _sweep(str(good_path), "--vary", "cars[0].gains.delta=-1", "--seeds", "0:1",
                  "--out", str(tmp_path / "out")) == 2
    assert capsys.readouterr().err == expected.replace(str(bad_path), str(good_path))


def test_cli_registers_sweep() -> None:
    with pytest.raises(SystemExit) as exit_info:
        cli_main(["sweep", "--help"])
    assert exit_info.value.code == 0


def test_a_torn_last_row_is_dropped_on_resume(tmp_path: Path) -> None:
    path = tmp_path / "sweep.csv"
    header = ["point", "seed", "passed", "wall_s"]
    path.write_text("point,seed,passed,wall_s\n0,0,true,1.5\n0,1,tr", encoding="utf-8")
    store = RowStore(path, header, (("point", int), ("seed", int)))
    store.load()
    assert list(store.rows) == [(0, 0)]
    store.open()
    store.append({"point": "0", "seed": "1", "passed": "false", "wall_s": "2.0"})
    store.finish()
    assert path.read_text() == "point,seed,passed,wall_s\n0,0,true,1.5\n0,1,false,2.0\n"
    with pytest.raises(StudyError, match="columns differ"):
        RowStore(path, [*header, "extra"], (("point", int), ("seed", int))).load()


def test_store_keys_any_identity_and_sorts_by_its_types(tmp_path: Path) -> None:
    """A compare-like key (scenario, controller, seed): seeds sort as numbers."""
    path = tmp_path / "rows.csv"
    header = ["scenario", "controller", "seed", "passed"]
    key = (("scenario", str), ("controller", str), ("seed", int))
    store = RowStore(path, header, key)
    store.load()
    store.open()
    for scenario, controller, seed in [("b", "apf", 10), ("a", "lbcs", 10), ("a", "lbcs", 2),
                                       ("a", "cbf", 1)]:
        store.append({"scenario": scenario, "controller": controller, "seed": str(seed),
                      "passed": "true"})
    store.close()
    again = RowStore(path, header, key)
    again.load()
    assert store.key_of({"scenario": "a", "controller": "lbcs", "seed": 2}) in again.rows
    again.open()
    again.finish()
    assert [line.split(",")[:3] for line in path.read_text().splitlines()[1:]] == [
        ["a", "cbf", "1"], ["a", "lbcs", "2"], ["a", "lbcs", "10"], ["b", "apf", "10"]]


def _square(task: dict) -> dict:
    return {"k": str(task["k"]), "square": str(task["k"] ** 2)}


def test_local_engine_maps_any_task_function() -> None:
    tasks = [{"k": k} for k in range(5)]
    rows = list(make_engine("local", workers=2, tasks=len(tasks)).run(_square, tasks))
    assert sorted(rows, key=lambda r: int(r["k"])) == [_square(t) for t in tasks]


def _mark_start(task: dict) -> dict:
    """Leave a file naming the task as it starts; the first task takes a second."""
    (Path(task["folder"]) / f"started{task['k']}").touch()
    time.sleep(1.0 if task["k"] == 0 else 0.0)
    return {"k": str(task["k"])}


@pytest.mark.parametrize("workers", [1, 2])
def test_local_engine_keeps_two_tasks_per_worker_in_flight(tmp_path: Path, workers: int) -> None:
    """While the first task runs the engine polls five times; none of those polls may add a
    task beyond the window (2 per worker), so a stop finds only the window started."""
    tasks = [{"k": k, "folder": str(tmp_path)} for k in range(8)]
    rows = make_engine("local", workers=workers, tasks=len(tasks)).run(_mark_start, tasks)
    next(rows)
    time.sleep(1.5)  # the workers run what they were given meanwhile
    rows.close()
    assert len(list(tmp_path.glob("started*"))) == 2 * workers


def test_missed_counts_group_cars_by_failure_kind() -> None:
    assert stats.missed_counts(["held;slow", "", "held", "overshoot"]) == {
        "held": 2, "slow": 1, "overshoot": 1}
    assert stats.missed_counts(["", ""]) == {}  # control: runs whose cars all arrived
    rows = [{"A.failure_kind": "held", "B.failure_kind": ""},
            {"A.failure_kind": "slow", "B.failure_kind": "held"}]
    assert stats.missed_kinds(rows, ["A", "B"]) == {"held": 2, "slow": 1}


@pytest.mark.skipif(not hasattr(os, "sched_setaffinity") or usable_cores() < 2,
                    reason="needs two cores or more to use (affinity mask and CPU quota)")
def test_the_default_workers_are_the_cores_this_process_may_use() -> None:
    """A process confined to one core (a batch job's cpuset) gets one worker, not one per
    core of the machine; the same process unconfined gets one per core it may use (its mask,
    within a CPU quota)."""
    code = ("import os, sys\n"
            "if sys.argv[1] == 'one': os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})\n"
            "from lbcs_mujoco.study.engines import make_engine\n"
            "print(make_engine('local', tasks=64).workers)")
    counts = {which: int(subprocess.run([sys.executable, "-c", code, which], cwd=REPO,
                                        capture_output=True, text=True, check=True).stdout)
              for which in ("one", "all")}
    assert counts == {"one": 1, "all": usable_cores()}
