"""A run's MP4 rendered in two processes at once: this one renders the first half of the
frames, a second (spawned) process the second half, each into its own MP4 segment from x264,
and ffmpeg joins the two without re-encoding (`-c copy`, fast start) into the final file.

    info = render_run_video(scenario, trajectory, extra, "renders/paper/paper.mp4", options)

The frames are the ones `video.render_video` makes, frame for frame (the second process
brings a chase camera to where the first half leaves it, `video.render_frames`); only the
encoding differs, the second segment starting on a key frame of its own. One process renders
it all (`video.render_video`) where the machine has one core, where the video has fewer than
SPLIT_MIN_FRAMES frames (a second process costs 1-2 s to start: imports, the scene, its GL
context), where `VideoOptions.workers` is 1, or inside a daemonic process (which may not
start one). If the second process fails (its GL context could not be made, it died), this
process renders its half too. A stop (`should_stop`) ends the second process and writes
nothing. The run's arrays reach the second process through a file in the segments' folder:
a spawned process that died before reading a large start message would leave this one
blocked writing it.
"""

from __future__ import annotations

import pickle
import queue
import subprocess
import tempfile
import time
from collections.abc import Callable
from multiprocessing import current_process, get_context
from pathlib import Path
from typing import Any

import numpy as np

from ..outputs import atomic_write_file
from ..physics.gl import configure_ffmpeg
from ..progress import progress_bar
from ..record.trajectory import Trajectory
from ..scenario.spec import Scenario
from ..threads import usable_cores
from .video import (
    RenderInterrupted,
    VideoOptions,
    frame_plan,
    render_segment,
    render_video,
    video_info,
)

SPLIT_MIN_FRAMES = 150
POLL_S = 0.1  # how often the wait for the second process looks at its messages and the stop


def workers_for(options: VideoOptions, frames: int) -> int:
    """How many processes render a video of `frames` frames (module docstring); one inside a
    daemonic process, which may not start another."""
    if current_process().daemon:
        return 1
    if options.workers is not None:
        return min(options.workers, 2)
    return 2 if usable_cores() >= 2 and frames >= SPLIT_MIN_FRAMES else 1


def render_run_video(scenario: Scenario, trajectory: Trajectory, extra: dict[str, np.ndarray],
                     path: str | Path, options: VideoOptions,
                     should_stop: Callable[[], str | None] | None = None) -> dict:
    """`video.render_video`'s MP4 and its info, in two processes where that pays (module
    docstring); `info["processes"]` says how many rendered it."""
    speed, times, samples = frame_plan(scenario, trajectory, options)
    if workers_for(options, len(times)) < 2:
        return {**render_video(scenario, trajectory, extra, path, options, should_stop),
                "processes": 1}
    half = len(times) // 2
    start = time.perf_counter()
    render_s = 0.0
    processes = 2

    def write(tmp: Path) -> None:
        nonlocal render_s, processes
        with tempfile.TemporaryDirectory(prefix=".segments.", dir=tmp.parent) as folder:
            first, second = Path(folder) / "first.mp4", Path(folder) / "second.mp4"
            job = Path(folder) / "job.pickle"  # the run's arrays: a file, not the start pipe
            with job.open("wb") as stream:
                pickle.dump((scenario, trajectory, extra, options), stream,
                            protocol=pickle.HIGHEST_PROTOCOL)
            context = get_context("spawn")
            messages = context.Queue()
            helper = context.Process(target=_second_half, daemon=True,
                                     args=(messages, str(job), half, str(second)))
            helper.start()
            try:
                with progress_bar(len(times), f"render {scenario.name}",
                                  enabled=options.progress, unit="frame", every=1) as advance:
                    tally = _Tally(advance, messages)
                    render_s = render_segment(scenario, trajectory, extra, options, times,
                                              samples, 0, half, first, should_stop,
                                              tally.mine)
                    outcome = tally.wait(helper, should_stop)
                if outcome is None:  # the second process failed: its half here
                    processes = 1
                    render_s += render_segment(scenario, trajectory, extra, options, times,
                                               samples, half, len(times), second, should_stop,
                                               lambda count: None)
                else:
                    render_s += outcome
            finally:
                if helper.is_alive():
                    helper.terminate()
                helper.join()
            _join_segments([first, second], tmp, Path(folder))

    atomic_write_file(path, write)
    info = video_info(path, options, speed, len(times), time.perf_counter() - start, render_s)
    return {**info, "processes": processes}


def _second_half(messages: Any, job: str, first: int, path: str) -> None:
    """The second process: frames `first`.. of the run pickled in `job` (scenario,
    trajectory, extra arrays, options) into the segment `path`; a ("frame", 1) message per
    frame, then ("done", seconds rendering) or ("failed", why)."""
    try:
        with open(job, "rb") as stream:
            scenario, trajectory, extra, options = pickle.load(stream)
        _, times, samples = frame_plan(scenario, trajectory, options)
        seconds = render_segment(scenario, trajectory, extra, options, times, samples, first,
                                 len(times), path, None,
                                 lambda count: messages.put(("frame", 1)))
    except Exception as err:  # reported to the parent, which renders its half instead
        messages.put(("failed", f"{type(err).__name__}: {err}"))
        return
    messages.put(("done", seconds))


class _Tally:
    """The frames both processes made so far, to the progress bar, and the second process's
    last word (`outcome`: ("done", seconds) or ("failed", why)) as its messages come."""

    def __init__(self, advance: Callable[[int], None], messages: Any) -> None:
        self.advance, self.messages = advance, messages
        self.own = self.other = 0
        self.outcome: tuple[str, object] | None = None

    def mine(self, count: int) -> None:
        """This process has made `count` frames."""
        self.own = count
        self.read(block=False)

    def read(self, block: bool) -> None:
        """Take the messages waiting (with `block`, wait up to POLL_S for the first)."""
        try:
            while self.outcome is None:
                kind, value = self.messages.get(timeout=POLL_S) if block \
                    else self.messages.get_nowait()
                block = False
                if kind == "frame":
                    self.other += int(value)
                else:
                    self.outcome = (kind, value)
        except queue.Empty:
            pass
        self.advance(self.own + self.other)

    def wait(self, helper: Any, should_stop: Callable[[], str | None] | None) -> float | None:
        """The second process's seconds rendering once it is done, or None if it failed or
        died. Raises RenderInterrupted when `should_stop()` gives a reason."""
        while self.outcome is None:
            if should_stop is not None and (reason := should_stop()):
                raise RenderInterrupted(f"rendering stopped while the second half rendered: "
                                        f"{reason}")
            alive = helper.is_alive()
            self.read(block=True)
            if self.outcome is None and not alive:
                self.read(block=False)  # what it put before it ended
                if self.outcome is None:
                    return None
        kind, value = self.outcome
        return float(value) if kind == "done" else None


def _join_segments(segments: list[Path], out: Path, folder: Path) -> None:
    """The segments one after the other into the MP4 `out`, streams copied, fast start."""
    listing = folder / "segments"  # the concat demuxer's list
    listing.write_text("".join(f"file '{segment}'\n" for segment in segments),
                       encoding="utf-8")
    subprocess.run([configure_ffmpeg(), "-v", "error", "-y", "-f", "concat", "-safe", "0",
                    "-i", str(listing), "-c", "copy", "-movflags", "+faststart", "-f", "mp4",
                    str(out)], check=True, capture_output=True)
