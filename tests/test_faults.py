"""Faults (issue 14): zero faults change nothing; noise is seeded; a delay shifts the response
by exactly the delay; a wrong mass scales the achieved acceleration; bad values exit 2."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import make_scenario, run_cli, scenario_dict

from lbcs_mujoco.physics.scene import mapping_terms
from lbcs_mujoco.pipeline import simulate
from lbcs_mujoco.report.summary import build_report, format_summary
from lbcs_mujoco.simulation import Simulation

SHORT = {"time": {"duration": 4, "dt": 0.01}}
ZERO_FAULTS = {"sensor_noise": {"position": 0, "heading": 0, "speed": 0, "yaw_rate": 0,
                                "boids": 0},
               "actuation_delay": 0, "actuation_noise": 0, "mass_error": 0, "inertia_error": 0,
               "boid_speed_factor": 1, "seed": 3}


def _cars(faults: dict | None, backend: str = "ode", **changes) -> np.ndarray:
    physics = {} if faults is None else {"faults": faults}
    scenario = make_scenario(**{**SHORT, **changes}, physics=physics)
    return simulate(scenario, backend, with_reference=False).trajectory.cars


@pytest.mark.parametrize("backend", ["ode", "mujoco"])
def test_zero_faults_are_bit_identical_to_no_faults(backend):
    np.testing.assert_array_equal(_cars(ZERO_FAULTS, backend), _cars(None, backend))


def test_noise_is_seeded_and_changes_the_trajectory_only_when_on():
    clean = _cars(None)
    noisy = _cars({"sensor_noise": {"position": 0.05}, "seed": 1})
    again = _cars({"sensor_noise": {"position": 0.05}, "seed": 1})
    other = _cars({"sensor_noise": {"position": 0.05}, "seed": 2})
    np.testing.assert_array_equal(noisy, again)  # same seed, same draws
    assert not np.array_equal(noisy, other)  # another seed, another trajectory
    assert not np.array_equal(noisy, clean)  # noise of 0.05 on position changes it
    np.testing.assert_array_equal(_cars({"sensor_noise": {"position": 0.0}, "seed": 1}),
                                  clean)  # noise 0 does not


def test_sensor_noise_reaches_the_controller_not_the_truth():
    """The controller sees noisy positions; the recorded state stays the physics' own: a car
    at rest with sigma held at zero does not move however noisy its sensors are."""
    scenario = make_scenario(swarms=[], **SHORT,
                             physics={"faults": {"sensor_noise": {"position": 0.5}}})
    sim = Simulation(scenario, "ode")
    sim.step(n=10)
    assert sim.evaluation.in_domain
    assert not np.array_equal(sim.command, Simulation(make_scenario(swarms=[], **SHORT),
                                                      "ode").command)


def _speed_response(backend: str, delay: float, periods: int = 60, onset: int = 10
                    ) -> np.ndarray:
    """v (per control step) for sigma = 0 until `onset`, then sigma1 = 0.3, from rest."""
    scenario = make_scenario(swarms=[], **SHORT,
                             physics={"faults": {"actuation_delay": delay}})
    sim = Simulation(scenario, backend)
    speeds = [sim.car_state[0, 3]]
    for k in range(periods):
        sim.step(sigma=np.array([[0.3 if k >= onset else 0.0, 0.0]]))
        speeds.append(sim.car_state[0, 3])
    return np.array(speeds)


def test_a_delay_of_one_period_shifts_the_response_by_exactly_one_period():
    on_time, late = _speed_response("ode", 0.0), _speed_response("ode", 0.01)
    np.testing.assert_array_equal(late[1:], on_time[:-1])
    assert late[11] == 0.0 and on_time[11] > 0  # negative control: it is a real shift


def test_a_delay_of_part_of_a_period_on_ode():
    """0.004 s of a 0.01 s period: the first step after the onset gains 0.3 x 0.006."""
    late = _speed_response("ode", 0.004)
    assert late[11] == pytest.approx(0.3 * 0.006, rel=1e-9)
    assert late[12] == pytest.approx(0.3 * 0.016, rel=1e-9)


def test_a_delay_on_mujoco_shifts_the_response_by_the_delay():
    on_time, late = _speed_response("mujoco", 0.0), _speed_response("mujoco", 0.01)
    assert np.abs(late[1:] - on_time[:-1]).max() < 1e-4
    assert np.abs(late - on_time).max() > 1e-3  # the shift is seen


def _mean_acceleration(mass_error: float, sigma1: float = 0.2) -> tuple[float, float]:
    """(the fitted v' under a constant sigma1, the model's effective mass m_eff)."""
    scenario = make_scenario(swarms=[], **SHORT, mapping="inverse-dynamics",
                             physics={"faults": {"mass_error": mass_error}})
    sim = Simulation(scenario, "mujoco")
    times, speeds = [], []
    for _ in range(200):
        sim.step(sigma=np.array([[sigma1, 0.0]]))
        times.append(sim.t)
        speeds.append(sim.car_state[0, 3])
    m_eff = float(mapping_terms(sim._physics.scene).m_eff[0])
    return float(np.polyfit(times[20:], speeds[20:], 1)[0]), m_eff


def test_mass_error_scales_the_achieved_acceleration_by_the_predicted_ratio():
    """The mapping's model is nominal and the car 1.2 times heavier, so under a constant
    sigma1 v' = sigma1 m_eff(nominal) / m_eff(true): the wheels' armature (the motors' own
    rotor inertia) does not scale with the car, so the ratio is a little above 1/1.2."""
    nominal, m_nominal = _mean_acceleration(0.0)
    heavier, m_true = _mean_acceleration(0.2)
    predicted = m_nominal / m_true
    assert nominal == pytest.approx(0.2, rel=5e-3)
    assert heavier / nominal == pytest.approx(predicted, rel=2e-3)
    assert predicted == pytest.approx(1 / 1.2, rel=0.015)


def test_friction_and_model_errors_reach_the_mujoco_model():
    base = make_scenario(swarms=[], **SHORT)
    faulty = make_scenario(swarms=[], **SHORT, physics={
        "faults": {"friction": 0.05, "mass_error": 0.5, "inertia_error": 1.0}})
    a, b = Simulation(base, "mujoco"), Simulation(faulty, "mujoco")
    ground = a._physics.scene.ground_geom
    assert a.model.geom_friction[ground, 0] == 1.0
    assert b.model.geom_friction[ground, 0] == 0.05
    chassis = int(a._physics.scene.chassis_body[0])
    assert b.model.body_subtreemass[chassis] == pytest.approx(
        1.5 * a.model.body_subtreemass[chassis])
    np.testing.assert_allclose(b.model.body_inertia[chassis],
                               3.0 * a.model.body_inertia[chassis])


def test_faster_boids_move_faster():
    """boid_speed_factor 2: the boids' law gives twice the velocity at the same state, and
    the cars' sigma does not change (their laws do not involve alpha)."""
    def start(factor: float) -> Simulation:
        return Simulation(make_scenario(**SHORT, physics={
            "faults": {"boid_speed_factor": factor}}), "ode")

    fast, nominal = start(2.0), start(1.0)
    np.testing.assert_allclose(fast.evaluation.boid_vel, 2.0 * nominal.evaluation.boid_vel,
                               rtol=1e-14)
    np.testing.assert_array_equal(fast.command, nominal.command)
    fast.step()
    nominal.step()
    assert not np.array_equal(fast.boid_pos, nominal.boid_pos)


