"""The `sweep` study: one scenario, a grid of key-path edits, many seeds.

    python -m lbcs_mujoco sweep scenarios/single_car.yaml --seeds 0:100 \\
        --vary cars[0].gains.delta=3,10 --backend ode --workers 2
    python -m lbcs_mujoco sweep ... --engine ray --ray-address ray://head:10001

Every run depends only on its fully specified raw scenario dict and its seed, never on the
engine or the worker count. The sweep is the full grid of `--vary` values (`study.grid`)
times the seeds; each seed regenerates every generated swarm and `--jitter R` moves the car
starts. Every grid point and every (grid point, seed) scenario is validated before anything
runs; bad key paths or values exit 2 with the same one-line message as `validate`.

Outputs in `--out DIR` (default `renders/<name>/sweep/`): `sweep.csv` (one row per run,
keyed by (point, seed), appended and fsynced as runs finish, sorted by grid point and seed
when the sweep completes; `wall_s` is the last column and the only one that depends on the
machine), `sweep.json` (what the sweep is, so a rerun can tell it is the same sweep),
`summary.json` (per grid point: the success rate and its 95 % Wilson interval, collision
rate, quantiles of time to target and min clearance), PNG plots, `index.html` (the study's
page: `study.index_page`) and `runs/point<P>_seed<S>/` for each kept run (the failed ones;
every one with `--keep-runs`: `study.runs`). Rerunning the same command resumes: rows
already in the CSV are kept and only missing runs run.
"""

from __future__ import annotations

import argparse
import hashlib
import math
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..outputs import OutputDir, atomic_write_json
from ..policies import check_available
from ..resources import default_output_root, resolve_scenario
from ..scenario.seeding import seeded_raw
from ..scenario.spec import load_scenario_data, read_scenario_text, scenario_from_dict
from . import command
from .batch import Batch
from .errors import StudyError
from .grid import Vary, grid_points, parse_seeds, parse_vary, value_text
from .index_page import StudyPage, run_links, with_interval, write_index
from .plots import plot_histogram, plot_rates
from .runs import DEFAULT_KEEP, run_cells, run_columns
from .stats import QUANTILES, floats, outcome, outcome_rates, summarize_group
from .store import RowStore, fingerprint

CSV_NAME, SPEC_NAME, SUMMARY_NAME = "sweep.csv", "sweep.json", "summary.json"
FILES = command.StudyFiles(CSV_NAME, SPEC_NAME)
HIST_NAME = "min_clearance_hist.png"
SPEC_VERSION = 1
KEY = (("point", int), ("seed", int))


# ---------------------------------------------------------------------------------------------
# The plan: grid points x seeds, every scenario validated up front


@dataclass
class Plan:
    """A sweep: its grid points (key -> value text), the tasks (grid point x seed) and the
    fingerprint a rerun compares."""

    source: str
    name: str
    backend: str
    varies: list[Vary]
    seeds: range
    jitter: float
    points: list[dict[str, str]]
    car_names: list[str]
    tasks: list[dict] = field(default_factory=list)
    redraws: int = 0
    fingerprint: str = ""

    @property
    def header(self) -> list[str]:
        """The CSV columns: identity, the varied keys, then the run's metric columns."""
        return ["point", "seed", *[v.key for v in self.varies], *run_columns(self.car_names)]


def build_plan(path: str | Path, seeds: range, varies: list[Vary], backend: str,
               jitter: float = 0.0, controller: str | None = None) -> Plan:
    """Load the YAML, apply every grid point's edits and every seed; validate everything.
    `controller` (--controller) drives the cars by that kind with its default parameters."""
    path = Path(path)
    source = str(path)
    text = read_scenario_text(path)
    raw = load_scenario_data(text, source)
    base = scenario_from_dict(raw, source, default_name=path.stem)  # the file itself is valid
    if controller:
        base = base.with_controller(controller)
        raw = base.raw
    check_available(base.controller.kind, source)  # a missing extra: exit 2 before any run
    points: list[dict[str, str]] = []
    point_raws: list[dict] = []
    car_names: list[str] = []
    for values, edited in grid_points(raw, varies, source, base.name):
        scenario = scenario_from_dict(edited, source, base.name)
        for name in scenario.cars.names:
            if name not in car_names:
                car_names.append(name)
        points.append(values)
        point_raws.append(edited)
    plan = Plan(source=source, name=base.name, backend=backend, varies=varies, seeds=seeds,
                jitter=jitter, points=points, car_names=car_names)
    for point, edited in enumerate(point_raws):
        for seed in seeds:
            seeded, attempt = seeded_raw(edited, seed, jitter, source)
            plan.redraws += attempt
            plan.tasks.append({"raw": seeded, "source": source, "backend": backend,
                               "point": point, "seed": seed, "values": points[point]})
    plan.fingerprint = fingerprint({
        "scenario_sha256": hashlib.sha256(text.encode("utf-8")).hexdigest(),
        "backend": plan.backend, "jitter": plan.jitter,
        "vary": [[v.key, [value_text(x) for x in v.values]] for v in plan.varies],
        "header": plan.header, "version": SPEC_VERSION,
        **({"controller": controller} if controller else {})})
    return plan


