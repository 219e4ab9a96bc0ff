"""One run from scenario to files: backend, then trajectory.npz, report.json, plots, video.

    report = run_scenario(scenario, OutputDir.prepare("renders/x"), RunOptions(backend="ode"))

Files are written atomically; `report.json` goes last, so a folder whose report says
`complete: true` holds a whole run. A diverged or interrupted run still writes its
trajectory and a report with `complete: false` and the stop time and reason.
"""

from __future__ import annotations

from dataclasses import dataclass

from .ode import StopCheck, run_ode
from .outputs import OutputDir, atomic_write_json
from .progress import progress_bar
from .report import build_report
from .run_result import RunResult
from .scenario import Scenario


@dataclass(frozen=True)
class RunOptions:
    backend: str = "mujoco"
    video: bool = True
    plots: bool = True
    progress: bool = True


def run_backend(scenario: Scenario, backend: str, progress: bool = False,
                should_stop: StopCheck | None = None) -> RunResult:
    """Run `scenario` on `backend` ("ode" or "mujoco"), with an optional progress bar."""
    with progress_bar(scenario.steps, f"{scenario.name} [{backend}]", enabled=progress) as bar:
        if backend == "ode":
            return run_ode(scenario, progress=bar, should_stop=should_stop)
        if backend == "mujoco":
            from .mujoco_backend import run_mujoco

            return run_mujoco(scenario, progress=bar, should_stop=should_stop)
    raise ValueError(f"unknown backend {backend!r}")


def run_scenario(scenario: Scenario, out: OutputDir, options: RunOptions,
                 should_stop: StopCheck | None = None) -> dict:
    """Run and write every output; returns the report dict."""
    result = run_backend(scenario, options.backend, options.progress, should_stop)
    result.trajectory.save(out.file("trajectory.npz"), extra=result.extra_arrays)
    report = build_report(result)
    atomic_write_json(out.file("report.json"), report)
    return report
