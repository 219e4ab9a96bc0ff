"""The error-controlled integrator: integration/dopri5.py, integration/dopri5_steppers.py and
their compiled twins.

- the tableau is scipy's RK45 (Dormand-Prince 5(4)), in both implementations;
- on a smooth scenario it agrees with scipy's solve_ivp(RK45) at the same tolerances, and with
  its step control off its global error falls like h^5;
- a boid beside a car with stiff gains: one RK4 period throws it more than a unit (the
  negative control), dopri5 moves it as a finely integrated run does;
- the compiled steppers equal the numpy ones per period (random states, both modes, held
  sigma, the boids alone) and over whole runs;
- an error that will not shrink ends the run as an integrator failure, a real overlap as a
  stop on that overlap (collision_free false).
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import make_scenario
from scipy.integrate import solve_ivp
from scipy.integrate._ivp.rk import RK45
from test_kernels import evaluation_mismatch, random_state, relative, scenario_for

from lbcs_mujoco.errors import DivergenceError
from lbcs_mujoco.integration import dopri5
from lbcs_mujoco.integration.dopri5_steppers import (
    AdaptiveBoidStepper,
    AdaptiveHeldSigmaStepper,
    AdaptiveIdealStepper,
    _Flat,
)
from lbcs_mujoco.integration.rk4 import BoidStepper
from lbcs_mujoco.integration.runge_kutta import Dopri5
from lbcs_mujoco.kernels import (
    CompiledAdaptiveBoidStepper,
    CompiledAdaptiveHeldSigmaStepper,
    CompiledAdaptiveIdealStepper,
    CompiledController,
)
from lbcs_mujoco.kernels import adaptive as adaptive_kernels
from lbcs_mujoco.kernels.adaptive import FLOOR
from lbcs_mujoco.lbcs.field import Controller
from lbcs_mujoco.physics.ode import initial_state
from lbcs_mujoco.pipeline import simulate
from lbcs_mujoco.report.outcomes import run_outcome
from lbcs_mujoco.report.summary import build_report
from lbcs_mujoco.scenario.spec import Integration
from lbcs_mujoco.simulation import Simulation

TOLERANCE = 1e-12
# One car far from every boid and wall, boids far from each other: a smooth closed loop.
SMOOTH = dict(time={"duration": 3, "dt": 0.5}, controller={"engine": "numpy"},
              swarms=[{"name": "far", "radius": 0.3, "positions": [[30, 4], [34, 16]]}])


def test_tableau_is_scipy_rk45():
    np.testing.assert_array_equal(Dopri5.C, RK45.C)
    for stage, row in enumerate(Dopri5.A):
        np.testing.assert_array_equal(row, RK45.A[stage, :stage])
    np.testing.assert_array_equal(Dopri5.B, RK45.B)
    np.testing.assert_array_equal(Dopri5.E, RK45.E)
    assert (Dopri5.order, Dopri5.error_estimator_order, Dopri5.n_stages) == \
        (RK45.order, RK45.error_estimator_order, RK45.n_stages)
    for stage, row in enumerate(Dopri5.A):  # the compiled steppers' form of the same tableau
        np.testing.assert_array_equal(dopri5.A_MATRIX[stage, :stage], row)
        assert not dopri5.A_MATRIX[stage, stage:].any()
    np.testing.assert_array_equal(dopri5.B_ARRAY, Dopri5.B)
    np.testing.assert_array_equal(dopri5.E_ARRAY, Dopri5.E)
    assert adaptive_kernels.A_MATRIX is dopri5.A_MATRIX  # imported, not copied


def _closed_loop(controller: Controller, flat: _Flat):
    """y' of the ideal closed loop (eq. (1)+(3) under the LbCS law), for scipy."""
    def rate(_t: float, y: np.ndarray) -> np.ndarray:
        cars, boids = flat.split(y)
        ev = controller.evaluate(cars, boids)
        return flat.pack(controller.car_motion(cars, ev.sigma), ev.boid_vel)
    return rate


