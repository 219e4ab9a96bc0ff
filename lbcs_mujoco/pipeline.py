"""One run from scenario to files: a Simulation driven to its end, then trajectory.npz,
plots, video, report.html, report.json.

    result = simulate(scenario, "mujoco")          # a RunResult (the ode reference included)
    report = run_scenario(scenario, OutputDir.prepare("renders/x"), RunOptions(backend="ode"))

`simulate` is the thin driver every batch front end shares (run, sweep): it steps a
`Simulation` to the end, polls the stop flag between control periods and advances a progress
callback. A MuJoCo run's ode reference runs in a second process (the kernels compiled
first, in this one, so it loads them from the cache) while MuJoCo runs when the
run is long and a second core exists, else in this process afterwards.

Files are written atomically; `report.json` goes last, so a folder whose report says
`complete: true` holds a whole run. A diverged or interrupted run still writes its
trajectory and a report with `complete: false` and the stop time and reason. The plots
(`report/plots.py`; `failure.png` of a failed run: `report/failure_plot.py`) and the MP4
(`report/video.py`, after the simulation, from the recorded samples) are listed in the report
under `outputs`, and so is `report.html` (`report.pages.run_page`: the run's page, written
after the plots and the video and before report.json; `RunOptions(html=False)` skips it); a
signal during rendering abandons the video (no partial MP4) and still writes the report.
Check `physics.gl.check_rendering()` before a run that
renders, so a machine without OpenGL fails before the simulation, not after it.
"""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from multiprocessing import get_context
from typing import TYPE_CHECKING

from .outputs import OutputDir, atomic_write_json
from .progress import progress_bar
from .record.run_result import RunResult
from .report.numerics import convergence, refined_scenario
from .report.summary import build_report
from .scenario.spec import Scenario
from .shutdown import skip_final_collection
from .simulation import Simulation, prepare_engine, run_reference
from .threads import usable_cores

Progress = Callable[[int], None]
StopCheck = Callable[[], str | None]
PARALLEL_REFERENCE_STEPS = 20000  # below this a second process costs more than it saves
STEPS_PER_CALL = 200  # control periods per Simulation.step call without a stop check
# ... and with one, polled between calls: a few ms of a run, and the plain MuJoCo loop's
# periods still batched, 10 to a compiled call (kernels/periods.py)
STEPS_PER_STOP_CHECK = 10

if TYPE_CHECKING:
    from .report.pages.run_page import RunPage
    from .report.video import VideoOptions


@dataclass(frozen=True)
class RunOptions:
    backend: str = "mujoco"
    video: bool = True
    plots: bool = True
    progress: bool = True
    video_options: VideoOptions | None = None  # None: render.VideoOptions()
    convergence: bool = False  # run it again with finer numerics (numerics.refined_scenario)
    html: bool = True  # report.html
    failure_plot: bool = False  # failure.png of a failed run even without `plots`


# Rough cost model of one controller evaluation on a 2-core CPU (benchmarks/bench_controller):
# a fixed overhead plus the boid-boid pairs (all pairs, or ~30 neighbours with a cut-off).
_EVAL_OVERHEAD_S, _EVAL_PAIR_S = 150e-6, 7e-9
_EVALS_PER_STEP = {"ode": 4.0, "mujoco": 8.5}  # mujoco: controller + boid RK4 + ode reference


def estimate_wall_seconds(scenario: Scenario, backend: str) -> float:
    """A rough estimate of a run's wall time, to warn before absurd runs."""
    n = scenario.boids.count
    pairs = n * n if scenario.interaction_radius is None else 30 * n
    per_eval = _EVAL_OVERHEAD_S + _EVAL_PAIR_S * pairs
    return scenario.steps * _EVALS_PER_STEP.get(backend, 4.0) * per_eval


def simulate(scenario: Scenario, backend: str, *, on_step: Progress | None = None,
             should_stop: StopCheck | None = None, reference: RunResult | None = None,
             with_reference: bool = True) -> RunResult:
    """Drive a Simulation of `scenario` on `backend` to its end; never raises on divergence
    or interrupt (the result's `stop` says). `on_step(steps)` follows progress; a reason from
    `should_stop()` interrupts. On MuJoCo, `reference` is the ode run for the tracking error
    (computed here when None, unless `with_reference` is False; here too when its process
    died). The kernels are compiled here before the reference's process starts, which then
    loads them from the cache."""
    prepare_engine(scenario)
    pending = _start_reference(scenario) if backend == "mujoco" and reference is None \
        and with_reference else None
    sim = Simulation(scenario, backend)
    while not sim.done:
        reason = should_stop() if should_stop else None
        if reason:
            sim.interrupt(reason)
            break
        sim.step(n=STEPS_PER_STOP_CHECK if should_stop else STEPS_PER_CALL)
        if on_step:
            on_step(sim.steps)
    died = False
    if pending is not None:
        reference, died = _finish_reference(pending, interrupted=sim.stop_reason is not None
                                            and sim.stop_reason.startswith("interrupted by"))
    return sim.result(reference=reference,
                      compute_reference=with_reference and (pending is None or died))


