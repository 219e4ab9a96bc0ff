"""The live viewer (issue 10): under Xvfb its window shows the car in the car's colour, a signal
ends it with `run`'s summary, space pauses and Backspace resets; without a display `view`
exits 2 with one line pointing to `run`.

The X server is Xvfb (Debian package `xvfb`), started here on a free display; its screen is
read from the XWD file it keeps under `-fbdir`, so no screenshot tool is needed. Without Xvfb
the window tests skip, saying why.
"""

from __future__ import annotations

import os
import select
import shutil
import signal
import struct
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest
import yaml
from conftest import REPO, run_cli, scenario_dict
from matplotlib.colors import rgb_to_hsv

from lbcs_mujoco.physics.scene import build_scene
from lbcs_mujoco.report.scene_markers import car_colours
from lbcs_mujoco.scenario.spec import scenario_from_dict

SCREEN = (800, 600)
WAIT_S = 90.0  # for the window to show the car (software OpenGL on a loaded machine)


@pytest.fixture(scope="module")
def xvfb(tmp_path_factory):
    """(DISPLAY, path of the screen's XWD file) of an Xvfb started for this module."""
    if shutil.which("Xvfb") is None:
        pytest.skip("no X server: Xvfb is not installed (Debian package xvfb)")
    folder = tmp_path_factory.mktemp("xvfb")
    read, write = os.pipe()
    server = subprocess.Popen(
        ["Xvfb", "-displayfd", str(write), "-screen", "0", f"{SCREEN[0]}x{SCREEN[1]}x24",
         "-fbdir", str(folder), "-nolisten", "tcp"],
        pass_fds=(write,), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    os.close(write)
    ready, _, _ = select.select([read], [], [], 30)
    number = os.read(read, 64).decode().strip() if ready else ""
    screen = folder / "Xvfb_screen0"
    deadline = time.monotonic() + 30
    while number and not screen.exists() and time.monotonic() < deadline:
        time.sleep(0.1)
    if not number or not screen.exists():
        server.kill()
        server.wait()
        os.close(read)
        pytest.skip("no X server: Xvfb did not start within 30 s")
    yield f":{number}", screen
    server.terminate()
    server.wait(timeout=30)
    os.close(read)  # open until the end: Xvfb writes its display number again at a reset


def read_xwd(path) -> np.ndarray:
    """(H, W, 3) uint8 RGB of an XWD file as Xvfb writes it (ZPixmap, 32 bits, LSB first)."""
    raw = path.read_bytes()
    header = struct.unpack(">25I", raw[:100])
    header_size, width, height = header[0], header[4], header[5]
    byte_order, bits_per_pixel, bytes_per_line = header[7], header[11], header[12]
    masks, colours = header[14:17], header[19]
    assert (bits_per_pixel, byte_order, masks) == (32, 0, (0xFF0000, 0xFF00, 0xFF)), header
    offset = header_size + 12 * colours
    rows = np.frombuffer(raw, np.uint8, bytes_per_line * height, offset)
    pixels = rows.reshape(height, bytes_per_line)[:, : 4 * width].reshape(height, width, 4)
    return pixels[:, :, 2::-1]  # B G R X -> R G B


def colour_mask(image: np.ndarray, rgba: np.ndarray) -> np.ndarray:
    """(H, W) pixels of the hue of `rgba`, saturated and bright."""
    hsv = rgb_to_hsv(image / 255.0)
    hue = rgb_to_hsv(np.asarray(rgba[:3], dtype=float))[0]
    distance = np.abs(hsv[..., 0] - hue)
    distance = np.minimum(distance, 1 - distance)
    return (distance < 0.04) & (hsv[..., 1] > 0.35) & (hsv[..., 2] > 0.3)


def window_box(image: np.ndarray) -> tuple[int, int, int, int]:
    """(left, top, right, bottom) of what is drawn on the black root window."""
    rows = np.flatnonzero(image.max(axis=(1, 2)) > 0)
    cols = np.flatnonzero(image.max(axis=(0, 2)) > 0)
    return int(cols[0]), int(rows[0]), int(cols[-1]) + 1, int(rows[-1]) + 1


def display_env(display: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k != "WAYLAND_DISPLAY"}
    env["DISPLAY"] = display
    return env


@pytest.fixture(scope="module")
def short_yaml(tmp_path_factory):
    """Car A from x = 8 to x = 32 of a 40 m workspace, 30 s (the tests end it earlier)."""
    raw = scenario_dict(name="live", time={"duration": 30, "dt": 0.01})
    path = tmp_path_factory.mktemp("view") / "live.yaml"
    path.write_text(yaml.safe_dump(raw, sort_keys=False), encoding="utf-8")
    return path, raw


@pytest.mark.parametrize("backend", ["ode", "mujoco"])
def test_window_shows_the_car_and_a_signal_prints_the_summary(xvfb, short_yaml, backend):
    display, screen = xvfb
    path, raw = short_yaml
    car_rgba = car_colours(build_scene(scenario_from_dict(raw, "live.yaml")))[0]
    other_rgba = np.array([0.60, 0.25, 0.70, 1.0])  # a car palette's purple: no geom has it
    bare = read_xwd(screen)
    assert not colour_mask(bare, car_rgba).any()  # negative control: nothing drawn yet
    view = subprocess.Popen([sys.executable, "-m", "lbcs_mujoco", "view", str(path),
                             "--backend", backend], cwd=REPO, env=display_env(display),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + WAIT_S
        car_pixels = 0
        while time.monotonic() < deadline and view.poll() is None:
            time.sleep(0.5)
            image = read_xwd(screen)
            if image.max() == 0:
                continue
            left, top, right, bottom = window_box(image)
            # The car starts at x = 8 of 40; its target (drawn in its colour) is at x = 32.
            car_side = colour_mask(image[top:bottom, left:left + (right - left) * 2 // 5],
                                   car_rgba)
            car_pixels = int(car_side.sum())
            if car_pixels >= 50:
                break
        assert view.poll() is None, view.communicate()
        assert car_pixels >= 50, f"the car's colour is not in the window ({car_pixels} px)"
        assert colour_mask(image, other_rgba).sum() < 10  # negative control: not any colour
        view.send_signal(signal.SIGINT)
        out, err = view.communicate(timeout=60)
    finally:
        if view.poll() is None:
            view.kill()
            view.communicate()
    assert view.returncode == 130, err
    assert f"live ({backend}, exact" in out
    assert "interrupted by SIGINT" in out and "FAILED" in out
    watched = out.strip().splitlines()[-1]  # the watched wall time, not the stepping time
    assert watched.startswith("watched ") and "x achieved (asked 1x)" in watched


def test_space_pauses_backspace_resets_and_closing_ends(xvfb, short_yaml):
    """In a process of its own (GLFW there dies with the X server, not pytest)."""
    display, _ = xvfb
    path, _ = short_yaml
    script = textwrap.dedent(f"""
        import lbcs_mujoco
        from lbcs_mujoco.scenario.spec import load_scenario
        from lbcs_mujoco.simulation import Simulation
        from lbcs_mujoco.viewer import KEY_BACKSPACE, KEY_SPACE, LiveView, display_problem

        assert display_problem() is None, display_problem()
        sim = Simulation(load_scenario({str(path)!r}), "ode")
        with LiveView(sim, speed=1000.0) as live:
            for _ in range(200):
                live.frame()
                if sim.t > 0.1:
                    break
            assert sim.t > 0.1, sim.t
            live.on_key(KEY_SPACE)
            live.frame()
            paused_at = sim.t
            for _ in range(5):
                live.frame()
            assert live.paused and sim.t == paused_at, (live.paused, sim.t, paused_at)
            live.on_key(KEY_BACKSPACE)
            live.frame()
            assert sim.t == 0.0 and live.paused, sim.t
            live.on_key(KEY_SPACE)
            for _ in range(200):
                live.frame()
                if sim.t > 0:
                    break
            assert not live.paused and sim.t > 0, sim.t
            live.handle.close()  # what the window's close button does
            assert live.run() is None and not live.is_open
        print("keys ok")
    """)
    done = subprocess.run([sys.executable, "-c", script], cwd=REPO, env=display_env(display),
                          capture_output=True, text=True, timeout=180)
    assert done.returncode == 0 and "keys ok" in done.stdout, done.stderr[-3000:]


def test_no_display_exits_2_with_one_line_pointing_to_run(short_yaml):
    path, _ = short_yaml
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    result = run_cli("view", str(path), "--backend", "ode", env=env, timeout=120)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert "no display" in lines[0] and f"lbcs_mujoco run {path}" in lines[0]
    assert result.stdout == ""


def test_bad_speed_exits_2():
    result = run_cli("view", "single_car", "--speed", "-1", timeout=120)
    assert result.returncode == 2
    assert "--speed" in result.stderr and "finite number > 0" in result.stderr
