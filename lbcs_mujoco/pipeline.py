"""One run from scenario to files: backend, then trajectory.npz, plots, video, report.json.

    report = run_scenario(scenario, OutputDir.prepare("renders/x"), RunOptions(backend="ode"))

Files are written atomically; `report.json` goes last, so a folder whose report says
`complete: true` holds a whole run. A diverged or interrupted run still writes its
trajectory and a report with `complete: false` and the stop time and reason. The plots
(`plots.py`) and the MP4 (`render.py`, after the simulation, from the recorded samples) are
listed in the report under `outputs`; a signal during rendering abandons the video (no
partial MP4) and still writes the report. Check `gl.check_rendering()` before a run that
renders, so a machine without OpenGL fails before the simulation, not after it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from .ode import StopCheck, run_ode
from .outputs import OutputDir, atomic_write_json
from .progress import progress_bar
from .report import build_report
from .run_result import RunResult
from .scenario import Scenario

if TYPE_CHECKING:
    from .render import VideoOptions


@dataclass(frozen=True)
class RunOptions:
    backend: str = "mujoco"
    video: bool = True
    plots: bool = True
    progress: bool = True
    video_options: VideoOptions | None = None  # None: render.VideoOptions()


# Rough cost model of one controller evaluation on a 2-core CPU (benchmarks/bench_controller):
# a fixed overhead plus the boid-boid pairs (all pairs, or ~30 neighbours with a cut-off).
_EVAL_OVERHEAD_S, _EVAL_PAIR_S = 150e-6, 7e-9
_EVALS_PER_STEP = {"ode": 4.0, "mujoco": 8.5}  # mujoco: controller + boid RK4 + ode reference


def estimate_wall_seconds(scenario: Scenario, backend: str) -> float:
    """A rough estimate of a run's wall time, to warn before absurd runs (issue 7)."""
    n = scenario.boids.count
    pairs = n * n if scenario.interaction_radius is None else 30 * n
    per_eval = _EVAL_OVERHEAD_S + _EVAL_PAIR_S * pairs
    return scenario.steps * _EVALS_PER_STEP.get(backend, 4.0) * per_eval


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
    # A re-run into a finished folder first marks the old report as stale, so a kill between
    # the files never leaves a new trajectory beside an old `complete: true` report.
    atomic_write_json(out.file("report.json"), {"complete": False, "status": "writing outputs",
                                                "scenario": scenario.name})
    result.trajectory.save(out.file("trajectory.npz"), extra=result.extra_arrays)
    report = build_report(result)
    outputs: dict = {"plots": [], "video": None}
    report["outputs"] = outputs
    try:
        if options.plots:
            from .plots import write_plots

            outputs["plots"] = write_plots(scenario, result.trajectory, result.extra_arrays, out)
        if options.video:
            outputs["video"] = _render(scenario, result, out, options, should_stop)
    finally:
        atomic_write_json(out.file("report.json"), report)
    return report


def _render(scenario: Scenario, result: RunResult, out: OutputDir, options: RunOptions,
            should_stop: StopCheck | None) -> dict:
    from .render import RenderInterrupted, VideoOptions, render_video

    video = options.video_options or VideoOptions(progress=options.progress)
    path = out.file(f"{scenario.name}.mp4")
    try:
        return render_video(scenario, result.trajectory, result.extra_arrays, path, video,
                            should_stop=should_stop)
    except RenderInterrupted as stopped:
        return {"file": None, "stopped": str(stopped)}
