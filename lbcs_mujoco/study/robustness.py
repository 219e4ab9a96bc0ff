"""The robustness study: how much of each fault a controller survives, over seeds.

    python -m lbcs_mujoco study robustness paper --seeds 0:20 --backend mujoco \\
        --faults sensor_noise.position=0,0.02,0.05,0.1 --faults actuation_delay=0,0.02,0.05 \\
        --controllers lbcs --mapping inverse-dynamics --out renders/paper/robustness

One fault at a time: for every `--faults NAME=L1,L2,...`, every level, every controller and
every seed, the scenario runs with `physics.faults.NAME` at that level and every other fault
as the file has them. A fault's neutral level (0, or 1 for `boid_speed_factor`) is the
fault-free run, the same for every fault: it runs once per controller and seed, filed under
the fault `(none)`. Each seed regenerates the generated swarms and the fault noise
(`scenario.seeding.apply_seed`), so two controllers at one level and seed meet the same swarm and
the same noise. NAME is a key of `physics.faults` (`actuation_delay`, `mass_error`,
`sensor_noise.position`, ...).

Outputs in `--out DIR` (default `renders/<name>/robustness/`): `robustness.csv` (one row per
fault x level x controller x seed, resumable like the sweep's), `robustness.json` (what the
study is), `summary.json` and `summary.md` (per fault, controller and level: the success,
collision, timeout and diverged rates with the success rate's 95 % Wilson interval, and the
break point: the first level whose success rate is below 90 %), one plot per fault
(`robustness_<NAME>.png`: success against the level, a curve per controller), `index.html`
(the study's page: `study.index_page`) and `runs/<fault>_<level>_<controller>_seed<S>/` for
each kept run (the failed ones; every one with `--keep-runs`: `study.runs`).
"""

from __future__ import annotations

import argparse
import hashlib
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..errors import EXIT_BAD_INPUT
from ..outputs import OutputDir, atomic_write_file, atomic_write_json
from ..resources import default_output_root, resolve_scenario
from ..scenario.faults import SENSOR_CHANNELS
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
from .grid import (
    parse_controllers,
    parse_key_path,
    parse_seeds,
    set_key_path,
    value_text,
    with_controller,
)
from .index_page import StudyPage, pct, run_links, with_interval, write_index
from .plots import plot_rate_curves
from .runs import DEFAULT_KEEP, run_cells, run_columns
from .stats import missed_kinds, outcome, outcome_rates
from .store import RowStore, fingerprint

CSV_NAME, SPEC_NAME, SUMMARY_NAME, REPORT_NAME = ("robustness.csv", "robustness.json",
                                                  "summary.json", "summary.md")
FILES = command.StudyFiles(CSV_NAME, SPEC_NAME)
SPEC_VERSION = 1
KEY = (("fault", str), ("level", float), ("controller", str), ("seed", int))
BREAK_SUCCESS = 0.9  # the break point: the first level whose success rate is below this
FAULT_NAMES = (*(f"sensor_noise.{c}" for c in SENSOR_CHANNELS), "actuation_delay",
               "actuation_noise", "mass_error", "inertia_error", "friction",
               "boid_speed_factor")
# The level at which a fault is off: those runs are the fault-free runs, the same for every
# fault, so they run once per controller and seed under the fault name NO_FAULT.
NEUTRAL = {name: 0.0 for name in FAULT_NAMES} | {"boid_speed_factor": 1.0}
NO_FAULT = "(none)"


@dataclass(frozen=True)
class FaultLevels:
    """One `--faults NAME=L1,L2,...`: a fault of physics.faults and its levels."""

    name: str
    levels: tuple[float, ...]


def parse_faults(text: str) -> FaultLevels:
    """`sensor_noise.position=0,0.02,0.05` -> FaultLevels; StudyError on anything else."""
    name, sep, values = text.partition("=")
    name = name.strip()
    if not sep or name not in FAULT_NAMES:
        raise StudyError(f"--faults {text!r}: expected NAME=L1,L2,... with NAME one of "
                         f"{', '.join(FAULT_NAMES)}")
    try:
        levels = tuple(float(v) for v in values.split(","))
    except ValueError:
        raise StudyError(f"--faults {text!r}: the levels must be numbers") from None
    if not levels or not all(math.isfinite(v) for v in levels):
        raise StudyError(f"--faults {text!r}: the levels must be finite numbers")
    if len(set(levels)) != len(levels):
        raise StudyError(f"--faults {text!r}: a level is given twice")
    return FaultLevels(name, tuple(sorted(levels)))