def _integrate(scenario, control: dopri5.StepControl | None = None):
    """The smooth scenario's end state by AdaptiveIdealStepper, period by period."""
    controller = Controller(scenario)
    stepper = AdaptiveIdealStepper(controller, scenario.integration, scenario.dt)
    if control is not None:
        stepper.control = control
    cars, boids = initial_state(scenario)
    ev = controller.evaluate(cars, boids)
    for step in range(scenario.steps):
        cars, boids, ev = stepper.step(step * scenario.dt, cars, boids, ev, scenario.dt)
    return stepper.flat.pack(cars, boids), stepper


def _reference(scenario, method="DOP853", rtol=1e-12, atol=1e-12) -> np.ndarray:
    controller = Controller(scenario)
    flat = _Flat(controller.m, controller.n)
    y0 = flat.pack(*initial_state(scenario))
    solution = solve_ivp(_closed_loop(controller, flat), (0.0, scenario.duration), y0,
                         method=method, rtol=rtol, atol=atol)
    assert solution.success
    return solution.y[:, -1]


def test_agrees_with_scipy_rk45_at_the_same_tolerances():
    rtol, atol = 1e-6, 1e-8
    scenario = make_scenario(**SMOOTH, integration={"rtol": rtol, "atol": atol})
    ours, stepper = _integrate(scenario)
    exact = _reference(scenario)
    scipy_rk45 = _reference(scenario, "RK45", rtol, atol)
    scale = atol + rtol * np.abs(exact)
    ours_error = np.max(np.abs(ours - exact) / scale)
    scipy_error = np.max(np.abs(scipy_rk45 - exact) / scale)
    assert ours_error < 10 and scipy_error < 10  # both within a few tolerances of the truth
    assert np.max(np.abs(ours - scipy_rk45) / scale) < 20
    assert stepper.control.accepted >= scenario.steps  # at least one step per period
    # negative control: a tolerance 1e4 times looser is visibly further from the truth
    loose = make_scenario(**SMOOTH, integration={"rtol": 1e-2, "atol": 1e-4})
    assert np.max(np.abs(_integrate(loose)[0] - exact) / scale) > 10 * ours_error


def test_fifth_order_with_step_control_off():
    """Fixed steps h = dt / N: the global error falls like h^5 (measured slopes 5.8 and 5.1
    between h = 1/16, 1/32 and 1/64; larger steps are not yet asymptotic)."""
    scenario = make_scenario(**{**SMOOTH, "time": {"duration": 2, "dt": 0.5}})
    exact = _reference(scenario, rtol=1e-13, atol=1e-15)
    errors = []
    steps_per_period = (8, 16, 32)
    for count in steps_per_period:
        control = dopri5.StepControl(rtol=1e-6, atol=1e-8, floor=1e-12, fixed=count)
        end, _ = _integrate(scenario, control)
        errors.append(np.max(np.abs(end - exact)))
    slopes = np.diff(np.log(errors)) / np.diff(np.log(1.0 / np.array(steps_per_period)))
    assert np.all((slopes > 4.5) & (slopes < 6.3)) and 4.5 < slopes[-1] < 5.6, (errors, slopes)


# A boid 0.05 from a car's protective disk, its swarm mate far away: stiff repulsion.
STIFF = dict(controller={"engine": "numpy"}, swarms=[{
    "name": "s", "radius": 0.3, "positions": [[10 + 1.11018 + 0.3 + 0.05, 10.0], [14, 12]],
    "gains": {"sigma": 1.0, "alpha": 1.0}}], cars=[{"name": "A", "start": [10, 10, 0.0],
                                                    "target": [32, 10, 0.0]}])


def test_stiff_boid_rk4_jumps_dopri5_does_not():
    scenario = make_scenario(**STIFF)
    controller = Controller(scenario)
    cars, boids = initial_state(scenario)
    rk4 = BoidStepper(controller).step(0.0, cars, boids, 0.01)
    assert np.linalg.norm(rk4[0] - boids[0]) > 1.0  # the negative control: RK4 throws it
    adaptive = AdaptiveBoidStepper(controller, scenario.integration, 0.01)
    moved = adaptive.step(0.0, cars, boids, 0.01)
    assert np.linalg.norm(moved[0] - boids[0]) < 0.5
    assert adaptive.control.rejected[dopri5.ERROR] > 0  # the error estimate caught it
    fine = AdaptiveBoidStepper(controller, Integration(rtol=1e-11, atol=1e-13), 0.01)
    assert np.max(np.abs(fine.step(0.0, cars, boids, 0.01) - moved)) < 1e-4