def test_the_report_states_the_faults_in_force():
    scenario = make_scenario(**SHORT, physics={"faults": {"actuation_noise": 0.1, "seed": 4}})
    report = build_report(simulate(scenario, "ode"))
    assert report["faults"] == {"actuation_noise": 0.1, "seed": 4}
    assert "faults in force: actuation_noise 0.1, seed 4" in format_summary(report)
    assert build_report(simulate(make_scenario(**SHORT), "ode"))["faults"] == {}


@pytest.mark.parametrize("faults, message", [
    ({"sensor_noise": {"position": -0.1}}, "physics.faults.sensor_noise.position: must be >= 0"),
    ({"actuation_delay": 0.003}, "physics.faults.actuation_delay: must be a multiple of "
                                 "physics.timestep"),
    ({"gremlins": 1}, "physics.faults.gremlins: unknown key"),
    ({"sensor_noise": {"lidar": 1}}, "physics.faults.sensor_noise.lidar: unknown key"),
    ({"mass_error": -1.5}, "physics.faults.mass_error: must be > -1"),
    ({"boid_speed_factor": 0}, "physics.faults.boid_speed_factor: must be > 0"),
])
def test_bad_fault_values_exit_2_naming_the_key(tmp_yaml, faults, message):
    path = tmp_yaml(scenario_dict(physics={"faults": faults}))
    proc = run_cli("validate", str(path))
    assert proc.returncode == 2
    assert message in proc.stderr and len(proc.stderr.strip().splitlines()) == 1


def test_a_study_seed_reseeds_the_fault_noise():
    from lbcs_mujoco.scenario.seeding import apply_seed

    raw = scenario_dict(physics={"faults": {"sensor_noise": {"position": 0.05}}})
    seeds = [apply_seed(raw, s)["physics"]["faults"]["seed"] for s in (0, 1, 0)]
    assert seeds[0] == seeds[2] != seeds[1]
    assert "physics" not in apply_seed(scenario_dict(), 3)  # no faults: nothing added


def _run_by_the_rock() -> Simulation:
    """A car driven past a boid that barely moves, seen with position noise 0.5 (seed 1):
    the run, to its stop."""
    scenario = make_scenario(**SHORT, swarms=[{"name": "rock", "radius": 0.3,
                                               "positions": [[10.2, 11.3]],
                                               "gains": {"alpha": 1e-6}}],
                             physics={"faults": {"sensor_noise": {"position": 0.5},
                                                 "seed": 1}})
    sim = Simulation(scenario, "ode")
    while not sim.done:
        sim.step()
    return sim


def test_a_noisy_view_outside_the_domain_stops_the_run_and_says_so():
    """Position noise of 0.5 next to a boid puts the measured car inside the boid's disk:
    the run stops naming the noise, while the true state is still in the domain."""
    sim = _run_by_the_rock()
    assert sim.stop_reason is not None
    assert sim.stop_reason.startswith("sensor noise put the measured state outside"), \
        sim.stop_reason
    assert sim.evaluation.in_domain  # the truth was fine


def test_a_stop_on_the_noisy_views_overlap_is_not_a_collision():
    """The run above stops on the overlap the noisy view saw; the true state never touched,
    so collision_free holds on the truth's clearances and the outcome is not a collision.
    The negative control (a true overlap stop reads collided) is test_dopri5's held sigma
    into a parked boid."""
    from lbcs_mujoco.report.outcomes import run_outcome

    sim = _run_by_the_rock()
    term = sim.stop_reason.rpartition(": ")[2]
    assert term.endswith("overlap"), sim.stop_reason
    report = build_report(sim.result())
    claim = {c["id"]: c for c in report["claims"]}["collision_free"]
    assert min(claim["evidence"]["min_clearance"]) > 0
    assert claim["held"] is True and claim["evidence"]["stopped_on"] is None
    assert "noisy view's " + term in claim["evidence"]["summary"]
    assert run_outcome(report) == "diverged"