def run_backend(scenario: Scenario, backend: str, *, progress: bool = False,
                should_stop: StopCheck | None = None) -> RunResult:
    """`simulate` with a progress bar when `progress` is set (opened after the kernels are
    compiled: the notice gets its own line and the bar's rate counts only the steps)."""
    prepare_engine(scenario)
    with progress_bar(scenario.steps, f"{scenario.name} [{backend}]", enabled=progress) as bar:
        return simulate(scenario, backend, on_step=bar, should_stop=should_stop)


def _start_reference(scenario: Scenario) -> Future | None:
    """Start the ode reference in a second process (None: run it in this one afterwards),
    which exits without the final collection (shutdown.py)."""
    if scenario.steps < PARALLEL_REFERENCE_STEPS or usable_cores() < 2:
        return None
    executor = ProcessPoolExecutor(max_workers=1, mp_context=get_context("spawn"),
                                   initializer=skip_final_collection)
    future = executor.submit(run_reference, scenario)
    executor.shutdown(wait=False)
    return future


def _finish_reference(pending: Future, interrupted: bool) -> tuple[RunResult | None, bool]:
    """(the ode reference run or None, whether its process died): None after an interrupted
    run or an interrupt while waiting, or when the process died (e.g. a script without a main
    guard, which the spawned process re-runs and fails in; the caller then computes it)."""
    if interrupted:
        pending.cancel()
        return None, False
    try:
        return pending.result(), False
    except BrokenProcessPool:
        return None, True
    except (OSError, KeyboardInterrupt):
        return None, False


def run_scenario(scenario: Scenario, out: OutputDir, options: RunOptions,
                 should_stop: StopCheck | None = None, page: RunPage | None = None) -> dict:
    """Run and write every output; returns the report dict (`page`: see write_outputs). With
    `options.convergence` the run is repeated with finer numerics and the report's
    numerics.convergence says whether its verdicts moved."""
    result = run_backend(scenario, options.backend, progress=options.progress,
                         should_stop=should_stop)
    refined = None
    interrupted = result.stop is not None and result.stop["reason"].startswith("interrupted by")
    if options.convergence and not interrupted:
        refined = run_backend(refined_scenario(scenario, options.backend), options.backend,
                              progress=options.progress, should_stop=should_stop)
    return write_outputs(result, out, options, should_stop, refined, page)


def write_outputs(result: RunResult, out: OutputDir, options: RunOptions,
                  should_stop: StopCheck | None = None, refined: RunResult | None = None,
                  page: RunPage | None = None) -> dict:
    """trajectory.npz, plots, the MP4, report.html and report.json (last) of a finished run;
    `refined` is the same run with finer numerics (--convergence); `page` gives report.html
    its scenario text and rerun command (None: the scenario's file and a `run` command of it
    into `out` on this backend)."""
    scenario = result.scenario
    # The folder is this run's: what an earlier run wrote goes first (outputs.py), and the
    # report is written as stale at once, so a kill between the files never leaves a new
    # trajectory beside an old `complete: true` report.
    out.start_over()
    atomic_write_json(out.file("report.json"), {"complete": False, "status": "writing outputs",
                                                "scenario": scenario.name})
    result.trajectory.save(out.file("trajectory.npz"), extra=result.extra_arrays)
    report = build_report(result)
    if refined is not None:
        report["numerics"]["convergence"] = convergence(report, build_report(refined), result,
                                                        refined)
    outputs: dict = {"plots": [], "video": None, "html": None}
    report["outputs"] = outputs
    try:
        if options.plots:
            from .report.plots import write_plots

            outputs["plots"] = write_plots(scenario, result.trajectory, result.extra_arrays, out)
        if options.plots or options.failure_plot:
            from .report.failure_plot import write_failure_plot

            failure = write_failure_plot(scenario, result.trajectory, report, out)
            outputs["plots"] += [failure] if failure else []
        if options.video:
            outputs["video"] = _render(scenario, result, out, options, should_stop)
        if options.html:
            outputs["html"] = _page(result, report, out, page)
    finally:
        atomic_write_json(out.file("report.json"), report)
    return report


def _page(result: RunResult, report: dict, out: OutputDir, page: RunPage | None) -> str:
    from .report.pages.run_page import RunPage, rerun_command, write_run_page
    from .report.pages.series import page_series

    if page is None:
        command = rerun_command(["run", result.scenario.source, "--backend", result.backend,
                                 "--out", str(out.path)])
        page = RunPage.for_file(result.scenario, command)
    video = report["outputs"].get("video") or {}
    series = page_series(result.scenario, result.trajectory,
                         video_speed=video.get("speed") if video.get("file") else None)
    return write_run_page(out, report, page, series)


def _render(scenario: Scenario, result: RunResult, out: OutputDir, options: RunOptions,
            should_stop: StopCheck | None) -> dict:
    from .report.parallel_video import render_run_video
    from .report.video import RenderInterrupted, VideoOptions

    video = options.video_options or VideoOptions(progress=options.progress)
    path = out.file(f"{scenario.name}.mp4")
    try:
        return render_run_video(scenario, result.trajectory, result.extra_arrays, path, video,
                                should_stop=should_stop)
    except RenderInterrupted as stopped:
        return {"file": None, "stopped": str(stopped)}
