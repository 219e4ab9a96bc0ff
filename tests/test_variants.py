"""The LbCS options beyond the paper (docs/math.md, "Options beyond the paper"): each off is
the paper's scheme bit for bit, each is the gradient of its L, keeps dL/dt <= 0 along an ideal
run, and fixes the failure it is for; every check has a case that must fail beside it."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import yaml
from conftest import MULTI, REPO, make_scenario
from test_baselines import parked_boid, run
from test_controller import (
    analytic_car_gradient,
    numeric_gradient,
    random_valid_state,
    relative_error,
)

from lbcs_mujoco.errors import ScenarioError
from lbcs_mujoco.lbcs.field import Controller
from lbcs_mujoco.lbcs.options import ranged_reciprocal
from lbcs_mujoco.pipeline import run_backend
from lbcs_mujoco.scenario.kinds import KINDS

OFF = {name: 0.0 for name in KINDS["lbcs"].params}
# MULTI's test states have car-boid clearances of 6-20 and car-car ones of 16-23: a range of
# 12 cuts some car-boid pairs, one of 20 some car-car pairs (checked below).
L_OPTIONS = [{"avoid_range": 12.0}, {"car_range": 20.0}, {"weight_floor": 0.7},
             {"cruise": 0.5},
             {"avoid_range": 12.0, "car_range": 20.0, "weight_floor": 0.7, "cruise": 0.5}]


def multi(params: dict, mode: str = "exact", engine: str = "numpy"):
    return make_scenario(**MULTI, controller={"mode": mode, "engine": engine, "params": params})


# -- off is the paper ---------------------------------------------------------------------------


@pytest.mark.parametrize("engine", ["numpy", "compiled"])
def test_every_option_off_equals_todays_lbcs_bit_for_bit(engine: str) -> None:
    today = make_scenario(**MULTI, time={"duration": 2, "dt": 0.01},
                          controller={"engine": engine})
    off = make_scenario(**MULTI, time={"duration": 2, "dt": 0.01},
                        controller={"engine": engine, "params": OFF})
    a, b = run_backend(today, "ode").trajectory, run_backend(off, "ode").trajectory
    for key in ("cars", "boids", "L", "dLdt", "sigma"):
        np.testing.assert_array_equal(getattr(a, key), getattr(b, key), err_msg=key)
    # negative control: the smallest weight floor changes the run
    floor = make_scenario(**MULTI, time={"duration": 2, "dt": 0.01},
                          controller={"engine": engine, "params": {"weight_floor": 1e-9}})
    assert not np.array_equal(run_backend(floor, "ode").trajectory.cars, a.cars)


# -- the ranged barrier ---------------------------------------------------------------------------


def test_ranged_barrier_is_one_over_S_near_contact_zero_beyond_and_C2() -> None:
    cutoff = np.array(2.0)
    S = np.array([1e-6, 0.5, 1.0, 1.9, 2.0, 3.0, np.inf])
    psi, slope = ranged_reciprocal(S, cutoff)
    assert psi[0] * S[0] == pytest.approx(1.0, rel=1e-5)
    assert np.all(psi[4:] == 0) and np.all(slope[4:] == 0)
    h = 1e-6
    for s in (0.3, 1.0, 1.7):
        up, down = ranged_reciprocal(np.array(s + h), cutoff), ranged_reciprocal(np.array(s - h),
                                                                                 cutoff)
        assert -(up[0] - down[0]) / (2 * h) == pytest.approx(ranged_reciprocal(np.array(s),
                                                                               cutoff)[1],
                                                             rel=1e-6)
    # C2 at the cut-off: the slope and its derivative vanish from both sides
    near = ranged_reciprocal(np.array(2.0 - 1e-4), cutoff)
    assert near[1] < 1e-7 and (near[1] - ranged_reciprocal(np.array(2.0 - 2e-4),
                                                           cutoff)[1]) / 1e-4 < 1e-3


# -- gradients ----------------------------------------------------------------------------------


@pytest.mark.parametrize("params", L_OPTIONS)
@pytest.mark.parametrize("seed", [0, 1])
def test_option_gradient_matches_finite_differences(params: dict, seed: int) -> None:
    scenario = multi(params)
    controller = Controller(scenario)
    cars, boids = random_valid_state(controller, scenario, np.random.default_rng(seed))
    ev = controller.evaluate(cars, boids)
    fd_cars, fd_boids = numeric_gradient(controller, cars, boids)
    assert relative_error(analytic_car_gradient(ev, cars), fd_cars) <= 1e-6
    assert relative_error(ev.boid_grad, fd_boids) <= 1e-6
    # negative control: the paper's gradient is not the gradient of this L
    paper = Controller(multi({})).evaluate(cars, boids)
    assert relative_error(np.vstack([analytic_car_gradient(paper, cars)[:, :2], paper.boid_grad]),
                          np.vstack([fd_cars[:, :2], fd_boids])) > 1e-4


def test_range_cuts_some_pairs_and_keeps_others_in_the_gradient_test_states() -> None:
    """The states above exercise both sides of the cut-off, for S (range 12) and for M
    (range 20): else the gradient test would not see the cut."""
    for option, terms, cutoff in (({"avoid_range": 12.0}, "S", "boid_car_cutoff"),
                                  ({"car_range": 20.0}, "M", "car_cutoff")):
        scenario = multi(option)
        controller = Controller(scenario)
        inside = outside = False
        for seed in (0, 1):
            cars, boids = random_valid_state(controller, scenario, np.random.default_rng(seed))
            values = controller.boid_terms(cars, boids).S if terms == "S" else \
                controller.car_terms(cars).M
            finite = np.isfinite(values)
            inside |= bool(np.any(values[finite] < getattr(controller, cutoff)[finite]))
            outside |= bool(np.any(values[finite] > getattr(controller, cutoff)[finite]))
        assert inside and outside, terms


@pytest.mark.parametrize("mode", ["exact", "paper"])
@pytest.mark.parametrize("params", [*L_OPTIONS, {"circulation": 0.4},
                                    {"speed_guard": 0.5, "circulation": 0.4}])
def test_compiled_engine_matches_numpy_with_options(params: dict, mode: str) -> None:
    from test_kernels import TOLERANCE, evaluation_mismatch

    from lbcs_mujoco.kernels import CompiledController

    scenario = multi(params, mode)
    reference, compiled = Controller(scenario), CompiledController(scenario)
    rng = np.random.default_rng(5)
    for _ in range(3):
        cars, boids = random_valid_state(reference, scenario, rng)
        ev, ref = compiled.evaluate(cars, boids), reference.evaluate(cars, boids)
        assert evaluation_mismatch(ev, ref) == {}
        assert ev.L == pytest.approx(ref.L, rel=TOLERANCE)
    if "speed_guard" in params:  # the guard binds in these states (else this checks nothing)
        unguarded = Controller(multi({"circulation": 0.4}, mode))
        assert not np.array_equal(unguarded.evaluate(cars, boids).sigma, ref.sigma)


# -- circulation --------------------------------------------------------------------------------


def test_circulation_changes_sigma_but_not_dLdt() -> None:
    plain, turning = Controller(multi({})), Controller(multi({"circulation": 0.4}))
    scenario = multi({})
    rng = np.random.default_rng(3)
    for _ in range(4):
        cars, boids = random_valid_state(plain, scenario, rng)
        a, b = plain.evaluate(cars, boids), turning.evaluate(cars, boids)
        assert np.max(np.abs(a.sigma - b.sigma)) > 1e-3
        assert b.dLdt == pytest.approx(a.dLdt, rel=1e-12, abs=1e-12)
        assert b.dLdt == pytest.approx(turning.closed_form_dLdt(cars, b.boid_grad), rel=1e-10)
        # negative control: the same size of change, not orthogonal to (v g1, w g2)
        v, w = cars[:, 3], cars[:, 4]
        skew = a.sigma + 0.4 * np.column_stack([w / a.g[:, 0], v / a.g[:, 1]])
        assert abs(plain.dLdt_under(cars, a, skew) - a.dLdt) > 1e-3


# -- dL/dt along ideal runs ---------------------------------------------------------------------


@pytest.mark.parametrize("params", [{"avoid_range": 1.5}, {"car_range": 1.5},
                                    {"weight_floor": 0.5}, {"circulation": 0.3},
                                    {"delta_auto": 0.8}, {"cruise": 0.8},
                                    {"avoid_range": 1.5, "car_range": 1.5, "weight_floor": 0.5,
                                     "circulation": 0.3, "cruise": 0.8}])
def test_dLdt_nonpositive_along_an_ode_run_with_the_option_on(params: dict) -> None:
    scenario = make_scenario(**MULTI, time={"duration": 4, "dt": 0.01},
                             controller={"params": params})
    tr = run_backend(scenario, "ode").trajectory
    assert len(tr.t) > 100
    assert np.max(tr.dLdt) <= 1e-9 * np.max(np.abs(tr.dLdt))
    assert np.max(np.diff(tr.L)) <= 1e-9 * np.max(np.abs(tr.L))


def test_negative_control_paper_mode_with_the_options_lets_L_rise() -> None:
    """The same check fails where the laws are not L's gradient: paper mode, a car driving
    between two clusters of one swarm (as in test_ode), weight floor and circulation on."""
    clusters = {"name": "pair", "radius": 0.3, "gains": {"sigma": 20, "gamma": 0.01},
                "positions": [[18, 12.3], [18.8, 12.6], [19.5, 12.2], [18, 7.7], [18.8, 7.4],
                              [19.5, 7.8]]}
    params = {"weight_floor": 0.5, "circulation": 0.3}
    paper = make_scenario(swarms=[clusters], time={"duration": 25, "dt": 0.01},
                          controller={"mode": "paper", "params": params})
    exact = make_scenario(swarms=[clusters], time={"duration": 25, "dt": 0.01},
                          controller={"params": params})
    assert np.max(run_backend(paper, "ode").trajectory.dLdt) > 0
    assert np.max(run_backend(exact, "ode").trajectory.dLdt) < 0


# -- the failures each option is for ------------------------------------------------------------


def test_lone_parked_boid_paper_weights_collide_weight_floor_avoids() -> None:
    hit = run(parked_boid("lbcs", duration=40.0))
    assert not hit["complete"] and hit["stop"]["reason"] == "boid 0 - car A overlap"
    clear = run(parked_boid("lbcs", {"weight_floor": 0.5}, duration=40.0))
    assert clear["complete"] and clear["passed"], clear["failures"]
    assert clear["cars"][0]["reached"] and clear["cars"][0]["min_clearance_boids"] > 0.3


def far_crowd(params: dict) -> dict:
    """A crowd of 60 sluggish boids 3-10 beyond the target: its summed 1/d^3 repulsion holds
    the car short of the target."""
    return {"name": "far_crowd", "workspace": {"width": 40, "height": 24},
            "time": {"duration": 60, "dt": 0.01}, "controller": {"params": params},
            "cars": [{"name": "A", "start": [5, 12, 0.0], "target": [24, 12, 0.0],
                      "gains": {"delta": [10, 2]}}],
            "swarms": [{"name": "crowd", "radius": 0.2, "count": 60, "center": [31, 12],
                        "spread": 1.5, "seed": 3, "gains": {"sigma": 1.0, "alpha": 0.05}}]}


def test_far_crowd_holds_the_car_without_range_and_not_with_it() -> None:
    held = run(far_crowd({}))
    assert held["complete"] and not held["cars"][0]["reached"]
    assert held["cars"][0]["final_position_error"] > 2.0
    arrived = run(far_crowd({"avoid_range": 1.5}))
    assert arrived["complete"] and arrived["cars"][0]["reached"], arrived["failures"]


@pytest.mark.slow
def test_delay_of_five_periods_compensated_keeps_the_speed_bound() -> None:
    """The paper scenario on MuJoCo at an actuation delay of 0.05 s (5 periods): the plain law
    rides through v_max (at ~143 s); evaluated at the predicted state it stays below."""
    raw = yaml.safe_load((REPO / "scenarios" / "paper.yaml").read_text(encoding="utf-8"))
    raw["time"]["duration"] = 150.0
    raw.setdefault("physics", {})["faults"] = {"actuation_delay": 0.05}
    plain = run(copy.deepcopy(raw), "mujoco")
    assert not plain["complete"] and "speed bound" in plain["stop"]["reason"]
    raw.setdefault("controller", {})["params"] = {"delay": 0.05}
    compensated = run(raw, "mujoco")
    assert compensated["complete"], compensated.get("stop")
    assert compensated["cars"][0]["max_speed_ratio"] < 0.9


# -- preset and validation ----------------------------------------------------------------------


def test_preset_robust_sets_its_params_and_a_key_overrides_it() -> None:
    preset = KINDS["lbcs"].presets["robust"]
    spec = make_scenario(controller={"params": {"preset": "robust"}}).controller
    assert {k: v for k, v in spec.params if k in preset} == preset
    spec = make_scenario(controller={"params": {"preset": "robust", "avoid_range": 0.0}})
    assert spec.controller.param("avoid_range") == 0.0


@pytest.mark.parametrize("params, path", [({"preset": "fast"}, "controller.params.preset"),
                                          ({"speed_guard": 1.0}, "controller.params.speed_guard"),
                                          ({"avoid_range": -1}, "controller.params.avoid_range"),
                                          ({"escape_around": 1.5},
                                           "controller.params.escape_around")])
def test_bad_option_names_its_key(params: dict, path: str) -> None:
    with pytest.raises(ScenarioError, match=path.replace(".", r"\.")):
        make_scenario(controller={"params": params})


def test_compare_has_an_lbcs_robust_row(tmp_path) -> None:
    """`compare --controllers lbcs,lbcs-robust` on the parked lone boid: the paper's weights
    collide (the negative control), the preset passes."""
    import csv

    from conftest import write_yaml

    from lbcs_mujoco import cli

    scenario = write_yaml(tmp_path / "parked.yaml", parked_boid("lbcs", duration=40.0))
    out = tmp_path / "cmp"
    assert cli.main(["compare", str(scenario), "--controllers", "lbcs,lbcs-robust", "--seeds",
                     "0:1", "--backend", "ode", "--out", str(out), "--quiet"]) == 0
    with open(out / "compare.csv", encoding="utf-8", newline="") as handle:
        outcome = {row["controller"]: row["outcome"] for row in csv.DictReader(handle)}
    assert outcome == {"lbcs": "collision", "lbcs-robust": "success"}


def dense_swarm(params: dict) -> dict:
    raw = yaml.safe_load((REPO / "scenarios" / "challenge" / "dense_swarm.yaml").read_text(
        encoding="utf-8"))
    raw["controller"]["params"] = params
    return raw


def test_escape_leaves_the_held_equilibrium_of_dense_swarm() -> None:
    """dense_swarm on the ideal backend, 200 s: with the ranged, floored, cruising L the car
    stalls in front of the sluggish swarm and creeps past it late (the negative control);
    with escape it is held for the dwell, switches to a sub-goal beside the swarm, comes
    back and arrives far sooner, within 2 duration / dwell switches."""
    base = {"cruise": 0.8, "avoid_range": 1.5, "weight_floor": 0.5, "speed_guard": 0.05}
    slow = dense_swarm(base)
    slow["time"]["duration"] = 200.0
    crept = run(slow)
    assert "escape" not in crept["controller"]
    escaping = dense_swarm({**base, "escape": 3.0})
    escaping["time"]["duration"] = 200.0
    escaped = run(escaping)
    assert escaped["complete"] and escaped["cars"][0]["reached"], escaped["failures"]
    per_car = escaped["controller"]["escape"]["per_car"]["A"]
    assert 1 <= per_car["switches"] <= 2 * 200 / 3.0
    assert escaped["cars"][0]["min_clearance_boids"] > 0
    crept_time = crept["cars"][0]["time_to_target"] or 200.0
    assert escaped["cars"][0]["time_to_target"] < 0.8 * crept_time


def test_robust_preset_goes_around_the_swarm_on_swarm_crossing() -> None:
    """swarm_crossing's seed-0 swarm on the ideal backend, under the steering limit: the
    robust preset's escape leaves on a blocked path for sub-goals beside the blocking cluster
    and takes both cars through, every claim it states held (theorem2 per mode, bounds i and
    ii, no overlap), both by 77.1 s; with the held rule's fixed sub-goals (escape_around 0,
    the negative control) car A is held in front of the swarm to the end of the run (car B
    arrives at 105.8 s)."""
    from lbcs_mujoco.scenario.seeding import seeded_raw

    raw = yaml.safe_load((REPO / "scenarios" / "challenge" / "swarm_crossing.yaml").read_text(
        encoding="utf-8"))
    raw, _ = seeded_raw(raw, 0, 0.0, "swarm_crossing.yaml")
    verdicts = {}
    for around in (None, 0.0):
        case = copy.deepcopy(raw)
        case["controller"]["params"] = {"preset": "robust"}
        if around is not None:
            case["controller"]["params"]["escape_around"] = around
        verdicts[around] = run(case)
    robust, fixed = verdicts[None], verdicts[0.0]
    assert all(car["reached"] for car in robust["cars"]), robust["failures"]
    claims = {c["id"]: c["held"] for c in robust["claims"]}
    assert all(claims[k] for k in ("theorem2", "bound_i", "bound_ii", "collision_free"))
    assert robust["controller"]["escape"]["around"] == 1.5
    assert any(e["why"] == "blocked" for e in robust["controller"]["escape"]["log"])
    assert not all(car["reached"] for car in fixed["cars"])


@pytest.mark.parametrize("name", ["swarm_slalom", "swarm_plaza", "swarm_overtake"])
def test_robust_preset_on_the_crowds_written_after_it(name: str) -> None:
    """The three crowds written after the preset's last change (docs/variants.md), seed 0 on
    the ideal backend: every car of the preset arrives with every claim it states held; the
    plain law on the same swarms is held short of its target (the negative control; on
    swarm_plaza it arrives late, in over three times the preset's time)."""
    from lbcs_mujoco.scenario.seeding import seeded_raw

    raw = yaml.safe_load((REPO / "scenarios" / "challenge" / f"{name}.yaml").read_text(
        encoding="utf-8"))
    raw, _ = seeded_raw(raw, 0, 0.0, f"{name}.yaml")
    plain = run(copy.deepcopy(raw))
    raw["controller"]["params"] = {"preset": "robust"}
    robust = run(raw)
    assert all(car["reached"] for car in robust["cars"]), robust["failures"]
    claims = {c["id"]: c["held"] for c in robust["claims"]}
    assert all(claims[k] for k in ("theorem2", "bound_i", "bound_ii", "collision_free"))
    slowest = max(car["time_to_target"] for car in robust["cars"])
    if name == "swarm_plaza":
        assert all(car["reached"] for car in plain["cars"])
        assert max(car["time_to_target"] for car in plain["cars"]) > 3 * slowest
    else:
        assert not all(car["reached"] for car in plain["cars"])
