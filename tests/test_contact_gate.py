"""Contact gating (issue 22, lbcs_mujoco/physics/contact_gate.py): boids out of every car's reach
leave MuJoCo's collision detection, and nothing a car could touch is ever left out. A car
driven at v_max into a boid that is driven at it, hitting the one point of the chassis box
that lies on the protective disk (a corner, with zero clearance), is in contact at the same
substep with gating on and off; with the margin taken away (a negative control) the gate
is late. A whole large_swarm stretch is bit for bit the ungated one."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from conftest import REPO, make_scenario

from lbcs_mujoco.integration.dopri5_steppers import AdaptiveBoidStepper
from lbcs_mujoco.lbcs.field import Controller
from lbcs_mujoco.physics.contact_gate import MIN_BOIDS, ContactGate
from lbcs_mujoco.physics.mujoco_physics import MujocoPhysics
from lbcs_mujoco.physics.steppers import make_steppers
from lbcs_mujoco.scenario.spec import load_scenario
from lbcs_mujoco.simulation import Simulation

BOID_VELOCITY = np.array([-0.2, 0.0])  # the driven boid's, straight at the car
# The car: 1.6 x 1.2 with zero clearance, so rv = 1.0 is the box's half-diagonal and its
# front-left corner (0.8, 0.6) lies on the protective disk. The boid (rb 0.3) waits on the
# line through that corner: at contact it is at (1 + rb)(0.8, 0.6) from the centre, exactly
# rv + rb away, so the gate has no slack but its margin. A second boid stays far away.
CORNER = dict(
    workspace={"width": 40, "height": 20}, time={"duration": 4, "dt": 0.01},
    cars=[{"name": "A", "start": [8, 10, 0.0], "target": [30, 10, 0.0], "length": 1.6,
           "width": 1.2, "clearance": [0.0, 0.0], "v_max": 1.0}],
    swarms=[{"name": "bees", "radius": 0.3,
             "positions": [[8 + 1.04 + 2.5, 10 + 0.78], [30.0, 3.0]]}],
)


class DrivenBoids(AdaptiveBoidStepper):
    """Boids moved at BOID_VELOCITY (the first) and held (the rest), not by their law: the
    run's boid stepper (its counts, its reset) with another motion."""

    def _step_impl(self, t: float, car_state: np.ndarray, boid_pos: np.ndarray, h: float,
                   velocity: np.ndarray | None) -> np.ndarray:
        moved = boid_pos.copy()
        moved[0] += h * BOID_VELOCITY
        return moved


def physics_of(scenario, capacity: int, engine: str = "numpy") -> MujocoPhysics:
    """MujocoPhysics of `scenario` whose boids are DrivenBoids."""
    controller = Controller(scenario)
    steppers = make_steppers(controller, scenario, "numpy")
    steppers.boids = DrivenBoids(controller, scenario.integration, scenario.dt)
    return MujocoPhysics(scenario, controller, capacity, steppers, engine)


def drive_into_the_boid(safety: float | None, engine: str = "numpy", coupling: str = "period"
                        ) -> tuple[MujocoPhysics, list[int], float]:
    """The car held near v_max until the first collision; `safety` None: no gate. Returns
    the physics, the control periods at which the driven boid was switched off and the
    car's speed when the period of the first contact began."""
    scenario = make_scenario(**CORNER, physics={"boid_coupling": coupling})
    physics = physics_of(scenario, scenario.steps + 1)
    assert physics.gate is None  # two boids: below MIN_BOIDS, no gate by default
    if safety is not None:
        physics.gate = ContactGate(physics.scene, safety, engine)
    car_state, boid_pos = physics.reset()
    law = SimpleNamespace(boid_vel=np.tile(BOID_VELOCITY, (2, 1)))
    off, speed = [], 0.0
    for period in range(scenario.steps):
        speed = float(car_state[0, 3])
        sigma = np.array([[8.0 * (0.999 - car_state[0, 3]), -2.0 * car_state[0, 4]]])
        car_state, boid_pos, _ = physics.advance(period * scenario.dt, car_state, boid_pos,
                                                 law, sigma, False)
        if physics.gate is not None and not physics.gate.on[0]:
            off.append(period)
        if physics.contacts.events:
            break
    return physics, off, speed


def first_contact(physics: MujocoPhysics) -> dict:
    events = physics.contacts.events
    assert events, "the car never touched the boid"
    return events[0]


@pytest.mark.parametrize("engine, coupling", [("numpy", "period"), ("compiled", "period"),
                                              ("compiled", "substep")])
def test_a_boid_at_the_largest_closing_speed_is_in_contact_at_the_same_substep(engine, coupling):
    """Also with the boids moved at every physics step (boid_coupling: substep)."""
    ungated, _, speed = drive_into_the_boid(None, coupling=coupling)
    gated, off, _ = drive_into_the_boid(2.0, engine, coupling)
    expected = first_contact(ungated)
    assert expected["body1"] == "A/chassis" and expected["body2"].startswith("boid/bees/0")
    assert first_contact(gated) == expected
    assert speed > 0.99  # the car hits at v_max (1.0)
    assert len(off) > 100 and not gated.gate.on[1]  # the gate had the boids off meanwhile
    np.testing.assert_array_equal(gated.data.qpos, ungated.data.qpos)