def run_task(task: dict) -> dict:
    """Run one (grid point, seed) and return its CSV row as a dict of strings."""
    return {"point": str(task["point"]), "seed": str(task["seed"]), **task["values"],
            **run_cells(task["raw"], task["source"], task["backend"],
                        task.get("convergence", False), task.get("keep"))}


# ---------------------------------------------------------------------------------------------
# Summary and plots


def _selected(plan: Plan, rows: dict[tuple, dict[str, str]]) -> list[dict[str, str]]:
    """The plan's rows, in (grid point, seed) order (a folder may hold more seeds)."""
    return [rows[(p, s)] for p in range(len(plan.points)) for s in plan.seeds
            if (p, s) in rows]


def summarize(plan: Plan, rows: dict[tuple, dict[str, str]]) -> dict[str, Any]:
    """Per grid point: success rate, Wilson 95 % interval, collision rate and quantiles."""
    points = []
    for point, values in enumerate(plan.points):
        mine = [rows[(point, seed)] for seed in plan.seeds if (point, seed) in rows]
        points.append({"point": point, "values": values,
                       **summarize_group(mine, plan.car_names)})
    everything = _selected(plan, rows)
    return {
        "scenario": plan.name, "source": plan.source, "backend": plan.backend,
        "seeds": f"{plan.seeds.start}:{plan.seeds.stop}", "jitter": plan.jitter,
        "vary": {v.key: [value_text(x) for x in v.values] for v in plan.varies},
        "runs": len(everything), "planned_runs": len(plan.tasks),
        "complete": len(everything) == len(plan.tasks), "start_redraws": plan.redraws,
        "overall": outcome_rates(everything), "quantiles": list(QUANTILES), "points": points,
    }


def plot_files(plan: Plan) -> list[str]:
    """The success plots' file names: one per varied key (success.png without --vary)."""
    return [f"success_{_slug(v.key)}.png" for v in plan.varies] or ["success.png"]


def write_plots(plan: Plan, rows: dict[tuple, dict[str, str]], out: OutputDir) -> None:
    """Success against each varied key's values, and the min-clearance histogram."""
    selected = _selected(plan, rows)
    title = f"{plan.name} [{plan.backend}]"
    varies = plan.varies or [Vary("all runs", (), ("all",))]
    for vary, name in zip(varies, plot_files(plan), strict=True):
        labels = [value_text(x) for x in vary.values]
        blocks = [outcome_rates([r for r in selected if r.get(vary.key, "all") == label])
                  for label in labels]
        plot_rates(out.file(name), vary.values, labels, blocks, xlabel=vary.key,
                   title=f"{title}, {len(plan.seeds)} seeds per point")
    values = floats(selected, "min_clearance")
    plot_histogram(out.file(HIST_NAME), values,
                   xlabel="min clearance over the run (protective disks)",
                   title=f"{title}, {len(values)} runs")


def write_page(plan: Plan, summary: dict[str, Any], rows: dict[tuple, dict[str, str]],
               tasks: list[dict], out: OutputDir, store: RowStore) -> None:
    """index.html: the table per grid point, the plots, the failures, a link per kept run."""
    keys = [v.key for v in plan.varies]
    table = [[*(block["values"][k] for k in keys), str(block["runs"]),
              with_interval(block["success_rate"], block["wilson_95"]),
              with_interval(block["collision_rate"], None), str(block["failed_runs"])]
             for block in summary["points"]]
    page = StudyPage(
        title=f"sweep of {plan.name} [{plan.backend}]",
        facts=[("scenario", plan.source), ("backend", plan.backend),
               ("seeds", summary["seeds"]), ("jitter", f"{plan.jitter:g}"),
               ("vary", "; ".join(f"{k} = {', '.join(v)}" for k, v in summary["vary"].items())
                or "(none)"), ("runs", f"{summary['runs']} of {summary['planned_runs']}")],
        header=[*keys, "runs", "success [95 % Wilson]", "collision", "failed runs"],
        table=table, plots=[*plot_files(plan), HIST_NAME],
        files=[CSV_NAME, SUMMARY_NAME, SPEC_NAME])
    ordered = [((p, s), rows[(p, s)]) for p in range(len(plan.points)) for s in plan.seeds
               if (p, s) in rows]
    write_index(out, page, ordered, ["point", *keys, "seed"], outcome,
                run_links(out, tasks, store.key_of))


