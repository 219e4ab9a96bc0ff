"""The paper's claims in report.json (issue 12) and the steering-limited ideal model they are
checked against: each claim can come out false, and does where the paper's promise breaks."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import make_scenario, run_cli, scenario_dict

from lbcs_mujoco.errors import ScenarioError
from lbcs_mujoco.lbcs.field import Controller, steering_limited_car_derivative
from lbcs_mujoco.pipeline import simulate
from lbcs_mujoco.report.summary import CHECKED_CLAIMS, CLAIMS_HEADER, build_report, format_summary

CLAIMS = ["theorem2", "bound_i", "bound_ii", "collision_free", "targets_reached",
          "orientations_reached"]

# The ideal laws ask for up to 1.125 phi_max on this turn (9.5 % of the time), and it passes
# every check; heading_tolerance 3.2 takes orientations_reached out of the way.
SHARP = dict(swarms=[], workspace={"width": 40, "height": 30}, time={"duration": 50, "dt": 0.01},
             cars=[{"name": "A", "start": [8, 8, 0.0], "target": [16, 18, 1.5708],
                    "heading_tolerance": 3.2, "gains": {"delta": [14, 2]}}])
# A gentle drift of 0.5 over 12 units: at most 0.09 phi_max.
GENTLE = dict(swarms=[], time={"duration": 50, "dt": 0.01},
              cars=[{"name": "A", "start": [8, 10, 0.0], "target": [20, 10.5, 0.0],
                     "gains": {"delta": [15, 2]}}])


def claims_of(report: dict) -> dict[str, dict]:
    return {claim["id"]: claim for claim in report["claims"]}


def ode_report(**changes: object) -> dict:
    return build_report(simulate(make_scenario(**changes), "ode"))


def test_claims_have_their_fields_in_a_fixed_order():
    report = ode_report(**GENTLE)
    assert [claim["id"] for claim in report["claims"]] == CLAIMS  # no tracks_ideal on ode
    for claim in report["claims"]:
        assert set(claim) == {"id", "statement", "held", "evidence"}
        assert isinstance(claim["statement"], str) and claim["evidence"]["summary"]
    assert all(claim["held"] for claim in report["claims"])
    summary = format_summary(report)
    for claim_id in CLAIMS:
        assert claim_id in summary


def test_bound_ii_false_where_the_laws_steer_beyond_phi_max():
    report = ode_report(**SHARP)
    assert report["passed"]  # no check fails: only the claim sees it
    bound = claims_of(report)["bound_ii"]
    assert bound["held"] is False
    assert bound["evidence"]["max_steer_ratio"][0] > 1.1
    assert 0.05 < bound["evidence"]["violated_fraction"][0] < 0.2
    assert [c["id"] for c in report["claims"] if not c["held"]] == ["bound_ii"]


def test_bound_ii_holds_on_gentle_turns():
    bound = claims_of(ode_report(**GENTLE))["bound_ii"]
    assert bound["held"] is True
    assert bound["evidence"]["max_steer_ratio"][0] < 0.2


def test_strict_exits_1_on_a_violated_claim(tmp_path, tmp_yaml):
    sharp = tmp_yaml(scenario_dict(**SHARP), "sharp.yaml")
    base = ("run", str(sharp), "--backend", "ode", "--no-video", "--no-plots", "--quiet")
    lenient = run_cli(*base, "--out", str(tmp_path / "lenient"))
    assert lenient.returncode == 0, lenient.stdout + lenient.stderr
    strict = run_cli(*base, "--strict", "--out", str(tmp_path / "strict"))
    assert strict.returncode == 1, strict.stdout + strict.stderr
    assert "bound_ii              NO" in strict.stdout
    # the table says which claims decide the exit status (a lenient NO exits 0 above)
    header = lenient.stdout.splitlines().index(CLAIMS_HEADER)
    assert lenient.stdout.splitlines()[header + 1].startswith("claim ")
    assert "--strict" in CLAIMS_HEADER and all(c in CLAIMS_HEADER for c in CHECKED_CLAIMS)
    report = json.loads((tmp_path / "strict" / "report.json").read_text())
    assert report["passed"] and claims_of(report)["bound_ii"]["held"] is False


def test_strict_exits_0_when_every_claim_holds(tmp_path, tmp_yaml):
    gentle = tmp_yaml(scenario_dict(**GENTLE), "gentle.yaml")
    result = run_cli("run", str(gentle), "--backend", "ode", "--no-video", "--no-plots",
                     "--quiet", "--strict", "--out", str(tmp_path / "o"))
    assert result.returncode == 0, result.stdout + result.stderr


def test_clip_never_exceeds_the_steering_bound():
    report = ode_report(**SHARP, controller={"steering_limit": "clip"})
    row = report["cars"][0]
    assert row["max_steer_ratio"] <= 1 + 1e-9
    assert row["steer_violated_fraction"] == 0
    assert claims_of(report)["bound_ii"]["held"] is True
    assert report["cars"][0]["reached"]


def test_negative_control_the_clip_was_active():
    """The limit was in force on the sharp turn (else the previous test proves nothing), and
    never on the gentle one."""
    sharp = simulate(make_scenario(**SHARP, controller={"steering_limit": "clip"}), "ode")
    gentle = simulate(make_scenario(**GENTLE, controller={"steering_limit": "clip"}), "ode")
    assert sharp.monitor.steering.summary()["at_limit_fraction"][0] > 0.01
    assert gentle.monitor.steering.summary()["at_limit_fraction"][0] == 0


CLUSTERS = {"name": "pair", "radius": 0.3, "gains": {"sigma": 20, "gamma": 0.01},
            "positions": [[18, 12.3], [18.8, 12.6], [19.5, 12.2], [18, 7.7], [18.8, 7.4],
                          [19.5, 7.8]]}


def test_theorem2_false_in_paper_mode_where_the_true_dLdt_rises():
    """A car between two clusters of one swarm: the paper's printed laws make the true dL/dt
    positive; the exact laws keep it negative on the same scenario."""
    base = dict(swarms=[CLUSTERS], time={"duration": 25, "dt": 0.01})
    paper = claims_of(ode_report(**base, controller={"mode": "paper"}))["theorem2"]
    exact = claims_of(ode_report(**base))["theorem2"]
    assert paper["held"] is False
    assert paper["evidence"]["max_dLdt"] > 0 and paper["evidence"]["positive_dLdt_fraction"] > 0
    assert exact["held"] is True


def test_theorem2_is_judged_on_L_itself():
    """The verdict is the rises of L between control steps beyond rtol: the paper's laws make
    L rise (the first rise's time is the evidence); the exact laws never do, and their
    sampled dL/dt is kept as evidence beside it."""
    base = dict(swarms=[CLUSTERS], time={"duration": 25, "dt": 0.01})
    paper = claims_of(ode_report(**base, controller={"mode": "paper"}))["theorem2"]
    evidence = paper["evidence"]
    assert paper["held"] is False and evidence["rises"] > 0
    assert 0 < evidence["first_rise_time"] <= 25 and evidence["max_increase"] > 0
    assert evidence["rise_tolerance"] == 1e-6 and "first at t = " in evidence["summary"]
    exact = claims_of(ode_report(**base))["theorem2"]
    assert exact["held"] is True and exact["evidence"]["rises"] == 0
    assert exact["evidence"]["max_dLdt"] is not None


def test_orientations_reached_uses_heading_tolerance():
    """The gentle car ends 0.04 rad off: reached at the default 0.1, not at 0.01."""
    assert claims_of(ode_report(**GENTLE))["orientations_reached"]["held"] is True
    tight = dict(GENTLE, cars=[{**GENTLE["cars"][0], "heading_tolerance": 0.01}])
    claim = claims_of(ode_report(**tight))["orientations_reached"]
    assert claim["held"] is False
    assert 0.01 < claim["evidence"]["final_heading_error"][0] < 0.1


def test_tracks_ideal_on_mujoco_against_the_protective_radius():
    report = build_report(simulate(make_scenario(**{**GENTLE, "time": {"duration": 10,
                                                                       "dt": 0.01}}), "mujoco"))
    claim = claims_of(report)["tracks_ideal"]
    assert claim["held"] is True
    assert claim["evidence"]["per_car_max"][0] < 0.05 < claim["evidence"]["radius"][0]
    unchecked = build_report(simulate(make_scenario(**GENTLE), "mujoco", with_reference=False))
    assert claims_of(unchecked)["tracks_ideal"]["held"] is None


# ---------------------------------------------------------------------------------------------
# The steering-limited motion (docs/math.md, "The steering limit")


KAPPA = np.array([np.tan(0.785) / 1.6])
HALF = np.array([0.8])


def test_limited_motion_is_eq1_inside_the_limit():
    from lbcs_mujoco.lbcs.field import car_derivative

    state = np.array([[5.0, 5.0, 0.3, 0.8, 0.2]])  # 0.2 < kappa 0.8 = 0.5
    sigma = np.array([[0.3, 0.4]])
    np.testing.assert_array_equal(steering_limited_car_derivative(state, sigma, HALF, KAPPA),
                                  car_derivative(state, sigma, HALF))


def test_limited_motion_slides_along_the_limit_and_cannot_turn_at_rest():
    bound = KAPPA[0] * 0.8
    on_limit = np.array([[5.0, 5.0, 0.3, 0.8, bound]])
    outward = steering_limited_car_derivative(on_limit, np.array([[-0.2, 1.0]]), HALF, KAPPA)
    assert outward[0, 4] == pytest.approx(KAPPA[0] * -0.2)  # w' = kappa d|v|/dt
    inward = steering_limited_car_derivative(on_limit, np.array([[-0.2, -1.0]]), HALF, KAPPA)
    assert inward[0, 4] == -1.0  # back inside: the demand itself
    beyond = np.array([[5.0, 5.0, 0.3, 0.8, 2 * bound]])  # kinematics use the clipped w
    assert steering_limited_car_derivative(beyond, np.zeros((1, 2)), HALF, KAPPA)[0, 2] == bound
    at_rest = np.array([[5.0, 5.0, 0.3, 0.0, 0.0]])
    still = steering_limited_car_derivative(at_rest, np.array([[0.0, 1.0]]), HALF, KAPPA)
    assert still[0, 4] == 0.0
    rolling = steering_limited_car_derivative(at_rest, np.array([[0.5, 1.0]]), HALF, KAPPA)
    assert rolling[0, 4] == pytest.approx(KAPPA[0] * 0.5)


def test_clip_dLdt_is_the_true_derivative_along_the_limited_motion():
    """On the limit, the reported dL/dt equals the central difference of L along the limited
    motion and differs from dL/dt along eq. (1)."""
    scenario = make_scenario(**SHARP, controller={"steering_limit": "clip"})
    limited, free = Controller(scenario), Controller(make_scenario(**SHARP))
    v = 0.6
    cars = np.array([[10.0, 9.0, -0.5, v, KAPPA[0] * v]])  # on the upper limit
    boids = np.zeros((0, 2))
    ev = limited.evaluate(cars, boids)
    assert ev.sigma[0, 1] > KAPPA[0] * ev.sigma[0, 0]  # the law pushes outward: limit active
    motion = limited.car_motion(cars, ev.sigma)
    eps = 1e-6
    numeric = (limited.lyapunov(cars + eps * motion, boids)
               - limited.lyapunov(cars - eps * motion, boids)) / (2 * eps)
    assert ev.dLdt == pytest.approx(numeric, rel=1e-6)
    assert abs(free.evaluate(cars, boids).dLdt - ev.dLdt) > 1e-3 * abs(ev.dLdt)


def test_steering_limit_is_validated():
    with pytest.raises(ScenarioError, match=r"controller\.steering_limit"):
        make_scenario(controller={"steering_limit": "soft"})
    assert make_scenario().steering_limit == "none"
    with pytest.raises(ScenarioError, match=r"cars\[0\]\.heading_tolerance"):
        make_scenario(cars=[{**GENTLE["cars"][0], "heading_tolerance": 0}])


def test_report_records_the_steering_limit():
    """report.json's controller section says which motion was integrated (issue 19)."""
    short = {"swarms": [], "time": {"duration": 0.5, "dt": 0.01}}
    assert ode_report(**short)["controller"]["steering_limit"] == "none"
    clipped = ode_report(**short, controller={"steering_limit": "clip"})
    assert clipped["controller"]["steering_limit"] == "clip"
