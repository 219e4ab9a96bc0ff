"""The held-sigma steppers under `controller.steering_limit: clip` integrate a period piece by
piece (integration/steering_switch.py): the switch times in closed form, a car sliding on its bound
integrated with the bound's rate, and periods in which w meets its bound and slides, or v
crosses zero, integrated in a few steps instead of dozens of rejected ones, as accurate as a
tight-tolerance run without the pieces, the compiled stepper agreeing with the numpy one.
Negative controls: no switch or slide where there is none, and the stepper without the pieces
rejecting step after step."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import make_scenario

from lbcs_mujoco.errors import IntegratorError
from lbcs_mujoco.integration import steering_switch
from lbcs_mujoco.integration.dopri5_steppers import AdaptiveHeldSigmaStepper
from lbcs_mujoco.kernels import CompiledAdaptiveHeldSigmaStepper, CompiledController
from lbcs_mujoco.lbcs.field import Controller
from lbcs_mujoco.physics.base import initial_state

KAPPA = np.array([0.8])
DT = 0.01
NEAR = (1e-6, 1e-9)  # rtol, atol


def test_switch_times_in_closed_form():
    # v = 0.002 - 0.4 s crosses zero at s = 0.005
    cars = np.array([[0.0, 0.0, 0.0, 0.002, 0.0]])
    assert steering_switch.first_switch(cars, np.array([[-0.4, 0.0]]), KAPPA, DT, 1e-9, NEAR) == \
        pytest.approx(0.005)
    # w = 4 s meets the bound kappa v = 0.8 * 0.01 at s = 0.002
    cars = np.array([[0.0, 0.0, 0.0, 0.01, 0.0]])
    s = steering_switch.first_switch(cars, np.array([[0.0, 4.0]]), KAPPA, DT, 1e-9, NEAR)
    assert s == pytest.approx(0.8 * 0.01 / 4.0)


def test_negative_control_no_switch_inside_the_limit():
    cars = np.array([[0.0, 0.0, 0.0, 1.0, 0.1]])  # far from the bound, v far from zero
    sigma = np.array([[0.1, 0.1]])
    assert steering_switch.first_switch(cars, sigma, KAPPA, DT, 1e-9, NEAR) is None
    assert steering_switch.sliding_sigma(cars, sigma, KAPPA, DT, NEAR) is sigma


def test_a_car_on_its_bound_pushed_out_slides_with_the_bound_rate():
    # on the upper bound w = kappa v, v' = -0.5: the bound shrinks at kappa 0.5 = 0.4
    cars = np.array([[0.0, 0.0, 0.0, 0.5, 0.8 * 0.5]])
    acting = steering_switch.sliding_sigma(cars, np.array([[-0.5, 1.0]]), KAPPA, DT, NEAR)
    assert acting[0, 1] == pytest.approx(-0.4) and acting[0, 0] == -0.5
    # pushed back inside (sigma2 below the bound's rate): it leaves the bound, no slide
    inward = np.array([[-0.5, -1.0]])
    assert steering_switch.sliding_sigma(cars, inward, KAPPA, DT, NEAR) is inward


def scenario(rtol: float | None = None):
    raw = dict(swarms=[{"name": "bees", "radius": 0.3, "count": 6, "center": [20, 14],
                        "spread": 1.0, "seed": 1}],
               controller={"steering_limit": "clip"}, time={"duration": 1, "dt": DT})
    if rtol is not None:
        raw["integration"] = {"rtol": rtol, "atol": rtol * 1e-3}
    return make_scenario(**raw)


# Near standstill (the paper scenario's creep to its target under position noise 0.3, t =
# 201.24 s), the held command braking hard: w meets the shrinking bound after 1.3 ms and
# slides on it; and a car on its bound whose v crosses zero within the period.
PERIODS = {"meets_and_slides": (np.array([[8.0, 10.0, 0.0, 0.0284, -0.0170]]),
                                np.array([[-0.8238, -0.0321]])),
           "v_crosses_zero": (np.array([[8.0, 10.0, 0.0, 0.002, np.nan]]),  # w on the bound
                              np.array([[-0.6, 3.0]]))}


def held_step(stepper_class, controller_class, period: str, rtol=None):
    sc = scenario(rtol)
    controller = controller_class(sc)
    stepper = stepper_class(controller, sc.integration, sc.dt)
    _, boids = initial_state(sc)
    cars, sigma = PERIODS[period]
    cars = np.where(np.isnan(cars), controller.max_curvature[0] * abs(cars[0, 3]), cars)
    cars, _, _ = stepper.step(0.0, cars, boids, sigma, DT)
    return cars, stepper.control.summary()


def unsplit(patch: pytest.MonkeyPatch) -> None:
    """The negative control: one piece with sigma as it is, the kinks left to the halving."""
    patch.setattr(steering_switch, "first_switch", lambda *args: None)
    patch.setattr(steering_switch, "sliding_sigma", lambda cars, sigma, *args: sigma)


@pytest.mark.parametrize("period", sorted(PERIODS))
def test_a_period_in_pieces_is_few_steps_and_as_accurate_as_a_tight_run(period, monkeypatch):
    cars, counts = held_step(CompiledAdaptiveHeldSigmaStepper, CompiledController, period)
    numpy_cars, _ = held_step(AdaptiveHeldSigmaStepper, Controller, period)
    np.testing.assert_allclose(cars, numpy_cars, rtol=1e-9, atol=1e-12)
    # the reference: in pieces at rtol 1e-12 (one piece that tight reaches the step floor)
    tight, _ = held_step(CompiledAdaptiveHeldSigmaStepper, CompiledController, period,
                         rtol=1e-12)
    assert np.max(np.abs(cars - tight)) < 1e-8
    counts_steps = counts["accepted_steps"] + counts["rejected_steps"]
    assert counts_steps <= 20, counts
    with monkeypatch.context() as patch:
        unsplit(patch)
        try:
            whole, whole_counts = held_step(CompiledAdaptiveHeldSigmaStepper,
                                            CompiledController, period)
        except IntegratorError:  # the kinks found by halving, down to the step floor
            return
    # measured: 12 against 165 steps (meets_and_slides)
    whole_steps = whole_counts["accepted_steps"] + whole_counts["rejected_steps"]
    assert 8 * counts_steps <= whole_steps, (counts, whole_counts)
    assert np.max(np.abs(cars - tight)) <= np.max(np.abs(whole - tight)) + 1e-12
