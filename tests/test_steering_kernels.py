"""The steering limit (`controller.steering_limit: clip`) in the compiled engine (issue 22):
the limited derivative and the projection per call, the evaluation's dL/dt and the ideal
stepper per step, each against the numpy reference on random states including states on the
limit, just inside and outside it, and at v ~ 0. A whole clip run agrees only to ~1e-6 (a
state sliding along the limit picks its branch on round-off), so runs are compared step by
step from the same states; each comparison has a negative control that must fail it."""

from __future__ import annotations

from itertools import pairwise

import numpy as np
import pytest
from conftest import MULTI, make_scenario
from test_kernels import TOLERANCE, evaluation_mismatch, random_state, relative

from lbcs_mujoco.integration.dopri5_steppers import AdaptiveHeldSigmaStepper, AdaptiveIdealStepper
from lbcs_mujoco.integration.rk4 import IdealStepper
from lbcs_mujoco.kernels import (
    CompiledAdaptiveHeldSigmaStepper,
    CompiledAdaptiveIdealStepper,
    CompiledController,
    CompiledIdealStepper,
)
from lbcs_mujoco.kernels import steering as kernels
from lbcs_mujoco.lbcs.field import (
    Controller,
    car_derivative,
    project_steering,
    steering_limited_car_derivative,
)
from lbcs_mujoco.physics.ode import initial_state
from lbcs_mujoco.simulation import Simulation

CLIP = {"steering_limit": "clip"}
# A sharp turn: the laws ask for up to 1.125 phi_max (tests/test_claims.py), so clip acts.
SHARP = dict(swarms=[], workspace={"width": 40, "height": 30}, time={"duration": 50, "dt": 0.01},
             cars=[{"name": "A", "start": [8, 8, 0.0], "target": [16, 18, 1.5708],
                    "heading_tolerance": 3.2, "gains": {"delta": [14, 2]}}])


def limit_states(rng: np.random.Generator, m: int, kappa: np.ndarray) -> np.ndarray:
    """(count, m, 5) car states whose w lies on, just inside, just outside, far outside or
    well inside the limit kappa |v|, with v from 0 and +-1e-300 to +-1."""
    speeds = [0.0, 1e-300, -1e-300, 1e-12, -1e-9, 0.3, -0.7, 1.0]
    factors = [1.0, -1.0, 1 - 1e-15, -(1 - 1e-15), 1 + 1e-15, 2.0, -3.0, 0.5, 0.0]
    states = []
    for v in speeds:
        for factor in factors:
            cars = np.zeros((m, 5))
            cars[:, :3] = rng.uniform(-5, 5, (m, 3))
            cars[:, 3] = v * rng.uniform(0.5, 1.0, m) * np.sign(rng.uniform(-1, 1, m)) \
                if v else 0.0
            cars[:, 4] = factor * kappa * np.abs(cars[:, 3])
            states.append(cars)
    return np.array(states)


def limit_sigmas(rng: np.random.Generator, m: int) -> list[np.ndarray]:
    """sigma pushing out of and into the limit, zero, and along it."""
    return [rng.normal(0, 1, (m, 2)), np.zeros((m, 2)), np.array([[0.0, 1.0]] * m),
            np.array([[-0.5, -2.0]] * m), np.array([[0.5, 2.0]] * m)]


def test_limited_derivative_and_projection_match_numpy_per_call():
    rng = np.random.default_rng(22)
    m = 3
    kappa, half = rng.uniform(0.2, 1.5, m), rng.uniform(0.3, 1.0, m)
    compared = clipped = 0
    for cars in limit_states(rng, m, kappa):
        for sigma in limit_sigmas(rng, m):
            expected = steering_limited_car_derivative(cars, sigma, half, kappa)
            got = np.empty((m, 5))
            kernels.steering_limited_car_derivative(kappa, half, cars, sigma, got)
            assert relative(got, expected) <= TOLERANCE, (cars, sigma)
            assert np.array_equal(got[:, 2:], expected[:, 2:])  # the rates: bit for bit
            compared += 1
            clipped += not np.array_equal(expected, car_derivative(cars, sigma, half))
        projected = cars.copy()
        kernels.project_steering_into(kappa, projected)
        assert np.array_equal(projected, project_steering(cars, kappa))
    assert compared == 360 and clipped > 100  # the limit acted on many of them


