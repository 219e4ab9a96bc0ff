"""The compare study: rows independent of the worker count, lbcs rows equal to `run`, outcomes
classified, resumable, bad input exits 2 with one line, the kept runs' folders written by the
study's own process where it has a core to spare (a folder it cannot write stops the study,
its row unstored), else by the workers."""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import REPO, write_yaml

from lbcs_mujoco import cli
from lbcs_mujoco.report.outcomes import run_outcome as outcome
from lbcs_mujoco.scenario.seeding import seeded_raw
from lbcs_mujoco.study import batch
from lbcs_mujoco.study.compare import HEADER, report_cells, run_task
from lbcs_mujoco.study.engines import LocalEngine, RayEngine
from lbcs_mujoco.study.runs import KEPT_KEY, write_kept

KINDS = "lbcs,cbf,orca,apf"
MACHINE_CELLS = ("act_us", "wall_s")  # the only cells that depend on the machine


def tiny(tmp_path: Path, duration: float = 2.0) -> Path:
    raw = yaml.safe_load((REPO / "scenarios" / "single_car.yaml").read_text(encoding="utf-8"))
    raw["name"] = "tiny"
    raw["time"]["duration"] = duration
    return write_yaml(tmp_path / "tiny.yaml", raw)


def parked(tmp_path: Path) -> Path:
    """A boid that never moves 0.2 off the car's path (a swarm of one: its own centroid)."""
    raw = {"name": "parked", "workspace": {"width": 30, "height": 12},
           "time": {"duration": 9.0, "dt": 0.01},
           "cars": [{"name": "A", "start": [5, 6, 0.0], "target": [22, 6, 0.0]}],
           "swarms": [{"name": "rock", "radius": 0.3, "positions": [[13, 6.2]]}]}
    return write_yaml(tmp_path / "parked.yaml", raw)


def compare(*args: str) -> int:
    """The compare command, keeping no run's folder (tests/test_pages.py checks those)."""
    return cli.main(["compare", *args, "--quiet", "--keep-runs", "none"])


def rows(folder: Path) -> list[dict[str, str]]:
    with open(folder / "compare.csv", encoding="utf-8", newline="") as handle:
        return list(csv.DictReader(handle))


def without_machine(table: list[dict[str, str]]) -> list[dict[str, str]]:
    return [{k: v for k, v in row.items() if k not in MACHINE_CELLS} for row in table]


def test_rows_equal_with_1_and_2_workers_and_lbcs_rows_equal_plain_runs(tmp_path) -> None:
    scenario = tiny(tmp_path)
    one, two = tmp_path / "one", tmp_path / "two"
    base = [str(scenario), "--controllers", KINDS, "--seeds", "0:2", "--backend", "ode"]
    assert compare(*base, "--workers", "1", "--out", str(one)) == 0
    assert compare(*base, "--workers", "2", "--out", str(two)) == 0
    first = rows(one)
    assert len(first) == 2 * 4 and list(first[0]) == HEADER
    assert without_machine(first) == without_machine(rows(two))
    assert {row["controller"] for row in first} == set(KINDS.split(","))
    assert all(row["act_us"] != "" for row in first if row["controller"] != "lbcs")
    raw = yaml.safe_load(scenario.read_text(encoding="utf-8"))
    for seed in (0, 1):
        seeded, _ = seeded_raw(raw, seed, 0.0, str(scenario))
        path = write_yaml(tmp_path / f"seed{seed}.yaml", seeded)
        out = tmp_path / f"run{seed}"
        cli.main(["run", str(path), "--backend", "ode", "--no-video", "--no-plots", "--quiet",
                  "--out", str(out)])
        report = json.loads((out / "report.json").read_text(encoding="utf-8"))
        row = next(r for r in first if r["controller"] == "lbcs" and r["seed"] == str(seed))
        expected = report_cells(report)
        assert {k: row[k] for k in expected if k not in MACHINE_CELLS} == \
            {k: v for k, v in expected.items() if k not in MACHINE_CELLS}
        assert float(row["path_length"]) == report["cars"][0]["path_length"] > 0
    assert rows(one)[0]["seed"] == "0"


