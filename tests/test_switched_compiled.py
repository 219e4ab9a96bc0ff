"""The steering limit's switched integration compiled (kernels/adaptive.py's `ideal_period`
with kernels/steering.py's modes) against the numpy one (integration/switched.py driven by
dopri5.advance), the readable reference.

Along a robust run of challenge/head_on (`preset: robust`, so `steering_limit: clip`), the
compiled engine's run with its compiled steppers and the same run with the numpy switched
steppers around the same compiled evaluations: the states at every period within STATE_BOUND,
the same mode of every car at every period, the same counts (steps, event retries, mode
switches) and the same claims; the law at every stage, or the law held over each period. Both
paths evaluate the same compiled field and sum the stages in the same order, so only the
motion's cos and sin (numba's against numpy's) may differ, by an ulp: STATE_BOUND = 1e-9
relative leaves three orders above what that can accumulate over the run, and lies three
below the error control's own drift (rtol 1e-6), which is what a different decision costs.
Negative controls that must fail: the numpy path with the event rule off (steps run through
the switches) departs by more than the bound and counts differently; the run without the
limit does not keep the same claims; a flipped sign in the modes' field is caught by the
kernels' check against SteeringModes; modes kept over `Simulation.reset` count differently.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import yaml

import lbcs_mujoco.kernels as kernels
from lbcs_mujoco.integration import dopri5_steppers
from lbcs_mujoco.integration.switched import SteeringModes, crossing
from lbcs_mujoco.kernels import adaptive_steppers, steering
from lbcs_mujoco.report.summary import build_report
from lbcs_mujoco.scenario.spec import scenario_from_dict
from lbcs_mujoco.simulation import Simulation, prepare_engine

SCENE = Path(__file__).resolve().parent.parent / "scenarios" / "challenge" / "head_on.yaml"
SECONDS = 18.0  # head_on reaches its limits from 11.2 s under the law, 16.4 s held
STATE_BOUND = 1e-9  # relative, max(1, |x|) (module docstring)


def robust(limit: str = "clip", **params):
    raw = yaml.safe_load(SCENE.read_text())
    raw["controller"] = {**raw.get("controller", {}),
                         "params": {"preset": "robust", **params},
                         "steering_limit": limit, "engine": "compiled"}
    raw["time"] = {**raw["time"], "duration": SECONDS}
    scenario = scenario_from_dict(raw, "head_on")
    prepare_engine(scenario)
    return scenario


def run(scenario, monkeypatch, numpy_stepping: bool, held: bool) -> dict:
    """The run on ode: the states and the cars' modes at every period, the counts, the
    claims. `numpy_stepping`: the numpy dopri5 steppers around the compiled field; `held`:
    the law's sigma held over each period (the held-sigma stepper)."""
    with monkeypatch.context() as patch:
        if numpy_stepping:
            patch.setattr(kernels, "CompiledAdaptiveIdealStepper",
                          dopri5_steppers.AdaptiveIdealStepper)
            patch.setattr(kernels, "CompiledAdaptiveHeldSigmaStepper",
                          dopri5_steppers.AdaptiveHeldSigmaStepper)
        sim = Simulation(scenario, "ode")
        steppers = sim._physics.steppers
        stepper = steppers.held if held else steppers.ideal
        assert isinstance(stepper, dopri5_steppers.ErrorControlled)
        assert (type(stepper).__module__ == dopri5_steppers.__name__) == numpy_stepping
        states, modes = [sim.car_state.copy()], []
        while not sim.done:
            sim.step(sigma=sim.evaluation.sigma if held else None)
            states.append(sim.car_state.copy())
            if scenario.steering_limit == "clip":
                modes.append(stepper.modes.mode.copy() if numpy_stepping
                             else stepper.modes[:, steering.MODE].astype(int))
        result = sim.result()
    return {"states": np.array(states), "modes": np.array(modes),
            "numerics": result.integration,
            "claims": {c["id"]: c["held"] for c in build_report(result)["claims"]}}


