"""The steering limit integrated as a switched system (integration/switched.py, docs/math.md
"The steering limit as a switched system"): the bound at every sample, L non-increasing along
every mode where the limit is engaged, the step count bounded by the periods, the same
solution as the kinked motion, and the compiled engine's run the numpy one's. Every check has
beside it a case that must fail: the modes decided with the wrong sign, the kinked path."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from conftest import make_scenario

from lbcs_mujoco.integration import dopri5_steppers
from lbcs_mujoco.integration.switched import FREE, LOWER, UPPER, SteeringModes, crossing
from lbcs_mujoco.simulation import Simulation

# One car turning a quarter circle to a target beside it from rest: the law asks for more yaw
# rate than the steering gives at low speed, so the car slides along its limit (bound ii at
# 1.2 phi_max without the limit, tests/test_claims.py).
SHARP = dict(swarms=[], workspace={"width": 40, "height": 30}, time={"duration": 8, "dt": 0.01},
             cars=[{"name": "A", "start": [8, 8, 0.0], "target": [16, 18, 1.5708],
                    "heading_tolerance": 3.2, "gains": {"delta": [14, 2]}}])
ON_LIMIT = 1e-9  # relative: a sample this close to |w| = kappa |v| is on the limit
L_ROUNDOFF = 1e-12  # relative rise of L between two samples that round-off explains


class WrongSide(SteeringModes):
    """The negative control: a car on a limit slides when the demand points back inside
    (sigma2 < kappa s sigma1 on the upper limit), and is free when it points out."""

    def decide(self, cars, sigma, atol, rtol):
        before = self.mode
        super().decide(cars, sigma, atol, rtol)
        v, w = cars[:, 3], cars[:, 4]
        bound = self.kappa * np.abs(v)
        near = atol + rtol * (bound + np.abs(w))
        on_upper, on_lower = w >= bound - near, w <= -bound + near
        self.mode = np.where(on_upper & (self.mode == FREE), UPPER,
                             np.where(on_lower & (self.mode == FREE), LOWER,
                                      np.where(self.mode != FREE, FREE, self.mode)))
        return int(np.count_nonzero(self.mode != before))


def sharp(engine: str = "numpy", seconds: float = 8.0):
    return replace(make_scenario(**SHARP, controller={"steering_limit": "clip",
                                                      "engine": engine}), duration=seconds)


def samples(scenario, monkeypatch=None, switched: bool = True, held: bool = False) -> dict:
    """Run `scenario` on ode; the states, L at every control period and the counts. `held`:
    the law's sigma held over each period (the held-sigma stepper)."""
    if not switched:
        init = dopri5_steppers._FlatDopri5.__init__
        monkeypatch.setattr(dopri5_steppers._FlatDopri5, "__init__",
                            lambda self, c, i, dt, switched=True: init(self, c, i, dt, False))
    sim = Simulation(scenario, "ode")
    cars, L = [sim.car_state.copy()], [sim.evaluation.L]
    while not sim.done:
        sim.step(sigma=sim.evaluation.sigma if held else None)
        cars.append(sim.car_state.copy())
        L.append(sim.evaluation.L)
    return {"cars": np.array(cars), "L": np.array(L), "kappa": sim.field.max_curvature,
            "numerics": sim.result().integration, "stop": sim.stop_reason}


def rises(L: np.ndarray) -> int:
    return int(np.sum(np.diff(L) > L_ROUNDOFF * np.maximum(1.0, np.abs(L[:-1]))))


def test_switched_run_keeps_the_bound_and_L_where_the_limit_engages(monkeypatch) -> None:
    """exact mode: along every mode dL/dt is the closed form plus w g2 (w' - sigma2) <= 0, so
    L never rises between samples; |w| <= kappa |v| at every sample; and the limit is engaged
    (samples on it while the car moves). The negative control decides the modes on the wrong
    side: L rises."""
    run = samples(sharp())
    v, w = run["cars"][:, 0, 3], run["cars"][:, 0, 4]
    bound = run["kappa"][0] * np.abs(v)
    assert run["stop"] is None and np.all(np.abs(w) <= bound)
    on_limit = (np.abs(w) >= bound * (1 - ON_LIMIT)) & (np.abs(v) > 0.05)
    assert on_limit.sum() > 10, "the limit never engaged"
    assert run["numerics"]["mode_switches"] >= 2
    assert rises(run["L"]) == 0

    monkeypatch.setattr(dopri5_steppers, "SteeringModes", WrongSide)
    wrong = samples(sharp())
    assert rises(wrong["L"]) > 0