@pytest.mark.parametrize("backend", ["ode", "mujoco"])
def test_the_run_to_keep_goes_to_its_writer_and_its_folder_holds_the_row(tmp_path,
                                                                       backend) -> None:
    raw = yaml.safe_load(tiny(tmp_path, duration=1.0).read_text(encoding="utf-8"))
    task = {"raw": raw, "source": "tiny.yaml", "backend": backend, "scenario": "tiny",
            "controller": "lbcs", "seed": 0}
    folders = {}
    for writer in ("study", "worker"):
        folder = tmp_path / writer / "tiny_lbcs_seed0"
        row = run_task({**task, "keep": {"which": "all", "folder": str(folder),
                                         "writer": writer}})
        assert row["outcome"] == "timeout"
        if writer == "study":
            assert not folder.exists() and isinstance(row[KEPT_KEY], bytes)
            write_kept(row.pop(KEPT_KEY))
        else:
            assert KEPT_KEY not in row  # the worker wrote it
        assert {p.name for p in folder.iterdir()} >= {"trajectory.npz", "report.json",
                                                      "report.html", "failure.png",
                                                      "scenario.yaml"}
        report = json.loads((folder / "report.json").read_text(encoding="utf-8"))
        assert {k: v for k, v in report_cells(report).items() if k not in MACHINE_CELLS} == \
            {k: v for k, v in row.items() if k in HEADER and k not in MACHINE_CELLS
             and k not in ("scenario", "controller", "seed")}
        folders[writer] = folder
    same = [np.load(folders[w] / "trajectory.npz") for w in ("study", "worker")]
    for key in same[0].files:
        np.testing.assert_array_equal(same[0][key], same[1][key], err_msg=key)
    # Controls: a run the rule does not keep carries nothing and writes nothing.
    for which in ("failed", "none"):
        other = run_task({**task, "controller": "apf", "keep": {
            "which": which, "folder": str(tmp_path / which), "writer": "study"}})
        assert (KEPT_KEY in other) == (which == "failed" and other["passed"] == "false")
        assert not (tmp_path / which).exists()
    assert KEPT_KEY not in run_task(task)


def test_the_study_writes_the_folders_only_with_a_core_to_spare(monkeypatch) -> None:
    monkeypatch.setattr(batch, "usable_cores", lambda: 4)
    assert batch.folder_writer(LocalEngine(workers=3)) == "study"
    assert batch.folder_writer(LocalEngine(workers=4)) == "worker"  # control: no core spare
    assert batch.folder_writer(RayEngine(workers=1)) == "worker"  # a Ray worker's own node


@pytest.mark.parametrize("writer", ["study", "worker"])
def test_a_kept_folder_that_cannot_be_written(tmp_path, writer, monkeypatch, capsys) -> None:
    """The study's process stops (exit 2, its row unstored, the same command resumes); a
    worker reports its run as failed, naming the error."""
    monkeypatch.setattr(batch, "folder_writer", lambda runner: writer)
    out = tmp_path / "out"
    out.mkdir()
    args = ["compare", str(tiny(tmp_path, duration=1.0)), "--controllers", "lbcs", "--seeds",
            "0:2", "--backend", "ode", "--workers", "1", "--quiet", "--out", str(out)]
    (out / "runs").write_text("not a folder", encoding="utf-8")
    assert cli.main([*args, "--force", "--keep-runs", "none"]) == 0  # control: nothing kept
    (out / "compare.csv").unlink()
    if writer == "worker":
        assert cli.main([*args, "--force"]) == 0
        assert [row["failure"].split(":")[0] for row in rows(out)] == ["error"] * 2
        return
    assert cli.main([*args, "--force"]) == 2
    error = capsys.readouterr().err.strip().splitlines()
    assert len(error) == 1 and error[0].startswith("error: cannot write a kept run's folder")
    assert rows(out) == []  # no row stored without its folder
    (out / "runs").unlink()
    assert cli.main(args) == 0  # the same command resumes
    assert len(rows(out)) == 2 and len(list((out / "runs").iterdir())) == 2


def test_rerun_resumes_and_summary_has_intervals_per_scenario_and_controller(tmp_path) -> None:
    scenario = tiny(tmp_path, duration=1.0)
    out = tmp_path / "out"
    args = [str(scenario), "--controllers", "apf,lbcs", "--seeds", "0:2", "--backend", "ode",
            "--workers", "1", "--out", str(out)]
    assert compare(*args) == 0
    complete = (out / "compare.csv").read_text(encoding="utf-8")
    lines = complete.splitlines(keepends=True)
    (out / "compare.csv").write_text("".join(lines[:-1]) + lines[-1][:20], encoding="utf-8")
    assert compare(*args) == 0  # the torn last row runs again, the others are kept
    assert without_machine(rows(out))[:-1] == without_machine(
        list(csv.DictReader(complete.splitlines())))[:-1]
    assert len(rows(out)) == 4
    summary = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    blocks = {(b["scenario"], b["controller"]): b for b in summary["blocks"]}
    assert set(blocks) == {("tiny", "apf"), ("tiny", "lbcs")}
    block = blocks[("tiny", "apf")]
    assert block["runs"] == 2 and block["success_rate"] == 0 and block["timeout_rate"] == 1
    assert block["wilson_95"][0] == 0 and 0.5 < block["wilson_95"][1] < 1
    assert set(block["path_length"]) == {"q0.05", "q0.5", "q0.95"}
    markdown = (out / "summary.md").read_text(encoding="utf-8")
    assert "## tiny" in markdown and "| apf |" in markdown and "| lbcs |" in markdown
    for name in ("success_tiny.png", "time_vs_clearance_tiny.png"):
        assert (out / name).stat().st_size > 1000


