"""The paper video's render and encode, the settings of this checkout against x264's default
preset and the scene's own floor grid, interleaved in one process.

    python benchmarks/bench_video.py TRAJECTORY.npz [rounds]   # results/video.json

TRAJECTORY.npz is a MuJoCo run of scenarios/paper.yaml (`run paper` writes one). Each round
renders the default video (1280 x 720, 30 fps, top camera, quality low) once each way, in
turn, into a temporary folder: `as_is` (this checkout: the floor on `FLOOR_GRID_CELLS` cells,
x264 `veryfast` at qp 26) and `fine_floor_medium` (the floor at the scene's 0.05 m grid,
x264's default `medium` at mediapy's qp 28). Per render: the wall time, this process's CPU
time (its threads: llvmpipe's included) and ffmpeg's (the child's, once reaped), the render
per frame, and the file's size. The medians of the rounds and their ratio go to the JSON.
"""

from __future__ import annotations

import json
import os
import resource
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / "benchmarks" / "results"

import lbcs_mujoco.physics._mujoco  # noqa: E402, F401 - MUJOCO_GL before mujoco is imported
from lbcs_mujoco.record.trajectory import Trajectory  # noqa: E402
from lbcs_mujoco.report import video  # noqa: E402
from lbcs_mujoco.scenario.spec import load_scenario  # noqa: E402


def medium_writer_options(width: int, height: int) -> dict:
    """x264's default preset at mediapy's default quantiser, fast start."""
    return {"qp": 20 if width * height <= 640 * 480 else 28,
            "ffmpeg_args": ["-movflags", "+faststart"]}


def render_once(way: str, scenario, trajectory, extra, folder: str) -> dict:
    coarsen, writer = video.coarsen_floor_grid, video.writer_options
    if way == "fine_floor_medium":
        video.coarsen_floor_grid = lambda model: None
        video.writer_options = medium_writer_options
    try:
        children = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu, started = time.process_time(), time.perf_counter()
        path = Path(folder) / f"{way}.mp4"
        info = video.render_video(scenario, trajectory, extra, path,
                                  video.VideoOptions(progress=False))
        wall, cpu = time.perf_counter() - started, time.process_time() - cpu
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        ffmpeg = (after.ru_utime + after.ru_stime) - (children.ru_utime + children.ru_stime)
        return {"wall_s": wall, "cpu_s": cpu, "ffmpeg_cpu_s": ffmpeg,
                "render_per_frame_s": info["render_per_frame_s"], "frames": info["frames"],
                "bytes": path.stat().st_size, "load_1min": os.getloadavg()[0]}
    finally:
        video.coarsen_floor_grid, video.writer_options = coarsen, writer


def main() -> None:
    source = Path(sys.argv[1])
    rounds = int(sys.argv[2]) if len(sys.argv) > 2 else 3
    scenario = load_scenario(REPO / "scenarios" / "paper.yaml")
    trajectory = Trajectory.load(source)
    with np.load(source) as data:
        extra = {"qpos": data["qpos"]} if "qpos" in data else {}
    ways = ("as_is", "fine_floor_medium")
    samples: dict[str, list[dict]] = {way: [] for way in ways}
    with tempfile.TemporaryDirectory() as folder:
        for index in range(rounds):
            for way in ways if index % 2 == 0 else ways[::-1]:
                samples[way].append(render_once(way, scenario, trajectory, extra, folder))
                print(way, {k: round(v, 4) for k, v in samples[way][-1].items()}, flush=True)
    keys = ("wall_s", "cpu_s", "ffmpeg_cpu_s", "render_per_frame_s", "bytes")
    medians = {way: {k: statistics.median(s[k] for s in samples[way]) for k in keys}
               for way in ways}
    ratio = {k: medians["as_is"][k] / medians["fine_floor_medium"][k] for k in keys}
    result = {"rounds": rounds, "samples": samples, "medians": medians,
              "as_is_over_fine_floor_medium": ratio, "cpu_count": os.cpu_count()}
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "video.json").write_text(json.dumps(result, indent=1) + "\n")
    print(json.dumps({"medians": medians, "ratio": ratio}, indent=1))


if __name__ == "__main__":
    main()
