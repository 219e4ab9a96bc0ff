"""The `compare` study: the controllers of the cars on the same scenarios and seeds.

    python -m lbcs_mujoco compare challenge/head_on challenge/crossing4 \\
        --controllers lbcs,cbf,orca,apf --seeds 0:20 --backend mujoco --workers 4 --out DIR

CrowdNav's test script over seeds: every scenario x controller x seed is one run; each seed
regenerates every generated swarm (`study.grid`), the same swarms for every controller, and a
controller replaces only `controller.kind` (with that kind's default parameters unless the
file itself names that kind and its parameters). The boids keep their own law. Runs go
through the study parts: the resumable row store, the local or Ray engine, Wilson intervals.
MuJoCo runs skip the ode reference (no tracking error is reported here).

Outputs in `--out DIR` (default `renders/compare/`):
- `compare.csv`: one row per scenario x controller x seed, keyed by them; `act_us` and
  `wall_s` (last) are the only cells that depend on the machine;
- `compare.json`: what the study is (a rerun of the same command resumes, more seeds too);
- `summary.json` and `summary.md`: per scenario x controller the success rate and its 95 %
  Wilson interval, the collision, timeout and diverged rates (each with its interval),
  quantiles (5, 50, 95 %) of time to target, path length, min clearance, discomfort, stall
  time, control effort, max v/v_max and the controller's compute per step;
- `paths_<scenario>.png` (every controller's paths on one top view, each seed faint, the
  median run by path length strong; from the kept runs' trajectories),
  `success_<scenario>.png` (per controller its runs as points and its success rate with the
  Wilson interval) and `time_vs_clearance_<scenario>.png` (each run's time to target against
  its min clearance);
- `index.html`: the study's page (`study.index_page`): the summary's columns with units, the
  plots, and a runs table that sorts and filters, linking `runs/<scenario>_<controller>_
  seed<S>/report.html` of every kept run (every run by default; `--keep-runs failed` or
  `none` keep fewer).

A run's outcome: `success` (every check of `run` passed), `collision` (a car's protective disk
touched a boid, a car or a wall: the run stopped on that overlap, a clearance <= 0 or a MuJoCo
contact), `integrator_failure` (the integrator's step fell below its floor: never counted
against a controller), `diverged` (the run stopped early for another reason: a speed bound
crossed, the boids' own barriers), `timeout` (it ran to the end without a collision, a car
is not at its target) or `other` (another check failed, e.g. |v| reached v_max on MuJoCo).
Per-run metrics (report.json `cars`): time to target is the last car's arrival (every car
reached), path length, discomfort (fraction of steps with clearance < 0.2 to a boid or another
car), stall time (|v| < 0.05 away from the target) and control effort (integral of
|(v', w')|^2) are averages over the cars; `act_us` is the controller's mean `act` time, empty
where it does not act once per step (lbcs on ode integrates its law at every integrator stage).
"""

from __future__ import annotations

import argparse
import hashlib
import math
import re
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..outputs import OutputDir, atomic_write_file, atomic_write_json
from ..policies import check_available
from ..report.outcomes import CLEARANCES, OUTCOMES, run_outcome
from ..resources import default_output_root, resolve_scenario
from ..scenario.kinds import KINDS, VARIANTS
from ..scenario.seeding import seeded_raw
from ..scenario.spec import (
    MAPPINGS,
    load_scenario_data,
    read_scenario_text,
    scenario_from_dict,
)
from . import command
from .batch import Batch
from .errors import StudyError
from .grid import parse_controllers, parse_seeds, with_controller
from .index_page import StudyPage, pct, run_links, with_interval, write_index
from .plots import plot_paths, plot_success, plot_time_vs_clearance
from .runs import (
    DEFAULT_KEEP,
    NUMERICS_COLUMNS,
    cell,
    kept_cell,
    numerics_cells,
    run_folder,
    run_report,
)
from .stats import (
    QUANTILES,
    convergence_counts,
    failure_kinds,
    floats,
    missed_counts,
    quantiles,
    wilson_interval,
)
from .store import RowStore, fingerprint

CSV_NAME, SPEC_NAME = "compare.csv", "compare.json"
FILES = command.StudyFiles(CSV_NAME, SPEC_NAME)
SUMMARY_NAME, MARKDOWN_NAME = "summary.json", "summary.md"
SPEC_VERSION = 1
KEY = (("scenario", str), ("controller", str), ("seed", int))
METRICS = ("outcome", "passed", "complete", "time_to_target", "path_length", "min_clearance",
           "discomfort", "stall_time", "control_effort", "max_speed_ratio", "qp_slack_active",
           "qp_failed", *NUMERICS_COLUMNS, "failure", "missed", "act_us", "wall_s")