# -- compiled against numpy -------------------------------------------------------------------


@pytest.mark.parametrize("name", ["multi", "zero_gains", "one_boid", "no_boids"])
@pytest.mark.parametrize("mode", ["exact", "paper"])
def test_compiled_periods_match_numpy(name, mode):
    scenario = scenario_for(name, None)
    reference, compiled = Controller(scenario, mode), CompiledController(scenario, mode)
    cars, boids = random_state(reference, scenario, np.random.default_rng(11))
    integration = Integration(rtol=1e-7, atol=1e-9)
    pairs = ((AdaptiveIdealStepper(reference, integration, 0.01),
              CompiledAdaptiveIdealStepper(compiled, integration, 0.01)),
             (AdaptiveHeldSigmaStepper(reference, integration, 0.01),
              CompiledAdaptiveHeldSigmaStepper(compiled, integration, 0.01)))
    sigma = np.tile([0.2, -0.05], (scenario.cars.count, 1))
    for h in (0.01, 0.3):  # the long interval takes many internal steps
        for kind, (ref_stepper, stepper) in zip(("ideal", "held"), pairs, strict=True):
            first = reference.evaluate(cars, boids) if kind == "ideal" else sigma
            again = compiled.evaluate(cars, boids) if kind == "ideal" else sigma
            x_ref, b_ref, ev_ref = ref_stepper.step(0.0, cars, boids, first, h)
            x, b, ev = stepper.step(0.0, cars, boids, again, h)
            assert relative(x, x_ref) <= TOLERANCE and relative(b, b_ref) <= TOLERANCE, kind
            assert evaluation_mismatch(ev, ev_ref) == {}, kind
            assert same_counts(stepper.control.summary(), ref_stepper.control.summary()), kind
    boid_ref = AdaptiveBoidStepper(reference, integration, 0.01)
    boid_stepper = CompiledAdaptiveBoidStepper(compiled, integration, 0.01)
    for velocity in (None, compiled.boid_velocity(cars, boids)[0]):
        for h in (0.01, 0.3):
            expected = boid_ref.step(0.0, cars, boids, h, velocity)
            assert relative(boid_stepper.step(0.0, cars, boids, h, velocity), expected) \
                <= TOLERANCE
            assert same_counts(boid_stepper.control.summary(), boid_ref.control.summary())


def same_counts(got: dict, expected: dict) -> bool:
    """The same accepted and rejected steps, the smallest step to 1e-6 relative (the error
    norm is a difference of nearly equal sums: its round-off reaches the step sizes ~1e-8)."""
    smallest = got.pop("min_step"), expected.pop("min_step")
    if None in smallest:
        return got == expected and smallest[0] == smallest[1]
    return got == expected and abs(smallest[0] - smallest[1]) <= 1e-6 * smallest[1]


@pytest.mark.parametrize("backend", ["ode", "mujoco"])
def test_compiled_run_matches_numpy(backend):
    """Whole runs of the stiff scene (many rejections) on both engines."""
    runs = {}
    for engine in ("numpy", "compiled"):
        scenario = make_scenario(**{**STIFF, "controller": {"engine": engine}},
                                 time={"duration": 2, "dt": 0.01})
        runs[engine] = simulate(scenario, backend, with_reference=False)
    a, b = runs["numpy"].trajectory, runs["compiled"].trajectory
    assert relative(b.cars, a.cars) <= 1e-9 and relative(b.boids, a.boids) <= 1e-9
    assert runs["numpy"].integration["rejected_steps"] > 0
    assert runs["numpy"].integration["rejected_steps"] == \
        runs["compiled"].integration["rejected_steps"]


# -- failures ---------------------------------------------------------------------------------


