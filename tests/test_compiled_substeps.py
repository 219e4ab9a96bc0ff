"""The MuJoCo period's physics steps in one compiled call (kernels/substeps.py,
physics/mujoco_memory.py), with the readout after them (readout.CompiledPeriod), and the chassis
mapping's compiled twin (kernels/chassis.py): the same ctrl, mocap writes, `mj_step` sequence,
contact log, readout and readout checks (slip, position-law residual, acceleration tracking) as
the Python loop with the numpy mapping, bit for bit, on a run without contacts and on one that
crashes into a wall; the memory layout is checked against the bindings. Negative controls: a
contact scan that sees no colliding geom loses the crash, a fused readout that sees the
previous state one ulp off changes the acceleration tracking, a layout with a wrong offset is
refused, and the mapping check sees a one-ulp change of sigma."""

from __future__ import annotations

import ctypes
from dataclasses import replace

import numpy as np
import pytest
from conftest import REPO, make_scenario

from lbcs_mujoco.kernels import readout
from lbcs_mujoco.kernels.substeps import DATA, NCON_AT
from lbcs_mujoco.physics import mujoco_memory, mujoco_physics
from lbcs_mujoco.scenario import load_scenario
from lbcs_mujoco.simulation import Simulation

# A car driven into the right wall (tau = 0, xi = 0, weak damping; as in test_mujoco).
WALL_CRASH = make_scenario(swarms=[], time={"duration": 12, "dt": 0.01},
                           cars=[{"name": "A", "start": [24, 10, 0.0],
                                  "target": [38.8, 10, 0.0],
                                  "gains": {"tau": 0, "xi": 0, "delta": [0.5, 2]}}])


def run(scenario, steps: int, numpy_mapping: bool = False) -> tuple[Simulation, dict]:
    """`steps` periods one at a time (each period's compiled calls; the batched periods of
    kernels/periods.py are test_periods.py's)."""
    sim = Simulation(scenario, "mujoco")
    sim._batch, sim._batch_possible = None, False
    if numpy_mapping:
        sim._physics.actuation._kernel = None
    sim.step(n=steps)
    assert sim._batch is None
    trajectory = sim.recorder.finish()
    physics = sim._physics
    return sim, {"t": trajectory.t, "cars": trajectory.cars, "boids": trajectory.boids,
                 "L": trajectory.L, "sigma": trajectory.sigma, "qpos": sim.data.qpos.copy(),
                 "slip": physics.slip_series[:len(trajectory.t)],
                 "max_slip": physics.max_slip.copy(), "max_residual": physics.max_residual.copy(),
                 "error_sq": physics.accel.error_sq.copy(),
                 "command_sq": physics.accel.command_sq.copy(),
                 "collisions": [(c["time"], c["body1"], c["body2"], c["depth"])
                                for c in sim.collisions]}


def python_loop(monkeypatch: pytest.MonkeyPatch) -> None:
    """Step every period from Python, as the numpy engine does."""
    monkeypatch.setattr(mujoco_memory, "step_layout", lambda model, data: None)


def assert_same(got: dict, expected: dict) -> None:
    assert got["collisions"] == expected["collisions"]
    for key in ("t", "cars", "boids", "L", "sigma", "qpos", "slip", "max_slip", "max_residual",
                "error_sq", "command_sq"):
        np.testing.assert_array_equal(got[key], expected[key], err_msg=key)


def crossing():
    scenario = load_scenario(REPO / "scenarios" / "crossing.yaml")
    return replace(scenario, record_period=scenario.dt)


@pytest.mark.parametrize(("scenario", "steps"), [(crossing(), 300), (WALL_CRASH, 1200)],
                         ids=["crossing", "wall_crash"])