HEADER = [name for name, _ in KEY] + list(METRICS)
SUMMARY_METRICS = ("time_to_target", "path_length", "min_clearance", "discomfort",
                   "stall_time", "control_effort", "max_speed_ratio", "L_rises", "act_us")
# The page's columns of a block's metrics: (column, label with unit, digits).
PAGE_METRICS = (("time_to_target", "time to target [s]", 1),
                ("min_clearance", "min clearance [m]", 3),
                ("L_rises", "L rises [control steps]", 0), ("path_length", "path length [m]", 1),
                ("discomfort", "discomfort [fraction of time]", 3),
                ("stall_time", "stall time [s]", 1),
                ("control_effort", "control effort [integral |(v', w')|^2]", 1),
                ("max_speed_ratio", "max |v| / v_max", 2), ("act_us", "compute per step [us]", 0))
# The runs table's metric columns: (CSV column, label with unit).
RUN_METRICS = (("time_to_target", "time to target [s]"), ("min_clearance", "min clearance [m]"),
               ("L_rises", "L rises"), ("path_length", "path length [m]"),
               ("max_speed_ratio", "max |v|/v_max"))


# ---------------------------------------------------------------------------------------------
# The plan: scenarios x controllers x seeds, every scenario validated up front


@dataclass(frozen=True)
class ScenarioEntry:
    name: str
    source: str
    sha256: str
    raw: dict


@dataclass
class Plan:
    """A comparison: its scenarios, controllers and seeds, the tasks and the fingerprint."""

    scenarios: list[ScenarioEntry]
    controllers: list[str]
    seeds: range
    backend: str
    mapping: str | None
    tasks: list[dict] = field(default_factory=list)
    redraws: int = 0
    fingerprint: str = ""


def build_plan(paths: Sequence[str | Path], controllers: Sequence[str], seeds: range,
               backend: str, mapping: str | None = None) -> Plan:
    """Load every scenario, drive it by every controller under every seed; validate all."""
    for kind in controllers:
        check_available(VARIANTS[kind][0] if kind in VARIANTS else kind, "--controllers")
    entries: list[ScenarioEntry] = []
    for path in paths:
        path = Path(path)
        source = str(path)
        text = read_scenario_text(path)
        raw = load_scenario_data(text, source)
        base = scenario_from_dict(raw, source, default_name=path.stem)  # validates a copy
        if base.name in [entry.name for entry in entries]:
            raise StudyError(f"{source}: a second scenario named {base.name!r} (names identify "
                             "the rows: give each scenario its own name)")
        raw.setdefault("name", base.name)
        entries.append(ScenarioEntry(base.name, source,
                                     hashlib.sha256(text.encode("utf-8")).hexdigest(), raw))
    plan = Plan(scenarios=entries, controllers=list(controllers), seeds=seeds, backend=backend,
                mapping=mapping)
    for entry in entries:
        for kind in controllers:
            edited = with_controller(entry.raw, kind, mapping)
            scenario_from_dict(edited, entry.source, entry.name)
            for seed in seeds:
                seeded, attempt = seeded_raw(edited, seed, 0.0, entry.source)
                plan.redraws += attempt
                plan.tasks.append({"raw": seeded, "source": entry.source, "backend": backend,
                                   "scenario": entry.name, "controller": kind, "seed": seed})
    plan.fingerprint = fingerprint({
        "scenarios": [[entry.name, entry.sha256] for entry in entries],
        "controllers": plan.controllers, "backend": backend, "mapping": mapping,
        "header": HEADER, "version": SPEC_VERSION})
    return plan


# ---------------------------------------------------------------------------------------------
# One run -> one row


def run_task(task: dict) -> dict:
    """Run one scenario x controller x seed; its CSV row as strings (a crash is a row too),
    with the run to keep (runs.kept_cell)."""

    start = time.perf_counter()
    row = {"scenario": task["scenario"], "controller": task["controller"],
           "seed": str(task["seed"])}
    try:
        scenario = scenario_from_dict(task["raw"], task["source"], task["scenario"])
        report, kept = run_report(scenario, task["backend"], task.get("convergence", False),
                                  with_reference=False, keep=task.get("keep"))
        wall = time.perf_counter() - start
        to_keep = kept_cell(kept)
    except Exception as err:  # a run that crashed is a failed run, reported in its row
        return {**row, "outcome": "other", "passed": "false", "complete": "false",
                "failure": f"error: {type(err).__name__}: {err}".splitlines()[0],
                "wall_s": cell(time.perf_counter() - start)}
    return {**row, **report_cells(report), "wall_s": cell(wall), **to_keep}