@dataclass
class Plan:
    """A robustness study: its faults and levels, controllers, seeds and every task."""

    source: str
    name: str
    backend: str
    mapping: str | None
    faults: list[FaultLevels]
    controllers: tuple[str, ...]
    seeds: range
    car_names: list[str]
    tasks: list[dict] = field(default_factory=list)
    fingerprint: str = ""

    @property
    def header(self) -> list[str]:
        return ["fault", "level", "controller", "seed", *run_columns(self.car_names)]


def build_plan(path: str | Path, seeds: range, faults: list[FaultLevels],
               controllers: Sequence[str], backend: str, mapping: str | None = None) -> Plan:
    """Every (fault, level, controller, seed) scenario, validated before anything runs."""
    path = Path(path)
    source = str(path)
    text = read_scenario_text(path)
    raw = load_scenario_data(text, source)
    base = scenario_from_dict(raw, source, default_name=path.stem)  # validates a copy
    names = [f.name for f in faults]
    if len(set(names)) != len(names):
        raise StudyError("--faults: a fault is given twice")
    plan = Plan(source=source, name=base.name, backend=backend, mapping=mapping,
                faults=faults, controllers=tuple(controllers), seeds=seeds,
                car_names=list(base.cars.names))
    neutral_done: set[str] = set()
    for fault in faults:
        tokens = parse_key_path(f"physics.faults.{fault.name}")
        for level in fault.levels:
            for kind in controllers:
                edited = _edited(raw, tokens, level, kind, mapping, source, base.name)
                scenario_from_dict(edited, source, base.name)  # exit 2 on a bad level
                name = _row_fault(fault.name, level)
                if name == NO_FAULT:
                    if kind in neutral_done:
                        continue
                    neutral_done.add(kind)
                for seed in seeds:
                    seeded, _ = seeded_raw(edited, seed, 0.0, source)
                    plan.tasks.append({"raw": seeded, "source": source, "backend": backend,
                                       "fault": name, "level": value_text(_row_level(name,
                                                                                     level)),
                                       "controller": kind, "seed": seed})
    plan.fingerprint = fingerprint({
        "scenario_sha256": hashlib.sha256(text.encode("utf-8")).hexdigest(),
        "backend": backend, "mapping": mapping, "controllers": list(controllers),
        "faults": [[f.name, list(f.levels)] for f in faults], "header": plan.header,
        "version": SPEC_VERSION})
    return plan


def _row_fault(name: str, level: float) -> str:
    """The fault a row is filed under: NO_FAULT at the fault's neutral level (the fault-free
    run, shared by every fault), else the fault's name."""
    return NO_FAULT if level == NEUTRAL[name] else name


def _row_level(filed: str, level: float) -> float:
    """The level a row is filed under: 0 for the shared fault-free runs."""
    return 0.0 if filed == NO_FAULT else level


def _edited(raw: dict, tokens: tuple, level: float, kind: str, mapping: str | None,
            source: str, name: str) -> dict:
    """`raw` driven by `kind` (grid.with_controller) with the fault at `level`."""
    edited = with_controller(raw, kind, mapping)
    set_key_path(edited, tokens, level, source)
    edited.setdefault("name", name)
    return edited


def run_task(task: dict) -> dict:
    """One (fault, level, controller, seed): its CSV row."""
    return {"fault": task["fault"], "level": task["level"], "controller": task["controller"],
            "seed": str(task["seed"]),
            **run_cells(task["raw"], task["source"], task["backend"],
                        task.get("convergence", False), task.get("keep"))}


def summarize(plan: Plan, rows: dict[tuple, dict[str, str]]) -> dict[str, Any]:
    """Per fault, controller and level: outcome rates and why cars missed their targets
    (`missed_target`: counts per failure kind); per fault and controller: the break
    point (the first level with success < BREAK_SUCCESS, None if none)."""
    faults = []
    for fault in plan.faults:
        curves = []
        for kind in plan.controllers:
            levels = []
            for level in fault.levels:
                filed = _row_fault(fault.name, level)
                mine = [rows[key] for seed in plan.seeds
                        if (key := (filed, _row_level(filed, level), kind, seed)) in rows]
                levels.append({"level": level, **outcome_rates(mine),
                               "missed_target": missed_kinds(mine, plan.car_names)})
            broken = [b["level"] for b in levels
                      if b["success_rate"] is not None and b["success_rate"] < BREAK_SUCCESS]
            curves.append({"controller": kind, "levels": levels,
                           "break_level": broken[0] if broken else None})
        faults.append({"fault": fault.name, "controllers": curves})
    return {"scenario": plan.name, "source": plan.source, "backend": plan.backend,
            "mapping": plan.mapping, "seeds": f"{plan.seeds.start}:{plan.seeds.stop}",
            "break_success": BREAK_SUCCESS, "runs": len(rows), "planned_runs": len(plan.tasks),
            "faults": faults}


