"""The MuJoCo backend: contact-based collision checks with their negative controls, the force
mapping, the substep choice, the kinematic-law residuals (issue 3)."""

from __future__ import annotations

import json

import mujoco
import numpy as np
import pytest
from conftest import CAR, SCENARIOS, make_scenario, run_cli, scenario_dict, scenario_params

from lbcs_mujoco.physics.actuation import ChassisForceMapping
from lbcs_mujoco.physics.mujoco_physics import CarReadout
from lbcs_mujoco.physics.scene import build_scene, car_mass_properties, mapping_terms
from lbcs_mujoco.pipeline import simulate
from lbcs_mujoco.report.summary import build_report
from lbcs_mujoco.scenario.spec import load_scenario

SLIP_BOUND = 0.01  # m/s: the rear axle must carry eq. (1)'s no-side-slip constraint


@pytest.mark.parametrize("path", scenario_params())
def test_bundled_scenario_has_no_collision_and_reaches(path):
    report = build_report(simulate(load_scenario(path), "mujoco"))
    assert report["complete"], report["stop"]
    assert report["collisions"] == []
    assert report["passed"], report["failures"]
    for car in report["cars"]:
        assert car["reached"]
        assert car["max_lateral_slip"] < SLIP_BOUND
    assert report["tracking"]["max_position_error"] < 0.5


# A lone boid sits on its own centroid (R = 0), so it never moves; with sigma = 0 the car
# ignores it too: they must meet.
PARKED = {"name": "rock", "radius": 0.4, "positions": [[18, 10]], "gains": {"sigma": 0}}


def test_negative_control_car_hits_a_parked_boid(tmp_path, tmp_yaml):
    path = tmp_yaml(scenario_dict(swarms=[PARKED], time={"duration": 15, "dt": 0.01},
                                  cars=[{**CAR, "gains": {"delta": [12, 2]}}]))
    result = run_cli("run", str(path), "--no-video", "--no-plots", "--quiet", "--out",
                     str(tmp_path / "o"))
    assert result.returncode == 1, result.stdout + result.stderr
    report = json.loads((tmp_path / "o" / "report.json").read_text())
    hits = [c for c in report["collisions"] if {c["body1"], c["body2"]} == {"A/chassis",
                                                                           "boid/rock/0"}]
    assert hits and hits[0]["depth"] > 0 and 4 < hits[0]["time"] < 15


def test_parked_boid_off_the_path_is_missed():
    """Negative control of the previous test: the same boid 3 units off the path is never
    touched, so a hit there is the car's path, not the detector."""
    off_path = {**PARKED, "positions": [[18, 13.5]]}
    report = build_report(simulate(make_scenario(
        swarms=[off_path], time={"duration": 15, "dt": 0.01},
        cars=[{**CAR, "gains": {"delta": [12, 2]}}]), "mujoco"))
    assert report["collisions"] == []


WALL_CRASH = [{**CAR, "start": [24, 10, 0.0], "target": [38.8, 10, 0.0],
               "gains": {"tau": 0, "xi": 0, "delta": [0.5, 2]}}]


def test_negative_control_car_driven_into_a_wall():
    """tau = 0 (no wall barrier), xi = 0 (no speed bound), weak damping: the car overshoots
    its target next to the right wall and hits it."""
    report = build_report(simulate(make_scenario(swarms=[], cars=WALL_CRASH,
                                                 time={"duration": 15, "dt": 0.01}), "mujoco"))
    assert not report["passed"]
    walls = [c for c in report["collisions"] if {c["body1"], c["body2"]} == {"A/chassis",
                                                                             "wall_right"}]
    assert walls and walls[0]["depth"] > 0, report["collisions"]


def test_wall_barrier_prevents_the_same_crash():
    """Negative control: with the wall barrier and speed bound on, no wall contact."""
    cars = [{**WALL_CRASH[0], "gains": {"delta": [12, 2]}}]
    report = build_report(simulate(make_scenario(swarms=[], cars=cars,
                                                 time={"duration": 15, "dt": 0.01}), "mujoco"))
    assert report["collisions"] == []


def drive_straight(mapping: str, sigma1: float, seconds: float = 2.0) -> float:
    """Constant sigma1 on a straight road: MuJoCo's mean v' (fit over the run)."""
    scenario = make_scenario(swarms=[], mapping=mapping)
    scene = build_scene(scenario)
    model, data = scene.model, mujoco.MjData(scene.model)
    readout = CarReadout(scene, scenario.cars.start[:, 2])
    forces = ChassisForceMapping(scene, mapping, scenario.cars.wheelbase)
    mujoco.mj_forward(model, data)
    times, speeds = [], []
    sigma = np.array([[sigma1, 0.0]])
    for step in range(int(seconds / 0.01)):
        state, _ = readout.read(data)
        times.append(step * 0.01)
        speeds.append(state[0, 3])
        force, torque = forces.forces(state, sigma)
        data.ctrl[scene.drive_actuator] = force
        data.ctrl[scene.steer_actuator] = torque
        for _ in range(5):
            mujoco.mj_step(model, data)
    return float(np.polyfit(times[20:], speeds[20:], 1)[0])  # after the contacts settle