@pytest.mark.parametrize("held", [False, True], ids=["law", "held_sigma"])
def test_switched_steps_are_bounded_by_the_periods_the_kinked_are_not(monkeypatch,
                                                                      held: bool) -> None:
    """No step straddles a kink: accepted + rejected steps stay within the control periods
    plus a few retries per mode switch (each located switch costs at most EVENT retries that
    converge from the linear estimate), and the smallest step within two orders of the
    period; the law at every stage, or held over each period. The kinked motion (the negative
    control) finds its kinks by rejecting steps."""
    periods = round(8.0 / 0.01)
    run = samples(sharp(), held=held)
    numerics = run["numerics"]
    bound = periods + 4 * (numerics["mode_switches"] + 1)
    assert numerics["accepted_steps"] + numerics["rejected_steps"] <= bound, numerics
    assert numerics["min_step"] >= 0.01 / 100 and numerics["mode_switches"] >= 2
    v, w = run["cars"][:, 0, 3], run["cars"][:, 0, 4]
    assert np.all(np.abs(w) <= run["kappa"][0] * np.abs(v))

    kinked = samples(sharp(), monkeypatch, switched=False, held=held)["numerics"]
    assert "mode_switches" not in kinked
    assert kinked["accepted_steps"] + kinked["rejected_steps"] > bound, kinked


def test_switched_and_kinked_integrate_the_same_solution(monkeypatch) -> None:
    """Both are the Filippov solution of the limited motion (the same choice at every state),
    integrated at the same tolerances: their states agree to well within the error control's
    drift over the run; a run without the limit (the negative control) does not."""
    switched = samples(sharp())["cars"]
    kinked = samples(sharp(), monkeypatch, switched=False)["cars"]
    assert np.max(np.abs(switched - kinked)) < 1e-4
    unlimited = samples(replace(sharp(), steering_limit="none"))["cars"]
    assert np.max(np.abs(switched - unlimited)) > 1e-2


def test_compiled_engine_steps_the_switched_system_compiled() -> None:
    """Under the compiled engine the steering-limited run is the compiled switched kernel
    (physics/steppers.py, kernels/adaptive.py): the same mode switches and counts as the numpy
    engine's run, states to round-off of the evaluations (tests/test_switched_compiled.py
    compares the two steppings around the same evaluations)."""
    numpy_run, compiled = samples(sharp()), samples(sharp("compiled"))
    counts = {**compiled["numerics"], "engine": "numpy"}
    assert counts == numpy_run["numerics"] and counts["mode_switches"] >= 2
    np.testing.assert_allclose(compiled["cars"], numpy_run["cars"], rtol=0, atol=1e-9)


@pytest.mark.parametrize("v, w, sigma, mode", [
    (1.0, 0.5, (0.0, 1.0), UPPER),     # on the upper limit, the demand out of it: slides
    (1.0, 0.5, (0.0, -1.0), FREE),     # on it, the demand back inside: free
    (1.0, -0.5, (0.0, -1.0), LOWER),
    (1.0, -0.5, (0.0, 1.0), FREE),
    (1.0, 0.1, (0.0, 9.0), FREE),      # inside: free whatever the demand
    (-1.0, 0.5, (1.0, 0.0), UPPER),    # reversing, |v| shrinks: the limit's rate -kappa sigma1
    (0.0, 0.0, (1.0, 0.1), FREE),      # at rest, |sigma2| < kappa |sigma1|: w grows inside b
    (0.0, 0.0, (1.0, 1.0), UPPER),     # at rest, sigma2 beyond kappa |sigma1|: on the limit
])
def test_decide_is_the_filippov_choice(v, w, sigma, mode) -> None:
    """The mode decided at a state is the branch the kinked motion takes there (kappa 0.5)."""
    modes = SteeringModes(np.array([0.5]))
    cars = np.array([[0.0, 0.0, 0.0, v, w]])
    modes.decide(cars, np.array([sigma]), 1e-8, 1e-6)
    assert modes.mode[0] == mode


def test_crossing_locates_the_first_switch() -> None:
    """Linear between the ends; none below the tolerance; 0 for a function that started at
    its switch (within tolerance)."""
    tol = np.full((1, 2), 1e-8)
    assert crossing((np.array([[1.0, 2.0]]), tol), (np.array([[-1.0, 1.0]]), tol)) == 0.5
    assert crossing((np.array([[1.0, 2.0]]), tol), (np.array([[-1e-9, 1.0]]), tol)) == 1.0
    assert crossing((np.array([[1e-9, 2.0]]), tol), (np.array([[-1.0, 1.0]]), tol)) == 0.0


def test_robust_preset_sets_the_steering_limit_a_file_may_override() -> None:
    """`controller.params: {preset: robust}` sets `steering_limit: clip` (bound ii by
    construction); a file's own `steering_limit: none` wins, and without the preset (the
    negative control) the paper's `none` stays."""
    robust = {"params": {"preset": "robust"}}
    assert make_scenario(controller=robust).steering_limit == "clip"
    assert make_scenario(controller={**robust, "steering_limit": "none"}).steering_limit == "none"
    assert make_scenario(controller={"params": {"cruise": 0.8}}).steering_limit == "none"
