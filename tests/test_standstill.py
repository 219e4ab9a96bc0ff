"""Steering at standstill (issue 19): below monitor.STANDSTILL_SPEED the angle atan(P w / v)
does not say how the wheels are turned, so those steps count for neither max_steer_ratio nor
bound_ii, in both engines, and bounds.png leaves them out."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import make_scenario

from lbcs_mujoco.kernels import CompiledMonitor
from lbcs_mujoco.lbcs.field import Controller
from lbcs_mujoco.lbcs.kinematics import STEER_HOLD_SPEED, steering_angle
from lbcs_mujoco.pipeline import simulate
from lbcs_mujoco.record.monitor import STANDSTILL_SPEED, Monitor
from lbcs_mujoco.report.plots import bounds_figure


def _fold(monitor_class: type, speed: float) -> Monitor:
    """A car turning at 0.2 rad/s at `speed`, for ten control steps."""
    scenario = make_scenario(swarms=[])
    controller, monitor = Controller(scenario), monitor_class(scenario)
    cars = np.array([[8.0, 10.0, 0.0, speed, 0.2]])
    for step in range(10):
        ev = controller.evaluate(cars, np.zeros((0, 2)))
        monitor.update(step * scenario.dt, cars, np.zeros((0, 2)),
                       steering_angle(cars, scenario.cars.wheelbase), ev)
    return monitor


@pytest.mark.parametrize("monitor_class", [Monitor, CompiledMonitor], ids=["numpy", "compiled"])
def test_a_creeping_car_does_not_count_for_bound_ii(monitor_class):
    assert STEER_HOLD_SPEED < 0.5 * STANDSTILL_SPEED  # the recorded angle is not 0 here
    creeping = _fold(monitor_class, 0.5 * STANDSTILL_SPEED)
    assert creeping.max_steer_ratio[0] == 0.0
    assert creeping.steering.summary()["violated_fraction"] == [0.0]
    # negative control: the same turn at twice the standstill speed is beyond phi_max
    moving = _fold(monitor_class, 2 * STANDSTILL_SPEED)
    assert moving.max_steer_ratio[0] > 1
    assert moving.steering.summary()["violated_fraction"] == [1.0]


def test_bounds_png_leaves_standstill_out_of_the_steering_panel():
    result = simulate(make_scenario(swarms=[], time={"duration": 1, "dt": 0.01}), "ode")
    tr = result.trajectory
    figure = bounds_figure(result.scenario, tr)
    speed_line, steer_line = figure.axes[0].lines[0], figure.axes[2].lines[0]
    standstill = np.abs(tr.cars[:, 0, 3]) < STANDSTILL_SPEED
    assert standstill.any() and not standstill.all()  # the car starts at rest, then drives
    assert np.array_equal(np.isnan(steer_line.get_ydata()), standstill)
    assert not np.isnan(speed_line.get_ydata()).any()  # control: v is drawn everywhere
