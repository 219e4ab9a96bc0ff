"""`report.html`: one run's page, from its report.json dict (docs/outputs.md, "The pages").

    page = RunPage.for_file(scenario, "python -m lbcs_mujoco run paper")
    write_run_page(out, report, page)

The page shows the scenario's name and description; the verdict, which names each car's
failure kind with its numbers and every broken claim with its figure (`verdict.py`); for a
failed run the failure figure (`failure.png`) and the failures; the video beside the page's
own plots (top view, L, dL/dt, clearance, speed, steering: `series.py` embeds their data,
`templates/explore.js` draws them with a time cursor that follows the video); every claim of
`claims` with its evidence; every car's fields under labels with units; every plot of
`outputs` with its caption (`plots.CAPTIONS`); then every other section of the report
(numerics, faults, lyapunov, tracking, ...) as nested tables, so a field added to report.json
shows up without a change to the template; last the scenario as it ran and the command that
reruns it. A run kept by a study links back to the study's index.html (`RunPage.index`).
Tables scroll inside their box on a narrow screen; the page prints without its navigation.
"""

from __future__ import annotations

import shlex
from dataclasses import dataclass
from functools import cache
from importlib.resources import files
from pathlib import Path
from typing import Any

import yaml

from ...outputs import OutputDir
from ...resources import package_version
from ..failure_plot import FAILURE_NAME
from ..plots import CAPTIONS
from . import write_page
from .series import series_json
from .verdict import CAR_LABELS, broken_claims, car_failures, kind_words, other_failures

PAGE_NAME = "report.html"
# Sections of report.json shown in their own place on the page (or not at all: `version`).
PLACED = ("version", "scenario", "source", "backend", "mode", "mapping", "complete", "passed",
          "failures", "stop", "claims", "cars", "outputs")
# Titles of the sections shown under "Details", in this order; any other key follows.
TITLES = {"numerics": "Numerics", "faults": "Faults in force", "integration": "Integration",
          "lyapunov": "Lyapunov function L", "tracking": "Tracking of the ideal run",
          "boids": "Boids", "collisions": "MuJoCo contacts", "boid_overlaps": "Boid overlaps",
          "controller": "Controller", "physics": "Physics", "timing": "Timing"}


@dataclass(frozen=True)
class RunPage:
    """What the page shows beside the report: the description, the scenario text (and where
    it comes from) and the command that reruns the run."""

    description: str
    scenario_label: str
    scenario_text: str
    command: str
    index: str | None = None  # the study's index.html, relative to this page

    @classmethod
    def for_file(cls, scenario: Any, command: str) -> RunPage:
        """The scenario file `scenario.source` as written (its edits, if any, are the
        command's options); the validated mapping as YAML where the file cannot be read."""
        path = Path(scenario.source)
        try:
            text, label = path.read_text(encoding="utf-8"), f"The scenario file {path}:"
        except (OSError, UnicodeDecodeError):
            text = yaml.safe_dump(scenario.raw, sort_keys=False)
            label = "The scenario as it ran:"
        return cls(scenario.description, label, text, command)


def rerun_command(argv: list[str]) -> str:
    """The shell command of `python -m lbcs_mujoco ARGV`."""
    return shlex.join(["python", "-m", "lbcs_mujoco", *argv])


@cache
def explore_script() -> str:
    """The page's own script (templates/explore.js), inlined."""
    script = files("lbcs_mujoco.report.pages") / "templates" / "explore.js"
    return script.read_text(encoding="utf-8")


def car_rows(report: dict[str, Any]) -> list[tuple[str, list[Any]]]:
    """The Cars table: (label with unit, one value per car) for every car field; a failure's
    detail in the words of failure_kinds.describe."""
    fields: list[str] = []
    for car in report["cars"]:
        fields += [key for key in car if key not in fields and key != "name"]
    rows = []
    for key in fields:
        values = [car.get(key) for car in report["cars"]]
        if key == "failure_detail":
            values = [kind_words(car["failure_kind"], car["failure_detail"])
                      if car.get("failure_kind") else None for car in report["cars"]]
        rows.append((CAR_LABELS.get(key, key), values))
    return rows


def context(report: dict[str, Any], page: RunPage, folder: Path,
            series: dict[str, Any] | None = None) -> dict[str, Any]:
    """The template's variables: the report, the page, the files present, the sections;
    `series` (`series.page_series`) gives the page its own plots."""
    outputs = report.get("outputs") or {}
    video = outputs.get("video") or None
    if video is not None and not video.get("file"):
        video = None
    kinds = [(car["name"], car["failure_kind"]) for car in report["cars"]
             if car.get("failure_kind")]
    order = [key for key in TITLES if key in report] + \
        [key for key in report if key not in TITLES and key not in PLACED]
    sections = [(TITLES.get(key, key), key, report[key]) for key in order
                if report[key] not in (None, [], {})]
    trajectory = "trajectory.npz" if (folder / "trajectory.npz").exists() else None
    plots = list(outputs.get("plots") or [])
    failure_plot = FAILURE_NAME if FAILURE_NAME in plots else None
    return {"report": report, "page": page, "video": video,
            "plots": [(name, CAPTIONS.get(name, name)) for name in plots
                      if name != FAILURE_NAME],
            "failure_plot": failure_plot, "failure_caption": CAPTIONS[FAILURE_NAME],
            "car_rows": car_rows(report), "car_failures": car_failures(report),
            "other_failures": other_failures(report), "broken_claims": broken_claims(report),
            "failure_kinds": kinds, "sections": sections, "trajectory": trajectory,
            "series": series_json(series) if series else None,
            "script": explore_script() if series else None, "version": package_version()}


def write_run_page(out: OutputDir, report: dict[str, Any], page: RunPage,
                   series: dict[str, Any] | None = None) -> str:
    """Write `report.html` into the run's folder; returns its name."""
    return write_page(out, PAGE_NAME, "run.html", **context(report, page, out.path, series))
