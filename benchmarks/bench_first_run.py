"""Where the README's first run spends its wall time: `run scenarios/paper.yaml`, phase by
phase, and the video per frame.

    python benchmarks/bench_first_run.py            # writes benchmarks/results/first_run.json
    python benchmarks/bench_first_run.py --cold     # with an empty numba cache (compile included)
    python benchmarks/bench_first_run.py --checkout ../other --out first_run_other.json
                                                    # another checkout's code, this venv

The run is the CLI's own (`lbcs_mujoco.cli.main`, outputs into a temporary folder) in a fresh
process; the phases are timed by wrapping the functions that make them: the imports, the
scenario and rendering check, the kernels (`prepare_engine`: a load from the cache, or the
compile), the simulation, the wait for the ode reference's process, the result, the
trajectory and report, the plots, the video and the page. The video is split per frame into
the pose, MuJoCo's `Renderer.update_scene` and `render` (the GL drawing and the read-back), the
PIL overlays and handing the frame to ffmpeg (`writer.add_image`: a pipe write, which waits
when the encoder is behind), and the encoder's closing flush. Beside each wall time goes this
process's CPU time (all its threads, llvmpipe's included) and at the end its children's
(ffmpeg). The load average goes beside it: on a shared 2-core machine the absolute figures move
with it, the split much less.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / "benchmarks" / "results"

CHILD = r"""
import json, sys, time
from collections import defaultdict
started = time.perf_counter()
totals = defaultdict(float)
cpu = defaultdict(float)
counts = defaultdict(int)

def timed(owner, name, label):
    inner = getattr(owner, name)
    def wrapper(*args, **kwargs):
        tick, cpu_tick = time.perf_counter(), time.process_time()
        try:
            return inner(*args, **kwargs)
        finally:
            totals[label] += time.perf_counter() - tick
            cpu[label] += time.process_time() - cpu_tick
            counts[label] += 1
    setattr(owner, name, wrapper)

from lbcs_mujoco import cli, pipeline, simulation
from lbcs_mujoco.physics import gl
from lbcs_mujoco.physics._mujoco import mujoco
from lbcs_mujoco.record import trajectory
from lbcs_mujoco.report import summary, video
import lbcs_mujoco.report.plots as plots
import lbcs_mujoco.report.failure_plot as failure_plot
import mediapy
totals["imports"] = time.perf_counter() - started

timed(gl, "check_rendering", "check_rendering")
timed(cli, "load_scenario", "load_scenario") if hasattr(cli, "load_scenario") else None
timed(pipeline, "prepare_engine", "kernels (prepare_engine)")
timed(simulation.Simulation, "step", "simulation")
timed(pipeline, "_finish_reference", "ode reference wait")
timed(simulation.Simulation, "result", "result")
timed(trajectory.Trajectory, "save", "trajectory.npz")
timed(pipeline, "build_report", "build_report")
timed(plots, "write_plots", "plots")
timed(failure_plot, "write_failure_plot", "failure plot")
timed(pipeline, "_render", "video")
timed(pipeline, "_page", "page")
timed(video.FrameRenderer, "__init__", "video: renderer setup")
timed(video.FrameRenderer, "pose", "frame: pose")
timed(video.FrameRenderer, "_aim", "frame: aim")
timed(mujoco.Renderer, "update_scene", "frame: update_scene")
timed(video, "add_targets", "frame: targets")
timed(video.FrameRenderer, "_add_trails", "frame: trails")
timed(mujoco.Renderer, "render", "frame: render")
timed(video.FrameRenderer, "_draw_paths_and_labels", "frame: paths and labels (PIL)")
timed(video.FrameRenderer, "_draw_text", "frame: text (PIL)")
timed(mediapy.VideoWriter, "add_image", "frame: to ffmpeg (add_image)")
timed(mediapy.VideoWriter, "__exit__", "video: ffmpeg close")
run_started = time.perf_counter()
code = cli.main(["run", "scenarios/paper.yaml", "--quiet", "--out", sys.argv[1], "--force"])
totals["cli.main"] = time.perf_counter() - run_started
totals["process"] = time.perf_counter() - started
cpu["process"] = time.process_time()
import resource
children = resource.getrusage(resource.RUSAGE_CHILDREN)
cpu["children (ffmpeg, reference: once reaped)"] = children.ru_utime + children.ru_stime
print(json.dumps({"exit": code, "seconds": dict(totals), "cpu_seconds": dict(cpu),
                  "calls": dict(counts)}))
"""


def measure(cold: bool, checkout: Path = REPO) -> dict:
    """One first run in a fresh process (`cold`: with an empty numba cache of its own) of the
    package in `checkout` (first on PYTHONPATH, so its helper processes import it too)."""
    with tempfile.TemporaryDirectory() as work:
        env = {**os.environ, "PYTHONPATH": str(checkout)}
        if cold:
            env["NUMBA_CACHE_DIR"] = os.path.join(work, "cache")
        load_before = os.getloadavg()[0]
        started = time.perf_counter()
        done = subprocess.run([sys.executable, "-c", CHILD, os.path.join(work, "out")],
                              env=env, cwd=checkout, capture_output=True, text=True, check=True)
        wall = time.perf_counter() - started
    result = json.loads(done.stdout.strip().splitlines()[-1])
    return {**result, "cold": cold, "checkout": str(checkout), "wall_s": wall,
            "load_1min_before": load_before, "load_1min_after": os.getloadavg()[0]}


def main() -> None:
    args = sys.argv[1:]
    cold = "--cold" in args
    checkout = Path(args[args.index("--checkout") + 1]).resolve() if "--checkout" in args \
        else REPO
    result = {**measure(cold, checkout), "cpu_count": os.cpu_count(),
              "python": sys.version.split()[0], "LP_NUM_THREADS": os.environ.get("LP_NUM_THREADS")}
    RESULTS.mkdir(exist_ok=True)
    name = args[args.index("--out") + 1] if "--out" in args else \
        "first_run_cold.json" if cold else "first_run.json"
    (RESULTS / name).write_text(json.dumps(result, indent=1) + "\n")
    frames = result["calls"].get("frame: render", 0)
    print(f"{checkout}: wall {result['wall_s']:.1f} s (load {result['load_1min_before']:.1f}), "
          f"{frames} frames")
    print("     wall      cpu  phase (cpu: this process, all its threads)")
    for label, seconds in result["seconds"].items():
        cpu = result["cpu_seconds"].get(label, float("nan"))
        per = (f"  {1000 * seconds / frames:6.1f} / {1000 * cpu / frames:6.1f} ms/frame"
               if label.startswith("frame") and frames else "")
        print(f"  {seconds:7.2f}  {cpu:7.2f}  {label}{per}")
    for label in result["cpu_seconds"].keys() - result["seconds"].keys():
        print(f"           {result['cpu_seconds'][label]:7.2f}  {label}")


if __name__ == "__main__":
    main()
