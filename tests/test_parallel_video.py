"""The MP4 in two processes (report/parallel_video.py): the frames one process makes, in their
order, one fast-start file; a chase camera carried across the split; a second process that
ends without a word leaves its half to this one; a stop ends both and writes nothing."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import scenario_dict

from lbcs_mujoco.physics.gl import configure_ffmpeg
from lbcs_mujoco.pipeline import simulate
from lbcs_mujoco.report import parallel_video
from lbcs_mujoco.report.parallel_video import render_run_video, workers_for
from lbcs_mujoco.report.video import (
    FrameRenderer,
    RenderInterrupted,
    VideoOptions,
    frame_plan,
    render_frames,
)
from lbcs_mujoco.scenario.spec import scenario_from_dict

SIZE = (320, 240)
# One frame decoded from two encodes differs by at most 26 of 255 in a pixel here (x264 at
# qp 18); a pixel further off than MOVED is the scene's content, not the encoding.
MOVED = 40


@pytest.fixture(scope="module")
def run():
    """An 8 s ode run of the test car: 81 frames at 10 fps and speed 1."""
    scenario = scenario_from_dict(scenario_dict(time={"duration": 8, "dt": 0.01}), "t.yaml")
    return scenario, simulate(scenario, "ode").trajectory


def options(**changes: object) -> VideoOptions:
    return VideoOptions(**{"size": SIZE, "fps": 10, "speed": 1.0, "quality": "low",
                           "progress": False, **changes})


def decoded(path) -> np.ndarray:
    import mediapy

    configure_ffmpeg()
    return mediapy.read_video(path).astype(float)


def moved(video: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """Per frame, the share of pixels more than MOVED off the reference frame of the same
    index in some channel."""
    return (np.abs(video - reference).max(axis=3) > MOVED).mean(axis=(1, 2))


def test_two_processes_give_the_frames_of_one_in_order(run, tmp_path, monkeypatch) -> None:
    """Every frame of the joined file is, up to encoding, the frame one process makes, and the
    file starts with its index (ftyp, then moov). The negative control joins the two halves the
    wrong way round: then every frame has the car elsewhere (about 1 % of its pixels moved)."""
    scenario, trajectory = run
    single = render_run_video(scenario, trajectory, {}, tmp_path / "one.mp4", options(workers=1))
    split = render_run_video(scenario, trajectory, {}, tmp_path / "two.mp4", options(workers=2))
    assert (single["processes"], split["processes"]) == (1, 2)
    assert split["frames"] == single["frames"] == 81
    one, two = decoded(tmp_path / "one.mp4"), decoded(tmp_path / "two.mp4")
    assert two.shape == one.shape == (81, SIZE[1], SIZE[0], 3)
    assert moved(two, one).max() == 0
    head = (tmp_path / "two.mp4").read_bytes()[:64]
    assert head[4:8] == b"ftyp" and b"moov" in head

    join = parallel_video._join_segments
    monkeypatch.setattr(parallel_video, "_join_segments",
                        lambda segments, out, folder: join(segments[::-1], out, folder))
    render_run_video(scenario, trajectory, {}, tmp_path / "swapped.mp4", options(workers=2))
    assert moved(decoded(tmp_path / "swapped.mp4"), one).min() > 0.005


class Frames:
    """A writer that keeps the frames (`render_frames`'s `add_image`)."""

    def __init__(self) -> None:
        self.images: list[np.ndarray] = []

    def add_image(self, image: np.ndarray) -> None:
        self.images.append(image.copy())


def test_the_second_half_starts_where_the_chase_camera_was(run) -> None:
    """`render_frames` from frame k brings the chase camera to where frames 0..k-1 leave it:
    the same pixels as frames k.. of one pass over every frame. The negative control renders
    frames k.. without that (the camera starts on the car's heading): other pixels."""
    scenario, trajectory = run
    chase = options(camera="chase")
    _, times, samples = frame_plan(scenario, trajectory, chase)
    k = len(times) // 2
    whole, second, cold = Frames(), Frames(), Frames()
    with FrameRenderer(scenario, trajectory, {}, chase) as frames:
        render_frames(frames, whole, times, samples, 0, len(times), None, lambda n: None)
    with FrameRenderer(scenario, trajectory, {}, chase) as frames:
        render_frames(frames, second, times, samples, k, len(times), None, lambda n: None)
    with FrameRenderer(scenario, trajectory, {}, chase) as frames:
        for index in range(k, len(times)):
            cold.add_image(frames.frame(int(samples[index]), float(times[index]), index))
    assert all(np.array_equal(a, b) for a, b in zip(whole.images[k:], second.images,
                                                    strict=True))
    assert not np.array_equal(whole.images[k], cold.images[0])


def ends_at_once(*args: object) -> None:
    """A second process that says nothing and ends (the failure the parent must survive)."""


def test_a_second_process_that_ends_leaves_its_half_here(run, tmp_path, monkeypatch) -> None:
    """The second process ends without rendering or a message: this process renders its half
    too, and the file has every frame."""
    scenario, trajectory = run
    monkeypatch.setattr(parallel_video, "_second_half", ends_at_once)
    info = render_run_video(scenario, trajectory, {}, tmp_path / "x.mp4", options(workers=2))
    assert info["processes"] == 1
    assert decoded(tmp_path / "x.mp4").shape[0] == 81


def test_a_stop_ends_both_and_writes_nothing(run, tmp_path) -> None:
    """A reason from `should_stop` during the first half: RenderInterrupted, nothing left in
    the folder (neither the video nor the segments)."""
    scenario, trajectory = run
    calls = []

    def stop_after_five() -> str | None:
        calls.append(1)
        return "SIGTERM" if len(calls) > 5 else None

    with pytest.raises(RenderInterrupted):
        render_run_video(scenario, trajectory, {}, tmp_path / "x.mp4", options(workers=2),
                         should_stop=stop_after_five)
    assert list(tmp_path.iterdir()) == []


def test_the_rule_for_how_many_processes(monkeypatch) -> None:
    """Two for a long video on two cores or more; one for a short video, one core,
    `workers=1` or a daemonic process; `workers` above 2 is 2."""
    monkeypatch.setattr(parallel_video, "usable_cores", lambda: 2)
    many = parallel_video.SPLIT_MIN_FRAMES
    assert workers_for(options(), many) == 2
    assert workers_for(options(), many - 1) == 1
    assert workers_for(options(workers=1), many) == 1
    assert workers_for(options(workers=8), 10) == 2
    monkeypatch.setattr(parallel_video, "usable_cores", lambda: 1)
    assert workers_for(options(), many) == 1
    monkeypatch.setattr(parallel_video, "usable_cores", lambda: 2)
    monkeypatch.setattr(parallel_video.current_process(), "daemon", True)
    assert workers_for(options(workers=2), many) == 1
    with pytest.raises(ValueError):
        options(workers=0)


UNGUARDED = """
from lbcs_mujoco.scenario.spec import scenario_from_dict
from lbcs_mujoco.pipeline import simulate
from lbcs_mujoco.report.parallel_video import render_run_video
from lbcs_mujoco.report.video import VideoOptions
raw = {raw!r}
scenario = scenario_from_dict(raw, "t.yaml")
trajectory = simulate(scenario, "ode").trajectory
info = render_run_video(scenario, trajectory, {{}}, {path!r},
                        VideoOptions(size=(160, 120), fps=10, speed=1.0, progress=False,
                                     workers=2))
print("processes", info["processes"], "frames", info["frames"])
"""


def test_a_script_without_a_main_guard_still_gets_its_video(tmp_path) -> None:
    """A user's script with no `if __name__ == "__main__"`: the spawned process re-runs it
    on import and dies starting its own second process; this one must not hang (the run's
    arrays go through a file, so nothing large waits in the start pipe) and renders the
    second half itself. With the arrays in the start message instead (checked by hand) the
    script hangs past this timeout."""
    import subprocess
    import sys

    script = tmp_path / "script.py"
    raw = scenario_dict(time={"duration": 8, "dt": 0.01})
    script.write_text(UNGUARDED.format(raw=raw, path=str(tmp_path / "x.mp4")),
                      encoding="utf-8")
    done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                          timeout=180, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert "processes 1 frames 81" in done.stdout
    assert decoded(tmp_path / "x.mp4").shape[0] == 81
