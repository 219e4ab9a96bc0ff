"""The live viewer: MuJoCo's passive viewer on a Simulation that steps at S times real time.

    python -m lbcs_mujoco view paper [--backend mujoco|ode] [--speed 5]

    sim = Simulation(scenario, "ode")
    with LiveView(sim, speed=5.0) as live:        # opens the window (display_problem() first)
        live.run()                                # frame after frame until the window closes
    print(format_summary(build_report(sim.result())))

The window shows the run as the video does (`scene_markers`): each car's target disc and arrow,
its fading trail, and over it the scenario, t, L and dL/dt. The window draws its own copy of
the scenario's MuJoCo scene, posed each frame as the video poses it: a MuJoCo run from the
simulation's `data.qpos` (the real poses), an ode run with its cars placed kinematically. So
the viewer never touches the physics (its mouse perturbations move nothing).

Things to trip on:
- Space pauses and resumes, Backspace resets to t = 0; the viewer's own mouse and keys still
  move the camera. The key callback runs on the viewer's thread: it only queues the key, and
  the stepping thread acts on it between frames.
- `--speed` is simulated seconds per wall second. A simulation slower than that runs as fast
  as it can (the overlay shows the rate it gets); it never tries to catch up a backlog. Each
  frame steps for at least as long as the last frame took to draw, so a slow (software)
  OpenGL costs frames, not simulated time.
- At the scenario's end (or when the run stops: divergence) the last state stays on screen
  until the window is closed. Closing it earlier ends the run there
  (`interrupted by closing the viewer`); `view` then prints the summary `run` prints.
- Without a display (no DISPLAY / WAYLAND_DISPLAY, or one GLFW cannot open a window on),
  `view` exits 2 with one line pointing to `run`, which needs no window.
"""

from __future__ import annotations

import argparse
import math
import os
import queue
import sys
import threading
import time
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from .errors import EXIT_BAD_INPUT, EXIT_FAILED, EXIT_OK, EXIT_SIGNAL
from .scenario.spec import MAPPINGS

if TYPE_CHECKING:  # the simulation loads the controller and scipy: only `view` itself does
    from .simulation import Simulation

# mujoco, and the modules that import it, load when a window opens, not with the CLI.

FRAME_S = 1 / 60  # the viewer's frame period (wall seconds)
STEP_BUDGET_S = 0.7 * FRAME_S  # stepping time per frame at least (more if drawing is slow)
LINE_PX = 3.0  # trail width
KEY_SPACE, KEY_BACKSPACE = 32, 259  # GLFW key codes, as key_callback receives them
CLOSED_BY = "closing the viewer"
JOIN_S = 10.0  # how long to wait for the viewer's thread after closing the window
RATE_GAIN = 0.1  # smoothing of the shown simulation rate, per frame


def display_problem() -> str | None:
    """Why no viewer window can be opened here (one line), or None if one can."""
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        return "no display (DISPLAY and WAYLAND_DISPLAY are not set)"
    from .physics._mujoco import mujoco

    try:
        import glfw
        import mujoco.viewer  # noqa: F401 - fails here, not in the viewer's thread
    except (ImportError, RuntimeError) as err:
        return f"the viewer cannot load GLFW ({type(err).__name__}: {err})"
    reporting, glfw.ERROR_REPORTING = glfw.ERROR_REPORTING, "ignore"
    try:
        display = os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
        if not glfw.init():
            return f"GLFW cannot open the display {display!r}"
        # mujoco's viewer thread would wait forever for a window it failed to make: try one.
        glfw.window_hint(glfw.VISIBLE, glfw.FALSE)
        window = glfw.create_window(16, 16, "probe", None, None)
        if not window:
            return f"GLFW cannot make an OpenGL window on the display {display!r}"
        glfw.destroy_window(window)
        glfw.default_window_hints()
    finally:
        glfw.ERROR_REPORTING = reporting
    return None