def departure(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b) / np.maximum(1.0, np.abs(b))))


@pytest.fixture(scope="module")
def runs():
    """The compiled and the numpy-stepped robust runs, law and held, computed once."""
    patch = pytest.MonkeyPatch()
    scenario = robust()
    out = {(held, numpy_stepping): run(scenario, patch, numpy_stepping, held)
           for held in (False, True) for numpy_stepping in (False, True)}
    patch.undo()
    return out


@pytest.mark.parametrize("held", [False, True], ids=["law", "held_sigma"])
def test_compiled_switched_run_is_the_numpy_one(runs, held: bool) -> None:
    """States within STATE_BOUND at every period, the same modes at every period, the same
    counts and claims; the limit engaged (switches and event retries happen)."""
    compiled, reference = runs[held, False], runs[held, True]
    assert departure(compiled["states"], reference["states"]) <= STATE_BOUND
    np.testing.assert_array_equal(compiled["modes"], reference["modes"])
    assert compiled["numerics"] == reference["numerics"]
    numerics = compiled["numerics"]
    assert numerics["mode_switches"] >= 4 and numerics["rejected_by"]["event"] >= 1, numerics
    assert np.any(compiled["modes"] != 0)
    assert compiled["claims"] == reference["claims"] and compiled["claims"]["bound_ii"]


def test_event_rule_off_departs_beyond_the_bound(runs, monkeypatch) -> None:
    """The negative control of the states, modes and counts: the numpy switched path whose
    steps run through the switches (crossing always 1.0: no event retry) departs from the
    compiled run by more than STATE_BOUND and counts differently."""
    monkeypatch.setattr(dopri5_steppers, "crossing", lambda before, after: 1.0)
    through = run(robust(), monkeypatch, numpy_stepping=True, held=False)
    compiled = runs[False, False]
    assert departure(compiled["states"], through["states"]) > STATE_BOUND
    assert through["numerics"]["rejected_by"]["event"] == 0
    assert through["numerics"] != compiled["numerics"]


def test_claims_move_without_the_limit(runs, monkeypatch) -> None:
    """The negative control of the claims' comparison: the same run without the steering
    limit does not keep bound ii, so equal claims are a finding, not a given."""
    unlimited = run(robust("none"), monkeypatch, numpy_stepping=False, held=False)
    assert unlimited["claims"] != runs[False, False]["claims"]
    assert not unlimited["claims"]["bound_ii"]


def rerun_counts(monkeypatch, numpy_stepping: bool) -> list[dict]:
    """The counts of head_on's first 18 s under the preset with escape's held rule alone
    (it ends with both cars on their limits), run, reset and run again in one Simulation."""
    scenario = robust(escape_around=0.0)
    with monkeypatch.context() as patch:
        if numpy_stepping:
            patch.setattr(kernels, "CompiledAdaptiveIdealStepper",
                          dopri5_steppers.AdaptiveIdealStepper)
        sim = Simulation(replace(scenario, duration=18.0), "ode")
        counts = []
        for _ in range(2):
            while not sim.done:
                sim.step()
            counts.append(sim.result().integration)
            sim.reset()
    return counts


@pytest.mark.parametrize("numpy_stepping", [False, True], ids=["compiled", "numpy"])
def test_a_reset_run_counts_as_a_fresh_one(monkeypatch, numpy_stepping: bool) -> None:
    """`Simulation.reset` resets the cars' modes with the counts: the run again counts the
    same mode switches as the first. The negative control keeps the modes over the reset
    (the step control's reset alone): the first decision of the second run counts a switch
    back from the mode the first run ended in."""
    first, again = rerun_counts(monkeypatch, numpy_stepping)
    assert again == first and first["mode_switches"] >= 1
    stepper = dopri5_steppers._FlatDopri5 if numpy_stepping else \
        adaptive_steppers._CompiledAdaptive
    monkeypatch.setattr(stepper, "reset", dopri5_steppers.ErrorControlled.reset)
    first, again = rerun_counts(monkeypatch, numpy_stepping)
    assert again["mode_switches"] > first["mode_switches"]


