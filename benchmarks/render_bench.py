"""Render time per frame on this machine: bare mujoco.Renderer vs the video pipeline.

    .venv/bin/python benchmarks/render_bench.py renders/bench/render.json [--frames 40]

For 1280x720 and 640x480 and each `--quality` (low, medium, high) it times, per frame:
- `bare`: `mujoco.Renderer.update_scene` + `render` of the scene with the top camera and the
  quality's settings (MSAA samples, shadow and reflection flags), nothing else;
- `frame`: `render.FrameRenderer.frame` (pose from the samples, target and trail user geoms,
  text overlay);
- `video`: `render.render_video` end to end (the above plus H.264 encoding, file written).
The scene is `scenarios/paper.yaml` if it exists, else a paper-like stand-in (100 x 60, one car
crossing past 20 boids); its trajectory comes from a short ode run. Also estimated: the wall
time of the default video of a 500 s scenario (default speed, 30 fps). Writes JSON to the path
given and prints it.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

import lbcs_mujoco.physics._mujoco  # noqa: E402, F401 - configures MUJOCO_GL before mujoco is imported
from lbcs_mujoco.physics.gl import check_rendering, requested_gl  # noqa: E402
from lbcs_mujoco.pipeline import simulate  # noqa: E402
from lbcs_mujoco.report.video import (  # noqa: E402
    DEFAULT_FPS,
    QUALITIES,
    FrameRenderer,
    VideoOptions,
    default_speed,
    frame_times,
    render_video,
)
from lbcs_mujoco.scenario.spec import load_scenario, scenario_from_dict  # noqa: E402

SIZES = ((1280, 720), (640, 480))
STAND_IN = {
    "name": "paper_like",
    "workspace": {"width": 100, "height": 60},
    "time": {"duration": 500, "dt": 0.01},
    "cars": [{"name": "A", "start": [10, 30, 0.0], "target": [90, 30, 0.0]}],
    "swarms": [{"name": "bees", "radius": 0.5, "count": 20, "center": [50, 30], "spread": 4.0,
                "seed": 7}],
}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("output", help="JSON file to write")
    parser.add_argument("--frames", type=int, default=40, help="frames timed per case (40)")
    parser.add_argument("--sim", type=float, default=40.0,
                        help="simulated seconds of trajectory to render from (40)")
    args = parser.parse_args()
    payload = run(frames=args.frames, sim=args.sim)
    Path(args.output).parent.mkdir(parents=True, exist_ok=True)
    Path(args.output).write_text(json.dumps(payload, indent=2) + "\n", encoding="utf-8")
    print(json.dumps(payload, indent=2))
    return 0


def run(quick: bool = False, frames: int = 40, sim: float = 40.0) -> dict:
    """Time every size and quality (`quick`: 10 frames each); returns the JSON payload."""
    frames = 10 if quick else frames
    backend = check_rendering()
    load_before = os.getloadavg()
    paper = REPO / "scenarios" / "paper.yaml"
    full = load_scenario(paper) if paper.exists() else scenario_from_dict(STAND_IN, "stand-in")
    short = replace(full, duration=min(full.duration, sim))
    trajectory = simulate(short, "ode").trajectory
    results = []
    for width, height in SIZES:
        for quality in QUALITIES:
            options = VideoOptions(size=(width, height), quality=quality, progress=False)
            row = {"size": f"{width}x{height}", "quality": quality}
            row["bare_s"] = _bare(short, trajectory, options, frames)
            row["frame_s"] = _frames(short, trajectory, options, frames)
            row["video_s"] = _video(short, trajectory, options, frames)
            row["frame_fps_over_bare_fps"] = row["bare_s"] / row["frame_s"]
            results.append(row)
            print(json.dumps(row), file=sys.stderr, flush=True)
    default = VideoOptions()
    frames_500 = len(frame_times(500.0, DEFAULT_FPS, default_speed(500.0)))
    per_frame = next(r["video_s"] for r in results
                     if r["size"] == "1280x720" and r["quality"] == default.quality)
    return {
        "machine": platform.machine(),
        "processor": platform.processor(),
        "python": platform.python_version(),
        "mujoco_gl": requested_gl(),
        "gl_backend": backend,
        "gl_renderer": _gl_renderer(),
        "scenario": full.name,
        "frames_timed": frames,
        "cpus": os.cpu_count(),
        "load_average_before_after": [load_before, os.getloadavg()],
        "results": results,
        "default_quality": default.quality,
        "estimate_500s_default_video": {"frames": frames_500,
                                        "speed": default_speed(500.0),
                                        "wall_s": frames_500 * per_frame},
    }


def _bare(scenario, trajectory, options, frames) -> float:
    import mujoco

    with FrameRenderer(scenario, trajectory, {}, options) as prepared:
        prepared.pose(0)
        prepared._aim(0, 0)  # the same top camera the video uses
        model, camera = prepared.scene.model, prepared.camera
        quality = QUALITIES[options.quality]
        width, height = options.size
        with mujoco.Renderer(model, height, width) as renderer:
            def once() -> None:
                renderer.update_scene(prepared.data, camera)
                renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = quality.shadow
                renderer.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = quality.reflection
                renderer.render()
            once()
            start = time.perf_counter()
            for _ in range(frames):
                once()
            return (time.perf_counter() - start) / frames


def _frames(scenario, trajectory, options, frames) -> float:
    samples = len(trajectory.t)
    with FrameRenderer(scenario, trajectory, {}, options) as renderer:
        renderer.frame(0)
        start = time.perf_counter()
        for i in range(frames):
            renderer.frame(int(i * (samples - 1) / max(1, frames - 1)), frame_index=i)
        return (time.perf_counter() - start) / frames


def _video(scenario, trajectory, options, frames) -> float:
    speed = float(trajectory.t[-1]) / (frames - 1) * options.fps
    with tempfile.TemporaryDirectory() as folder:
        info = render_video(scenario, trajectory, {}, Path(folder) / "bench.mp4",
                            replace(options, speed=speed))
    return info["per_frame_s"]


def _gl_renderer() -> str | None:
    try:
        from OpenGL import GL

        value = GL.glGetString(GL.GL_RENDERER)
        return value.decode() if value else None
    except Exception:
        return None


if __name__ == "__main__":
    sys.exit(main())