def _slug(key: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", key.replace("[", "_").replace("]", "")).strip("_")


# ---------------------------------------------------------------------------------------------
# Running a plan


def run_sweep(plan: Plan, out: OutputDir, engine: str = "local", workers: int | None = None,
              ray_address: str | None = None, progress: bool | None = None,
              should_stop: Callable[[], str | None] | None = None,
              keep: str = DEFAULT_KEEP) -> Batch:
    """Run the missing runs of `plan` into `out`; writes CSV rows, then summary, plots and
    index.html. `keep`: which runs keep their folder (runs.KEEP_CHOICES)."""
    store = command.open_store(out, FILES, plan.fingerprint, plan.header, KEY, {
        "scenario": plan.name, "source": plan.source, "backend": plan.backend,
        "jitter": plan.jitter, "vary": {v.key: [value_text(x) for x in v.values]
                                        for v in plan.varies},
        "seeds": f"{plan.seeds.start}:{plan.seeds.stop}"},
        "a different sweep (scenario, backend, --vary or --jitter changed)")
    tasks = command.with_keep(out, keep, plan.tasks, lambda task: (
        f"point{task['point']}", f"seed{task['seed']}"))

    def finish(batch: Batch) -> dict:
        summary = summarize(plan, store.rows)
        rate = batch.ran / batch.wall_s if batch.ran and batch.wall_s else None
        summary["timing"] = command.timing(batch, engine, workers, runs_per_s=rate)
        atomic_write_json(out.file(SUMMARY_NAME), summary)
        write_plots(plan, store.rows, out)
        write_page(plan, summary, store.rows, tasks, out, store)
        return summary

    return command.run_study(run_task, tasks, store, f"sweep {plan.name} [{plan.backend}]",
                             finish, engine=engine, workers=workers, ray_address=ray_address,
                             progress=progress, should_stop=should_stop)


# ---------------------------------------------------------------------------------------------
# Command line


def cmd_sweep(args: argparse.Namespace) -> int:
    """The `sweep` command: exit 0 completed, 1 an engine broke, 2 bad input, 130/143 stopped."""
    return command.guarded(_cmd_sweep, args)


def _cmd_sweep(args: argparse.Namespace) -> int:
    seeds = parse_seeds(args.seeds)
    varies = [parse_vary(text) for text in args.vary]
    if args.jitter < 0 or not math.isfinite(args.jitter):
        raise StudyError(f"--jitter {args.jitter:g}: must be a finite radius >= 0")
    command.check_options(args)  # e.g. ray not installed: before anything is written
    plan = command.with_convergence(
        build_plan(resolve_scenario(args.scenario), seeds, varies, args.backend, args.jitter,
                   controller=args.controller), args.convergence)
    out = command.prepare_out(args, default_output_root() / plan.name / "sweep", CSV_NAME,
                              SPEC_NAME, plan.fingerprint)
    return command.run_command(args, run_sweep, plan, out, "sweep", format_summary)


def format_summary(summary: dict) -> str:
    """The console table: one line per grid point, then the rate of runs."""
    lines = [f"{summary['scenario']} [{summary['backend']}]: {summary['runs']} runs "
             f"(seeds {summary['seeds']}), {summary['timing']['ran']} run now"]
    for block in summary["points"]:
        values = ", ".join(f"{k}={v}" for k, v in block["values"].items()) or "all"
        interval = block["wilson_95"]
        shown = (f"[{interval[0]:.3f}, {interval[1]:.3f}]" if interval else "-")
        rate = block["success_rate"]
        collision = block["collision_rate"]
        lines.append(f"  {values}: success {rate:.3f} {shown} of {block['runs']}"
                     + ("" if collision is None else f", collisions {collision:.3f}"))
    rps = summary["timing"]["runs_per_s"]
    if rps:
        lines.append(f"{rps:.2f} runs/s ({summary['timing']['engine']})")
    return "\n".join(lines)


def add_sweep_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Register `sweep` on the CLI's sub-command parsers (handler: cmd_sweep)."""
    sweep = subparsers.add_parser(
        "sweep", help="Monte-Carlo sweep: a grid of --vary edits times many seeds",
        description="Run SCENARIO for every seed and every combination of --vary values, in "
        "parallel; writes DIR/sweep.csv (a row per run), DIR/summary.json (success rate with "
        "95 % Wilson interval, collision rate, quantiles per grid point), plots, DIR/index.html "
        "and DIR/runs/ (the failed runs' folders; every run's with --keep-runs). Rerunning "
        "the same command resumes. Exit 0 completed (whatever the runs found), 2 bad input, "
        "130/143 interrupted.")
    sweep.add_argument("scenario", help="scenario YAML file, or the name of a bundled one")
    command.add_seeds_option(sweep, "0:10")
    sweep.add_argument("--vary", action="append", default=[], metavar="KEY=V1,V2,...",
                       help="a key path into the scenario and its values, e.g. "
                       "cars[0].gains.delta=10,25,50 (repeatable; the sweep is the full grid)")
    sweep.add_argument("--jitter", type=float, default=0.0, metavar="R",
                       help="move each car's start x, y uniformly within radius R per seed")
    sweep.add_argument("--controller", metavar="KIND",
                       help="controller of the cars (lbcs, cbf, orca, apf) with its default "
                       "parameters (overrides the scenario's controller.kind)")
    sweep.add_argument("--backend", choices=("mujoco", "ode"), default="mujoco",
                       help="physics (mujoco, default) or the ideal ODE reference (ode)")
    command.add_batch_options(sweep, "renders/<name>/sweep/", "a different sweep")
    sweep.set_defaults(handler=cmd_sweep)
    return sweep
