"""One run of a study: a raw scenario dict on a backend -> its metric cells, as CSV strings.

    row = {"point": "0", "seed": "3", **run_cells(raw, "f.yaml", "ode")}

Every study's row holds these cells after its own identity columns (`run_columns` names them
in order, `wall_s` last: the only cell that depends on the machine). A run that raises is a
failed run, reported in its cells, never an exception out of a worker.

A task may carry `keep` (`keep_spec`): then the run's own folder `runs/<name>/` in the study's
folder is written as `run --no-video --no-plots` writes one (trajectory.npz, report.json and
report.html, whose own plots over time and top view are drawn from data in the page; a
failed run adds failure.png) beside `scenario.yaml`, the scenario exactly as the study ran
it, which `python -m lbcs_mujoco run` reruns to the same numbers (the page gives the command,
and links back to the study's index.html). Which runs keep their folder: `all` (the default
of every study), `failed` or `none`. Keeping a folder changes no cell of the row.

Who writes the folder is the keep spec's `writer` (batch.run_batch sets it): "study", the
study's own process, where it has a core to spare: the row carries the run under `KEPT_KEY`
(a `KeptRun`, pickled), and `write_kept` writes it while the worker runs the next run, before
the row joins the store; or "worker" (the default), the worker that ran it, before it returns
the row.
"""

from __future__ import annotations

import math
import pickle
import re
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import yaml

from ..scenario.spec import Scenario, scenario_from_dict

if TYPE_CHECKING:
    from ..outputs import OutputDir
    from ..record.run_result import RunResult

RUNS_FOLDER, SCENARIO_NAME = "runs", "scenario.yaml"
KEEP_CHOICES = ("failed", "all", "none")
DEFAULT_KEEP = "all"
KEPT_KEY = "kept_run"  # a row's run to keep (pickled KeptRun bytes), never a CSV cell
INDEX_FROM_RUN = "/".join(("..", "..", "index.html"))  # runs/<name>/ up to the study
CLEARANCE_FIELDS = ("min_clearance_boids", "min_clearance_cars", "min_clearance_walls")
# failure_kind: why the car missed (report.json cars[k].failure_kind), "" when it arrived.
CAR_FIELDS = ("reached", "time_to_target", *CLEARANCE_FIELDS, "failure_kind")


def run_columns(car_names: Sequence[str]) -> list[str]:
    """The metric columns of a run whose scenarios name these cars, in CSV order."""
    cars = [f"{name}.{item}" for name in car_names for item in CAR_FIELDS]
    return ["passed", "complete", *cars, "min_clearance", "collisions", "max_dLdt",
            "tracking_error", *NUMERICS_COLUMNS, "failure", "wall_s"]


NUMERICS_COLUMNS = ("max_boid_speed", "L_rises", "converged")


@dataclass
class KeptRun:
    """A run whose folder the study keeps: its result and, after the convergence check, the
    refined run; `keep` is the task's `keep_spec`."""

    keep: dict[str, str]
    result: RunResult
    refined: RunResult | None = None


def run_report(scenario: Scenario, backend: str, convergence: bool = False,
               with_reference: bool = True, keep: dict[str, str] | None = None
               ) -> tuple[dict, KeptRun | None]:
    """The run's report.json dict; with `convergence` the run is repeated with finer
    numerics and the report's numerics.convergence filled (numerics.py). Beside it, the run
    to keep when `keep` (`keep_spec`) asks for this one (`kept_run`), else None."""
    from ..pipeline import simulate
    from ..report.numerics import convergence as check
    from ..report.numerics import refined_scenario
    from ..report.summary import build_report

    result = simulate(scenario, backend, with_reference=with_reference)
    report = build_report(result)
    finer = None
    if convergence:
        finer = simulate(refined_scenario(scenario, backend), backend,
                         with_reference=with_reference)
        report["numerics"]["convergence"] = check(report, build_report(finer), result, finer)
    return report, kept_run(result, report, keep, finer)


def numerics_cells(report: dict) -> dict[str, str]:
    """The NUMERICS_COLUMNS of a report: the fastest boid, how often the L that theorem2 is
    judged on rose (under escape the L of the modes in force, else the scenario's), and (after
    the convergence check) whether the verdicts stayed."""
    numerics = report["numerics"]
    check = numerics.get("convergence")
    theorem2 = next(c for c in report["claims"] if c["id"] == "theorem2")["evidence"]
    return {"max_boid_speed": cell(numerics["max_boid_speed"]),
            "L_rises": cell(theorem2.get("mode_rises", report["lyapunov"]["rises"])),
            "converged": cell(None if check is None else check["converged"])}


