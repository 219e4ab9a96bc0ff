"""The MP4 of a run, rendered offscreen from its recorded samples after the simulation.

    options = VideoOptions(fps=30, size=(1280, 720), camera="top", quality="low")
    info = render_video(scenario, trajectory, extra, "renders/paper/paper.mp4", options)
    info["frames"], info["per_frame_s"]

Nothing is rendered inside the physics loop: a frame is made only at each video frame time
`i * speed / fps`, from the recorded sample nearest to it. A MuJoCo run's frames set `qpos` from
its `qpos` extra array (the real poses, wheels and all); an ode run (no `qpos`) places each car's
free joint kinematically from (x, y, theta) at its resting height, wheels at qpos0. Boids are the
mocap spheres at `trajectory.boids`. On top of the model's own geoms go user geoms (each car's
target disc and heading arrow, a fading trail of its path) and a text line (time, L): the
markers of `scene_markers.py`, which the live viewer draws too. Over the rendered image go each
car's whole path so far (a thin line in its colour; top and free cameras) and its name beside
it (`_draw_paths_and_labels`). The MP4 is written fast-start (`movflags +faststart`: the moov
atom before the media data, so a browser starts playing a hosted copy before it has all of it).

Things to trip on:
- `lbcs_mujoco.physics.gl.configure_gl()` must have run before mujoco was imported (the package's
  `__init__` does it); call `gl.check_rendering()` first to fail early with a clear message.
- The video is streamed to ffmpeg frame by frame (`mediapy.VideoWriter`), so memory stays flat
  however long the run; the file appears under its final name only when complete.
- `--speed` is simulated seconds per video second; the default makes a video of about
  `TARGET_VIDEO_S` seconds (never slow motion).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from ..outputs import atomic_write_file
from ..physics._mujoco import mujoco
from ..physics.gl import configure_ffmpeg
from ..physics.scene import SceneModel, build_scene
from ..progress import progress_bar
from ..record.trajectory import Trajectory
from ..scenario.spec import Scenario
from .scene_markers import (
    add_targets,
    add_trails,
    arrow_z,
    car_colours,
    fit_distance,
    max_marker_geoms,
    nearest_samples,
    overlay_text,
    path_points,
    pose_scene,
    rest_heights,
    trail_points,
    trail_seconds,
)

CAMERAS = ("top", "chase", "free")
DEFAULT_SIZE = (1280, 720)
DEFAULT_FPS = 30.0
DEFAULT_QUALITY = "low"
TARGET_VIDEO_S = 15.0
MAX_SIDE = 4096
FLOOR_GRID_CELLS = 128  # cells of a plane's render grid along its longer side, at most


@dataclass(frozen=True)
class Quality:
    """Render settings: MSAA samples of the offscreen buffer, shadows, floor reflections."""

    offsamples: int
    shadow: bool
    reflection: bool


QUALITIES = {
    "low": Quality(offsamples=0, shadow=False, reflection=False),
    "medium": Quality(offsamples=4, shadow=False, reflection=False),
    "high": Quality(offsamples=4, shadow=True, reflection=True),
}


class RenderInterrupted(RuntimeError):  # noqa: N818 - pairs with gl.RenderUnavailable
    """Rendering stopped by a signal (`should_stop` gave a reason); no video was written."""


@dataclass(frozen=True)
class VideoOptions:
    fps: float = DEFAULT_FPS
    speed: float | None = None  # simulated s per video s; None: default_speed(duration)
    size: tuple[int, int] = DEFAULT_SIZE  # width, height
    camera: str = "top"
    quality: str = DEFAULT_QUALITY
    progress: bool = True
    workers: int | None = None  # processes rendering it; None: parallel_video's rule

    def __post_init__(self) -> None:
        if not (math.isfinite(self.fps) and 1 <= self.fps <= 240):
            raise ValueError(f"fps must be in [1, 240], got {self.fps!r}")
        if self.speed is not None and not (math.isfinite(self.speed) and self.speed > 0):
            raise ValueError(f"speed must be a finite number > 0, got {self.speed!r}")
        width, height = self.size
        if not (16 <= width <= MAX_SIDE and 16 <= height <= MAX_SIDE):
            raise ValueError(f"size must be within 16..{MAX_SIDE} on each side, got "
                             f"{width}x{height}")
        if width % 2 or height % 2:
            raise ValueError(f"size must have even width and height (H.264), got "
                             f"{width}x{height}")
        if self.camera not in CAMERAS:
            raise ValueError(f"camera must be one of {', '.join(CAMERAS)}, got {self.camera!r}")
        if self.workers is not None and self.workers < 1:
            raise ValueError(f"workers must be >= 1, got {self.workers!r}")
        if self.quality not in QUALITIES:
            raise ValueError(f"quality must be one of {', '.join(QUALITIES)}, "
                             f"got {self.quality!r}")


def default_speed(duration: float) -> float:
    """Simulated seconds per video second so the video lasts about TARGET_VIDEO_S (>= 1)."""
    return max(1.0, float(duration) / TARGET_VIDEO_S)


def frame_times(t_end: float, fps: float, speed: float) -> np.ndarray:
    """(F,) simulated times of the video frames, `i * speed / fps` for every one <= t_end."""
    step = speed / fps
    count = math.floor(t_end / step + 1e-9) + 1
    return np.arange(count) * step


ENCODER_PRESET = "veryfast"  # x264's speed preset (its default: medium)


def writer_options(width: int, height: int) -> dict:
    """mediapy.VideoWriter's options: a fast-start MP4 from x264's `veryfast` preset at a
    quantiser 2 below mediapy's own default (qp 18 up to 640 x 480, else 26).

    On the paper video (451 frames at 1280 x 720) x264's default `medium` at qp 28 took 7.4
    CPU-s for 42.7 dB PSNR against the frames; `veryfast` at qp 26 takes 3.8 CPU-s for
    41.5 dB and a file 5 % larger (`veryfast` at qp 28: 40.8 dB); docs/performance.md."""
    return {"qp": 18 if width * height <= 640 * 480 else 26,
            "ffmpeg_args": ["-preset", ENCODER_PRESET, "-movflags", "+faststart"]}


def coarsen_floor_grid(model: mujoco.MjModel) -> None:
    """Give each finite plane of `model` a render grid of at most FLOOR_GRID_CELLS cells along
    its longer side (`geom_size[:, 2]`, the spacing; drawing only: a plane collides as an
    infinite one whatever its size).

    MuJoCo draws a plane as a grid of quads at that spacing, up to mjMAXPLANEGRID lines a side,
    so that per-vertex lighting follows a spot light across it; the scene's 0.05 gives the full
    200 x 200 on the paper floor, about half of llvmpipe's time per frame. The sun's light
    varies slowly across the floor: at 128 cells at most 1 pixel in 10,000 moves by more than
    2 of 255, where a marker just above the floor meets it (tests/test_render.py). Call it
    before the `mujoco.Renderer` (its context holds the grid).
    """
    planes = (model.geom_type == mujoco.mjtGeom.mjGEOM_PLANE) & (model.geom_size[:, 0] > 0) \
        & (model.geom_size[:, 1] > 0)
    half = model.geom_size[planes, :2].max(axis=1)
    model.geom_size[planes, 2] = np.maximum(model.geom_size[planes, 2],
                                            2 * half / FLOOR_GRID_CELLS)


def render_video(scenario: Scenario, trajectory: Trajectory, extra: dict[str, np.ndarray],
                 path: str | Path, options: VideoOptions,
                 should_stop: Callable[[], str | None] | None = None) -> dict:
    """Render `trajectory` to the MP4 `path` (atomically) in this process; returns what was
    rendered (`video_info`). `parallel_video.render_run_video` splits it over processes.

    Raises RenderInterrupted (nothing written) when `should_stop()` returns a reason.
    """
    speed, times, samples = frame_plan(scenario, trajectory, options)
    start = time.perf_counter()
    render_s = 0.0

    def write(tmp: Path) -> None:
        nonlocal render_s
        with progress_bar(len(times), f"render {scenario.name}", enabled=options.progress,
                          unit="frame", every=1) as advance:
            render_s = render_segment(scenario, trajectory, extra, options, times, samples, 0,
                                      len(times), tmp, should_stop, advance)

    atomic_write_file(path, write)
    return video_info(path, options, speed, len(times), time.perf_counter() - start, render_s)


def render_segment(scenario: Scenario, trajectory: Trajectory, extra: dict[str, np.ndarray],
                   options: VideoOptions, times: np.ndarray, samples: np.ndarray, first: int,
                   last: int, path: str | Path,
                   should_stop: Callable[[], str | None] | None,
                   on_frame: Callable[[int], None]) -> float:
    """Frames first..last-1 of the plan (`frame_plan`) into the MP4 `path` (`render_frames`,
    x264 at `writer_options`); the seconds spent making them."""
    import mediapy

    configure_ffmpeg()
    width, height = options.size
    with (FrameRenderer(scenario, trajectory, extra, options) as frames,
          mediapy.VideoWriter(path, shape=(height, width), fps=options.fps,
                              **writer_options(width, height)) as writer):
        return render_frames(frames, writer, times, samples, first, last, should_stop,
                             on_frame)


def frame_plan(scenario: Scenario, trajectory: Trajectory,
               options: VideoOptions) -> tuple[float, np.ndarray, np.ndarray]:
    """(speed, the frame times, the recorded sample nearest to each)."""
    speed = options.speed if options.speed is not None else default_speed(scenario.duration)
    times = frame_times(float(trajectory.t[-1]), options.fps, speed)
    return speed, times, nearest_samples(trajectory.t, times)


def render_frames(frames: FrameRenderer, writer: Any, times: np.ndarray, samples: np.ndarray,
                  first: int, last: int, should_stop: Callable[[], str | None] | None,
                  on_frame: Callable[[int], None]) -> float:
    """Frames first..last-1 of the plan into `writer` (`add_image`), `on_frame(count)` after
    each; the seconds spent making them (encoding excluded). A chase camera is first brought
    to where frames 0..first-1 leave it (`FrameRenderer.follow`). Raises RenderInterrupted
    when `should_stop()` gives a reason."""
    for frame_index in range(first):
        frames.follow(int(samples[frame_index]), frame_index)
    render_s = 0.0
    for frame_index in range(first, last):
        if should_stop is not None and (reason := should_stop()):
            raise RenderInterrupted(f"rendering stopped at frame {frame_index}: {reason}")
        tick = time.perf_counter()
        image = frames.frame(int(samples[frame_index]), float(times[frame_index]), frame_index)
        render_s += time.perf_counter() - tick
        writer.add_image(image)
        on_frame(frame_index - first + 1)
    return render_s


def video_info(path: str | Path, options: VideoOptions, speed: float, count: int, wall: float,
               render_s: float) -> dict:
    """What was rendered: the report's `outputs.video`."""
    return {
        "file": Path(path).name,
        "frames": count,
        "fps": options.fps,
        "speed": speed,
        "video_s": count / options.fps,
        "size": list(options.size),
        "camera": options.camera,
        "quality": options.quality,
        "wall_s": wall,
        "per_frame_s": wall / count,
        "render_per_frame_s": render_s / count,
    }