def report_cells(report: dict) -> dict[str, str]:
    """The metric cells of one run's report.json (module docstring), without `wall_s`."""
    cars = report["cars"]
    clearances = [car[key] for car in cars for key in CLEARANCES if car[key] is not None]
    reached = all(car["reached"] for car in cars)
    qp = (report.get("controller") or {}).get("qp") or {}
    act = report["timing"].get("controller_act") or {}
    acted = act.get("calls", 0) >= report["timing"]["steps"] and act.get("per_call_s")
    return {
        "outcome": run_outcome(report),
        "passed": cell(report["passed"]),
        "complete": cell(report["complete"]),
        "time_to_target": cell(max(car["time_to_target"] for car in cars) if reached else None),
        "path_length": cell(_mean(car["path_length"] for car in cars)),
        "min_clearance": cell(min(clearances) if clearances else None),
        "discomfort": cell(_mean(car["discomfort"] for car in cars)),
        "stall_time": cell(_mean(car["stall_time"] for car in cars)),
        "control_effort": cell(_mean(car["control_effort"] for car in cars)),
        "max_speed_ratio": cell(max(car["max_speed_ratio"] for car in cars)),
        "qp_slack_active": cell(qp.get("slack_active")),
        "qp_failed": cell(qp.get("failed")),
        **numerics_cells(report),
        "failure": report["failures"][0] if report["failures"] else "",
        "missed": ";".join(car["failure_kind"] for car in cars if car["failure_kind"]),
        "act_us": cell(1e6 * act["per_call_s"] if acted else None),
    }


def _mean(values: Any) -> float:
    values = list(values)
    return sum(values) / len(values)


# ---------------------------------------------------------------------------------------------
# Summary, tables and plots


def summarize_block(rows: Sequence[dict[str, str]]) -> dict[str, Any]:
    """One scenario x controller: outcome rates with Wilson intervals, metric quantiles."""
    n = len(rows)
    kinds = [row["outcome"] for row in rows]
    block: dict[str, Any] = {"runs": n}
    for kind in OUTCOMES:
        interval = wilson_interval(kinds.count(kind), n)
        block[f"{kind}_rate"] = kinds.count(kind) / n if n else None
        block[f"{kind}_wilson_95"] = list(interval) if interval else None
    block["wilson_95"] = block["success_wilson_95"]  # the name study.plots reads
    for column in SUMMARY_METRICS:
        block[column] = quantiles(floats(rows, column))
    block["qp_slack_active_steps"] = sum(int(v) for v in floats(rows, "qp_slack_active"))
    block["qp_failed_steps"] = sum(int(v) for v in floats(rows, "qp_failed"))
    block["failures"] = failure_kinds(rows)
    block["missed_target"] = missed_counts(row.get("missed", "") for row in rows)
    block.update(convergence_counts(rows))
    return block


def summarize(plan: Plan, rows: dict[tuple, dict[str, str]]) -> dict[str, Any]:
    """The blocks of every scenario x controller over the plan's seeds."""
    blocks = []
    for entry in plan.scenarios:
        for kind in plan.controllers:
            mine = [rows[(entry.name, kind, seed)] for seed in plan.seeds
                    if (entry.name, kind, seed) in rows]
            blocks.append({"scenario": entry.name, "controller": kind,
                           **summarize_block(mine)})
    return {"scenarios": [entry.name for entry in plan.scenarios],
            "sources": [entry.source for entry in plan.scenarios],
            "controllers": plan.controllers, "backend": plan.backend, "mapping": plan.mapping,
            "seeds": f"{plan.seeds.start}:{plan.seeds.stop}", "start_redraws": plan.redraws,
            "quantiles": list(QUANTILES), "blocks": blocks}


