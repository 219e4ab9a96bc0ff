"""The controller against docs/math.md: gradient, laws, dL/dt, and the paper mode's flaws."""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest
from conftest import MULTI, REPO, make_scenario

from lbcs_mujoco.lbcs.field import Controller, car_derivative


def random_valid_state(controller: Controller, scenario, rng: np.random.Generator):
    """Perturb the start state randomly until it lies inside the domain of L."""
    for _ in range(1000):
        cars = np.zeros((scenario.cars.count, 5))
        cars[:, :2] = scenario.cars.start[:, :2] + rng.normal(0, 2.0, (scenario.cars.count, 2))
        cars[:, 2] = rng.uniform(-3, 3, scenario.cars.count)
        cars[:, 3] = rng.uniform(-0.9, 0.9, scenario.cars.count) * scenario.cars.v_max
        cars[:, 4] = rng.uniform(-0.9, 0.9, scenario.cars.count) * scenario.cars.w_max
        boids = scenario.boids.start + rng.normal(0, 0.3, scenario.boids.start.shape)
        if controller.evaluate(cars, boids).in_domain:
            return cars, boids
    raise AssertionError("no valid random state found")


def numeric_gradient(controller: Controller, cars: np.ndarray, boids: np.ndarray, h=1e-6):
    car_grad, boid_grad = np.zeros_like(cars), np.zeros_like(boids)
    for array, grad in ((cars, car_grad), (boids, boid_grad)):
        for index in np.ndindex(array.shape):
            saved = array[index]
            array[index] = saved + h
            up = controller.lyapunov(cars, boids)
            array[index] = saved - h
            down = controller.lyapunov(cars, boids)
            array[index] = saved
            grad[index] = (up - down) / (2 * h)
    return car_grad, boid_grad


def analytic_car_gradient(ev, cars):
    """(m, 5): dL/dx, dL/dy, dL/dtheta, dL/dv = v g1, dL/dw = w g2."""
    return np.column_stack([ev.f, cars[:, 3] * ev.g[:, 0], cars[:, 4] * ev.g[:, 1]])


def relative_error(a, b):
    return np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-12)


def evaluated_random_state(seed: int, mode: str = "exact"):
    """MULTI at a random valid state: (scenario, controller, cars, boids, evaluation, and the
    finite-difference gradients of L for the cars and the boids)."""
    scenario = make_scenario(**MULTI)
    controller = Controller(scenario, mode)
    cars, boids = random_valid_state(controller, scenario, np.random.default_rng(seed))
    fd_cars, fd_boids = numeric_gradient(controller, cars, boids)
    return scenario, controller, cars, boids, controller.evaluate(cars, boids), fd_cars, fd_boids


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_exact_gradient_matches_finite_difference(seed):
    _, _, cars, _, ev, fd_cars, fd_boids = evaluated_random_state(seed)
    assert relative_error(analytic_car_gradient(ev, cars), fd_cars) <= 1e-6
    assert relative_error(ev.boid_grad, fd_boids) <= 1e-6


def test_paper_gradient_ignores_boids_in_the_car_law():
    """One-way avoidance: near a boid the paper's f_k differs from dL/dp_k by exactly the
    omitted car-boid term, while the exact f_k matches the finite difference."""
    scenario = make_scenario(
        cars=[{"name": "A", "start": [18, 11, 0.0], "target": [32, 10, 0.0]}],
        swarms=[{"name": "bees", "radius": 0.3, "positions": [[19.8, 12.0], [17.0, 9.3],
                                                              [22.0, 15.0]]}])
    cars = np.zeros((1, 5))
    cars[:, :3] = scenario.cars.start
    boids = scenario.boids.start.copy()
    exact, paper = Controller(scenario, "exact"), Controller(scenario, "paper")
    fd_cars, _ = numeric_gradient(exact, cars, boids)
    ev = exact.evaluate(cars, boids)
    paper_f = paper._paper_car_gradient(paper.car_terms(cars))
    assert relative_error(ev.f[:, :2], fd_cars[:, :2]) <= 1e-6
    mismatch = np.abs(paper_f[:, :2] - fd_cars[:, :2]).max()
    assert mismatch > 1e-3 * np.abs(fd_cars[:, :2]).max()
    omitted = paper.omitted_boid_term(cars, boids)
    np.testing.assert_allclose(paper_f[:, :2] + omitted, ev.f[:, :2], rtol=1e-9, atol=1e-12)


def test_paper_gradient_matches_when_boids_are_far():
    """Negative control of the previous test: with the swarm far away the omitted boid term
    is negligible, so the paper's car gradient agrees with the exact one (heading on target,
    so the missing f_k3 is zero too)."""
    scenario = make_scenario(
        swarms=[{"name": "bees", "radius": 0.3, "count": 4, "center": [35, 17], "spread": 0.5,
                 "seed": 1, "gains": {"sigma": 1e-9}}])
    cars = np.zeros((1, 5))
    cars[:, :3] = scenario.cars.start
    exact, paper = Controller(scenario, "exact"), Controller(scenario, "paper")
    ev = exact.evaluate(cars, scenario.boids.start)
    paper_f = paper._paper_car_gradient(paper.car_terms(cars))
    np.testing.assert_allclose(paper_f[:, :2], ev.f[:, :2], rtol=1e-8, atol=1e-9)


