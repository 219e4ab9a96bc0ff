"""The MP4 of a run, rendered offscreen from its recorded samples after the simulation.

    options = VideoOptions(fps=30, size=(1280, 720), camera="top", quality="low")
    info = render_video(scenario, trajectory, extra, "renders/paper/paper.mp4", options)
    info["frames"], info["per_frame_s"]

Nothing is rendered inside the physics loop: a frame is made only at each video frame time
`i * speed / fps`, from the recorded sample nearest to it. A MuJoCo run's frames set `qpos` from
its `qpos` extra array (the real poses, wheels and all); an ode run (no `qpos`) places each car's
free joint kinematically from (x, y, theta) at its resting height, wheels at qpos0. Boids are the
mocap spheres at `trajectory.boids`. On top of the model's own geoms go user geoms (each car's
target disc and heading arrow, a fading trail of its path) and a text line (time, L).

Things to trip on:
- `lbcs_mujoco.gl.configure_gl()` must have run before mujoco was imported (the package's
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

import mujoco
import numpy as np
from PIL import Image, ImageDraw, ImageFont

from .gl import configure_ffmpeg
from .model import SceneModel, build_scene
from .outputs import atomic_write_file
from .progress import progress_bar
from .scenario import Scenario
from .trajectory import Trajectory

CAMERAS = ("top", "chase", "free")
DEFAULT_SIZE = (1280, 720)
DEFAULT_FPS = 30.0
DEFAULT_QUALITY = "low"
TARGET_VIDEO_S = 15.0
MAX_SIDE = 4096
TRAIL_SEGMENTS = 60
TRAIL_FRACTION = 0.25  # of the duration a trail reaches back (at least TRAIL_MIN_S)
TRAIL_MIN_S = 5.0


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


def nearest_samples(t: np.ndarray, times: np.ndarray) -> np.ndarray:
    """(F,) index of the sample of `t` (sorted) nearest to each of `times`."""
    right = np.clip(np.searchsorted(t, times), 1, len(t) - 1) if len(t) > 1 else None
    if right is None:
        return np.zeros(len(times), dtype=int)
    left = right - 1
    return np.where(np.abs(times - t[left]) <= np.abs(t[right] - times), left, right)


def render_video(scenario: Scenario, trajectory: Trajectory, extra: dict[str, np.ndarray],
                 path: str | Path, options: VideoOptions,
                 should_stop: Callable[[], str | None] | None = None) -> dict:
    """Render `trajectory` to the MP4 `path` (atomically); returns what was rendered.

    Raises RenderInterrupted (nothing written) when `should_stop()` returns a reason.
    """
    import mediapy

    configure_ffmpeg()
    speed = options.speed if options.speed is not None else default_speed(scenario.duration)
    times = frame_times(float(trajectory.t[-1]), options.fps, speed)
    samples = nearest_samples(trajectory.t, times)
    width, height = options.size
    start = time.perf_counter()
    render_s = 0.0

    def write(tmp: Path) -> None:
        nonlocal render_s
        with (FrameRenderer(scenario, trajectory, extra, options) as frames,
              mediapy.VideoWriter(tmp, shape=(height, width), fps=options.fps) as writer,
              progress_bar(len(times), f"render {scenario.name}", enabled=options.progress,
                           unit="frame", every=1) as advance):
            for frame_index, (t_frame, sample) in enumerate(zip(times, samples, strict=True)):
                if should_stop is not None and (reason := should_stop()):
                    raise RenderInterrupted(f"rendering stopped at frame {frame_index}: {reason}")
                tick = time.perf_counter()
                image = frames.frame(int(sample), float(t_frame), frame_index)
                render_s += time.perf_counter() - tick
                writer.add_image(image)
                advance(frame_index + 1)

    atomic_write_file(path, write)
    wall = time.perf_counter() - start
    return {
        "file": Path(path).name,
        "frames": len(times),
        "fps": options.fps,
        "speed": speed,
        "video_s": len(times) / options.fps,
        "size": [width, height],
        "camera": options.camera,
        "quality": options.quality,
        "wall_s": wall,
        "per_frame_s": wall / len(times),
        "render_per_frame_s": render_s / len(times),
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
        self.quality = quality
        self.data = mujoco.MjData(model)
        qpos = extra.get("qpos")
        self.qpos = qpos if qpos is not None and qpos.shape[1:] == (model.nq,) else None
        m = scenario.cars.count
        self.car_rgba = model.geom_rgba[self.scene.chassis_geom].copy()  # (m, 4)
        self.rest_z = model.qpos0[np.asarray(self.scene.qpos_adr) + 2].copy()  # (m,)
        self._span = max(scenario.width, scenario.height)
        self._arrow_z = 2.5 * self.scene.boid_z  # above the chassis: visible once it arrives
        self.trail_s = max(TRAIL_MIN_S, TRAIL_FRACTION * scenario.duration)
        self._user_geoms = m * (TRAIL_SEGMENTS + 2)
        self.renderer = mujoco.Renderer(model, height, width,
                                        max_geom=model.ngeom + self._user_geoms + 100)
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        self._chase_azimuth: float | None = None
        self._image = np.empty((height, width, 3), dtype=np.uint8)
        self._font = _font(height)

    def __enter__(self) -> FrameRenderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        self.renderer.close()

    # -- one frame ---------------------------------------------------------------------------

    def pose(self, sample: int) -> None:
        """Set qpos and the boids' mocap_pos to recorded sample `sample`; update kinematics."""
        model, data, scene = self.scene.model, self.data, self.scene
        if self.qpos is not None:
            data.qpos[:] = self.qpos[sample]
        else:
            data.qpos[:] = model.qpos0
            cars = self.trajectory.cars[sample]  # (m, 5)
            adr = np.asarray(scene.qpos_adr)
            half = cars[:, 2] / 2
            data.qpos[adr] = cars[:, 0]
            data.qpos[adr + 1] = cars[:, 1]
            data.qpos[adr + 2] = self.rest_z
            data.qpos[adr + 3] = np.cos(half)
            data.qpos[adr + 4] = 0.0
            data.qpos[adr + 5] = 0.0
            data.qpos[adr + 6] = np.sin(half)
        if scene.boid_count:
            mocap = np.asarray(scene.boid_mocap)
            data.mocap_pos[mocap, :2] = self.trajectory.boids[sample]
            data.mocap_pos[mocap, 2] = scene.boid_z
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        mujoco.mj_camlight(model, data)

    def frame(self, sample: int, t_frame: float | None = None, frame_index: int = 0) -> np.ndarray:
        """The frame of recorded sample `sample` (time shown: the sample's time)."""
        self.pose(sample)
        self._aim(sample, frame_index)
        renderer = self.renderer
        renderer.update_scene(self.data, self.camera)
        flags = renderer.scene.flags
        flags[mujoco.mjtRndFlag.mjRND_SHADOW] = self.quality.shadow
        flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = self.quality.reflection
        self._add_targets()
        self._add_trails(sample)
        renderer.render(out=self._image)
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
        fovy = math.radians(float(self.scene.model.vis.global_.fovy))
        margin = 1.0  # wall thickness and a little air
        half_v = max(sc.height / 2, sc.width / 2 * height / width) + margin
        fit = half_v / math.tan(fovy / 2)
        if self.options.camera == "top":
            cam.lookat[:] = [sc.width / 2, sc.height / 2, 0.0]
            cam.distance, cam.azimuth, cam.elevation = fit, 90.0, -90.0
        elif self.options.camera == "free":
            cam.lookat[:] = [sc.width / 2, sc.height / 2, 0.0]
            cam.distance, cam.azimuth, cam.elevation = 1.15 * fit, 60.0, -50.0
        else:  # chase the first car from behind, heading smoothed over ~1 s of video
            x, y, theta = self.trajectory.cars[sample, 0, :3]
            target = math.degrees(theta)
            if self._chase_azimuth is None or frame_index == 0:
                self._chase_azimuth = target
            else:
                gain = 1.0 - math.exp(-1.0 / self.options.fps)
                delta = (target - self._chase_azimuth + 180.0) % 360.0 - 180.0
                self._chase_azimuth += gain * delta
            size = float(self.scenario.cars.length[0])
            cam.lookat[:] = [x, y, 0.3]
            cam.distance = max(6.0, 8.0 * size)
            cam.azimuth, cam.elevation = self._chase_azimuth, -25.0

    # -- overlays ----------------------------------------------------------------------------

    def _add_targets(self) -> None:
        """A translucent disc of radius target_tolerance and an arrow along the target heading."""
        scn, cars = self.renderer.scene, self.scenario.cars
        eye = np.eye(3).ravel()
        for k in range(cars.count):
            if scn.ngeom + 2 > scn.maxgeom:
                return
            x, y, heading = (float(v) for v in cars.target[k])
            rgba = self.car_rgba[k].astype(np.float32)
            disc = scn.geoms[scn.ngeom]
            mujoco.mjv_initGeom(disc, mujoco.mjtGeom.mjGEOM_CYLINDER,
                                np.array([float(cars.target_tolerance[k]), 0.005, 0.0]),
                                np.array([x, y, 0.006]), eye,
                                np.array([rgba[0], rgba[1], rgba[2], 0.45], dtype=np.float32))
            scn.ngeom += 1
            arrow = scn.geoms[scn.ngeom]
            length = max(1.5 * float(cars.length[k]), self._span / 15)
            mujoco.mjv_initGeom(arrow, mujoco.mjtGeom.mjGEOM_ARROW, np.zeros(3), np.zeros(3),
                                eye, np.array([rgba[0], rgba[1], rgba[2], 0.9], dtype=np.float32))
            mujoco.mjv_connector(arrow, mujoco.mjtGeom.mjGEOM_ARROW, 0.1 * length,
                                 np.array([x, y, self._arrow_z]),
                                 np.array([x + length * math.cos(heading),
                                           y + length * math.sin(heading), self._arrow_z]))
            scn.ngeom += 1

    def _add_trails(self, sample: int) -> None:
        """Capsules along each car's path over the last `trail_s`, fading with age."""
        scn, traj = self.renderer.scene, self.trajectory
        t_now = float(traj.t[sample])
        ages = np.linspace(0.0, self.trail_s, TRAIL_SEGMENTS + 1)
        times = t_now - ages
        times = times[times >= traj.t[0]]
        if len(times) < 2:
            return
        index = nearest_samples(traj.t, times)
        index[0] = sample
        points = traj.cars[index, :, :2]  # (P, m, 2)
        alpha = 0.85 * (1.0 - ages[: len(times)] / self.trail_s)
        eye = np.eye(3).ravel()
        zeros = np.zeros(3)
        # GL lines, not capsules: 60 capsule meshes per car cost ~30 % of a frame on llvmpipe
        line_px = max(3.0, self.options.size[1] / 120)
        for k in range(traj.cars.shape[1]):
            rgba = self.car_rgba[k].astype(np.float32)
            for j in range(len(times) - 1):
                a, b = points[j, k], points[j + 1, k]
                if abs(a[0] - b[0]) + abs(a[1] - b[1]) < 1e-6:
                    continue
                if scn.ngeom >= scn.maxgeom:
                    return
                geom = scn.geoms[scn.ngeom]
                mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_LINE, zeros, zeros, eye,
                                    np.array([rgba[0], rgba[1], rgba[2], alpha[j + 1]],
                                             dtype=np.float32))
                mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_LINE, line_px,
                                     np.array([a[0], a[1], 0.02]), np.array([b[0], b[1], 0.02]))
                scn.ngeom += 1

    def _draw_text(self, sample: int) -> None:
        """`t = ... s   L = ...` in the top-left corner, white on a dark box (PIL)."""
        traj = self.trajectory
        text = f"{self.scenario.name}   t = {traj.t[sample]:7.1f} s   L = {traj.L[sample]:.4g}"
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