def test_negative_control_the_per_call_comparison_sees_a_wrong_limit():
    """The comparison above fails for a limit off by one part in 1e9."""
    kappa, half = np.array([0.6]), np.array([0.8])
    cars = np.array([[1.0, 2.0, 0.3, 0.5, 0.6 * 0.5]])  # on the upper limit
    sigma = np.array([[0.2, 1.0]])  # pushing out: w' follows the limit
    got = np.empty((1, 5))
    kernels.steering_limited_car_derivative(kappa * (1 + 1e-9), half, cars, sigma, got)
    assert relative(got, steering_limited_car_derivative(cars, sigma, half, kappa)) > TOLERANCE


@pytest.mark.parametrize("mode", ["exact", "paper"])
def test_clip_evaluation_matches_numpy(mode):
    """dL/dt along the limited motion (the only field the limit changes), on states on,
    inside and beyond the limit; the same state without the limit gives another dL/dt."""
    scenario = make_scenario(**MULTI, controller=CLIP)
    reference, compiled = Controller(scenario, mode), CompiledController(scenario, mode)
    free = CompiledController(make_scenario(**MULTI), mode)
    rng = np.random.default_rng(24)
    kappa = reference.max_curvature
    differs = 0
    for factor in (1.0, -1.0, 1 - 1e-15, 1.5, 0.3):
        for _ in range(100):  # w on the limit may break the w bound: draw again
            cars, boids = random_state(reference, scenario, rng)
            cars[:, 4] = factor * kappa * np.abs(cars[:, 3])
            ref = reference.evaluate(cars, boids)
            if ref.in_domain:
                break
        ev = compiled.evaluate(cars, boids)
        assert ref.in_domain and evaluation_mismatch(ev, ref) == {}
        differs += relative([free.evaluate(cars, boids).dLdt], [ref.dLdt]) > 1e-6
    assert differs >= 2  # negative control: without the limit the comparison fails


def clip_run(scenario, steps: int) -> list[tuple]:
    """The numpy reference's clip run: (cars, boids, ev) at each of `steps` + 1 states."""
    reference = Controller(scenario)
    stepper = IdealStepper(reference)
    cars, boids = initial_state(scenario)
    states = [(cars, boids, reference.evaluate(cars, boids))]
    for step in range(steps):
        states.append(stepper.step(step * scenario.dt, *states[-1], scenario.dt))
    return states


@pytest.mark.parametrize("changes, steps", [
    (SHARP, 1150),  # on the limit over steps 621-1124
    pytest.param(MULTI, 2700, marks=pytest.mark.slow),  # over 1214-2687
], ids=["sharp", "multi"])
def test_clip_run_matches_numpy_step_by_step(changes, steps):
    """Each compiled step from the reference's state gives the reference's next state to
    round-off (but where round-off picks the branch on the limit); the limit is active."""
    scenario = make_scenario(**changes, controller=CLIP)
    states = clip_run(scenario, steps)
    reference, compiled = Controller(scenario), CompiledController(scenario)
    kappa = compiled.max_curvature
    on_limit, errors = 0, []
    for step, ((cars, boids, _), (x_ref, b_ref, _)) in enumerate(pairwise(states)):
        ev = compiled.evaluate(cars, boids)
        x, b, ev_new = CompiledIdealStepper(compiled).step(step * scenario.dt, cars, boids, ev,
                                                           scenario.dt)
        errors.append(max(relative(x, x_ref), relative(b, b_ref)))
        # The evaluation it returns is the reference's at the state it reached.
        assert evaluation_mismatch(ev_new, reference.evaluate(x, b)) == {}, step
        on_limit += bool(np.any(np.abs(x_ref[:, 4]) >= kappa * np.abs(x_ref[:, 3]) - 1e-12))
    assert on_limit > 100
    # A stage landing on the limit picks its branch on round-off: one step in MULTI's 2700
    # differs by 7.5e-11, every other one by <= 2e-16.
    errors = np.array(errors)
    assert errors.max() <= 1e-9 and np.count_nonzero(errors > TOLERANCE) <= len(errors) // 1000