def test_collisions_are_counted_lbcs_ignores_a_swarm_of_one(tmp_path) -> None:
    """LbCS weights the boid-car barrier by R_i = |b_i - c_S|^2 / 2, zero for a swarm of one:
    its cars drive into a parked boid; the CBF filter does not."""
    out = tmp_path / "out"
    assert compare(str(parked(tmp_path)), "--controllers", "lbcs,cbf", "--seeds", "0:1",
                   "--backend", "ode", "--workers", "1", "--out", str(out)) == 0
    by_kind = {row["controller"]: row for row in rows(out)}
    assert by_kind["lbcs"]["outcome"] == "collision"
    assert by_kind["lbcs"]["failure"].endswith("boid 0 - car A overlap")
    assert by_kind["cbf"]["outcome"] == "timeout"  # it goes round, slowly: not there in 9 s
    assert float(by_kind["cbf"]["min_clearance"]) > 0


def report_with(passed: bool = False, stop: str | None = None, reached: bool = True,
                clearance: float = 0.5, collisions: list | None = None) -> dict:
    car = {"reached": reached, "min_clearance_boids": clearance, "min_clearance_cars": None,
           "min_clearance_walls": 1.0}
    return {"passed": passed, "cars": [car], "collisions": collisions,
            "stop": None if stop is None else {"time": 1.0, "reason": stop}}


@pytest.mark.parametrize("report, expected", [
    (report_with(passed=True), "success"),
    (report_with(stop="boid 3 - car A overlap"), "collision"),
    (report_with(stop="physics left the controller's domain: cars A-B overlap"), "collision"),
    (report_with(stop="car B right wall"), "collision"),
    (report_with(clearance=-0.01), "collision"),
    (report_with(collisions=[{"time": 1.0}]), "collision"),
    (report_with(stop="car A speed bound"), "diverged"),
    (report_with(stop="boids 3-7 overlap"), "diverged"),
    (report_with(stop="boid 2 left wall"), "diverged"),
    (report_with(reached=False), "timeout"),
    (report_with(), "other"),
])
def test_outcome_of_a_run(report: dict, expected: str) -> None:
    assert outcome(report) == expected


@pytest.mark.parametrize("args, says", [
    (["--controllers", "lbcs,mpc"], "unknown kind 'mpc'"),
    (["--controllers", "cbf,cbf"], "cbf listed twice"),
    (["--seeds", "3:1"], "--seeds"),
    (["--workers", "0"], "--workers"),
])
def test_bad_options_exit_2_in_one_line(args, says, tmp_path, capsys) -> None:
    code = compare(str(tiny(tmp_path)), *args, "--out", str(tmp_path / "out"))
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and says in err
    assert not (tmp_path / "out").exists()


def test_missing_extra_exits_2_with_the_pip_command(tmp_path, monkeypatch, capsys) -> None:
    monkeypatch.setitem(sys.modules, "pyrvo", None)
    code = compare(str(tiny(tmp_path)), "--controllers", "lbcs,orca", "--out",
                   str(tmp_path / "out"))
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1
    assert "controller.kind" in err and "pip install 'lbcs_mujoco[baselines]'" in err
    assert not (tmp_path / "out").exists()


def test_two_scenarios_of_one_name_exit_2(tmp_path, capsys) -> None:
    first = tiny(tmp_path)
    second = tmp_path / "again.yaml"
    second.write_text(first.read_text(encoding="utf-8"), encoding="utf-8")
    assert compare(str(first), str(second), "--out", str(tmp_path / "out")) == 2
    assert "a second scenario named 'tiny'" in capsys.readouterr().err


def test_sweep_controller_runs_what_compare_runs(tmp_path) -> None:
    scenario = tiny(tmp_path, duration=1.0)
    common = [str(scenario), "--seeds", "0:1", "--backend", "ode", "--workers", "1",
              "--keep-runs", "none"]
    assert cli.main(["sweep", *common, "--controller", "apf", "--quiet",
                     "--out", str(tmp_path / "apf")]) == 0
    assert cli.main(["sweep", *common, "--quiet", "--out", str(tmp_path / "lbcs")]) == 0
    assert compare(*common, "--controllers", "apf", "--out", str(tmp_path / "cmp")) == 0
    with open(tmp_path / "apf" / "sweep.csv", encoding="utf-8", newline="") as handle:
        apf = next(csv.DictReader(handle))
    with open(tmp_path / "lbcs" / "sweep.csv", encoding="utf-8", newline="") as handle:
        lbcs = next(csv.DictReader(handle))
    compared = rows(tmp_path / "cmp")[0]
    assert apf["failure"] == compared["failure"]  # "car A missed its target (error ...)"
    assert apf["max_dLdt"] != lbcs["max_dLdt"] and apf["failure"] != lbcs["failure"]


def test_l_rises_column_counts_the_l_theorem2_is_judged_on() -> None:
    """Under escape the column counts rises of the L of the modes in force (the claim's
    `mode_rises`), not the scenario's L, which the sub-goal modes raise by design; without
    escape it is the scenario's. The negative control: the two differ, and each report gets
    its own."""
    from lbcs_mujoco.study.runs import numerics_cells

    def report(**evidence):
        return {"numerics": {"max_boid_speed": 1.0}, "lyapunov": {"rises": 17},
                "claims": [{"id": "theorem2", "evidence": {"rises": 17, **evidence}}]}

    assert numerics_cells(report(mode_rises=0))["L_rises"] == "0"
    assert numerics_cells(report())["L_rises"] == "17"