def format_markdown(summary: dict) -> str:
    """summary.md: one table per scenario, a row per controller (medians [5 %, 95 %])."""
    lines = [f"# compare: {', '.join(summary['controllers'])} on {summary['backend']}"
             + (f" ({summary['mapping']})" if summary["mapping"] else "")
             + f", seeds {summary['seeds']}", ""]
    header = ("| controller | success [95 % CI] | collision | timeout | diverged | integrator "
              "| time to target | path | min clearance | discomfort | stall s | effort | "
              "max v/vmax | act us |")
    for name in summary["scenarios"]:
        lines += [f"## {name}", "", header, "|" + "---|" * 14]
        for block in summary["blocks"]:
            if block["scenario"] != name:
                continue
            low, high = block["wilson_95"] or (math.nan, math.nan)
            lines.append(
                f"| {block['controller']} | {_pct(block['success_rate'])} "
                f"[{_pct(low)}, {_pct(high)}] | {_pct(block['collision_rate'])} | "
                f"{_pct(block['timeout_rate'])} | {_pct(block['diverged_rate'])} | "
                f"{_pct(block['integrator_failure_rate'])} | "
                + " | ".join(_median(block[column], digits) for column, digits in (
                    ("time_to_target", 1), ("path_length", 1), ("min_clearance", 3),
                    ("discomfort", 3), ("stall_time", 1), ("control_effort", 1),
                    ("max_speed_ratio", 2), ("act_us", 0))) + " |")
        lines.append("")
    lines.append("Rates over the runs (n per row: the seeds); metrics: median [5 %, 95 %] over "
                 "the runs that have them (time to target: runs where every car arrived).")
    return "\n".join(lines) + "\n"


def format_console(summary: dict) -> str:
    """The console table: a line per scenario x controller."""
    lines = [f"compare [{summary['backend']}]: seeds {summary['seeds']}"]
    for block in summary["blocks"]:
        low, high = block["wilson_95"] or (math.nan, math.nan)
        lines.append(f"  {block['scenario']:<18} {block['controller']:<5} success "
                     f"{_pct(block['success_rate'])} [{_pct(low)}, {_pct(high)}] of "
                     f"{block['runs']}, collision {_pct(block['collision_rate'])}, timeout "
                     f"{_pct(block['timeout_rate'])}, time "
                     f"{_median(block['time_to_target'], 1)}")
    return "\n".join(lines)


def plot_names(name: str) -> tuple[str, str, str]:
    """The plot files of one scenario: paths, success, time vs clearance."""
    slug = re.sub(r"[^A-Za-z0-9_.-]+", "_", name)
    return f"paths_{slug}.png", f"success_{slug}.png", f"time_vs_clearance_{slug}.png"


def write_plots(plan: Plan, summary: dict, rows: dict[tuple, dict[str, str]],
                out: OutputDir, tasks: Sequence[dict] = ()) -> list[str]:
    """Per scenario: every controller's paths (from the kept runs of `tasks`; none kept: no
    figure), success with its interval per controller, and time vs clearance; the files
    written."""
    written = []
    for entry in plan.scenarios:
        paths_png, success, scatter = plot_names(entry.name)
        scenario = scenario_from_dict(entry.raw, entry.source, entry.name)
        groups = {kind: [rows[(entry.name, kind, s)] for s in plan.seeds
                         if (entry.name, kind, s) in rows] for kind in plan.controllers}
        paths = kept_paths(out, [t for t in tasks if t["scenario"] == entry.name], rows)
        if paths:
            kept = sum(len(runs) for runs in paths.values())
            total = len(plan.controllers) * len(plan.seeds)
            which = "every run" if kept == total else f"the {kept} kept runs of {total}"
            plot_paths(out.file(paths_png), scenario, paths, title=f"{entry.name} "
                       f"[{plan.backend}]: paths of {which}, the median strong")
            written.append(paths_png)
        blocks = [b for b in summary["blocks"] if b["scenario"] == entry.name]
        plot_success(out.file(success), plan.controllers, blocks,
                     {kind: [row["outcome"] == "success" for row in mine]
                      for kind, mine in groups.items()},
                     title=f"{entry.name} [{plan.backend}], {len(plan.seeds)} seeds")
        plot_time_vs_clearance(out.file(scatter), groups, duration=float(scenario.duration),
                               title=f"{entry.name} [{plan.backend}]")
        written += [success, scatter]
    return written