def assert_closed_form_is_the_chain_rule(scenario, controller, cars, ev, fd_cars,
                                         fd_boids) -> None:
    """Exact mode: dL/dt = -sum delta v^2 - sum alpha |Lx|^2 < 0, the evaluation's dL/dt is
    it, and so is the chain rule with the finite-difference gradient of L."""
    xdot = car_derivative(cars, ev.sigma, scenario.cars.length / 2)
    chain = np.sum(fd_cars * xdot) + np.sum(fd_boids * ev.boid_vel)
    closed = controller.closed_form_dLdt(cars, ev.boid_grad)
    assert closed < 0
    assert ev.dLdt == pytest.approx(closed, rel=1e-9)
    assert chain == pytest.approx(closed, rel=1e-6)


@pytest.mark.parametrize("seed", [0, 1])
def test_closed_form_dLdt_equals_chain_rule(seed):
    scenario, controller, cars, _, ev, fd_cars, fd_boids = evaluated_random_state(seed)
    assert_closed_form_is_the_chain_rule(scenario, controller, cars, ev, fd_cars, fd_boids)


def test_paper_dLdt_is_the_true_derivative_not_the_closed_form():
    scenario, controller, cars, _, ev, fd_cars, fd_boids = evaluated_random_state(7, "paper")
    xdot = car_derivative(cars, ev.sigma, scenario.cars.length / 2)
    chain = np.sum(fd_cars * xdot) + np.sum(fd_boids * ev.boid_vel)
    assert ev.dLdt == pytest.approx(chain, rel=1e-6)
    assert ev.dLdt != pytest.approx(controller.closed_form_dLdt(cars, ev.boid_grad), rel=1e-3)


def test_zero_gain_switches_a_term_off():
    """sigma = 0: a boid overlapping the car's disk is outside no domain and adds nothing."""
    on = make_scenario()
    off = make_scenario(swarms=[{**on_swarm(), "gains": {"sigma": 0}}])
    cars = np.zeros((1, 5))
    cars[:, :3] = [20, 11, 0]
    boids = off.boids.start
    assert not Controller(on).evaluate(cars, boids).in_domain
    ev = Controller(off).evaluate(cars, boids)
    assert ev.in_domain and np.all(np.isfinite(ev.sigma))


def on_swarm():
    return {"name": "bees", "radius": 0.3, "count": 6, "center": [20, 11], "spread": 1.0,
            "seed": 1}


def test_domain_violation_names_the_term():
    scenario = make_scenario(**MULTI)
    controller = Controller(scenario)
    cars = np.zeros((3, 5))
    cars[:, :3] = scenario.cars.start
    boids = scenario.boids.start.copy()
    assert controller.domain_violation(cars, boids) is None
    fast = cars.copy()
    fast[1, 3] = scenario.cars.v_max[1]
    assert controller.domain_violation(fast, boids) == "car B speed bound"
    bumped = boids.copy()
    bumped[3] = bumped[5]
    assert controller.domain_violation(cars, bumped) == "boids 3-5 overlap"
    walled = cars.copy()
    walled[0, 0] = 0.5
    assert controller.domain_violation(walled, boids) == "car A left wall"


def test_interaction_radius_covering_every_pair_equals_all_pairs():
    scenario = make_scenario(**MULTI)
    """...up to the shift beta/Q_c of each pair term, O(n / r_c^2): ~1e-8 at r_c = 3e4."""
    wide = make_scenario(**MULTI, controller={"interaction_radius": 3e4})
    cars, boids = random_valid_state(Controller(scenario), scenario, np.random.default_rng(3))
    exact, cut = Controller(scenario).evaluate(cars, boids), Controller(wide).evaluate(cars, boids)
    np.testing.assert_allclose(cut.boid_vel, exact.boid_vel, rtol=1e-6, atol=1e-10)
    np.testing.assert_allclose(cut.sigma, exact.sigma, rtol=1e-6, atol=1e-10)
    assert cut.L == pytest.approx(exact.L, rel=1e-6)


def test_interaction_radius_gradient_is_that_of_the_truncated_L():
    """With a cut-off, the laws are the exact gradient of the switched, shifted L (the
    default width; no pair near the radius here: tests/test_cutoff.py checks the ends of the
    switch), and they differ from the all-pairs laws: the model has changed."""
    scenario = make_scenario(**MULTI, controller={"interaction_radius": 2.5})
    controller = Controller(scenario)
    cars, boids = random_valid_state(controller, scenario, np.random.default_rng(5))
    gaps = np.linalg.norm(boids[:, None] - boids[None], axis=2)
    assert np.min(np.abs(gaps - 2.5)) > 1e-3  # finite differences do not cross the cut-off
    ev = controller.evaluate(cars, boids)
    fd_cars, fd_boids = numeric_gradient(controller, cars, boids)
    assert relative_error(ev.boid_grad, fd_boids) <= 1e-6
    assert relative_error(analytic_car_gradient(ev, cars), fd_cars) <= 1e-6
    all_pairs = Controller(make_scenario(**MULTI)).evaluate(cars, boids)
    assert np.abs(all_pairs.boid_vel - ev.boid_vel).max() > 1e-9


def test_vectorized_controller_equals_the_loop_transcription():
    """An independent plain-loop transcription of docs/math.md (benchmarks/loop_reference.py)
    gives the same sigma, boid velocities and L to 1e-12."""
    spec = importlib.util.spec_from_file_location(
        "loop_reference", REPO / "benchmarks" / "loop_reference.py")
    loop = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(loop)
    scenario = make_scenario(**MULTI)
    controller = Controller(scenario)
    for seed in range(3):
        cars, boids = random_valid_state(controller, scenario, np.random.default_rng(seed))
        ev = controller.evaluate(cars, boids)
        sigma, velocity, L = loop.loop_controller(scenario, cars, boids)
        assert relative_error(ev.sigma, sigma) <= 1e-12
        assert relative_error(ev.boid_vel, velocity) <= 1e-12
        assert ev.L == pytest.approx(L, rel=1e-12)