def run_cells(raw: dict, source: str, backend: str, convergence: bool = False,
              keep: dict[str, str] | None = None) -> dict[str, str | bytes]:
    """Run the scenario `raw` (validated by `scenario_from_dict`) and return its cells, and
    the run to keep under KEPT_KEY (`kept_cell`) when `keep` asks for it (`convergence`,
    `keep`: see run_report)."""
    start = time.perf_counter()
    try:
        scenario: Scenario = scenario_from_dict(raw, source, raw.get("name", "scenario"))
        report, kept = run_report(scenario, backend, convergence, keep=keep)
        to_keep = kept_cell(kept)
    except Exception as err:  # a run that crashed is a failed run, reported in its row
        return {"passed": "false", "complete": "false",
                "failure": f"error: {type(err).__name__}: {err}".splitlines()[0],
                "wall_s": cell(time.perf_counter() - start)}
    row = {"passed": cell(report["passed"]), "complete": cell(report["complete"])}
    clearances = []
    for car in report["cars"]:
        for item in CAR_FIELDS:
            row[f"{car['name']}.{item}"] = cell(car[item])
        clearances += [car[k] for k in CLEARANCE_FIELDS if car[k] is not None]
    row["min_clearance"] = cell(min(clearances) if clearances else None)
    collisions = report["collisions"]
    row["collisions"] = cell(None if collisions is None else len(collisions))
    row["max_dLdt"] = cell(report["lyapunov"]["max_dLdt"])
    row["tracking_error"] = cell((report["tracking"] or {}).get("max_position_error"))
    row.update(numerics_cells(report))
    row["failure"] = report["failures"][0] if report["failures"] else ""
    row["wall_s"] = cell(report["timing"]["wall_s"])
    return {**row, **to_keep}


def cell(value: Any) -> str:
    """A value as its CSV cell: "" for None and non-finite floats, true/false, repr of floats."""
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ""
    return str(value)


def keep_spec(out: OutputDir, which: str, *parts: Any) -> dict[str, str]:
    """What a task carries so that its run keeps `runs/<name>/` in the study's folder `out`
    (`which`: one of KEEP_CHOICES; the name joins `parts`, e.g. point0, seed3)."""
    name = "_".join(re.sub(r"[^A-Za-z0-9.-]+", "_", str(part)).strip("_") for part in parts)
    return {"which": which, "folder": str(out.path / RUNS_FOLDER / name)}


def run_folder(task: dict) -> str | None:
    """The kept folder of a task's run relative to the study's folder, where it may have
    one."""
    keep = task.get("keep")
    return None if not keep else f"{RUNS_FOLDER}/{Path(keep['folder']).name}"


def kept_run(result: RunResult, report: dict[str, Any], keep: dict[str, str] | None,
             refined: RunResult | None = None) -> KeptRun | None:
    """The run to keep if `keep` asks for this one (every run, or a failed one), else None;
    `refined`: the same run with finer numerics, for the report's numerics.convergence."""
    if not keep or keep["which"] == "none" or (keep["which"] == "failed" and report["passed"]):
        return None
    return KeptRun(keep, result, refined)


def kept_cell(kept: KeptRun | None) -> dict[str, bytes]:
    """What a row carries of the run to keep (`KEPT_KEY`) when the study's process writes its
    folder: the run pickled, so that the pool's thread that receives the row imports nothing.
    Nothing when there is none, or when its writer is the worker: then its folder is written
    here and now (module docstring)."""
    if kept is None:
        return {}
    if kept.keep.get("writer", "worker") == "worker":
        write_folder(kept)
        return {}
    return {KEPT_KEY: pickle.dumps(kept, protocol=pickle.HIGHEST_PROTOCOL)}


def write_kept(data: bytes) -> None:
    """Write the folder of the run that `kept_cell` pickled into `data`."""
    write_folder(pickle.loads(data))


def write_folder(kept: KeptRun) -> None:
    """Write the run's folder at its `keep["folder"]` (module docstring)."""
    from ..outputs import OutputDir, atomic_write_file
    from ..pipeline import RunOptions, write_outputs
    from ..report.pages.run_page import RunPage, rerun_command

    result, refined = kept.result, kept.refined
    folder = Path(kept.keep["folder"])
    folder.parent.mkdir(parents=True, exist_ok=True)
    out = OutputDir.prepare(folder, force=True)  # the study owns its runs/ folder
    scenario = result.scenario
    text = yaml.safe_dump({"name": scenario.name, **scenario.raw}, sort_keys=False)
    command = rerun_command(["run", str(folder / SCENARIO_NAME), "--backend", result.backend,
                             "--no-video", "--out", str(folder),
                             *(["--convergence"] if refined is not None else [])])
    page = RunPage(scenario.description, f"The scenario as the study ran it ({SCENARIO_NAME} "
                   f"in this folder; from {scenario.source}):", text, command,
                   index=INDEX_FROM_RUN)
    write_outputs(result, out, RunOptions(backend=result.backend, video=False, plots=False,
                                          failure_plot=True, progress=False),
                  refined=refined, page=page)
    # after the outputs: write_outputs first removes what an earlier run wrote here
    atomic_write_file(out.file(SCENARIO_NAME),
                      lambda tmp: tmp.write_text(text, encoding="utf-8"))