def test_constant_sigma1_gives_v_dot_sigma1():
    """inverse-dynamics: v' = sigma1 within 0.5 %; plain (F = m sigma1 with the model's
    real mass) falls short by the wheels' spin inertia, (m_eff - m)/m_eff ~ 7.4 %."""
    assert drive_straight("inverse-dynamics", 0.2) == pytest.approx(0.2, rel=5e-3)
    plain = drive_straight("plain", 0.2)
    assert plain == pytest.approx(0.2, rel=0.10)
    assert plain < 0.2 * 0.95  # the shortfall is real: the check can tell the two apart


TURN = dict(swarms=[], workspace={"width": 30, "height": 30}, time={"duration": 25, "dt": 0.01},
            cars=[{"name": "A", "start": [8, 8, 0.0], "target": [16, 16, 1.5708],
                   "gains": {"delta": [12, 1]}}])


def test_inverse_dynamics_tracks_the_ideal_run_better_than_plain():
    errors = {}
    for mapping in ("plain", "inverse-dynamics"):
        report = build_report(simulate(make_scenario(**TURN, mapping=mapping), "mujoco"))
        errors[mapping] = report["tracking"]["max_position_error"]
    print(f"turning tracking error: {errors}")
    assert errors["inverse-dynamics"] < errors["plain"]


def test_mapping_uses_the_compiled_mass_and_inertia():
    for mass, length in ((1.0, 1.6), (2.5, 2.2)):
        scenario = make_scenario(cars=[{**CAR, "mass": mass, "length": length,
                                        "wheelbase": length}])
        scene = build_scene(scenario)
        plain = ChassisForceMapping(scene, "plain", scenario.cars.wheelbase)
        subtree_mass = scene.model.body_subtreemass[scene.chassis_body]
        np.testing.assert_allclose(plain.mass, subtree_mass, rtol=1e-12)
        np.testing.assert_allclose(plain.mass, mass, rtol=1e-9)
        _, inertia = car_mass_properties(scene)
        np.testing.assert_allclose(plain.inertia, inertia, rtol=1e-12)
        terms = mapping_terms(scene)
        inverse = ChassisForceMapping(scene, "inverse-dynamics", scenario.cars.wheelbase)
        np.testing.assert_allclose(inverse.effective_mass, terms.m_eff)
        np.testing.assert_allclose(terms.rear_to_centre, length / 2, rtol=1e-9)


def test_halving_the_physics_timestep_does_not_change_the_result():
    base = dict(time={"duration": 20, "dt": 0.01}, mapping="inverse-dynamics",
                cars=[{**CAR, "gains": {"delta": [20, 2]}}])
    coarse = simulate(make_scenario(**base, physics={"timestep": 0.002}), "mujoco")
    fine = simulate(make_scenario(**base, physics={"timestep": 0.001}), "mujoco")
    difference = np.abs(coarse.trajectory.cars[:, :, :2] - fine.trajectory.cars[:, :, :2]).max()
    assert difference < 0.01


def test_yaw_is_unwrapped_continuously():
    scenario = make_scenario(swarms=[])
    scene = build_scene(scenario)
    data = mujoco.MjData(scene.model)
    readout = CarReadout(scene, np.array([0.0]))
    adr = scene.qpos_adr[0]
    for theta in np.linspace(0, 3 * 2 * np.pi, 200):
        data.qpos[adr + 3:adr + 7] = [np.cos(theta / 2), 0, 0, np.sin(theta / 2)]
        state, _ = readout.read(data)
    assert state[0, 2] == pytest.approx(6 * np.pi, abs=1e-9)


def test_model_command_writes_a_loadable_composed_model(tmp_path):
    out = tmp_path / "crossing.xml"
    result = run_cli("model", str(SCENARIOS[0].parent / "crossing.yaml"), "-o", str(out))
    assert result.returncode == 0, result.stderr
    model = mujoco.MjModel.from_xml_path(str(out))
    names = {model.body(b).name for b in range(model.nbody)}
    assert {"A/chassis", "B/chassis"} <= names
    assert sum(name.startswith("boid/bees/") for name in names) == 10
    assert model.nmocap == 10


def test_steered_front_wheels_run_and_are_reported():
    """The over-constrained alternative to the casters (docs/model.md, "The car") runs; its steering
    servo follows atan(P w / v) and the report says which front axle was used."""
    scenario = make_scenario(physics={"front_wheels": "steered"}, mapping="inverse-dynamics",
                             time={"duration": 6, "dt": 0.01},
                             cars=[{**CAR, "gains": {"delta": [20, 2]}}])
    report = build_report(simulate(scenario, "mujoco", with_reference=False))
    assert report["physics"]["front_wheels"] == "steered"
    assert report["complete"] and report["collisions"] == []