class FrameRenderer:
    """Poses the scene at one recorded sample and renders it with overlays, (H, W, 3) uint8.

        with FrameRenderer(scenario, trajectory, extra, options) as frames:
            image = frames.frame(sample, t_frame)
            pixels = frames.project(points)     # (N, 2) column, row of world points
    """

    def __init__(self, scenario: Scenario, trajectory: Trajectory,
                 extra: dict[str, np.ndarray], options: VideoOptions,
                 scene: SceneModel | None = None) -> None:
        self.scenario, self.trajectory, self.options = scenario, trajectory, options
        self.scene = scene if scene is not None else build_scene(scenario)
        model = self.scene.model
        quality = QUALITIES[options.quality]
        width, height = options.size
        model.vis.global_.offwidth = max(int(model.vis.global_.offwidth), width)
        model.vis.global_.offheight = max(int(model.vis.global_.offheight), height)
        model.vis.quality.offsamples = quality.offsamples
        if quality.shadow:
            model.light_castshadow[:] = 1
        coarsen_floor_grid(model)
        self.quality = quality
        self.data = mujoco.MjData(model)
        qpos = extra.get("qpos")
        self.qpos = qpos if qpos is not None and qpos.shape[1:] == (model.nq,) else None
        self.car_rgba = car_colours(self.scene)  # (m, 4)
        self.rest_z = rest_heights(self.scene)  # (m,)
        self._arrow_z = arrow_z(self.scene)
        self.trail_s = trail_seconds(scenario)
        self._user_geoms = max_marker_geoms(scenario)
        self.renderer = mujoco.Renderer(model, height, width,
                                        max_geom=model.ngeom + self._user_geoms + 100)
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        self._chase_azimuth: float | None = None
        self._image = np.empty((height, width, 3), dtype=np.uint8)
        self._font = _font(height)
        self._label_font = _font(int(height * 0.8))

    def __enter__(self) -> FrameRenderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        self.renderer.close()

    # -- one frame ---------------------------------------------------------------------------

    def pose(self, sample: int) -> None:
        """Set qpos and the boids' mocap_pos to recorded sample `sample`; update kinematics."""
        if self.qpos is not None:
            pose_scene(self.scene, self.data, self.trajectory.boids[sample],
                       qpos=self.qpos[sample])
        else:
            pose_scene(self.scene, self.data, self.trajectory.boids[sample],
                       car_state=self.trajectory.cars[sample], rest_z=self.rest_z)

    def frame(self, sample: int, t_frame: float | None = None, frame_index: int = 0) -> np.ndarray:
        """The frame of recorded sample `sample` (time shown: the sample's time)."""
        self.pose(sample)
        self._aim(sample, frame_index)
        renderer = self.renderer
        renderer.update_scene(self.data, self.camera)
        flags = renderer.scene.flags
        flags[mujoco.mjtRndFlag.mjRND_SHADOW] = self.quality.shadow
        flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = self.quality.reflection
        add_targets(renderer.scene, self.scenario, self.car_rgba, self._arrow_z)
        self._add_trails(sample)
        renderer.render(out=self._image)
        self._draw_paths_and_labels(sample)
        self._draw_text(sample)
        return self._image

    def project(self, points: np.ndarray) -> np.ndarray:
        """(N, 2) image column, row of world points (N, 3) under the last frame's camera."""
        cams = self.renderer.scene.camera
        pos = (np.asarray(cams[0].pos) + np.asarray(cams[1].pos)) / 2
        forward, up = np.asarray(cams[0].forward), np.asarray(cams[0].up)
        right = np.cross(forward, up)
        near, top, bottom = cams[0].frustum_near, cams[0].frustum_top, cams[0].frustum_bottom
        width, height = self.options.size
        rel = np.atleast_2d(points) - pos
        depth = rel @ forward
        x = rel @ right * near / depth
        y = rel @ up * near / depth
        half_h = (top - bottom) / 2
        half_w = half_h * width / height
        col = width / 2 + x / half_w * width / 2
        row = height / 2 - (y - (top + bottom) / 2) / half_h * height / 2
        return np.stack([col, row], axis=1)

    # -- camera ------------------------------------------------------------------------------

    def _aim(self, sample: int, frame_index: int) -> None:
        sc, cam = self.scenario, self.camera
        width, height = self.options.size
        fit = fit_distance(sc, float(self.scene.model.vis.global_.fovy), width, height)
        if self.options.camera == "top":
            cam.lookat[:] = [sc.width / 2, sc.height / 2, 0.0]
            cam.distance, cam.azimuth, cam.elevation = fit, 90.0, -90.0
        elif self.options.camera == "free":
            cam.lookat[:] = [sc.width / 2, sc.height / 2, 0.0]
            cam.distance, cam.azimuth, cam.elevation = 1.15 * fit, 60.0, -50.0
        else:  # chase the first car from behind, heading smoothed over ~1 s of video
            self.follow(sample, frame_index)
            x, y = self.trajectory.cars[sample, 0, :2]
            size = float(self.scenario.cars.length[0])
            cam.lookat[:] = [x, y, 0.3]
            cam.distance = max(6.0, 8.0 * size)
            cam.azimuth, cam.elevation = self._chase_azimuth, -25.0

    def follow(self, sample: int, frame_index: int) -> None:
        """The chase camera's azimuth after frame `frame_index` (of sample `sample`): the first
        car's heading, smoothed with gain 1 - exp(-1 / fps) per frame; frame 0 starts on it."""
        target = math.degrees(self.trajectory.cars[sample, 0, 2])
        if self._chase_azimuth is None or frame_index == 0:
            self._chase_azimuth = target
        else:
            gain = 1.0 - math.exp(-1.0 / self.options.fps)
            delta = (target - self._chase_azimuth + 180.0) % 360.0 - 180.0
            self._chase_azimuth += gain * delta

    # -- overlays ----------------------------------------------------------------------------

    def _add_trails(self, sample: int) -> None:
        """Each car's path over the last `trail_s`, fading with age (`scene_markers`)."""
        traj = self.trajectory
        trail = trail_points(traj.t, traj.cars[:, :, :2], sample, self.trail_s)
        if trail is not None:
            line_px = max(3.0, self.options.size[1] / 120)
            add_trails(self.renderer.scene, *trail, self.car_rgba, line_px)

    def _draw_paths_and_labels(self, sample: int) -> None:
        """Each car's path up to `sample` (top and free cameras) and its name beside it, in
        its colour, drawn on the rendered image (PIL)."""
        traj, width, height = self.trajectory, *self.options.size
        image = Image.fromarray(self._image)
        draw = ImageDraw.Draw(image)
        line = max(1, height // 360)
        for k, name in enumerate(self.scenario.cars.names):
            colour = tuple(int(255 * c) for c in self.car_rgba[k][:3])
            if self.options.camera != "chase":
                path = path_points(traj.cars[:, k, :2], sample)
                if len(path) > 1:
                    pixels = self.project(np.column_stack([path, np.full(len(path), 0.02)]))
                    draw.line([tuple(p) for p in pixels], fill=colour, width=line)
            x, y = traj.cars[sample, k, :2]
            if not (np.isfinite(x) and np.isfinite(y)):
                continue
            col, row = self.project(np.array([[x, y, self._arrow_z]]))[0]
            offset = 0.6 * float(self.scenario.cars.radius[k]) * height / max(
                self.scenario.height, 1e-9) + 4
            if 0 <= col < width and 0 <= row < height:
                draw.text((col + offset, row - offset), name, font=self._label_font,
                          fill=(255, 255, 255), stroke_width=max(2, line + 1),
                          stroke_fill=colour, anchor="ld")
        self._image[:] = np.asarray(image)

    def _draw_text(self, sample: int) -> None:
        """`t = ... s   L = ...` in the top-left corner, white on a dark box (PIL)."""
        traj = self.trajectory
        text = overlay_text(self.scenario.name, float(traj.t[sample]), float(traj.L[sample]))
        font = self._font
        _, _, right, bottom = font.getbbox(text)
        pad = max(4, self.options.size[1] // 90)
        box_w = min(self.options.size[0], right + 2 * pad)
        box_h = min(self.options.size[1], bottom + 2 * pad)
        region = self._image[:box_h, :box_w]
        strip = Image.fromarray(region)
        dark = Image.new("RGB", strip.size, (0, 0, 0))
        strip = Image.blend(strip, dark, 0.55)
        ImageDraw.Draw(strip).text((pad, pad), text, fill=(255, 255, 255), font=font)
        region[:] = np.asarray(strip)


def _font(height: int) -> ImageFont.FreeTypeFont | ImageFont.ImageFont:
    return ImageFont.load_default(size=max(10, height // 28))
