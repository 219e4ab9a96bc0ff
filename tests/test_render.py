"""The MP4: frame count and size, real content, the car where the camera says it is (issue 4)."""

from __future__ import annotations

import colorsys
import json
import os

import numpy as np
import pytest
from conftest import CAR, run_cli, scenario_dict

from lbcs_mujoco.physics.gl import configure_ffmpeg
from lbcs_mujoco.pipeline import simulate
from lbcs_mujoco.record.trajectory import Trajectory
from lbcs_mujoco.report.video import (
    FrameRenderer,
    RenderInterrupted,
    VideoOptions,
    default_speed,
    frame_times,
    nearest_samples,
    render_video,
)
from lbcs_mujoco.scenario.spec import load_scenario, scenario_from_dict

SIZE = (320, 240)
VIDEO_ARGS = ("--size", "320x240", "--quality", "low", "--fps", "10", "--speed", "1", "--quiet")


def _car_like(region: np.ndarray, rgba: np.ndarray) -> float:
    """Fraction of pixels in `region` (h, w, 3) whose hue is the car's and that are saturated."""
    car_hue = colorsys.rgb_to_hsv(*rgba[:3])[0]
    hits = 0
    pixels = region.reshape(-1, 3) / 255.0
    for r, g, b in pixels:
        hue, sat, val = colorsys.rgb_to_hsv(r, g, b)
        distance = min(abs(hue - car_hue), 1 - abs(hue - car_hue))
        hits += distance < 0.04 and sat > 0.35 and val > 0.3
    return hits / len(pixels)


def _window(image: np.ndarray, col: float, row: float, half: int = 2) -> np.ndarray:
    r, c = round(row), round(col)
    return image[r - half: r + half + 1, c - half: c + half + 1]


@pytest.fixture(scope="module")
def mujoco_video(tmp_path_factory):
    """A 3 s MuJoCo run rendered by the CLI (top camera, 320x240, 10 fps, speed 1)."""
    import yaml

    folder = tmp_path_factory.mktemp("video")
    path = folder / "short.yaml"
    raw = scenario_dict(name="short", time={"duration": 3, "dt": 0.01})
    path.write_text(yaml.safe_dump(raw, sort_keys=False), encoding="utf-8")
    out = folder / "out"
    result = run_cli("run", str(path), "--backend", "mujoco", "--out", str(out), "--no-plots",
                     *VIDEO_ARGS, timeout=120)
    assert result.returncode in (0, 1), result.stderr
    return path, out


