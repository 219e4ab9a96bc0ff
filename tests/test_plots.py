"""PNG plots: every file written and non-trivial; clearances match the monitor (issue 4)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import make_scenario, run_cli, scenario_dict
from PIL import Image

from lbcs_mujoco.outputs import OutputDir
from lbcs_mujoco.pipeline import RunOptions, run_scenario, simulate
from lbcs_mujoco.report.plots import PLOT_NAMES, TRACKING_NAME, clearances, write_plots

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _assert_real_png(path):
    assert path.is_file(), path
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC and len(data) > 5000, path
    with Image.open(path) as image:
        pixels = np.asarray(image.convert("L"), dtype=float)
    assert pixels.shape[0] > 300 and pixels.shape[1] > 300
    assert pixels.std() > 5, f"{path.name} is blank"


def test_ode_run_writes_every_plot_and_lists_them(tmp_path):
    scenario = make_scenario(time={"duration": 3, "dt": 0.01})
    out = OutputDir.prepare(tmp_path / "o")
    report = run_scenario(scenario, out, RunOptions(backend="ode", video=False, progress=False))
    for name in PLOT_NAMES:
        _assert_real_png(out.path / name)
    assert not (out.path / TRACKING_NAME).exists()  # ode: no MuJoCo-vs-ideal figure
    assert report["outputs"] == {"plots": list(PLOT_NAMES), "video": None, "html": "report.html"}
    assert not list(out.path.glob("*.mp4"))
    assert not list(out.path.glob(".*.tmp")) and not list(out.path.glob(".*.png"))
    assert set(PLOT_NAMES) <= out.written()


def test_mujoco_run_adds_the_tracking_plot(tmp_path):
    scenario = make_scenario(time={"duration": 2, "dt": 0.01})
    result = simulate(scenario, "mujoco")
    out = OutputDir.prepare(tmp_path / "m")
    names = write_plots(scenario, result.trajectory, result.extra_arrays, out)
    assert names == [*PLOT_NAMES, TRACKING_NAME]
    for name in names:
        _assert_real_png(out.path / name)


def test_cli_no_video_writes_plots_but_no_mp4_and_no_plots_writes_none(tmp_path, tmp_yaml):
    path = tmp_yaml(scenario_dict(time={"duration": 2, "dt": 0.01}))
    plots = tmp_path / "plots"
    result = run_cli("run", str(path), "--backend", "ode", "--no-video", "--out", str(plots),
                     "--quiet")
    assert result.returncode in (0, 1), result.stderr
    for name in PLOT_NAMES:
        _assert_real_png(plots / name)
    assert not list(plots.glob("*.mp4"))
    bare = tmp_path / "bare"
    result = run_cli("run", str(path), "--backend", "ode", "--no-video", "--no-plots", "--out",
                     str(bare), "--quiet")
    assert result.returncode in (0, 1), result.stderr
    assert not list(bare.glob("*.png")) and not list(bare.glob("*.mp4"))
    report = json.loads((bare / "report.json").read_text())
    assert report["outputs"] == {"plots": [], "video": None, "html": "report.html"}


def test_sampled_clearances_agree_with_the_per_step_monitor():
    scenario = make_scenario(time={"duration": 3, "dt": 0.01},
                             cars=[{"name": "A", "start": [8, 10, 0.0], "target": [32, 10, 0.0]},
                                   {"name": "B", "start": [8, 14, 0.0], "target": [32, 14, 0.0]}])
    result = simulate(scenario, "ode")
    values = clearances(scenario, result.trajectory)
    monitor = result.monitor
    for key, per_step in (("boids", monitor.min_clearance_boids),
                          ("cars", monitor.min_clearance_cars),
                          ("walls", monitor.min_clearance_walls)):
        sampled = values[key].min(axis=0)
        assert np.all(sampled >= per_step - 1e-9), key  # samples cannot go below every step
        assert np.allclose(sampled, per_step, atol=0.05), key  # and barely miss anything
    assert np.allclose(values["cars"][:, 0], values["cars"][:, 1])  # the pair is symmetric


def test_clearance_negative_control_detects_overlap():
    """A car put on top of a boid must show a negative car-boid clearance."""
    scenario = make_scenario(time={"duration": 0.1, "dt": 0.01})
    trajectory = simulate(scenario, "ode").trajectory
    cars = trajectory.cars.copy()
    cars[-1, 0, :2] = trajectory.boids[-1, 0]
    from dataclasses import replace

    values = clearances(scenario, replace(trajectory, cars=cars))
    assert values["boids"][-1, 0] < 0 < values["boids"][0, 0]
    expected = -(scenario.cars.radius[0] + scenario.boids.radius[0])
    assert values["boids"][-1, 0] == pytest.approx(expected)