def test_negative_control_the_unlimited_kernel_step_misses_the_clip_step():
    """Stepping the same states with the plain eq. (1) kernels fails the comparison above."""
    scenario = make_scenario(**SHARP, controller=CLIP)
    states = clip_run(scenario, 1150)
    free = CompiledController(make_scenario(**SHARP))
    worst = 0.0
    for step, ((cars, boids, _), (x_ref, _, _)) in enumerate(pairwise(states)):
        x, _, _ = CompiledIdealStepper(free).step(step * scenario.dt, cars, boids,
                                                  free.evaluate(cars, boids), scenario.dt)
        worst = max(worst, relative(x, x_ref))
    assert worst > 1e-6


@pytest.mark.parametrize("held", [False, True], ids=["law", "held_sigma"])
def test_dopri5_clip_periods_match_numpy_step_by_step(held):
    """The error-controlled steppers (integration.method: dopri5) under the limit's kinked
    motion: each compiled period from the reference's state gives the numpy period's result
    (both with a fresh step proposal and `switched=False`: the kinked motion, not the
    switched system both integrate by default), the law's sigma at every stage or a sigma
    held over the period."""
    scenario = make_scenario(**SHARP, controller=CLIP)
    states = clip_run(scenario, 1150)[600::5]  # through the stretch on the limit
    reference, compiled = Controller(scenario), CompiledController(scenario)
    integration, dt = scenario.integration, scenario.dt
    kinds = (AdaptiveHeldSigmaStepper, CompiledAdaptiveHeldSigmaStepper) if held else \
        (AdaptiveIdealStepper, CompiledAdaptiveIdealStepper)
    free = CompiledController(make_scenario(**SHARP))  # the negative control: no limit
    worst, worst_free, on_limit = 0.0, 0.0, 0
    for cars, boids, ev_ref in states:
        ev = compiled.evaluate(cars, boids)
        numpy_stepper = kinds[0](reference, integration, dt, switched=False)
        compiled_stepper = kinds[1](compiled, integration, dt, switched=False)
        if held:
            x_ref, b_ref, _ = numpy_stepper.step(0.0, cars, boids, ev_ref.sigma, dt)
            x, b, _ = compiled_stepper.step(0.0, cars, boids, ev_ref.sigma, dt)
        else:
            x_ref, b_ref, _ = numpy_stepper.step(0.0, cars, boids, ev_ref, dt)
            x, b, _ = compiled_stepper.step(0.0, cars, boids, ev, dt)
        worst = max(worst, relative(x, x_ref), relative(b, b_ref))
        x_free, _, _ = kinds[1](free, integration, dt).step(
            0.0, cars, boids, ev_ref.sigma if held else free.evaluate(cars, boids), dt)
        worst_free = max(worst_free, relative(x_free, x_ref))
        assert compiled_stepper.control.summary() == numpy_stepper.control.summary()
        on_limit += bool(np.any(np.abs(x_ref[:, 4]) >= compiled.max_curvature
                                * np.abs(x_ref[:, 3]) - 1e-12))
    assert worst <= 1e-9 and on_limit > 20
    assert worst_free > 1e-6


def test_a_clip_run_runs_compiled_and_agrees_with_numpy():
    """controller.engine: compiled now runs a clip scenario on the kernels; the whole run
    agrees with the numpy engine's to ~1e-6 (round-off picks the branch on the limit)."""
    runs = {}
    for engine in ("compiled", "numpy"):
        sim = Simulation(make_scenario(**SHARP, controller={**CLIP, "engine": engine}), "ode")
        assert sim.engine == engine
        sim.step(n=2000)
        runs[engine] = sim.car_state.copy()
    assert relative(runs["compiled"], runs["numpy"]) <= 1e-6