def test_mp4_decodes_with_expected_frames_size_and_content(mujoco_video):
    import mediapy

    _, out = mujoco_video
    configure_ffmpeg()
    video = mediapy.read_video(out / "short.mp4")
    expected_frames = 3 * 10 // 1 + 1  # t = 0, 0.1, ..., 3.0
    assert video.shape == (expected_frames, SIZE[1], SIZE[0], 3)
    assert video.metadata.fps == pytest.approx(10)
    for frame in video[[0, len(video) // 2, -1]]:
        assert frame.std() > 10, "blank frame"
    change = np.abs(video[-1].astype(int) - video[0].astype(int)).mean()
    assert change > 0.2, "frames do not change over time"
    report = json.loads((out / "report.json").read_text())
    assert report["outputs"]["video"]["file"] == "short.mp4"
    assert report["outputs"]["video"]["frames"] == expected_frames
    assert not list(out.glob("*.png"))  # --no-plots


def test_car_colour_appears_where_the_car_projects(mujoco_video):
    """Project the car centre with the top camera; its colour must be there, not elsewhere."""
    import mediapy

    path, out = mujoco_video
    configure_ffmpeg()
    video = mediapy.read_video(out / "short.mp4")
    scenario = load_scenario(path)
    trajectory = Trajectory.load(out / "trajectory.npz")
    with np.load(out / "trajectory.npz") as saved:
        extra = {"qpos": saved["qpos"]}
    options = VideoOptions(size=SIZE, fps=10, speed=1, quality="low")
    times = frame_times(float(trajectory.t[-1]), 10, 1)
    samples = nearest_samples(trajectory.t, times)
    with FrameRenderer(scenario, trajectory, extra, options) as frames:
        rgba = frames.car_rgba[0]
        for index in (0, len(video) - 1):
            frames.frame(int(samples[index]))
            x, y = trajectory.cars[samples[index], 0, :2]
            car_z = frames.rest_z[0] + 0.1
            (col, row), (far_col, far_row) = frames.project(
                np.array([[x, y, car_z], [x, y + 5.0, 0.0]]))
            assert 3 <= col < SIZE[0] - 3 and 3 <= row < SIZE[1] - 3, "car out of view"
            image = video[index]
            assert _car_like(_window(image, col, row), rgba) > 0.6, (index, col, row)
            # Negative control: 5 m to the car's side there is floor, not car.
            assert _car_like(_window(image, far_col, far_row), rgba) < 0.1
        # The top camera shows the whole workspace: its corners project inside the frame.
        corners = np.array([[0, 0, 0], [scenario.width, 0, 0], [0, scenario.height, 0],
                            [scenario.width, scenario.height, 0]], dtype=float)
        pixels = frames.project(corners)
        assert np.all((pixels >= 0) & (pixels < SIZE)), pixels
        centre = frames.project(np.array([[scenario.width / 2, scenario.height / 2, 0.0]]))[0]
        assert np.allclose(centre, np.array(SIZE) / 2, atol=2)


def test_mujoco_frames_use_recorded_qpos_and_ode_frames_place_cars(mujoco_video):
    path, out = mujoco_video
    scenario = load_scenario(path)
    trajectory = Trajectory.load(out / "trajectory.npz")
    with np.load(out / "trajectory.npz") as saved:
        qpos = saved["qpos"]
    options = VideoOptions(size=SIZE, quality="low")
    with FrameRenderer(scenario, trajectory, {"qpos": qpos}, options) as frames:
        frames.pose(len(trajectory.t) - 1)
        assert np.array_equal(frames.data.qpos, qpos[-1])
        body = frames.scene.chassis_body[0]
        assert np.allclose(frames.data.xpos[body, :2], trajectory.cars[-1, 0, :2], atol=1e-6)
        boid = frames.scene.boid_body[0]
        assert np.allclose(frames.data.xpos[boid, :2], trajectory.boids[-1, 0])
    with FrameRenderer(scenario, trajectory, {}, options) as frames:  # as for an ode run
        frames.pose(len(trajectory.t) - 1)
        body = frames.scene.chassis_body[0]
        assert np.allclose(frames.data.xpos[body, :2], trajectory.cars[-1, 0, :2])
        heading = frames.data.xmat[body].reshape(3, 3)[:2, 0]
        theta = trajectory.cars[-1, 0, 2]
        assert np.allclose(heading, [np.cos(theta), np.sin(theta)], atol=1e-9)
        assert frames.data.xpos[body, 2] == pytest.approx(frames.rest_z[0])


def test_chase_camera_follows_the_first_car():
    scenario = scenario_from_dict(scenario_dict(time={"duration": 2, "dt": 0.01}), "t.yaml")
    trajectory = simulate(scenario, "ode").trajectory
    options = VideoOptions(size=SIZE, camera="chase", quality="low")
    with FrameRenderer(scenario, trajectory, {}, options) as frames:
        for sample in (0, len(trajectory.t) - 1):
            image = frames.frame(sample).copy()
            x, y = trajectory.cars[sample, 0, :2]
            col, row = frames.project(np.array([[x, y, 0.3]]))[0]
            assert np.allclose([col, row], np.array(SIZE) / 2, atol=1)
            assert _car_like(_window(image, col, row + 8, half=3), frames.car_rgba[0]) > 0.5


def test_frame_times_and_nearest_samples():
    times = frame_times(3.0, 10, 1.0)
    assert len(times) == 31 and times[-1] == pytest.approx(3.0)
    assert len(frame_times(2.95, 10, 1.0)) == 30
    t = np.array([0.0, 0.1, 0.2, 0.3])
    assert list(nearest_samples(t, np.array([0.0, 0.04, 0.06, 0.29, 5.0]))) == [0, 0, 1, 3, 3]
    assert default_speed(500) == pytest.approx(500 / 15) and default_speed(5) == 1
    assert 10 <= 500 / default_speed(500) <= 30


def test_bad_video_options_are_refused():
    for bad in ({"size": (321, 240)}, {"fps": 0}, {"camera": "side"}, {"quality": "ultra"},
                {"speed": -1.0}, {"size": (8, 8)}):
        with pytest.raises(ValueError):
            VideoOptions(**bad)
    VideoOptions()  # the defaults are valid


def test_interrupted_render_leaves_no_file(tmp_path):
    scenario = scenario_from_dict(scenario_dict(time={"duration": 1, "dt": 0.01}), "t.yaml")
    trajectory = simulate(scenario, "ode").trajectory
    calls = []

    def stop_after_three() -> str | None:
        calls.append(1)
        return "SIGINT" if len(calls) > 3 else None

    target = tmp_path / "x.mp4"
    with pytest.raises(RenderInterrupted):
        render_video(scenario, trajectory, {}, target,
                     VideoOptions(size=SIZE, progress=False, quality="low"),
                     should_stop=stop_after_three)
    assert list(tmp_path.iterdir()) == []


def test_cli_bad_size_exits_2(tmp_path, tmp_yaml):
    path = tmp_yaml(scenario_dict(time={"duration": 1, "dt": 0.01}))
    result = run_cli("run", str(path), "--backend", "ode", "--size", "big", "--out",
                     str(tmp_path / "o"))
    assert result.returncode == 2 and "--size" in result.stderr
    assert not (tmp_path / "o").exists()


def test_bogus_mujoco_gl_exits_2_before_running_and_no_video_still_works(tmp_path, tmp_yaml):
    path = tmp_yaml(scenario_dict(time={"duration": 1, "dt": 0.01},
                                  cars=[{**CAR, "target": [32, 10, 0.0]}]))
    env = {**os.environ, "MUJOCO_GL": "bogus"}
    out = tmp_path / "video"
    result = run_cli("run", str(path), "--backend", "ode", "--out", str(out), "--quiet",
                     env=env, timeout=120)
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert "Traceback" not in result.stderr
    for word in ("MUJOCO_GL=bogus", "EGL", "OSMesa"):
        assert word in lines[0]
    assert not out.exists()  # checked before the simulation: nothing written
    for backend in ("ode", "mujoco"):
        out = tmp_path / backend
        result = run_cli("run", str(path), "--backend", backend, "--no-video", "--out",
                         str(out), "--quiet", env=env, timeout=120)
        assert result.returncode in (0, 1), result.stderr
        assert (out / "report.json").is_file() and (out / "topview.png").is_file()
        assert not list(out.glob("*.mp4"))


def _top_level_boxes(path) -> list[str]:
    """The MP4's top-level box types in file order (ftyp, moov, mdat, ...)."""
    import struct

    data, found, at = path.read_bytes(), [], 0
    while at + 8 <= len(data):
        size, kind = struct.unpack(">I4s", data[at: at + 8])
        if size == 1:
            size = struct.unpack(">Q", data[at + 8: at + 16])[0]
        found.append(kind.decode("latin-1"))
        at += size if size else len(data)
    return found


def _fast_start(path) -> bool:
    boxes = _top_level_boxes(path)
    return "moov" in boxes and "mdat" in boxes and boxes.index("moov") < boxes.index("mdat")


def test_the_mp4_is_fast_start(mujoco_video, tmp_path):
    """moov before mdat: a browser plays a hosted copy before it has the whole file."""
    import subprocess

    _, out = mujoco_video
    assert _fast_start(out / "short.mp4"), _top_level_boxes(out / "short.mp4")
    # Negative control: the same stream remuxed by ffmpeg's default puts moov last.
    plain = tmp_path / "plain.mp4"
    subprocess.run([configure_ffmpeg(), "-v", "error", "-i", str(out / "short.mp4"), "-c",
                    "copy", str(plain)], check=True)
    assert not _fast_start(plain), _top_level_boxes(plain)


def test_frames_label_each_car_and_draw_its_path():
    """The car's name beside it and its whole path so far: the pixels there change when they
    are drawn, the pixels away from both do not."""
    raw = scenario_dict(time={"duration": 4, "dt": 0.01})
    scenario = scenario_from_dict(raw, "t.yaml")
    trajectory = simulate(scenario, "ode").trajectory
    options = VideoOptions(size=(640, 480), quality="low")
    last = len(trajectory.t) - 1
    with FrameRenderer(scenario, trajectory, {}, options) as frames:
        drawn = frames.frame(last).copy()
        frames._draw_paths_and_labels = lambda sample: None
        bare = frames.frame(last).copy()
        x, y = trajectory.cars[last, 0, :2]
        sx, sy = trajectory.cars[0, 0, :2]
        (col, row), (start_col, start_row), (far_col, far_row) = frames.project(np.array(
            [[x, y, 0.0], [sx, sy, 0.02], [x, y - 8.0, 0.0]]))
    changed = np.abs(drawn.astype(int) - bare.astype(int)).sum(axis=2) > 30
    label = changed[int(row) - 40: int(row), int(col): int(col) + 60]
    assert label.mean() > 0.02, "no label up and right of the car"
    assert _window(changed, start_col, start_row, half=3).any(), "no path at the start"
    # Negative control: 8 m beside the car nothing was drawn.
    assert not _window(changed, far_col, far_row, half=6).any()


def test_the_coarse_floor_grid_leaves_frames_visibly_the_same(monkeypatch):
    """The video's floor drawn on FLOOR_GRID_CELLS cells instead of the scene's 0.05 m grid:
    at most 1 pixel in 10,000 moves by more than 2 of 255 (top and free cameras; such a pixel
    is where a marker just above the floor meets it, whose depth the grid's triangles set)."""
    from lbcs_mujoco.report import video

    raw = scenario_dict(time={"duration": 4, "dt": 0.01})
    scenario = scenario_from_dict(raw, "t.yaml")
    trajectory = simulate(scenario, "ode").trajectory
    last = len(trajectory.t) - 1

    def frames_of(camera: str) -> np.ndarray:
        options = VideoOptions(size=(640, 480), quality="low", camera=camera)
        with FrameRenderer(scenario, trajectory, {}, options) as frames:
            plane = frames.scene.model.geom_type == 0
            spacing = float(frames.scene.model.geom_size[plane, 2].max())
            return frames.frame(last).astype(int), spacing

    for camera in ("top", "free"):
        coarse, coarse_spacing = frames_of(camera)
        with monkeypatch.context() as patch:
            patch.setattr(video, "coarsen_floor_grid", lambda model: None)
            fine, fine_spacing = frames_of(camera)
        assert coarse_spacing > 4 * fine_spacing  # the grid did get coarser
        moved = (np.abs(coarse - fine).max(axis=2) > 2).mean()
        assert moved <= 1e-4, (camera, moved)
        # Negative control: a floor of 4 cells moves the spot light's shading visibly.
        with monkeypatch.context() as patch:
            patch.setattr(video, "FLOOR_GRID_CELLS", 4)
            crude, _ = frames_of(camera)
        assert (np.abs(crude - fine).max(axis=2) > 2).mean() > 1e-4, camera
