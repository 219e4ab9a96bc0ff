"""The baseline controllers (cbf, orca, apf) and the shared tracking law: they reach, they
avoid (with negative controls beside), the QP survives infeasibility, and bad or missing
choices exit 2 with one line."""

from __future__ import annotations

import sys

import numpy as np
import pytest
import qpsolvers
import yaml
from conftest import REPO, write_yaml

from lbcs_mujoco import cli, policies
from lbcs_mujoco.errors import ScenarioError
from lbcs_mujoco.lbcs.field import car_derivative
from lbcs_mujoco.policies import check_available, make_policy
from lbcs_mujoco.policies.cbf import CbfPolicy, centre_acceleration_terms
from lbcs_mujoco.policies.tracking import BoidVelocityEstimate, TrackingLaw, centre_velocity
from lbcs_mujoco.report.summary import build_report
from lbcs_mujoco.scenario.kinds import KINDS
from lbcs_mujoco.scenario.spec import MAPPINGS, load_scenario, scenario_from_dict
from lbcs_mujoco.simulation import Simulation

BASELINES = ("cbf", "orca", "apf")
SINGLE_CAR = REPO / "scenarios" / "single_car.yaml"


def single_car(kind: str, duration: float, **changes: object) -> dict:
    raw = yaml.safe_load(SINGLE_CAR.read_text(encoding="utf-8"))
    raw["time"]["duration"] = duration
    raw["controller"] = {"kind": kind}
    raw.update(changes)
    return raw


def parked_boid(kind: str, params: dict | None = None, duration: float = 10.0) -> dict:
    """One car 8 units from a boid that never moves: a swarm of one (its own centroid, so its
    law gives it zero velocity), 0.2 off the car's straight path."""
    controller = {"kind": kind, **({"params": params} if params else {})}
    return {"name": "parked", "workspace": {"width": 30, "height": 12},
            "time": {"duration": duration, "dt": 0.01}, "controller": controller,
            "cars": [{"name": "A", "start": [5, 6, 0.0], "target": [22, 6, 0.0]}],
            "swarms": [{"name": "rock", "radius": 0.3, "positions": [[13, 6.2]]}]}


def run(raw: dict, backend: str = "ode", policy_factory=None) -> dict:
    scenario = scenario_from_dict(raw, "test.yaml")
    policy = policy_factory(scenario) if policy_factory else None
    sim = Simulation(scenario, backend, policy=policy)
    while not sim.done:
        sim.step(n=500)
    return build_report(sim.result(compute_reference=False))


# ---------------------------------------------------------------------------------------------
# Reaching and avoiding


@pytest.mark.parametrize("backend", ["ode", "mujoco"])
@pytest.mark.parametrize("kind", [*BASELINES, "lbcs"])
def test_every_kind_reaches_single_car_without_collision(kind: str, backend: str) -> None:
    duration = 80.0 if kind == "lbcs" else 25.0  # lbcs arrives at ~66 s, the others at ~21 s
    report = run(single_car(kind, duration), backend)
    car = report["cars"][0]
    assert report["controller"]["kind"] == kind
    assert report["complete"] and car["reached"], report["failures"]
    assert car["min_clearance_boids"] > 0 and car["min_clearance_walls"] > 0
    assert car["max_speed_ratio"] < 1 and car["max_yaw_rate_ratio"] < 1
    assert report["passed"], report["failures"]
    if backend == "mujoco":
        assert report["collisions"] == []


@pytest.mark.parametrize("mapping", MAPPINGS)
@pytest.mark.parametrize("kind", BASELINES)
def test_every_kind_drives_every_mapping(kind: str, mapping: str) -> None:
    report = run(single_car(kind, 3.0, mapping=mapping), "mujoco")
    car = report["cars"][0]
    assert report["complete"], report["failures"]
    assert car["path_length"] > 1.5  # moved towards the target at ~0.95 v_max
    assert car["final_position_error"] < 16.0 - 1.5


@pytest.mark.parametrize("kind, off, on", [
    ("cbf", lambda s: CbfPolicy(s, dict(s.controller.params), avoid_boids=False), None),
    ("apf", None, None),
])
def test_negative_control_hits_the_parked_boid_and_the_real_one_does_not(kind, off, on) -> None:
    params_off = {"repulsion": 0.0} if kind == "apf" else None
    hit = run(parked_boid(kind, params_off), policy_factory=off)
    assert not hit["complete"]
    assert hit["stop"]["reason"] == "boid 0 - car A overlap"
    clear = run(parked_boid(kind), policy_factory=on)
    assert clear["complete"], clear["failures"]
    assert clear["cars"][0]["min_clearance_boids"] > 0