class LiveView:
    """A Simulation shown in MuJoCo's passive viewer, stepped live (module docstring)."""

    def __init__(self, sim: Simulation, speed: float = 1.0) -> None:
        if not (math.isfinite(speed) and speed > 0):
            raise ValueError(f"speed must be a finite number > 0, got {speed!r}")
        self.sim, self.speed = sim, float(speed)
        self.paused = False
        self.rate = 0.0  # simulated seconds per wall second, smoothed over frames
        from .physics._mujoco import mujoco
        from .physics.scene import build_scene
        from .report import scene_markers as markers

        scenario = sim.scenario
        self.scene = build_scene(scenario)
        self.data = mujoco.MjData(self.scene.model)
        self._colours = markers.car_colours(self.scene)
        self._arrow_z = markers.arrow_z(self.scene)
        self._trail_s = markers.trail_seconds(scenario)
        self._trail_every = self._trail_s / (2 * markers.TRAIL_SEGMENTS)
        self._keys: queue.SimpleQueue[int] = queue.SimpleQueue()
        self.handle = None
        self._thread: threading.Thread | None = None
        self._draw_s = 0.0  # wall time the last frame took to draw
        self._frame_wall = time.perf_counter()  # when the last frame was drawn
        self._reanchor()

    # -- window -----------------------------------------------------------------------------

    def __enter__(self) -> LiveView:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def open(self) -> None:
        """Open the window, looking down on the whole workspace as the video's top camera."""
        import mujoco.viewer

        from .report.scene_markers import fit_distance

        self._pose()
        before = set(threading.enumerate())
        self.handle = mujoco.viewer.launch_passive(self.scene.model, self.data,
                                                   key_callback=self.on_key,
                                                   show_left_ui=False, show_right_ui=False)
        started = [t for t in threading.enumerate() if t not in before]
        self._thread = started[0] if started else None
        sc = self.sim.scenario
        viewport = self.handle.viewport
        width, height = (viewport.width, viewport.height) if viewport is not None and \
            viewport.width > 0 and viewport.height > 0 else (4, 3)
        with self.handle.lock():
            cam = self.handle.cam
            cam.lookat[:] = [sc.width / 2, sc.height / 2, 0.0]
            cam.distance = fit_distance(sc, float(self.scene.model.vis.global_.fovy),
                                        width, height)
            cam.azimuth, cam.elevation = 90.0, -90.0
        self._reanchor()  # the wall clock starts with the window
        self._draw()

    def close(self) -> None:
        """Close the window and wait for the viewer's thread (its GL calls end with it)."""
        if self.handle is not None:
            self.handle.close()
            if self._thread is not None:
                self._thread.join(JOIN_S)
            self.handle = None

    @property
    def is_open(self) -> bool:
        return self.handle is not None and self.handle.is_running()

    # -- stepping ---------------------------------------------------------------------------

    def on_key(self, key: int) -> None:
        """The viewer's key callback (its thread): queue the key for the stepping thread."""
        self._keys.put(key)

    def run(self, should_stop: Callable[[], str | None] | None = None) -> str | None:
        """Frame after frame until the window is closed, or `should_stop()` gives a reason
        (returned; the window is left to `close`)."""
        while self.is_open:
            if should_stop is not None and (reason := should_stop()):
                return reason
            started = time.perf_counter()
            self.frame()
            time.sleep(max(0.0, FRAME_S - (time.perf_counter() - started)))
        return None

    def frame(self) -> None:
        """One frame: act on the queued keys, step the simulation up to the wall clock's
        target time (within STEP_BUDGET_S), draw."""
        while True:
            try:
                key = self._keys.get_nowait()
            except queue.Empty:
                break
            self._act(key)
        t_before = self.sim.t
        if not self.paused and not self.sim.done:
            self._advance()
        started = time.perf_counter()
        rate = (self.sim.t - t_before) / max(started - self._frame_wall, FRAME_S)
        self.rate += RATE_GAIN * (rate - self.rate)
        self._frame_wall = started
        self._pose()
        self._draw()
        self._draw_s = time.perf_counter() - started

    def _act(self, key: int) -> None:
        if key == KEY_SPACE:
            self.paused = not self.paused
            self._reanchor()
        elif key == KEY_BACKSPACE:
            self.sim.reset()
            self._reanchor()

    def _reanchor(self) -> None:
        """Pace from here: the wall clock and simulated time now, a fresh trail."""
        self._anchor_wall, self._anchor_t = time.perf_counter(), self.sim.t
        self._trail_t: list[float] = []
        self._trail_xy: list[np.ndarray] = []

    def _advance(self) -> None:
        sim, dt = self.sim, self.sim.scenario.dt
        started = time.perf_counter()
        budget = max(STEP_BUDGET_S, self._draw_s)
        target = self._anchor_t + (started - self._anchor_wall) * self.speed
        while sim.t + dt / 2 <= target and not sim.done:
            sim.step()
            if time.perf_counter() - started > budget:  # slower than asked: no backlog
                self._anchor_wall, self._anchor_t = time.perf_counter(), sim.t
                break

    # -- drawing ----------------------------------------------------------------------------

    def _pose(self) -> None:
        from .report.scene_markers import pose_scene

        sim = self.sim
        if sim.backend == "mujoco":
            pose_scene(self.scene, self.data, sim.boid_pos, qpos=sim.data.qpos)
        else:
            pose_scene(self.scene, self.data, sim.boid_pos, car_state=sim.car_state)

    def _trail(self) -> tuple[np.ndarray, np.ndarray] | None:
        """The trail over the last trail_s: points kept every trail_s / 120 s, and now."""
        from .report.scene_markers import trail_points

        t, xy = self.sim.t, self.sim.car_state[:, :2].copy()
        if not self._trail_t or t - self._trail_t[-1] >= self._trail_every:
            self._trail_t.append(t)
            self._trail_xy.append(xy)
        while len(self._trail_t) > 2 and self._trail_t[1] < t - self._trail_s:
            del self._trail_t[0], self._trail_xy[0]
        times, points = list(self._trail_t), list(self._trail_xy)
        if times[-1] < t:
            times.append(t)
            points.append(xy)
        return trail_points(np.array(times), np.array(points), len(times) - 1, self._trail_s)

    def _draw(self) -> None:
        from .physics._mujoco import mujoco
        from .report.scene_markers import add_targets, add_trails, overlay_text

        handle, sim = self.handle, self.sim
        trail = self._trail()
        ev = sim.evaluation
        if sim.done:
            state = f"done: {sim.stop_reason or 'end of the scenario'} (close the window to end)"
        elif self.paused:
            state = "paused"
        else:
            state = f"{self.speed:g}x asked, {self.rate:.3g}x now"
        with handle.lock():
            scn = handle.user_scn
            scn.ngeom = 0
            add_targets(scn, sim.scenario, self._colours, self._arrow_z)
            if trail is not None:
                add_trails(scn, *trail, self._colours, LINE_PX)
        font = mujoco.mjtFontScale.mjFONTSCALE_150
        handle.set_texts([
            (font, mujoco.mjtGridPos.mjGRID_TOPLEFT,
             overlay_text(sim.scenario.name, sim.t, ev.L), f"dL/dt = {ev.dLdt:.4g}"),
            (font, mujoco.mjtGridPos.mjGRID_BOTTOMLEFT, state, ""),
            (font, mujoco.mjtGridPos.mjGRID_BOTTOMRIGHT, "space: pause   Backspace: reset", ""),
        ])
        handle.sync()