def test_compiled_steps_are_the_python_loop_bit_for_bit(scenario, steps, monkeypatch):
    periods = []
    real_run = readout.CompiledPeriod.run
    monkeypatch.setattr(readout.CompiledPeriod, "run",
                        lambda self, *args: periods.append(real_run(self, *args)) or periods[-1])
    sim, compiled = run(scenario, steps)
    assert sim._physics._step_layout is not None  # the compiled steps were taken
    read = sum(not collided for _, collided, _ in periods)
    assert read > steps // 2  # most periods were one call, the readout in it
    with monkeypatch.context() as patch:
        python_loop(patch)
        reference_sim, reference = run(scenario, steps, numpy_mapping=True)
        assert reference_sim._physics._step_layout is None
    assert_same(compiled, reference)
    if scenario is WALL_CRASH:  # the crash is in both, found at the same substep
        assert any("wall_right" in c[1:3] for c in compiled["collisions"])
        assert read < len(periods)  # and the crash's period went on from Python


def test_negative_control_a_fused_readout_off_by_one_ulp_is_seen(monkeypatch):
    _, expected = run(crossing(), 100)
    real = readout.steps_then_read

    def previous_off(*args):
        args = list(args)
        args[16] = np.nextafter(args[16], np.inf)  # the state a period ago, one ulp up
        return real(*args)

    monkeypatch.setattr(readout, "steps_then_read", previous_off)
    _, got = run(crossing(), 100)
    np.testing.assert_array_equal(got["cars"], expected["cars"])  # the physics is the same
    with pytest.raises(AssertionError, match="error_sq"):
        assert_same(got, expected)


def test_negative_control_a_scan_blind_to_colliding_geoms_loses_the_crash(monkeypatch):
    with monkeypatch.context() as patch:
        python_loop(patch)
        _, reference = run(WALL_CRASH, 1200)
    monkeypatch.setattr(mujoco_physics.ContactLog, "collides",
                        property(lambda log: np.zeros_like(log._collides)))
    _, compiled = run(WALL_CRASH, 1200)
    assert reference["collisions"] and not compiled["collisions"]
    with pytest.raises(AssertionError):
        assert_same(compiled, reference)


def test_the_layout_reads_ncon_as_the_bindings_do():
    sim = Simulation(crossing(), "mujoco")
    physics = sim._physics
    layout = physics._step_layout
    counts = set()
    for _ in range(50):
        sim.step()
        read = ctypes.c_int.from_address(int(layout[DATA] + layout[NCON_AT])).value
        assert read == physics.data.ncon
        counts.add(int(read))
    assert counts and min(counts) > 0


def test_negative_control_a_wrong_offset_is_refused(monkeypatch):
    sim = Simulation(crossing(), "mujoco")
    physics = sim._physics
    assert mujoco_memory.step_layout(physics.model, physics.data) is not None
    real = mujoco_memory._struct

    def shifted(name, structs, last):
        layout = real(name, structs, last)
        if name != "mjData":
            return layout
        # one int more before ncon: every offset the check reads moves by 4 bytes
        return type("mjDataShifted", (ctypes.Structure,),
                    {"_fields_": [("pad", ctypes.c_int), *layout._fields_]})

    monkeypatch.setattr(mujoco_memory, "_struct", shifted)
    assert mujoco_memory.step_layout(physics.model, physics.data) is None


def test_the_compiled_chassis_mapping_is_the_numpy_one_bit_for_bit():
    sim = Simulation(crossing(), "mujoco")
    actuation, data = sim._physics.actuation, sim._physics.data
    assert actuation._kernel is not None
    rng = np.random.default_rng(3)
    for _ in range(20):
        cars = rng.normal(size=(2, 5))
        sigma = rng.normal(size=(2, 2))
        actuation.apply(data, cars, sigma)
        force, torque = actuation.forces(cars, sigma)
        np.testing.assert_array_equal(data.ctrl[actuation.drive_actuator], force)
        np.testing.assert_array_equal(data.ctrl[actuation.steer_actuator], torque)
    sigma[0, 0] = np.nextafter(sigma[0, 0], np.inf)  # negative control: one ulp is seen
    actuation.apply(data, cars, sigma)
    assert not np.array_equal(data.ctrl[actuation.drive_actuator], force)
