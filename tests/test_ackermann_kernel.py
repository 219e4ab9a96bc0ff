"""The ackermann mapping compiled (issue 22, kernels/ackermann.py) against the numpy
reference (actuation.AckermannMapping): per call on random states of two cars, including a
held angle (|v_ahead| below the hold speed), a clipped angle and clipped traction, the
actuator commands, the held angle, the counters and the maxima agree to round-off; a whole
run on the compiled engine follows the numpy one."""

from __future__ import annotations

import mujoco
import numpy as np
from conftest import CAR, make_scenario
from test_ackermann import TURN

from lbcs_mujoco.physics.actuation import HOLD_SPEED, AckermannMapping
from lbcs_mujoco.physics.scene import build_scene
from lbcs_mujoco.pipeline import simulate

TOLERANCE = 1e-12
TWO = dict(TURN, cars=[TURN["cars"][0], {**CAR, "name": "B", "start": [20, 8, 1.0],
                                          "target": [24, 24, 1.0]}])


def mappings() -> tuple:
    """(scene, numpy mapping, compiled mapping, data for each)."""
    scene = build_scene(make_scenario(**TWO))
    wheelbase = scene.scenario.cars.wheelbase
    reference = AckermannMapping(scene, wheelbase, "numpy")
    compiled = AckermannMapping(scene, wheelbase, "compiled")
    return scene, reference, compiled, mujoco.MjData(scene.model), mujoco.MjData(scene.model)


def test_one_period_matches_numpy_on_random_states():
    scene, reference, compiled, data_ref, data = mappings()
    rng = np.random.default_rng(22)
    held = 0
    for step in range(300):
        cars = np.zeros((2, 5))
        cars[:, :3] = rng.uniform(-5, 5, (2, 3))
        cars[:, 3] = rng.uniform(-1, 1, 2) * (1e-3 if step % 5 == 0 else 1.0)
        cars[:, 4] = rng.normal(0, 1.5, 2)
        sigma = rng.normal(0, 1.0, (2, 2)) * (20.0 if step % 7 == 0 else 1.0)
        if step % 5 == 0:
            sigma[:, 0] = 0.0  # v_ahead within the hold speed: the angle is held
        qpos = rng.normal(0, 0.4, scene.model.nq)
        qvel = rng.normal(0, 2.0, scene.model.nv)
        for d in (data_ref, data):
            d.time = 0.01 * (step + 1)
            d.qpos[:], d.qvel[:] = qpos, qvel
        reference.apply(data_ref, cars, sigma)
        compiled.apply(data, cars, sigma)
        scale = max(1.0, float(np.max(np.abs(data_ref.ctrl))))
        assert np.max(np.abs(data.ctrl - data_ref.ctrl)) <= TOLERANCE * scale, step
        np.testing.assert_allclose(compiled.angle, reference.angle, rtol=TOLERANCE, atol=0)
        np.testing.assert_array_equal(compiled._counts, reference._counts)
        for name in ("max_steer_demand_ratio", "max_wheel_spin"):
            np.testing.assert_allclose(getattr(compiled, name), getattr(reference, name),
                                       rtol=TOLERANCE, atol=0)
        v_ahead = cars[:, 3] + sigma[:, 0] * reference.lookahead
        held += int(np.sum(np.abs(v_ahead) < HOLD_SPEED))
    counts = reference._counts.sum(axis=0)
    clipped, traction = int(counts[0]), int(counts[2])
    assert held > 50 and clipped > 50 and traction > 10  # every branch was taken
    assert compiled.describe() == reference.describe()


def test_negative_control_a_different_wheelbase_fails_the_comparison():
    _, reference, compiled, data_ref, data = mappings()
    compiled._params[:, 0] *= 1 + 1e-9
    cars = np.array([[0.0, 0.0, 0.3, 0.5, 0.2], [1.0, 1.0, 0.0, 0.4, -0.1]])
    sigma = np.array([[0.2, 0.1], [0.1, -0.3]])
    reference.apply(data_ref, cars, sigma)
    compiled.apply(data, cars, sigma)
    assert np.max(np.abs(data.ctrl - data_ref.ctrl)) > TOLERANCE


def test_a_run_on_the_compiled_engine_follows_the_numpy_one():
    runs = {}
    for engine in ("compiled", "numpy"):
        scenario = make_scenario(**{**TURN, "time": {"duration": 4, "dt": 0.01},
                                    "controller": {"engine": engine}})
        result = simulate(scenario, "mujoco", with_reference=False)
        runs[engine] = (result.trajectory.cars, result.physics["details"])
    np.testing.assert_allclose(runs["compiled"][0], runs["numpy"][0], rtol=0, atol=1e-6)
    for name in ("steer_clipped_fraction", "steer_held_fraction", "traction_clipped_fraction"):
        assert runs["compiled"][1][name] == runs["numpy"][1][name]