def test_orca_passes_the_parked_boid() -> None:
    report = run(parked_boid("orca", duration=22.0))
    assert report["passed"], report["failures"]
    assert report["cars"][0]["min_clearance_boids"] >= 0.04  # rides its margin of 0.05


# ---------------------------------------------------------------------------------------------
# The QP: an infeasible hard QP is counted and handled by the slack


def ring_scenario(radius: float) -> dict:
    """A car at rest inside a ring of 12 boids of one swarm centred on it: their law pulls
    them to their centroid (gamma 1, alpha 5), on the car, which they barely avoid."""
    angles = np.linspace(0, 2 * np.pi, 12, endpoint=False)
    ring = [[15 + radius * np.cos(a), 8 + radius * np.sin(a)] for a in angles]
    return {"workspace": {"width": 30, "height": 16}, "time": {"duration": 2, "dt": 0.01},
            "controller": {"kind": "cbf"},
            "cars": [{"name": "A", "start": [15, 8, 0.0], "target": [25, 8, 0.0]}],
            "swarms": [{"name": "ring", "radius": 0.3, "positions": ring,
                        "gains": {"gamma": 1.0, "sigma": 0.001, "alpha": 5.0}}]}


def test_a_ring_of_boids_inside_the_margin_makes_the_hard_qp_infeasible_and_the_slack_takes_it():
    scenario = scenario_from_dict(ring_scenario(1.43), "ring.yaml")
    D = scenario.cars.radius[0] + 0.3 + KINDS["cbf"].params["margin"].default
    assert scenario.cars.radius[0] + 0.3 < 1.43 < D  # clear of the car, inside the margin
    policy = make_policy(scenario, None)
    car = np.array([[15.0, 8.0, 0.0, 0.0, 0.0]])
    ring = np.asarray(scenario.boids.start)
    sigma = policy.act(0.0, car, ring)
    G, h = policy.rows(car, ring, np.zeros_like(ring))
    hard = qpsolvers.daqp_solve_qp(policy.P[:2, :2], np.zeros(2), G[:, :2], h,
                                   lb=np.full(2, -1e3), ub=np.full(2, 1e3))
    assert hard is None  # without the slack no sigma satisfies every boid row
    qp = policy.describe()["qp"]
    assert qp["slack_active"] == 1 and qp["failed"] == 0 and qp["max_slack"] > 0
    assert np.all(np.isfinite(sigma))


def test_a_closing_ring_in_a_run_is_counted_never_raised() -> None:
    report = run(ring_scenario(2.0))
    qp = report["controller"]["qp"]
    assert qp["solves"] == report["timing"]["steps"] + 1
    assert qp["slack_active"] > 0 and qp["failed"] == 0


# ---------------------------------------------------------------------------------------------
# The models the baselines build on


def test_centre_acceleration_is_B_sigma_plus_d0() -> None:
    rng = np.random.default_rng(3)
    state = np.column_stack([rng.uniform(0, 10, (4, 2)), rng.uniform(-3, 3, 4),
                             rng.uniform(-1, 1, 4), rng.uniform(-0.5, 0.5, 4)])
    sigma = rng.normal(size=(4, 2))
    half = np.array([0.8, 0.8, 0.5, 1.0])
    e, f, d0 = centre_acceleration_terms(state, half)
    h = 1e-6
    ahead = state + h * car_derivative(state, sigma, half)
    behind = state - h * car_derivative(state, sigma, half)
    numeric = (centre_velocity(ahead, half) - centre_velocity(behind, half)) / (2 * h)
    model = e * sigma[:, :1] + f * sigma[:, 1:] + d0
    np.testing.assert_allclose(model, numeric, rtol=1e-6, atol=1e-8)


def test_tracking_law_maps_centre_velocity_to_clipped_speed_and_yaw_rate() -> None:
    scenario = load_scenario(SINGLE_CAR).with_controller("apf")
    law = TrackingLaw(scenario, dict(scenario.controller.params))
    state = np.array([[20.0, 10.0, np.pi / 2, 0.2, 0.1]])
    half = scenario.cars.length[0] / 2
    ahead = law.desired(state, np.array([[0.0, 0.4]]))  # along the heading
    np.testing.assert_allclose(ahead, [[0.4, 0.0]], atol=1e-12)
    side = law.desired(state, np.array([[-0.2, 0.0]]))  # to the left of the heading
    np.testing.assert_allclose(side, [[0.0, 0.2 / half]], atol=1e-12)
    fast = law.desired(state, np.array([[5.0, 5.0]]))
    np.testing.assert_allclose(fast, [[law.v_cap[0], -law.w_cap[0]]])
    sigma = law.sigma(state, np.array([[0.0, 0.4]]))
    np.testing.assert_allclose(sigma, [[5.0 * (0.4 - 0.2), 5.0 * (0.0 - 0.1)]])
    far = law.attraction(np.array([[0.0, 10.0, 0, 0, 0]]))
    np.testing.assert_allclose(np.hypot(*far[0]), law.v_cap[0])


