"""`report.html`: one run's page, from its report.json dict (docs/outputs.md, "The pages").

    page = RunPage.for_file(scenario, "python -m lbcs_mujoco run paper")
    write_run_page(out, report, page)

The page shows the scenario's name and description, the verdict and (for a failed run) the
failure with each car's failure kind where the report gives one, every claim of `claims` with
its evidence, every car's fields, the video and every plot of `outputs`, then every other
section of the report (numerics, faults, lyapunov, tracking, ...) as nested tables, so a field
added to report.json shows up without a change to the template; last the scenario as it ran
and the command that reruns it.
"""

from __future__ import annotations

import shlex
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from ...outputs import OutputDir
from ...resources import package_version
from . import write_page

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


def context(report: dict[str, Any], page: RunPage, folder: Path) -> dict[str, Any]:
    """The template's variables: the report, the page, the files present, the sections."""
    outputs = report.get("outputs") or {}
    video = outputs.get("video") or None
    if video is not None and not video.get("file"):
        video = None
    car_fields: list[str] = []
    for car in report["cars"]:
        car_fields += [key for key in car if key not in car_fields and key != "name"]
    kinds = [(car["name"], car["failure_kind"]) for car in report["cars"]
             if car.get("failure_kind")]
    order = [key for key in TITLES if key in report] + \
        [key for key in report if key not in TITLES and key not in PLACED]
    sections = [(TITLES.get(key, key), key, report[key]) for key in order
                if report[key] not in (None, [], {})]
    trajectory = "trajectory.npz" if (folder / "trajectory.npz").exists() else None
    return {"report": report, "page": page, "video": video,
            "plots": list(outputs.get("plots") or []), "car_fields": car_fields,
            "failure_kinds": kinds, "sections": sections, "trajectory": trajectory,
            "version": package_version()}


def write_run_page(out: OutputDir, report: dict[str, Any], page: RunPage) -> str:
    """Write `report.html` into the run's folder; returns its name."""
    return write_page(out, PAGE_NAME, "run.html", **context(report, page, out.path))
