"""`index.html`: a study's page (docs/outputs.md, "The pages").

    write_index(out, StudyPage(title=..., facts=..., table=..., plots=..., files=...),
                rows, identity=("point", "seed"), outcome_of=stats.outcome, tasks=plan.tasks)

The page shows what the study is, its summary table (rates with their 95 % Wilson
intervals), its plots with their captions (`caption`), the failed runs grouped by kind (the
first failure with its numbers masked: `stats.failure_kind`) and a row per run with its
identity, outcome, the study's chosen metrics (`metrics`), first failure and a link to the
run's report.html where the study kept the run's folder (`runs.keep_run`), so a failed seed
is two clicks from the study. The runs table sorts by any column (a click on its head) and
filters by words typed above it (`templates/table.js`, inlined). Links are relative to the
study's folder.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import cache
from importlib.resources import files
from pathlib import Path
from typing import Any

import yaml

from ..outputs import OutputDir
from ..resources import package_version
from .runs import SCENARIO_NAME, run_folder
from .stats import failure_kind

INDEX_NAME = "index.html"
Row = Mapping[str, str]
# A plot's caption by the start of its file name.
CAPTIONS = (
    ("paths_", "Every controller's car paths on one top view: each seed faint, the median run "
               "(by path length) strong."),
    ("success_", "Success per controller or level: each run a point at 1 (success) or 0, the "
                 "success rate with its 95 % Wilson interval beside them."),
    ("time_vs_clearance_", "Each run's time to target against its smallest clearance; a run "
                           "whose cars did not all arrive sits at the duration, marked x."),
    ("robustness_", "Success against the fault's level, a curve per controller, with 95 % "
                    "Wilson intervals."),
    ("min_clearance_hist", "The runs' smallest clearance: a collision left of the red line."),
)


def caption(name: str) -> str:
    """The sentence under a study's plot `name`."""
    for prefix, text in CAPTIONS:
        if name.startswith(prefix):
            return text
    return name


@cache
def table_script() -> str:
    """The runs table's sorting and filtering (templates/table.js), inlined."""
    script = files("lbcs_mujoco.report.pages") / "templates" / "table.js"
    return script.read_text(encoding="utf-8")


@dataclass
class StudyPage:
    """The study's own part of its page: title, facts, summary table, plots and files."""

    title: str
    facts: list[tuple[str, str]]
    header: list[str]
    table: list[list[str]]
    plots: list[str]
    files: list[str]
    notes: list[str] = field(default_factory=list)


def run_links(out: OutputDir, tasks: Sequence[dict],
              key_of: Callable[[Mapping[str, Any]], tuple]) -> dict[tuple, str]:
    """Each task's key -> the link to its kept report.html, for the runs whose folder holds
    one and whose scenario.yaml is this task's scenario (not a folder left by another study
    in the same place)."""
    from ..report.pages.run_page import PAGE_NAME  # the pages load Jinja2: only a study's end does

    links = {}
    for task in tasks:
        folder = run_folder(task)
        if folder and (out.path / folder / PAGE_NAME).is_file() \
                and _same_scenario(out.path / folder / SCENARIO_NAME, task["raw"]):
            links[key_of(task)] = f"{folder}/{PAGE_NAME}"
    return links


def _same_scenario(path: Path, raw: dict) -> bool:
    try:
        kept = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (OSError, yaml.YAMLError):
        return False
    if not isinstance(kept, dict):
        return False
    kept.pop("name", None)
    return kept == {key: value for key, value in raw.items() if key != "name"}


def write_index(out: OutputDir, page: StudyPage, rows: Sequence[tuple[tuple, Row]],
                identity: Sequence[str], outcome_of: Callable[[Row], str],
                links: Mapping[tuple, str],
                metrics: Sequence[tuple[str, str]] = ()) -> str:
    """Write `index.html` into the study's folder `out`; `rows` are (key, row) in order;
    `metrics`: (column, label) of the row's cells the runs table shows."""
    from ..report.pages import write_page

    runs, groups = [], {}
    for key, row in rows:
        outcome = outcome_of(row)
        entry = {"cells": [row[name] for name in identity], "outcome": outcome,
                 "metrics": [_short(row.get(column, "")) for column, _ in metrics],
                 "failure": row.get("failure", ""), "href": links.get(key),
                 "label": ", ".join(f"{name} {row[name]}" for name in identity)}
        runs.append(entry)
        if outcome != "success":
            kind = failure_kind(row.get("failure", "")) or "(no failure text)"
            groups.setdefault((outcome, kind), []).append(entry)
    failures = [{"outcome": outcome, "kind": kind, "runs": entries}
                for (outcome, kind), entries in sorted(groups.items(),
                                                       key=lambda item: -len(item[1]))]
    return write_page(out, INDEX_NAME, "study.html", study=page, identity=list(identity),
                      metrics=[label for _, label in metrics], runs=runs, failures=failures,
                      kept=sum(bool(r["href"]) for r in runs),
                      plots=[(name, caption(name)) for name in page.plots],
                      script=table_script(), version=package_version())


def _short(text: str) -> str:
    """A metric cell for the page: 4 significant digits."""
    try:
        return f"{float(text):.4g}" if text else ""
    except ValueError:
        return text


def pct(value: float | None) -> str:
    """A rate as a percentage ('-' for None)."""
    return "-" if value is None else f"{100 * value:.0f} %"


def with_interval(rate: float | None, interval: Sequence[float] | None) -> str:
    """`80 % [49 %, 94 %]`: a rate and its Wilson interval."""
    if rate is None:
        return "-"
    return pct(rate) + (f" [{pct(interval[0])}, {pct(interval[1])}]" if interval else "")