@pytest.mark.parametrize("engine", ["numpy", "compiled"])
def test_negative_control_without_the_margin_the_contact_is_late(engine):
    expected = first_contact(drive_into_the_boid(None)[0])
    late = first_contact(drive_into_the_boid(0.0, engine)[0])
    assert late["time"] > expected["time"]


def test_compiled_gate_decides_as_the_numpy_one():
    """On random states of 300 boids around three cars, some of them just inside and just
    outside a car's reach, both gates switch the same boids and write the same conaffinity."""
    rng = np.random.default_rng(22)
    cars = [{"name": name, "start": [x, 37.0, 0.0], "target": [x, 30.0, 0.0]}
            for name, x in (("A", 10.0), ("B", 25.0), ("C", 40.0))]
    scenario = make_scenario(workspace={"width": 50, "height": 40}, cars=cars,
                             swarms=[{"name": "b", "radius": 0.15, "count": 300,
                                      "center": [25, 20], "spread": 12, "seed": 3}])
    gates = []
    for engine in ("numpy", "compiled"):
        physics = physics_of(scenario, 10, engine)
        gates.append(physics.gate)
    assert all(gate is not None for gate in gates)  # 300 >= MIN_BOIDS: gated by default
    switched = 0
    for _ in range(20):
        state = np.zeros((3, 5))
        state[:, :2] = rng.uniform(5, 45, (3, 2))
        state[:, 2:] = rng.normal(0, 1, (3, 3))
        boids = rng.uniform(0, 50, (300, 2))
        sigma, vel = rng.normal(0, 2, (3, 2)), rng.normal(0, 1, (300, 2))
        reach = gates[0].car_reach[0] + gates[0].rb[0] + gates[0].margin(state, sigma, vel)
        boids[:10] = state[0, :2] + (1 - 1e-12) * reach * np.array([[1.0, 0.0]])  # just in
        boids[10:20] = state[0, :2] + (1 + 1e-12) * reach * np.array([[0.0, 1.0]])  # out
        for gate in gates:
            gate.update(state, boids, sigma, vel)
        np.testing.assert_array_equal(gates[0].on, gates[1].on)
        for gate in gates:
            assert np.array_equal(gate.model.geom_conaffinity[gate.geoms] > 0, gate.on)
            assert np.array_equal(gate.model.body_conaffinity[gate.bodies] > 0, gate.on)
        switched += int(np.count_nonzero(gates[0].on))
        assert gates[0].on[:10].all()
    assert 0 < switched < 20 * 300
    assert gates[0].summary() == gates[1].summary()


def test_margin_is_the_closing_distance_of_one_period_times_the_safety_factor():
    scenario = make_scenario(**CORNER)
    physics = physics_of(scenario, 10)
    gate = ContactGate(physics.scene, 2.0)
    car = np.array([[8.0, 10.0, 0.0, 0.6, 0.5]])
    sigma = np.array([[1.0, -3.0]])
    vb = np.array([[0.3, 0.4], [0.0, 0.0]])
    v, w = 0.6 + 0.01, 0.5 + 0.03
    expected = 2.0 * 0.01 * (np.hypot(v, 0.8 * w) + 0.5)
    assert gate.margin(car, sigma, vb) == pytest.approx(expected, rel=1e-12)
    np.testing.assert_allclose(gate.car_reach, [1.0])  # the box's circumradius = rv


def test_reset_switches_every_boid_back_on():
    scenario = make_scenario(**CORNER)
    physics = physics_of(scenario, 10)
    physics.gate = ContactGate(physics.scene)
    car_state, boid_pos = physics.reset()
    physics.gate.update(car_state, boid_pos, np.zeros((1, 2)), np.zeros((2, 2)))
    assert not physics.gate.on.any()
    assert not physics.model.geom_conaffinity[physics.scene.boid_geoms].any()
    physics.reset()
    assert physics.gate.on.all() and physics.gate.steps == 0
    assert physics.model.geom_conaffinity[physics.scene.boid_geoms].all()


@pytest.mark.slow
def test_large_swarm_is_bit_for_bit_the_ungated_run():
    """large_swarm (1000 boids) gates by default; 150 control periods with and without the
    gate end in the same MuJoCo state, boids and contacts."""
    scenario = load_scenario(REPO / "scenarios" / "large_swarm.yaml")
    assert scenario.boids.count >= MIN_BOIDS
    runs = []
    for gated in (True, False):
        sim = Simulation(scenario, "mujoco")
        if not gated:
            sim._physics.gate = None
        sim.step(n=150)
        runs.append((sim.data.qpos.copy(), sim.boid_pos.copy(), list(sim.collisions)))
        if gated:
            summary = sim._physics.gate.summary()
            assert summary["steps"] == 150 and summary["max_on"] < scenario.boids.count
    np.testing.assert_array_equal(runs[0][0], runs[1][0])
    np.testing.assert_array_equal(runs[0][1], runs[1][1])
    assert runs[0][2] == runs[1][2]