def format_markdown(summary: dict[str, Any]) -> str:
    """summary.md: a table per fault, then the break points."""
    lines = [f"# Robustness of {summary['scenario']} [{summary['backend']}"
             + (f", {summary['mapping']}" if summary["mapping"] else "") + "]", "",
             f"Seeds {summary['seeds']} per level; success = every check passed. Break point: "
             f"the first level whose success rate is below {summary['break_success']:.0%}.", ""]
    for fault in summary["faults"]:
        lines += [f"## {fault['fault']}", "",
                  "| level | controller | success [95 % Wilson] | collision | timeout | "
                  "diverged | runs |", "|---|---|---|---|---|---|---|"]
        for curve in fault["controllers"]:
            for block in curve["levels"]:
                interval = block["wilson_95"]
                lines.append(
                    f"| {block['level']:g} | {curve['controller']} | "
                    f"{_rate(block['success_rate'])} "
                    + (f"[{interval[0]:.2f}, {interval[1]:.2f}]" if interval else "")
                    + f" | {_rate(block['collision_rate'])} | {_rate(block['timeout_rate'])} | "
                    f"{_rate(block['diverged_rate'])} | {block['runs']} |")
        lines.append("")
        for curve in fault["controllers"]:
            level = curve["break_level"]
            lines.append(f"- {curve['controller']}: "
                         + (f"breaks at {level:g}" if level is not None
                            else "holds at every level tried"))
        lines.append("")
    return "\n".join(lines)


def _rate(value: float | None) -> str:
    return "-" if value is None else f"{value:.2f}"


def write_plots(plan: Plan, summary: dict[str, Any], out: OutputDir) -> list[str]:
    names = []
    for fault in summary["faults"]:
        name = f"robustness_{fault['fault']}.png"
        series = {curve["controller"]: ([b["level"] for b in curve["levels"]], curve["levels"])
                  for curve in fault["controllers"]}
        plot_rate_curves(out.file(name), series, xlabel=f"physics.faults.{fault['fault']}",
                         title=f"{plan.name} [{plan.backend}], {len(plan.seeds)} seeds per "
                         "level")
        names.append(name)
    return names


def write_page(plan: Plan, summary: dict[str, Any], rows: dict[tuple, dict[str, str]],
               tasks: list[dict], out: OutputDir, store: RowStore) -> None:
    """index.html: a row per fault, controller and level, the plots, the failures, every run."""
    table = [[fault["fault"], curve["controller"], f"{block['level']:g}", str(block["runs"]),
              with_interval(block["success_rate"], block["wilson_95"]),
              pct(block["collision_rate"]), pct(block["timeout_rate"]),
              pct(block["diverged_rate"]),
              "-" if curve["break_level"] is None else f"{curve['break_level']:g}"]
             for fault in summary["faults"] for curve in fault["controllers"]
             for block in curve["levels"]]
    page = StudyPage(
        title=f"robustness of {plan.name} [{plan.backend}]",
        facts=[("scenario", plan.source),
               ("backend", plan.backend + (f", mapping {plan.mapping}" if plan.mapping else "")),
               ("controllers", ", ".join(plan.controllers)),
               ("faults", "; ".join(f"{f.name} = {', '.join(f'{x:g}' for x in f.levels)}"
                                    for f in plan.faults)),
               ("seeds", summary["seeds"])],
        header=["fault", "controller", "level", "runs", "success [95 % Wilson]", "collision",
                "timeout", "diverged", "break level"],
        table=table, plots=list(summary["plots"]),
        files=[CSV_NAME, SUMMARY_NAME, REPORT_NAME, SPEC_NAME],
        notes=[f"Break level: the first level whose success rate is below "
               f"{BREAK_SUCCESS:.0%}; the fault-free runs are filed under the fault {NO_FAULT} "
               "and count as every fault's neutral level."])
    write_index(out, page, sorted(rows.items()), [name for name, _ in KEY], outcome,
                run_links(out, tasks, store.key_of))


