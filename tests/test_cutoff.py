"""The smooth boid-boid cut-off (docs/math.md, "The cut-off"): the gradient of L against
finite differences at both ends of the switch and inside it, its continuity (and that of the
second derivative) where the shifted truncation jumps, the kernels against numpy, and dL/dt.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import MULTI, make_scenario
from test_controller import (
    assert_closed_form_is_the_chain_rule,
    numeric_gradient,
    relative_error,
)
from test_kernels import evaluation_mismatch, random_state

from lbcs_mujoco.kernels import CompiledController
from lbcs_mujoco.lbcs import field as controller_module
from lbcs_mujoco.lbcs.cutoff import smoothstep
from lbcs_mujoco.lbcs.field import Controller
from lbcs_mujoco.physics.ode import initial_state
from lbcs_mujoco.scenario.spec import default_width

RADIUS, WIDTH, RB = 2.0, 0.5, 0.2
EDGE = 5e-7  # how far from an end of the switch the tested pair sits (the FD step is 1e-6)


def pair_scenario(width: float, gap: float, mode: str = "exact"):
    """Three boids of one swarm: boids 0 and 1 `gap` apart (the pair under test), boid 2 well
    inside the radius of boid 0 and beyond it from boid 1; a strong pair gain, so the pair
    term dominates the boids' gradient; the car far away."""
    positions = [[20.0, 10.0], [20.0 + gap, 10.0], [19.0, 10.5]]
    return make_scenario(
        controller={"mode": mode, "interaction_radius": RADIUS, "interaction_width": width},
        swarms=[{"name": "bees", "radius": RB, "positions": positions,
                 "gains": {"beta": 5.0, "sigma": 0.1, "gamma": 0.01, "eta": 0.01}}])


def gradient_at(width: float, gap: float) -> np.ndarray:
    """dL/db (n, 2) of `pair_scenario` by the controller's formula."""
    scenario = pair_scenario(width, gap)
    cars, boids = initial_state(scenario)
    ev = Controller(scenario).evaluate(cars, boids)
    assert ev.in_domain
    return ev.boid_grad


def fd_error(width: float, gap: float) -> float:
    scenario = pair_scenario(width, gap)
    controller = Controller(scenario)
    cars, boids = initial_state(scenario)
    ev = controller.evaluate(cars, boids)
    _, fd_boids = numeric_gradient(controller, cars, boids)
    return relative_error(ev.boid_grad, fd_boids)


GAPS = {"outer end -": RADIUS - EDGE, "outer end +": RADIUS + EDGE,
        "inner end -": RADIUS - WIDTH - EDGE, "inner end +": RADIUS - WIDTH + EDGE,
        "middle": RADIUS - WIDTH / 2}


@pytest.mark.parametrize("where", list(GAPS))
def test_switched_gradient_matches_finite_differences(where):
    """Central differences of L with step 1e-6 straddle the end of the switch the pair sits
    beside (within 5e-7): the gradient of the twice-differentiable L still matches."""
    assert fd_error(WIDTH, GAPS[where]) <= 1e-6


def test_negative_control_truncation_fails_finite_differences_at_the_radius():
    """Width 0 (the shifted truncation): beside r_c the difference quotient averages the two
    one-sided slopes and misses the gradient by a fraction of the jump; away from r_c it
    matches (so the check above can fail, and fails for the right reason)."""
    assert fd_error(0.0, RADIUS - EDGE) > 1e-3
    assert fd_error(0.0, RADIUS - 0.1) <= 1e-6


@pytest.mark.parametrize("end", [RADIUS, RADIUS - WIDTH])
def test_switched_gradient_is_continuous_at_both_ends(end):
    """The gradient just inside and just outside an end of the switch agree to O(eps)."""
    eps = 1e-9
    inside, outside = gradient_at(WIDTH, end - eps), gradient_at(WIDTH, end + eps)
    assert relative_error(outside, inside) <= 1e-6


def test_negative_control_truncation_gradient_jumps_at_the_radius():
    """Width 0: crossing r_c by 2e-9 changes the gradient by the whole pair force there."""
    eps = 1e-9
    inside, outside = gradient_at(0.0, RADIUS - eps), gradient_at(0.0, RADIUS + eps)
    assert relative_error(outside, inside) > 1e-2
    # the jump is the pair's force at r_c: (R_0 beta + R_1 beta) / Q_c^2 (b_0 - b_1)
    jump = inside - outside
    assert abs(jump[1, 0]) > 0.1 * np.abs(inside).max()


def second_derivative_jump(width: float, end: float, delta: float = 1e-6) -> float:
    """d^2 L / dx_1^2 (x_1 the pair's axis) from one-sided differences of the gradient just
    outside and just inside `end`, their difference relative to the larger. For a C^2 L it
    is O(delta) (the third derivative may jump): 8e-5 at r_c - w, 2e-9 at r_c."""
    below = (gradient_at(width, end) - gradient_at(width, end - delta))[1, 0] / delta
    above = (gradient_at(width, end + delta) - gradient_at(width, end))[1, 0] / delta
    return abs(above - below) / max(abs(above), abs(below))


@pytest.mark.parametrize("end", [RADIUS, RADIUS - WIDTH])
def test_second_derivative_is_continuous_at_both_ends(end):
    """L is C^2: its second derivative along the pair does not jump at either end."""
    assert second_derivative_jump(WIDTH, end) <= 1e-3