def test_boid_velocity_is_estimated_from_consecutive_positions() -> None:
    estimate = BoidVelocityEstimate()
    first = np.array([[1.0, 2.0], [3.0, 4.0]])
    np.testing.assert_array_equal(estimate.update(0.0, first), np.zeros((2, 2)))
    later = first + np.array([[0.01, 0.0], [0.0, -0.02]])
    np.testing.assert_allclose(estimate.update(0.01, later), [[1.0, 0.0], [0.0, -2.0]])
    np.testing.assert_allclose(estimate.update(0.01, later), [[1.0, 0.0], [0.0, -2.0]])
    np.testing.assert_array_equal(estimate.update(0.0, first), np.zeros((2, 2)))


# ---------------------------------------------------------------------------------------------
# Bad or missing choices: exit 2, one line


@pytest.mark.parametrize("kind, module", [("cbf", "qpsolvers"), ("cbf", "daqp"),
                                          ("orca", "pyrvo")])
def test_missing_extra_exits_2_with_the_pip_command(kind, module, monkeypatch, capsys) -> None:
    monkeypatch.setitem(sys.modules, module, None)  # `import module` now raises ImportError
    code = cli.main(["run", str(SINGLE_CAR), "--backend", "ode", "--controller", kind,
                     "--no-video", "--out", "/nonexistent/never-written"])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and "controller.kind" in err
    assert "pip install 'lbcs_mujoco[baselines]'" in err and module in err
    scenario = load_scenario(SINGLE_CAR).with_controller(kind)
    with pytest.raises(ScenarioError, match=r"controller\.kind"):
        make_policy(scenario, None)


def test_an_extra_that_is_installed_but_cannot_load_fails_when_its_policy_is_built(
        monkeypatch) -> None:
    """A study's plan only looks the modules up (no 0.4 s import of qpsolvers); building the
    policy imports them, so a broken install still ends in the one-line error."""
    real = policies.importlib.import_module

    def broken(name: str, *args: object) -> object:
        if name == "daqp":
            raise ImportError("libdaqp.so: cannot open shared object file")
        return real(name, *args)

    monkeypatch.setattr(policies.importlib, "import_module", broken)
    check_available("cbf", "f.yaml")  # found where it is installed: the plan goes on
    with pytest.raises(ScenarioError, match=r"controller\.kind: .*daqp is not installed"):
        check_available("cbf", "f.yaml", load=True)
    with pytest.raises(ScenarioError, match=r"controller\.kind"):
        make_policy(load_scenario(SINGLE_CAR).with_controller("cbf"), None)


@pytest.mark.parametrize("controller, key_path", [
    ({"kind": "mpc"}, "controller.kind"),
    ({"kind": "cbf", "params": {"gamma": 1.0}}, "controller.params.gamma"),
    ({"kind": "apf", "params": {"influence": 0}}, "controller.params.influence"),
    ({"kind": "orca", "params": {"margin": -1}}, "controller.params.margin"),
])
def test_unknown_kind_or_parameter_exits_2_naming_the_key_path(controller, key_path, tmp_path,
                                                               capsys) -> None:
    raw = single_car("lbcs", 5.0)
    raw["controller"] = controller
    path = write_yaml(tmp_path / "bad.yaml", raw)
    assert cli.main(["validate", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f": {key_path}: " in err


def test_unknown_controller_option_exits_2_in_one_line(capsys) -> None:
    code = cli.main(["run", str(SINGLE_CAR), "--controller", "mpc", "--no-video",
                     "--out", "/nonexistent/never-written"])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "controller.kind" in err


def test_every_kind_declares_parameters_that_validate_at_their_defaults() -> None:
    for name, kind in KINDS.items():
        raw = single_car(name, 5.0)
        raw["controller"] = {"kind": name,
                             "params": {key: p.default for key, p in kind.params.items()}}
        scenario = scenario_from_dict(raw, "defaults.yaml")
        assert dict(scenario.controller.params) == {k: p.default for k, p in kind.params.items()}
