"""PNG plots: every file written and non-trivial; clearances match the monitor (issue 4)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import make_scenario, run_cli, scenario_dict
from PIL import Image

from lbcs_mujoco.outputs import OutputDir
from lbcs_mujoco.pipeline import RunOptions, run_scenario, simulate
from lbcs_mujoco.report.failure_plot import failed_cars, failure_figure
from lbcs_mujoco.report.plots import (
    PLOT_NAMES,
    TRACKING_NAME,
    clearance_figure,
    clearances,
    symlog_ticks,
    write_plots,
)
from lbcs_mujoco.report.summary import build_report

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
    failure = [] if report["passed"] else ["failure.png"]  # 3 s: too short to arrive
    assert report["outputs"] == {"plots": [*PLOT_NAMES, *failure], "video": None,
                                 "html": "report.html"}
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


def test_the_failure_figure_is_drawn_for_a_failed_run_only():
    scenario = make_scenario(time={"duration": 2, "dt": 0.01})
    result = simulate(scenario, "ode")
    report = build_report(result)
    assert not report["passed"] and report["cars"][0]["failure_kind"]
    assert failed_cars(scenario, result.trajectory, report) == [(0, len(result.trajectory.t) - 1)]
    figure = failure_figure(scenario, result.trajectory, report)
    assert figure is not None and len(figure.axes) == 2
    assert "distance to target" in figure.axes[1].get_ylabel()
    # Negative control: the same run marked passed has no failure figure.
    assert failure_figure(scenario, result.trajectory, {**report, "passed": True}) is None


def test_clearance_panels_only_for_the_pairs_there_are():
    one = make_scenario(time={"duration": 1, "dt": 0.01})
    two = make_scenario(time={"duration": 1, "dt": 0.01},
                        cars=[{"name": "A", "start": [8, 10, 0.0], "target": [32, 10, 0.0]},
                              {"name": "B", "start": [8, 14, 0.0], "target": [32, 14, 0.0]}])
    labels = []
    for scenario in (one, two):
        figure = clearance_figure(scenario, simulate(scenario, "ode").trajectory)
        labels.append([ax.get_ylabel() for ax in figure.axes])
    assert labels[0] == ["car-boid [m]", "car-wall [m]"]  # one car: no car-car panel
    assert labels[1] == ["car-boid [m]", "car-car [m]", "car-wall [m]"]


def test_symlog_ticks_leave_the_band_around_zero_clear():
    values = np.array([-20.0, -1e-3, 0.0, 1e-4])
    ticks = symlog_ticks(values, linthresh=1e-5)
    assert 0.0 in ticks and all(t == 0 or abs(t) >= 1e-4 for t in ticks)
    assert len([t for t in ticks if t < 0]) <= 4 and -10.0 in ticks
    # Negative control: every decade down to the threshold would crowd the band.
    crowded = [-(10.0 ** k) for k in range(-5, 2)]
    assert len(crowded) > len([t for t in ticks if t < 0])


def test_the_failure_figure_rings_what_holds_a_held_car():
    """Five nearly still boids around the target (tests/test_failure_kinds.py's HELD case)."""
    scenario = make_scenario(time={"duration": 60, "dt": 0.02}, swarms=[{
        "name": "bees", "radius": 0.4, "gains": {"alpha": 0.001},
        "positions": [[33.5, 10], [31, 12.5], [31, 7.5], [34, 12], [34, 8]]}])
    result = simulate(scenario, "ode")
    report = build_report(result)
    car = report["cars"][0]
    assert car["failure_kind"] == "held"
    zoom = failure_figure(scenario, result.trajectory, report).axes[0]
    labels = [text.get_text() for text in zoom.texts if "%" in text.get_text()]
    holders = [h for h in car["failure_detail"]["holders"] if h["name"].startswith("boid ")]
    assert labels and len(labels) == min(5, len(holders))
    assert labels[0] == f"{holders[0]['name'][5:]} {100 * holders[0]['share']:.0f} %"
    assert "held by boid bees/" in zoom.get_title(loc="left")
    # Negative control: a car that only ran out of time has nothing ringed.
    slow = make_scenario(time={"duration": 2, "dt": 0.01})
    slow_result = simulate(slow, "ode")
    slow_zoom = failure_figure(slow, slow_result.trajectory,
                               build_report(slow_result)).axes[0]
    assert not [text for text in slow_zoom.texts if "%" in text.get_text()]
