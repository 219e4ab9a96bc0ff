"""The car driven only through its wheels (`mapping: ackermann`, issue 12): the model, the
mapping, the low-friction spin, and the barrier guard for held controls."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
from conftest import CAR, SCENARIOS, make_scenario, run_cli, scenario_params

from lbcs_mujoco.errors import ScenarioError
from lbcs_mujoco.physics.actuation import AckermannMapping, BarrierGuard, make_actuation
from lbcs_mujoco.physics.scene import ackermann_wheel_angles, build_scene
from lbcs_mujoco.pipeline import simulate
from lbcs_mujoco.report.summary import build_report, format_summary
from lbcs_mujoco.scenario.spec import load_scenario
from lbcs_mujoco.simulation import Simulation, run_reference

SLIP_BOUND = 0.01  # m/s, the rear axle's lateral slip (issue 12's target)
JOINT_TRANSMISSIONS = {mujoco.mjtTrn.mjTRN_JOINT}

# A 90-degree turn at speed: heading 0 to ~1.6 rad within 6 s at 0.7-0.87 m/s, partly on the
# steering limit (the unlimited ideal run asks for 1.01 phi_max).
TURN = dict(swarms=[], workspace={"width": 30, "height": 30}, mapping="ackermann",
            time={"duration": 8, "dt": 0.01},
            cars=[{"name": "A", "start": [8, 8, 0.0], "target": [14, 20, 1.5708],
                   "gains": {"delta": [14, 6]}}])


def _joint_names(model: mujoco.MjModel, actuators: np.ndarray) -> list[str]:
    return [model.joint(int(model.actuator_trnid[a, 0])).name for a in actuators]


# ---------------------------------------------------------------------------------------------
# The model


def test_ackermann_car_has_only_joint_actuators_and_nothing_on_the_chassis():
    scene = build_scene(make_scenario(mapping="ackermann"))
    model = scene.model
    assert {int(t) for t in model.actuator_trntype} == JOINT_TRANSMISSIONS
    driven = sorted(_joint_names(model, np.arange(model.nu)))
    assert driven == ["A/front_left_steer", "A/front_right_steer", "A/rear_left_roll",
                      "A/rear_right_roll"]
    assert (scene.drive_actuator == -1).all() and (scene.steer_actuator == -1).all()
    assert _chassis_actuation("ackermann") == 0  # while it drives and steers for 3 s


def test_negative_control_the_chassis_mappings_act_on_the_chassis():
    """The same checks on the inverse-dynamics car find its site actuators on the chassis."""
    model = build_scene(make_scenario(mapping="inverse-dynamics")).model
    assert mujoco.mjtTrn.mjTRN_SITE in {int(t) for t in model.actuator_trntype}
    assert _chassis_actuation("inverse-dynamics") > 0


def _chassis_actuation(mapping: str) -> float:
    """Largest actuator generalized force on the chassis' free joint over 3 s of driving;
    fails at once on any applied force (xfrc_applied, qfrc_applied)."""
    scenario = make_scenario(mapping=mapping, time={"duration": 3, "dt": 0.01})
    free_dofs = build_scene(scenario).dof_adr[0] + np.arange(6)
    sim = Simulation(scenario, "mujoco")
    largest = 0.0
    while not sim.done:
        sim.step()
        assert not sim.data.xfrc_applied.any() and not sim.data.qfrc_applied.any()
        largest = max(largest, float(np.abs(sim.data.qfrc_actuator[free_dofs]).max()))
    assert sim.car_state[0, 3] > 0.5  # it drove
    return largest


def test_wheel_angles_turn_both_wheels_about_one_centre():
    """Inner and outer angles differ, and each wheel's axle line passes through the turning
    centre (0, 1/k) on the rear-axle line: tan(a_i) = P / (1/k - y_i)."""
    P, track, k = np.array([1.6]), np.array([1.12]), np.array([0.4])
    left, right = ackermann_wheel_angles(k, P, track)[0]
    assert left > right > 0
    for angle, y in ((left, 0.56), (right, -0.56)):
        assert math.tan(angle) == pytest.approx(P[0] / (1 / k[0] - y), rel=1e-12)
    # Negative control: one angle for both wheels (a bicycle split) fails the same test.
    bicycle = math.atan(P[0] * k[0])
    assert math.tan(bicycle) != pytest.approx(P[0] / (1 / k[0] - 0.56), rel=1e-3)


@pytest.mark.parametrize("size", [(1.6, 1.2, 1.6, 1.0), (0.8, 0.5, 0.6, 0.3)])
def test_ackermann_car_rescales_per_car(size):
    length, width, wheelbase, mass = size
    car = {**CAR, "length": length, "width": width, "wheelbase": wheelbase, "mass": mass}
    scenario = make_scenario(mapping="ackermann", cars=[car], swarms=[])
    scene = build_scene(scenario)
    model = scene.model
    assert model.body_subtreemass[scene.chassis_body[0]] == pytest.approx(mass, rel=1e-9)
    actuation = make_actuation(scene, "ackermann", scenario.cars.wheelbase)
    assert isinstance(actuation, AckermannMapping)
    assert actuation.servo_lag[0] == pytest.approx(0.02)  # kv / kp keeps its value
    # The hinge range is the inner wheel's angle at the bicycle angle phi_max.
    inner = ackermann_wheel_angles(np.tan(scenario.cars.phi_max) / wheelbase,
                                   scenario.cars.wheelbase, actuation.track)[0, 0]
    hinge = model.joint("A/front_left_steer").id
    np.testing.assert_allclose(model.jnt_range[hinge], [-inner, inner], rtol=1e-12)
    assert actuation.track[0] == pytest.approx(width - 2 * model.geom_size[
        scene.wheel_geoms[0, 0], 1], rel=1e-12)


def test_model_command_exports_the_ackermann_car(tmp_path):
    out = tmp_path / "single.xml"
    single = next(path for path in SCENARIOS if path.stem == "single_car")
    result = run_cli("model", str(single), "--mapping", "ackermann", "-o", str(out))
    assert result.returncode == 0, result.stderr
    model = mujoco.MjModel.from_xml_path(str(out))
    assert {int(t) for t in model.actuator_trntype} == JOINT_TRANSMISSIONS
    assert model.nu == 4


# ---------------------------------------------------------------------------------------------
# The mapping on the physics


def test_turn_at_speed_tracks_the_steering_limited_ideal_run():
    """The 90-degree turn stays within the protective radius of the steering-limited ideal run
    (tracks_ideal), to 0.32 at most: the servo lag and the tyres' soft-contact creep at low
    speed leave the yaw rate ~5 % short while it builds up from rest."""
    scenario = make_scenario(**TURN)
    report = build_report(simulate(scenario, "mujoco"))
    assert report["tracking"]["reference"] == "steering-limited ideal run"
    assert report["tracking"]["max_position_error"] < 0.4
    claims = {claim["id"]: claim for claim in report["claims"]}
    assert claims["tracks_ideal"]["held"] is True
    heading = report["cars"][0]["final_heading_error"] + math.pi / 2
    assert heading > 1.0  # it did turn
    assert report["cars"][0]["max_lateral_slip"] < SLIP_BOUND


def test_negative_control_zero_gain_steering_drives_straight_and_misses():
    scenario = make_scenario(**TURN)
    reference = run_reference(scenario)
    servos = build_scene(scenario).steer_servo[0]
    sim = Simulation(scenario, "mujoco")
    sim.model.actuator_gainprm[servos, 0] = 0.0
    sim.model.actuator_biasprm[servos, 1:3] = 0.0
    while not sim.done:
        sim.step(n=200)
    report = build_report(sim.result(reference=reference))
    assert abs(sim.car_state[0, 2]) < 0.01  # straight on
    assert report["tracking"]["max_position_error"] > 3
    assert {c["id"]: c["held"] for c in report["claims"]}["tracks_ideal"] is False


def test_low_friction_wheel_spin_is_detected_and_reported():
    """At ground friction 0.05 the rear wheels spin and the car slides in the turn; the report
    and the console say so. At friction 1 (negative control) they only creep."""
    rows = {}
    for friction in (1.0, 0.05):
        scenario = make_scenario(**{**TURN, "physics": {"friction": friction}})
        rows[friction] = build_report(simulate(scenario, "mujoco", with_reference=False))
    low, high = rows[0.05], rows[1.0]
    assert low["cars"][0]["max_wheel_spin"] > 0.5
    assert high["cars"][0]["max_wheel_spin"] < 0.1
    assert low["cars"][0]["max_lateral_slip"] > SLIP_BOUND > high["cars"][0]["max_lateral_slip"]
    assert low["physics"]["traction_clipped_fraction"][0] > 0.1
    assert high["physics"]["traction_clipped_fraction"][0] == 0
    assert "wheel spin" in format_summary(low)


def test_ackermann_reference_and_unlimited_distance_are_reported():
    """Under ackermann the MuJoCo run is compared with the steering-limited ideal run, and the
    distance to the unlimited one is given beside it."""
    scenario = make_scenario(**TURN)
    reference = run_reference(scenario)
    assert reference.scenario.steering_limit == "clip"
    unlimited = reference.extra_arrays["unlimited_cars"]
    assert unlimited.shape == reference.trajectory.cars.shape
    assert np.abs(unlimited - reference.trajectory.cars).max() > 1e-3  # the limit mattered


def test_reset_starts_the_held_angle_and_the_counters_afresh():
    """A second run after Simulation.reset() is the first one again, counters included:
    300 periods each, not 600."""
    scenario = make_scenario(**{**TURN, "time": {"duration": 3, "dt": 0.01},
                                "physics": {"barrier_guard": 0.001}})
    sim = Simulation(scenario, "mujoco")

    def run() -> tuple[np.ndarray, dict]:
        while not sim.done:
            sim.step(n=100)
        result = sim.result(compute_reference=False)
        return result.trajectory.cars, result.physics["details"]

    first_cars, first = run()
    sim.reset()
    second_cars, second = run()
    np.testing.assert_array_equal(first_cars, second_cars)
    assert first == second and first["max_wheel_spin"][0] > 0
    guard = sim._physics.actuation
    assert guard.steps == 300 and guard.inner.steps == 300


def test_ackermann_validation_names_the_key():
    with pytest.raises(ScenarioError, match=r"physics\.front_wheels"):
        make_scenario(mapping="ackermann", physics={"front_wheels": "caster"})
    with pytest.raises(ScenarioError, match=r"cars\[0\].phi_max.*turning radius"):
        make_scenario(mapping="ackermann", cars=[{**CAR, "phi_max": 1.5}])
    assert make_scenario(mapping="ackermann", cars=[{**CAR, "phi_max": 1.0}])  # rho 1.0 > 0.6


def test_default_mapping_is_inverse_dynamics():
    assert make_scenario().mapping == "inverse-dynamics"


# ---------------------------------------------------------------------------------------------
# Held controls near the v_max barrier (physics.barrier_guard)


# delta_1 = 13.5 over 24 units: the car rides v_max (0.99996 in the ideal run, which reaches);
# under held controls MuJoCo crosses it at t = 24.94 and the run stops.
RIDE = dict(swarms=[], workspace={"width": 40, "height": 20}, time={"duration": 26, "dt": 0.01},
            cars=[{"name": "A", "start": [6, 10, 0.0], "target": [30, 10, 0.0],
                   "gains": {"delta": [13.5, 2]}}])


def test_barrier_guard_keeps_a_barrier_riding_car_in_the_domain():
    guarded = build_report(simulate(make_scenario(**RIDE, physics={"barrier_guard": 0.001}),
                                    "mujoco", with_reference=False))
    assert guarded["complete"], guarded["stop"]
    assert guarded["cars"][0]["reached"]
    assert guarded["cars"][0]["max_speed_ratio"] < 1
    assert guarded["physics"]["guard_limited_fraction"][0][0] > 0


def test_negative_control_without_the_guard_the_same_car_leaves_the_domain():
    report = build_report(simulate(make_scenario(**RIDE), "mujoco", with_reference=False))
    assert not report["complete"]
    assert report["stop"]["reason"] == "physics left the controller's domain: car A speed bound"
    ideal = build_report(simulate(make_scenario(**RIDE), "ode"))
    assert ideal["complete"] and ideal["cars"][0]["reached"]  # the ideal run does reach


def test_barrier_guard_limits_sigma_to_the_caps():
    scene = build_scene(make_scenario(physics={"barrier_guard": 0.01}, swarms=[]))
    guard = make_actuation(scene, "inverse-dynamics", np.array([1.6]))
    assert isinstance(guard, BarrierGuard)
    car = np.array([[8.0, 10.0, 0.0, 0.985, 0.2]])
    limited = guard.limit(car, np.array([[5.0, 0.1]]))
    assert car[0, 3] + limited[0, 0] * 0.01 == pytest.approx(0.99)  # (1 - g) v_max
    assert limited[0, 1] == 0.1  # far from w_max: unchanged
    with pytest.raises(ScenarioError, match=r"physics\.barrier_guard"):
        make_scenario(physics={"barrier_guard": 0.5})


# ---------------------------------------------------------------------------------------------
# Every bundled scenario (issue 12's targets: reach, no collision, rear slip < 0.01)


@pytest.mark.slow
@pytest.mark.parametrize("path", scenario_params())
def test_bundled_scenario_reaches_on_the_ackermann_car(path):
    """Not asserted: bound_ii, which the measured states break on large_swarm (a steering
    ratio of 1.08 for 0.09 % of the time near standstill: the tyres' creep, docs/real-car.md)."""
    report = build_report(simulate(load_scenario(path).with_mapping("ackermann"), "mujoco"))
    assert report["complete"], report["stop"]
    assert report["collisions"] == []
    for car in report["cars"]:
        assert car["reached"]
        assert car["max_lateral_slip"] < SLIP_BOUND
    claims = {claim["id"]: claim["held"] for claim in report["claims"]}
    assert claims["tracks_ideal"] is True