def mode_cases(rng: np.random.Generator, count: int) -> tuple:
    """Cars (count, 5) and sigma (count, 2) with kappa 0.5: on the upper and lower limits, at
    rest, within tolerance of a limit, inside, reversing."""
    kappa = np.full(count, 0.5)
    cars = rng.normal(size=(count, 5))
    cars[::7, 3] = 0.0
    cars[1::7, 3] = 3e-9  # within atol of rest
    bound = kappa * np.abs(cars[:, 3])
    cars[2::7, 4] = bound[2::7]
    cars[3::7, 4] = -bound[3::7]
    cars[4::7, 4] = bound[4::7] * (1 - 1e-7)  # within the tolerance of the limit
    cars[5::7, 4] = 0.3 * bound[5::7]
    sigma = rng.normal(size=(count, 2))
    return kappa, cars, sigma


def test_mode_kernels_are_steering_modes_decision_for_decision() -> None:
    """decide_modes, mode_motion, mode_margins and crossing give SteeringModes' and
    switched.crossing's results bit for bit, from a state where every car was free and again
    from the decided modes (changes counted alike); a flipped sign in the compiled field (the
    negative control) is told apart."""
    rng = np.random.default_rng(7)
    kappa, cars, sigma = mode_cases(rng, 700)
    half_length = np.full(len(kappa), 0.6)
    atol, rtol = 1e-8, 1e-6
    reference = SteeringModes(kappa)
    modes = np.zeros((len(kappa), 2))
    modes[:, steering.SIGN] = 1.0
    for state in (cars, cars + 1e-3 * rng.normal(size=cars.shape)):
        changed = steering.decide_modes(kappa, state, sigma, atol, rtol, modes)
        assert changed == reference.decide(state, sigma, atol, rtol)
        np.testing.assert_array_equal(modes[:, steering.MODE], reference.mode)
        np.testing.assert_array_equal(modes[:, steering.SIGN], reference.sign)
    assert set(reference.mode) == {-1, 0, 1}
    motion = np.empty_like(cars)
    steering.mode_motion(kappa, half_length, modes, cars, sigma, motion)
    expected = reference.motion(cars, sigma, half_length)
    np.testing.assert_allclose(motion, expected, rtol=1e-15, atol=0)
    np.testing.assert_array_equal(motion[:, 2:], expected[:, 2:])
    values, tols = np.empty((len(kappa), 2)), np.empty((len(kappa), 2))
    steering.mode_margins(kappa, modes, cars, sigma, atol, rtol, values, tols)
    ref_values, ref_tols = reference.margins(cars, sigma, atol, rtol)
    np.testing.assert_array_equal(values, ref_values)
    np.testing.assert_array_equal(tols, ref_tols)
    later = cars + 0.05 * rng.normal(size=cars.shape)
    end, end_tols = reference.margins(later, sigma, atol, rtol)
    for rows in (slice(None), slice(0, 40), slice(5, 6)):
        reach = steering.crossing(values[rows], tols[rows], end[rows], end_tols[rows])
        assert reach == crossing((values[rows], tols[rows]), (end[rows], end_tols[rows]))
    assert steering.crossing(values, tols, np.abs(values), tols) == 1.0  # nothing crossed

    flipped = modes.copy()
    flipped[:, steering.SIGN] *= -1.0
    steering.mode_motion(kappa, half_length, flipped, cars, sigma, motion)
    on_limit = reference.mode != 0
    assert np.all(motion[on_limit, 4] == -expected[on_limit, 4])
    assert np.any(motion[on_limit, 4] != expected[on_limit, 4])