@pytest.mark.parametrize("engine", ["numpy", "compiled"])
def test_step_size_underflow_is_an_integrator_failure(engine):
    """The stiff boid on MuJoCo with the floor raised to half the period: the error-rejected
    step is below it, so the run stops with the integrator's own reason, and studies count
    it as integrator_failure, not as the controller's failure."""
    scenario = make_scenario(**{**STIFF, "controller": {"engine": engine}},
                             time={"duration": 1, "dt": 0.01})
    sim = Simulation(scenario, "mujoco")
    stepper = sim._physics.boid_stepper
    if engine == "numpy":
        stepper.control.floor = scenario.dt / 2
    else:
        stepper.control.tol[FLOOR] = scenario.dt / 2
    sim.step(n=100)
    assert sim.done and sim.stop_reason.startswith("integrator: step size underflow at t = 0 ")
    report = build_report(sim.result(compute_reference=False))
    assert run_outcome(report) == "integrator_failure"
    assert report["claims"][0]["id"] == "theorem2"
    # negative control: the same run with the normal floor ends without a failure
    normal = Simulation(scenario, "mujoco")
    normal.step(n=100)
    assert normal.stop_reason is None and normal._physics.boid_stepper.splits > 0


# A lone boid: its own swarm's centroid, so R_i = 0 and nothing moves it out of the way.
PARKED = {"name": "parked", "radius": 0.3, "positions": [[14, 10]]}


@pytest.mark.parametrize("engine", ["numpy", "compiled"])
def test_a_held_sigma_into_a_parked_boid_stops_on_the_overlap(engine):
    """The car is driven straight at a lone boid (nothing moves it): the step that would
    overlap is shrunk to the floor and the run stops on that term; collision_free is false
    though every recorded clearance is positive."""
    scenario = make_scenario(swarms=[PARKED], controller={"engine": engine},
                             time={"duration": 10, "dt": 0.01})
    sim = Simulation(scenario, "ode")
    while not sim.done:
        sim.step(sigma=np.array([[0.5 if sim.car_state[0, 3] < 0.9 else 0.0, 0.0]]))
    assert sim.stop_reason == "boid 0 - car A overlap"
    report = build_report(sim.result())
    claim = {c["id"]: c for c in report["claims"]}["collision_free"]
    assert claim["held"] is False and claim["evidence"]["stopped_on"] == "boid 0 - car A overlap"
    assert min(claim["evidence"]["min_clearance"]) > 0
    assert run_outcome(report) == "collision"


def test_a_run_that_misses_the_parked_boid_is_collision_free():
    """Negative control: the same car driven beside the boid line stays collision-free."""
    scenario = make_scenario(swarms=[{**PARKED, "positions": [[14, 14]]}],
                             time={"duration": 6, "dt": 0.01})
    sim = Simulation(scenario, "ode")
    while not sim.done:
        sim.step(sigma=np.array([[0.5 if sim.car_state[0, 3] < 0.9 else 0.0, 0.0]]))
    claim = {c["id"]: c for c in build_report(sim.result())["claims"]}["collision_free"]
    assert sim.stop_reason is None and claim["held"] is True


def test_period_divergence_names_the_term_in_both_engines():
    """A held sigma that drives a car through its speed bound: both engines stop at the same
    time naming the same term."""
    found = []
    for engine in ("numpy", "compiled"):
        scenario = make_scenario(controller={"engine": engine}, time={"duration": 5,
                                                                      "dt": 0.01})
        sim = Simulation(scenario, "ode")
        while not sim.done:
            sim.step(sigma=np.array([[2.0, 0.0]]))
        found.append((sim.stop_reason, round(sim.t, 6)))
    assert found[0] == found[1] and found[0][0] == "car A speed bound"


def test_the_flat_state_round_trips():
    flat = _Flat(2, 3)
    cars, boids = np.arange(10.0).reshape(2, 5), np.arange(6.0).reshape(3, 2)
    back = flat.split(flat.pack(cars, boids))
    assert np.array_equal(back[0], cars) and np.array_equal(back[1], boids)
    with pytest.raises(DivergenceError):
        AdaptiveHeldSigmaStepper(Controller(make_scenario(swarms=[PARKED])), Integration(),
                                 0.01).step(0.0, np.array([[14.0, 10.0, 0, 0, 0]]),
                                            make_scenario(swarms=[PARKED]).boids.start,
                                            np.zeros((1, 2)), 0.01)
