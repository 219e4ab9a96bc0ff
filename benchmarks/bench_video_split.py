"""The paper video in one process against two (`report/parallel_video.py`), interleaved.

    python benchmarks/bench_video_split.py TRAJECTORY.npz [rounds]   # results/video_split.json

TRAJECTORY.npz is a MuJoCo run of scenarios/paper.yaml (`run paper` writes one). Each round
renders the README's default video (1280 x 720, 30 fps, top camera, quality low) with
`render_run_video` at `workers=1` and at `workers=2`, in turn (the order alternating by
round), into a temporary folder: the wall time of each, the load beside it, the medians and
their ratio two / one.
"""

from __future__ import annotations

import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from common import machine, write_results

import lbcs_mujoco.physics._mujoco  # noqa: F401 - MUJOCO_GL before mujoco is imported
from lbcs_mujoco.record.trajectory import Trajectory
from lbcs_mujoco.report.parallel_video import render_run_video
from lbcs_mujoco.report.video import VideoOptions
from lbcs_mujoco.scenario.spec import load_scenario

REPO = Path(__file__).resolve().parents[1]


def render_once(workers: int, scenario, trajectory, extra, folder: str) -> dict:
    started = time.perf_counter()
    info = render_run_video(scenario, trajectory, extra, Path(folder) / f"{workers}.mp4",
                            VideoOptions(progress=False, workers=workers))
    return {"wall_s": time.perf_counter() - started, "processes": info["processes"],
            "frames": info["frames"], "load_1min": os.getloadavg()[0]}


def run(source: Path, rounds: int) -> dict:
    scenario = load_scenario(REPO / "scenarios" / "paper.yaml")
    trajectory = Trajectory.load(source)
    with np.load(source) as data:
        extra = {"qpos": data["qpos"]} if "qpos" in data else {}
    samples: dict[int, list[dict]] = {1: [], 2: []}
    with tempfile.TemporaryDirectory() as folder:
        for index in range(rounds):
            for workers in (1, 2) if index % 2 == 0 else (2, 1):
                samples[workers].append(render_once(workers, scenario, trajectory, extra,
                                                    folder))
                print(workers, samples[workers][-1], file=sys.stderr, flush=True)
    medians = {str(w): statistics.median(s["wall_s"] for s in samples[w]) for w in samples}
    return {"machine": machine(), "rounds": rounds, "samples": samples,
            "median_wall_s": medians, "two_over_one": medians["2"] / medians["1"]}


if __name__ == "__main__":
    write_results(REPO / "benchmarks" / "results" / "video_split.json",
                  lambda: run(Path(sys.argv[1]), int(sys.argv[2]) if len(sys.argv) > 2 else 3))