def test_negative_control_a_cubic_switch_jumps_in_the_second_derivative(monkeypatch):
    """With the cubic smoothstep 3t^2 - 2t^3 (S'' = -6 at t = 1) L is only C^1: the check
    above sees the jump of the second derivative at r_c - w."""
    def cubic(t):
        return t * t * (3.0 - 2.0 * t), 6.0 * t * (1.0 - t)

    monkeypatch.setattr(controller_module, "smoothstep", cubic)
    assert second_derivative_jump(WIDTH, RADIUS - WIDTH) > 1e-2


def test_smoothstep_ends():
    S, dS = smoothstep(np.array([0.0, 1.0, 0.5]))
    assert S.tolist() == [0.0, 1.0, 0.5] and dS[:2].tolist() == [0.0, 0.0]
    h = 1e-4  # S'' = 60 t (1 - t)(1 - 2 t) vanishes at both ends
    assert abs(smoothstep(np.array([h]))[1][0] / h) < 1e-2
    assert abs(smoothstep(np.array([1 - h]))[1][0] / h) < 1e-2


def band_scenario(width: float | None):
    controller = {"interaction_radius": 2.5}
    if width is not None:
        controller["interaction_width"] = width
    return make_scenario(**MULTI, controller=controller)


def pairs_in_band(scenario, boids: np.ndarray) -> int:
    r, w = scenario.interaction_radius, scenario.interaction_width
    gaps = np.linalg.norm(boids[:, None] - boids[None], axis=2)[np.triu_indices(len(boids), 1)]
    return int(((gaps < r) & (gaps > r - w)).sum())


@pytest.mark.parametrize("width", [None, 0.0, 1.2])
@pytest.mark.parametrize("mode", ["exact", "paper"])
def test_kernels_equal_numpy_with_the_switch(width, mode):
    """Random MULTI states with pairs inside the switch: the cell-list kernel equals numpy
    to 1e-12 (the default width, a wide one, and width 0)."""
    scenario = band_scenario(width)
    reference, compiled = Controller(scenario, mode), CompiledController(scenario, mode)
    rng = np.random.default_rng(11)
    in_band = 0
    for _ in range(4):
        cars, boids = random_state(reference, scenario, rng)
        in_band += pairs_in_band(scenario, boids)
        assert evaluation_mismatch(compiled.evaluate(cars, boids),
                                   reference.evaluate(cars, boids)) == {}
        velocity, ok = compiled.boid_velocity(cars, boids)
        ref_velocity, _ = reference.boid_velocity(cars, boids)
        assert ok and relative_error(velocity, ref_velocity) <= 1e-12
    assert in_band > 0 or width == 0.0


def test_switch_changes_the_laws_only_inside_the_band():
    """The switch is not a no-op: with pairs inside the band the boid law differs from the
    truncation's; with the boids' pairs all inside r_c - w (or beyond r_c) it is the same
    bit for bit."""
    scenario, truncated = band_scenario(1.2), band_scenario(0.0)
    rng = np.random.default_rng(12)
    cars, boids = random_state(Controller(scenario), scenario, rng)
    assert pairs_in_band(scenario, boids) > 0
    smooth_ev = Controller(scenario).evaluate(cars, boids)
    assert np.abs(smooth_ev.boid_vel - Controller(truncated).evaluate(cars, boids).boid_vel
                  ).max() > 1e-6
    far = pair_scenario(WIDTH, RADIUS - WIDTH - 0.1)
    cars, boids = initial_state(far)
    plain = pair_scenario(0.0, RADIUS - WIDTH - 0.1)
    assert np.array_equal(Controller(far).evaluate(cars, boids).boid_vel,
                          Controller(plain).evaluate(cars, boids).boid_vel)


@pytest.mark.parametrize("seed", [0, 1])
def test_closed_form_dLdt_equals_chain_rule_with_the_switch(seed):
    """Exact mode with pairs inside the switch: dL/dt = -sum delta v^2 - sum alpha |Lx|^2,
    and the chain rule with the finite-difference gradient of L gives the same."""
    scenario = band_scenario(1.2)
    controller = Controller(scenario)
    cars, boids = random_state(controller, scenario, np.random.default_rng(20 + seed))
    assert pairs_in_band(scenario, boids) > 0
    ev = controller.evaluate(cars, boids)
    fd_cars, fd_boids = numeric_gradient(controller, cars, boids)
    assert_closed_form_is_the_chain_rule(scenario, controller, cars, ev, fd_cars, fd_boids)


def test_negative_control_paper_mode_dLdt_is_not_the_closed_form():
    """Paper mode with the switch keeps the printed approximations: its boid law is not the
    gradient, and the closed form does not hold."""
    scenario = band_scenario(1.2)
    controller = Controller(scenario, "paper")
    cars, boids = random_state(controller, scenario, np.random.default_rng(20))
    ev = controller.evaluate(cars, boids)
    assert ev.dLdt != pytest.approx(controller.closed_form_dLdt(cars, ev.boid_grad), rel=1e-3)


def test_default_width_is_a_quarter_of_the_free_gap():
    scenario = band_scenario(None)
    assert scenario.interaction_width == default_width(2.5, 0.5) == 0.25 * (2.5 - 1.0)
    assert make_scenario().interaction_width is None  # no radius, no switch