# ---------------------------------------------------------------------------------------------
# The command


def add_view_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register `view` on the CLI's subcommands."""
    view = subparsers.add_parser(
        "view", help="watch a scenario live in MuJoCo's viewer",
        description="Step a scenario live in MuJoCo's passive viewer: targets, trails, t, L "
        "and dL/dt as in the video. Space pauses, Backspace resets; closing the window prints "
        "the summary `run` prints. Exit 0 passed, 1 a check failed (or closed before the end), "
        "2 bad input or no display.")
    view.add_argument("scenario", help="scenario YAML file, or the name of a bundled one "
                      "(paper; see list)")
    view.add_argument("--backend", choices=("mujoco", "ode"), default="mujoco",
                      help="physics (mujoco, default) or the ideal ODE reference (ode, cars "
                      "placed kinematically)")
    view.add_argument("--speed", type=_speed, default=1.0, metavar="S",
                      help="simulated seconds per wall second (1)")
    view.add_argument("--mapping", choices=MAPPINGS,
                      help="sigma-to-force mapping for mujoco (overrides the scenario, as in "
                      "run)")
    view.set_defaults(handler=cmd_view)


def cmd_view(args: argparse.Namespace) -> int:
    from .pipeline import simulate
    from .report.summary import build_report, format_summary
    from .resources import resolve_scenario
    from .scenario.spec import load_scenario
    from .signals import SignalFlag
    from .simulation import Simulation

    scenario = load_scenario(resolve_scenario(args.scenario))
    if args.mapping:
        scenario = scenario.with_mapping(args.mapping)
    problem = display_problem()
    if problem is not None:
        print(f"error: view needs a window: {problem}; `python -m lbcs_mujoco run "
              f"{args.scenario}` runs it without one", file=sys.stderr)
        return EXIT_BAD_INPUT
    sim = Simulation(scenario, args.backend)
    with SignalFlag() as stop_flag:
        opened = time.perf_counter()
        with LiveView(sim, args.speed) as live:
            live.run(should_stop=stop_flag.reason)
        watched = time.perf_counter() - opened
        if not sim.done:
            sim.interrupt(stop_flag.signal_name or CLOSED_BY)
        reference = None
        if sim.backend == "mujoco" and sim.stop_reason is None and not stop_flag.signal_name:
            print("view: running the ode reference for the tracking error", file=sys.stderr,
                  flush=True)
            ideal = simulate(scenario, "ode", should_stop=stop_flag.reason)
            reference = ideal if ideal.complete else None
        report = build_report(sim.result(reference=reference, compute_reference=False))
    print(format_summary(report))
    print(watched_line(sim.t, watched, args.speed))
    if stop_flag.signal_name:
        return EXIT_SIGNAL[stop_flag.signal_name]
    return EXIT_OK if report["passed"] else EXIT_FAILED


def watched_line(simulated_s: float, watched_s: float, speed: float) -> str:
    """The viewer's last line: how long the window was watched and the speed achieved (the
    summary's `steps in ... s` line above is the stepping time alone)."""
    achieved = simulated_s / watched_s if watched_s > 0 else math.nan
    return (f"watched {watched_s:.1f} s for {simulated_s:.2f} simulated s: {achieved:.2f}x "
            f"achieved (asked {speed:g}x); the line above is the stepping time alone")


def _speed(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"expected a finite number > 0, got {text!r}")
    return value