def run_robustness(plan: Plan, out: OutputDir, engine: str = "local",
                   workers: int | None = None, ray_address: str | None = None,
                   progress: bool | None = None,
                   should_stop: Callable[[], str | None] | None = None,
                   keep: str = DEFAULT_KEEP) -> Batch:
    """Run the plan's missing runs into `out`; then the summaries, plots and index.html.
    `keep`: which runs keep their folder (runs.KEEP_CHOICES)."""
    store = command.open_store(out, FILES, plan.fingerprint, plan.header, KEY, {
        "scenario": plan.name, "source": plan.source, "backend": plan.backend,
        "mapping": plan.mapping, "controllers": plan.controllers,
        "faults": {f.name: list(f.levels) for f in plan.faults},
        "seeds": f"{plan.seeds.start}:{plan.seeds.stop}"}, "a different robustness study")
    tasks = command.with_keep(out, keep, plan.tasks, lambda task: (
        task["fault"], task["level"], task["controller"], f"seed{task['seed']}"))

    def finish(batch: Batch) -> dict:
        summary = summarize(plan, store.rows)
        summary["timing"] = command.timing(batch, engine, workers)
        summary["plots"] = write_plots(plan, summary, out)
        atomic_write_json(out.file(SUMMARY_NAME), summary)
        text = format_markdown(summary)
        atomic_write_file(out.file(REPORT_NAME),
                          lambda tmp: Path(tmp).write_text(text, encoding="utf-8"))
        write_page(plan, summary, store.rows, tasks, out, store)
        return summary

    return command.run_study(run_task, tasks, store,
                             f"robustness {plan.name} [{plan.backend}]", finish,
                             engine=engine, workers=workers, ray_address=ray_address,
                             progress=progress, should_stop=should_stop)


# ---------------------------------------------------------------------------------------------
# Command line


def cmd_robustness(args: argparse.Namespace) -> int:
    """`study robustness`: exit 0 completed, 1 an engine broke, 2 bad input, 130/143 stopped."""
    return command.guarded(_cmd_robustness, args)


def _cmd_robustness(args: argparse.Namespace) -> int:
    if not args.faults:
        raise StudyError("--faults NAME=L1,L2,...: give at least one fault (e.g. "
                         "--faults sensor_noise.position=0,0.02,0.05)")
    command.check_options(args)
    plan = command.with_convergence(
        build_plan(resolve_scenario(args.scenario), parse_seeds(args.seeds),
                   [parse_faults(t) for t in args.faults], parse_controllers(args.controllers),
                   args.backend, args.mapping), args.convergence)
    out = command.prepare_out(args, default_output_root() / plan.name / "robustness", CSV_NAME,
                              SPEC_NAME, plan.fingerprint)
    return command.run_command(args, run_robustness, plan, out, "study", format_markdown)


def add_study_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Register `study` (with `robustness`) on the CLI's sub-command parsers."""
    study = subparsers.add_parser("study", help="studies over seeds: robustness",
                                  description="Studies that run a scenario over many seeds.")
    kinds = study.add_subparsers(title="studies", metavar="STUDY")
    robust = kinds.add_parser(
        "robustness", help="success against fault levels, per controller",
        description="For each --faults NAME=L1,L2,... (one fault at a time), each level, "
        "each controller and each seed, run SCENARIO with that fault; writes DIR/"
        "robustness.csv, summary.json, summary.md (rates with Wilson intervals, the level "
        "where success first drops below 90 %), a plot per fault, DIR/index.html and DIR/runs/ "
        "(the failed runs' folders; every run's with --keep-runs). Rerunning resumes.")
    robust.add_argument("scenario", help="scenario YAML file, or the name of a bundled one")
    command.add_seeds_option(robust, "0:20", " per level")
    robust.add_argument("--faults", action="append", default=[], metavar="NAME=L1,L2,...",
                        help=f"a fault and its levels (repeatable); NAME one of "
                        f"{', '.join(FAULT_NAMES)}")
    robust.add_argument("--controllers", default="lbcs", metavar="K1,K2",
                        help="controller kinds (default lbcs)")
    robust.add_argument("--backend", choices=("mujoco", "ode"), default="mujoco",
                        help="physics (mujoco, default) or the ideal ODE (ode: the sensor, "
                        "delay, actuation and boid faults only)")
    robust.add_argument("--mapping", choices=MAPPINGS, help="sigma-to-MuJoCo mapping "
                        "(overrides the scenario)")
    command.add_batch_options(robust, "renders/<name>/robustness/", "a different study")
    robust.set_defaults(handler=cmd_robustness)
    study.set_defaults(handler=lambda _args: (study.print_help(), EXIT_BAD_INPUT)[1])
    return study