def kept_paths(out: OutputDir, tasks: Sequence[dict], rows: dict[tuple, dict[str, str]]
               ) -> dict[str, list[tuple[Any, bool]]]:
    """Per controller, (cars' xy (T, m, 2), is_median) of each run of `tasks` whose kept
    folder holds its trajectory.npz; the median run is the one of median path length (the
    lower one of an even count)."""
    import numpy as np

    found: dict[str, list[tuple[float, Any]]] = {}
    for task in tasks:
        folder = run_folder(task)
        npz = out.path / folder / "trajectory.npz" if folder else None
        row = rows.get((task["scenario"], task["controller"], task["seed"]))
        if npz is None or row is None or not npz.is_file():
            continue
        with np.load(npz) as data:
            xy = data["cars"][:, :, :2]
        length = float(row["path_length"]) if row.get("path_length") else math.inf
        found.setdefault(task["controller"], []).append((length, xy))
    paths = {}
    for kind, runs in found.items():
        order = sorted(range(len(runs)), key=lambda i: runs[i][0])
        median = order[(len(order) - 1) // 2]
        paths[kind] = [(xy, i == median) for i, (_, xy) in enumerate(runs)]
    return paths


def write_page(plan: Plan, summary: dict, rows: dict[tuple, dict[str, str]],
               tasks: list[dict], out: OutputDir, store: RowStore,
               plots: Sequence[str] = ()) -> None:
    """index.html: a row per scenario x controller, the plots, the failures, every run."""
    table = [[block["scenario"], block["controller"], str(block["runs"]),
              with_interval(block["success_rate"], block["success_wilson_95"]),
              with_interval(block["collision_rate"], block["collision_wilson_95"]),
              _missed(block),
              *(_median(block[column], digits) for column, _, digits in PAGE_METRICS),
              pct(block["diverged_rate"]), pct(block["integrator_failure_rate"])]
             for block in summary["blocks"]]
    page = StudyPage(
        title=f"compare: {', '.join(plan.controllers)} [{plan.backend}]",
        facts=[("scenarios", ", ".join(f"{e.name} ({e.source})" for e in plan.scenarios)),
               ("controllers", ", ".join(plan.controllers)),
               ("backend", plan.backend + (f", mapping {plan.mapping}" if plan.mapping else "")),
               ("seeds", summary["seeds"])],
        header=["scenario", "controller", "runs", "success [95 % Wilson]",
                "collision [95 % Wilson]", "short of a target at the end (why)",
                *(label for _, label, _ in PAGE_METRICS), "diverged", "integrator failure"],
        table=table, plots=plots,
        files=[CSV_NAME, SUMMARY_NAME, MARKDOWN_NAME, SPEC_NAME],
        notes=["Rates over the runs (n: the seeds); metrics: median [5 %, 95 %] over the runs "
               "that have them (time to target: runs where every car arrived). L rises: "
               "control steps at which the Lyapunov function L rose (Theorem 2 says none; "
               "under escape, the L of the mode in force)."])
    ordered = [(key, rows[key]) for e in plan.scenarios for kind in plan.controllers
               for seed in plan.seeds if (key := (e.name, kind, seed)) in rows]
    write_index(out, page, ordered, [name for name, _ in KEY], outcome_label,
                run_links(out, tasks, store.key_of), metrics=RUN_METRICS)


def outcome_label(row: dict[str, str]) -> str:
    """A run's outcome as the page names it: a `timeout` says why its cars missed (`held`,
    `slow`, ...: report.json's failure kinds), not only that time ran out."""
    if row["outcome"] == "timeout" and row.get("missed"):
        return "missed: " + ", ".join(dict.fromkeys(row["missed"].split(";")))
    return row["outcome"]


def _missed(block: dict) -> str:
    """The timeout rate with how its cars missed: `50 % (cars held 2, slow 1)`."""
    kinds = block.get("missed_target") or {}
    return pct(block["timeout_rate"]) + (" (cars " + ", ".join(f"{kind} {count}" for kind, count
                                                          in kinds.items()) + ")"
                                         if kinds and block["timeout_rate"] else "")


def _pct(value: float | None) -> str:
    return "-" if value is None or not math.isfinite(value) else f"{100 * value:.0f} %"


def _median(q: dict[str, float] | None, digits: int) -> str:
    if not q:
        return "-"
    return f"{q['q0.5']:.{digits}f} [{q['q0.05']:.{digits}f}, {q['q0.95']:.{digits}f}]"


# ---------------------------------------------------------------------------------------------
# Running a plan


def run_compare(plan: Plan, out: OutputDir, engine: str = "local", workers: int | None = None,
                ray_address: str | None = None, progress: bool | None = None,
                should_stop: Callable[[], str | None] | None = None,
                keep: str = DEFAULT_KEEP) -> Batch:
    """Run the missing runs of `plan` into `out`; then the summary, tables, plots and
    index.html. `keep`: which runs keep their folder (runs.KEEP_CHOICES)."""
    store = command.open_store(out, FILES, plan.fingerprint, HEADER, KEY, {
        "scenarios": [e.name for e in plan.scenarios],
        "sources": [e.source for e in plan.scenarios], "controllers": plan.controllers,
        "backend": plan.backend, "mapping": plan.mapping,
        "seeds": f"{plan.seeds.start}:{plan.seeds.stop}"},
        "a different comparison (scenarios, controllers, backend or mapping changed)")
    tasks = command.with_keep(out, keep, plan.tasks, lambda task: (
        task["scenario"], task["controller"], f"seed{task['seed']}"))

    def finish(batch: Batch) -> dict:
        summary = summarize(plan, store.rows)
        run_wall = sum(floats([store.rows[store.key_of(t)] for t in tasks], "wall_s"))
        summary["timing"] = command.timing(batch, engine, workers, runs_wall_s=run_wall)
        atomic_write_json(out.file(SUMMARY_NAME), summary)
        atomic_write_file(out.file(MARKDOWN_NAME),
                          lambda tmp: tmp.write_text(format_markdown(summary), encoding="utf-8"))
        plots = write_plots(plan, summary, store.rows, out, tasks)
        write_page(plan, summary, store.rows, tasks, out, store, plots)
        return summary

    return command.run_study(run_task, tasks, store, f"compare [{plan.backend}]", finish,
                             engine=engine, workers=workers, ray_address=ray_address,
                             progress=progress, should_stop=should_stop)


# ---------------------------------------------------------------------------------------------
# Command line


def cmd_compare(args: argparse.Namespace) -> int:
    """The `compare` command: exit 0 completed, 1 an engine broke, 2 bad input, 130/143."""
    return command.guarded(_cmd_compare, args)


def _cmd_compare(args: argparse.Namespace) -> int:
    seeds = parse_seeds(args.seeds)
    controllers = parse_controllers(args.controllers)
    command.check_options(args)
    plan = command.with_convergence(
        build_plan([resolve_scenario(name) for name in args.scenarios], controllers, seeds,
                   args.backend, args.mapping), args.convergence)
    out = command.prepare_out(args, default_output_root() / "compare", CSV_NAME, SPEC_NAME,
                              plan.fingerprint, claim_parent=False)
    return command.run_command(args, run_compare, plan, out, "comparison", format_console)


def add_compare_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Register `compare` on the CLI's sub-command parsers (handler: cmd_compare)."""
    compare = subparsers.add_parser(
        "compare", help="controllers side by side: scenarios x controllers x seeds",
        description="Run every SCENARIO under every controller for every seed (the same "
        "swarms for every controller); writes DIR/compare.csv (a row per run), "
        "DIR/summary.json and DIR/summary.md (success rate with 95 % Wilson interval, "
        "collision and timeout rates, time to target, path length, clearance, discomfort, "
        "stall time, control effort, compute per step), plots, DIR/index.html and DIR/runs/ "
        "(the failed runs' folders; every run's with --keep-runs). Rerunning resumes. Exit 0 "
        "completed (whatever the runs found), 2 bad input, 130/143 interrupted.")
    compare.add_argument("scenarios", nargs="+", metavar="SCENARIO",
                         help="scenario YAML files or names of bundled scenarios")
    compare.add_argument("--controllers", default=",".join(KINDS), metavar="K1,K2,...",
                         help=f"controller kinds (default {','.join(KINDS)}) or named variants "
                         "(" + ", ".join(f"{name}: {kind} with params {{preset: {preset}}}"
                                         for name, (kind, preset) in VARIANTS.items())
                         + "); cbf and orca need pip install 'lbcs_mujoco[baselines]'")
    command.add_seeds_option(compare, "0:10")
    compare.add_argument("--backend", choices=("mujoco", "ode"), default="mujoco",
                         help="physics (mujoco, default) or the ideal ODE model (ode)")
    compare.add_argument("--mapping", choices=MAPPINGS,
                         help="sigma-to-actuator mapping on mujoco (overrides the scenarios)")
    command.add_batch_options(compare, "renders/compare/", "a different comparison")
    compare.set_defaults(handler=cmd_compare)
    return compare
