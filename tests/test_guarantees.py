"""What each LbCS option keeps (docs/variants.md, "What each option keeps"; docs/math.md),
checked where it matters: escape's per-car timers and switch counts, Theorem 2 per mode,
the continuous integration of state-feedback options against the held sigma, speed_guard's
bound and sign, cruise's speed, the predictor's exactness, the ranges engaged along a run.
Every check has beside it a case that must fail."""

from __future__ import annotations

import numpy as np
import pytest
import yaml
from conftest import REPO, make_scenario
from test_baselines import run

from lbcs_mujoco.lbcs.field import Controller
from lbcs_mujoco.lbcs.options import guard_sigma
from lbcs_mujoco.policies.escape import (
    SUB_GOALS_PER_CAR,
    Escape,
    blocking_cluster,
    on_path,
)
from lbcs_mujoco.policies.lbcs import LbcsPolicy
from lbcs_mujoco.report.summary import build_report
from lbcs_mujoco.scenario import scenario_from_dict
from lbcs_mujoco.simulation import Simulation

TWO_CARS = dict(workspace={"width": 40, "height": 30},
                cars=[{"name": "A", "start": [5, 8, 0.0], "target": [35, 8, 0.0]},
                      {"name": "B", "start": [5, 22, 0.0], "target": [35, 22, 0.0]}])
DT, DWELL = 0.01, 2.0


class CrossCarReset(Escape):
    """The negative control: a switch of any car zeroes every car's hold timer."""

    def update(self, t, car_state, boid_pos, scenario_L):
        before = self.switches.sum()
        law = super().update(t, car_state, boid_pos, scenario_L)
        if self.switches.sum() > before:
            self.held_periods[:] = 0
        return law


def held_run(escape_class: type[Escape], b_moves_until: float, seconds: float) -> Escape:
    """Two cars standing far from their targets, car B moving (|v| = 1) until
    `b_moves_until`: escape's rule applied at every period (no motion is integrated)."""
    controller = Controller(make_scenario(**TWO_CARS))
    escape = escape_class(controller, DT, DWELL, np.array([0.2, 0.2]), (40.0, 30.0))
    state = np.zeros((2, 5))
    state[:, :3] = [[5, 8, 0.0], [5, 22, 0.0]]
    for step in range(1, round(seconds / DT) + 1):
        t = step * DT
        state[1, 3] = 1.0 if t < b_moves_until - 1e-9 else 0.0
        escape.update(t, state, np.zeros((0, 2)), lambda: 0.0)
    return escape


def first_switch(escape: Escape, car: str) -> float:
    return next(e["t"] for e in escape.log if e["car"] == car)


def test_escape_hold_timers_are_per_car() -> None:
    """A held from the start leaves at 2.0 s; B held from 1.0 s leaves at 3.0 s, A's switch
    does not reset B's timer; the dwell is whole periods (not T + dt)."""
    escape = held_run(Escape, 1.0, 3.5)
    assert first_switch(escape, "A") == pytest.approx(2.0)
    assert first_switch(escape, "B") == pytest.approx(3.0 - DT)  # held from the 1.0 s sample
    control = held_run(CrossCarReset, 1.0, 5.0)
    assert first_switch(control, "B") > 3.5  # reset by A's switch at 2.0 s


def test_escape_counts_switches_per_car_within_its_bounds() -> None:
    """Two cars held together switch at the same instants: both count (a count of periods
    with a switch, the negative control, is half); per car at most 2 floor(t / T) and
    2 SUB_GOALS_PER_CAR switches, and after the budget a car stays in mode 0."""
    seconds = 30.0
    escape = held_run(Escape, 0.0, seconds)
    described = escape.describe()
    per_car = {car: row["switches"] for car, row in described["per_car"].items()}
    assert per_car == {"A": 2 * SUB_GOALS_PER_CAR, "B": 2 * SUB_GOALS_PER_CAR}
    assert described["switches"] == len(escape.log) == sum(per_car.values())
    periods_with_a_switch = len({e["t"] for e in escape.log})
    assert periods_with_a_switch == len(escape.log) // 2  # what the count must not be
    assert all(n <= 2 * np.floor(seconds / DWELL) for n in per_car.values())
    assert not escape.escaping.any() and escape.log[-1]["to"] == 0
    assert [e["to"] for e in escape.log if e["car"] == "A"] == [1, 0] * SUB_GOALS_PER_CAR
    for row in described["per_car"].values():
        assert len(row["L_at_exit"]) == len(row["L_at_reentry"]) == SUB_GOALS_PER_CAR


# -- Theorem 2 per mode, and the continuous law against the held one ------------------------


def challenge(name: str, params: dict, **controller) -> dict:
    raw = yaml.safe_load((REPO / "scenarios" / "challenge" / f"{name}.yaml").read_text(
        encoding="utf-8"))
    raw.setdefault("controller", {}).update(controller, params=params)
    return raw


class HeldLbcs(LbcsPolicy):
    """The negative control: the same law, its sigma held over each period (no
    continuous_law), as the ideal backend integrated every state-keeping option before."""

    @property
    def continuous_law(self):
        return None


def theorem2(report: dict) -> dict:
    return next(c for c in report["claims"] if c["id"] == "theorem2")


def test_escape_keeps_theorem2_per_mode() -> None:
    """head_on with the robust preset and the steering limit on the ideal backend: the cars'
    modes switch, the L of the modes in force never rises between switches (the claim is
    held, and so are bound ii and collision_free), while the scenario's L (judged across the
    switches: the negative control) rises in the sub-goal mode."""
    raw = challenge("head_on", {"preset": "robust"}, steering_limit="clip")
    raw["time"]["duration"] = 40.0
    report = run(raw)
    claim = theorem2(report)
    escape = report["controller"]["escape"]
    assert escape["switches"] >= 1 and claim["held"], claim["evidence"]["summary"]
    assert claim["evidence"]["mode_rises"] == 0 and claim["evidence"]["rises"] > 0
    assert claim["evidence"]["switches_per_car"] == {
        car: row["switches"] for car, row in escape["per_car"].items()}
    assert escape["mode_lyapunov"]["mode_changes"] == len({e["t"] for e in escape["log"]})
    held = {c["id"]: c["held"] for c in report["claims"]}
    assert held["bound_ii"] and held["collision_free"] and held["bound_i"]


@pytest.mark.parametrize("params", [{}, {"speed_guard": 0.05}])
def test_state_feedback_integrated_continuously_keeps_theorem2_held_sigma_does_not(
        params: dict) -> None:
    """A lone car riding its speed barrier (dt = 0.05): the law integrated continuously (the
    ideal backend's rule for every state-feedback option) never raises L; the same law with
    its sigma held over each period, the negative control, does."""
    raw = straight_run(params)
    raw["time"]["dt"] = 0.05
    report = run(raw)
    assert theorem2(report)["held"], theorem2(report)["evidence"]["summary"]
    held = run(raw, policy_factory=lambda scenario: HeldLbcs(Controller(scenario), scenario))
    assert theorem2(held)["evidence"]["rises"] > 0


# -- speed_guard ------------------------------------------------------------------------------


def test_speed_guard_term_is_never_positive_and_two_sided_clip_can_be() -> None:
    """s g (guarded - sigma) <= 0 for s = v or w, g >= 1 (docs/math.md, "Speed guard"); the
    two-sided clip, the negative control, raises dL/dt where it brakes a car less."""
    rng = np.random.default_rng(0)
    speeds = rng.uniform(-1.2, 1.2, (2000, 2))
    sigma = rng.uniform(-300, 300, (2000, 2))
    g = 1 + rng.exponential(10, (2000, 2))
    caps = np.full((2000, 2), 1.0)
    guarded = guard_sigma(sigma, speeds, caps, 100.0)
    assert np.max(speeds * g * (guarded - sigma)) <= 0
    assert np.any(guarded != sigma)
    two_sided = np.clip(sigma, (-caps - speeds) * 100.0, (caps - speeds) * 100.0)
    assert np.max(speeds * g * (two_sided - sigma)) > 0


def straight_run(params: dict, duration: float = 40.0) -> dict:
    """One car, 60 m to go, no boids, low damping: the plain law rides its speed barrier."""
    return {"name": "straight", "workspace": {"width": 80, "height": 20},
            "time": {"duration": duration, "dt": 0.01}, "controller": {"params": params},
            "cars": [{"name": "A", "start": [8, 10, 0.0], "target": [68, 10, 0.0],
                      "gains": {"delta": [2, 2]}}]}


def test_speed_guard_keeps_the_speed_within_its_cap_and_theorem2() -> None:
    plain = run(straight_run({}))
    assert plain["cars"][0]["max_speed_ratio"] > 0.95
    guarded = run(straight_run({"speed_guard": 0.1}))
    assert guarded["cars"][0]["max_speed_ratio"] <= 0.9 + 1e-9
    assert theorem2(guarded)["held"], theorem2(guarded)["evidence"]["summary"]
    assert guarded["cars"][0]["max_speed_ratio"] > 0.89  # the guard is what binds


# -- cruise -----------------------------------------------------------------------------------


def test_cruise_cruises_near_f_v_max_off_its_speed_barrier() -> None:
    """cruise f on the straight run: the top speed is about (1 + K) f v_max, K small far
    from walls; the plain law (the negative control) rides the barrier."""
    for f in (0.4, 0.6):
        report = run(straight_run({"cruise": f}))
        top = report["cars"][0]["max_speed_ratio"]
        assert f <= top <= 1.1 * f, (f, top)
        assert theorem2(report)["held"], theorem2(report)["evidence"]["summary"]
    assert run(straight_run({}))["cars"][0]["max_speed_ratio"] > 0.95


def test_cruise_damping_is_critical_at_the_target() -> None:
    """delta_1 = 2 sqrt(1 + K_k) with K_k at the target at rest; 2 would be underdamped."""
    scenario = scenario_from_dict(straight_run({"cruise": 0.5}), "t.yaml")
    controller = Controller(scenario)
    at_rest = np.zeros((1, 5))
    at_rest[0, :3] = scenario.cars.target[0]
    K = controller.car_terms(at_rest).K
    assert K[0] > 0
    assert controller.delta[0, 0] == pytest.approx(2 * np.sqrt(1 + K[0]))
    assert controller.delta[0, 0] > 2


# -- the predictor ----------------------------------------------------------------------------


def test_predictor_is_exact_on_the_ideal_model() -> None:
    """delay 0.05 (5 periods) against an actuation delay of 0.05 on the ideal backend: the
    state predicted at t equals the state reached at t + 0.05 to the integrator's accuracy;
    the same comparison 4 or 6 periods on (the negative control) is off by far more."""
    raw = straight_run({"delay": 0.05}, duration=6.0)
    raw["physics"] = {"faults": {"actuation_delay": 0.05}}
    raw["integration"] = {"rtol": 1e-10, "atol": 1e-12}
    scenario = scenario_from_dict(raw, "t.yaml")
    sim = Simulation(scenario, "ode")
    predictor = sim.policy.predictor
    predicted, states = {}, {}
    real_predict = predictor.predict

    def recording(car_state):
        ahead = real_predict(car_state)
        predicted[sim.steps] = ahead.copy()
        return ahead

    predictor.predict = recording
    sim.reset()
    while not sim.done:
        states[sim.steps] = sim.car_state.copy()
        sim.step()
    states[sim.steps] = sim.car_state.copy()

    def worst(lag: int) -> float:
        return max(np.max(np.abs(predicted[k] - states[k + lag]))
                   for k in predicted if k + lag in states and k > 10)

    assert worst(5) < 1e-7
    assert worst(4) > 1e-3 and worst(6) > 1e-3


# -- the ranges, engaged ----------------------------------------------------------------------


def test_ranges_engaged_along_a_run_keep_L_non_increasing() -> None:
    """head_on with avoid_range and car_range on the ideal backend: inside the run some
    car-boid S and car-car M fall below their cut-offs (asserted), and L never rises."""
    raw = challenge("head_on", {"avoid_range": 1.5, "car_range": 1.5})
    raw["time"]["duration"] = 40.0
    scenario = scenario_from_dict(raw, "t.yaml")
    sim = Simulation(scenario, "ode")
    ctrl = sim.field if isinstance(sim.field, Controller) else sim.field.reference
    min_S, min_M = np.inf, np.inf
    while not sim.done:
        sim.step()
        ev = sim.evaluation
        min_S = min(min_S, float(np.min(ev.S_raw / ctrl.boid_car_cutoff)))
        min_M = min(min_M, float(np.min(ev.M_raw / ctrl.car_cutoff)))
    assert min_S < 1 and min_M < 1, (min_S, min_M)
    lyapunov = sim.monitor.lyapunov.summary()
    assert lyapunov["rises"] == 0, lyapunov


# -- bound ii at standstill -------------------------------------------------------------------


def test_bound_ii_reports_the_standstill_it_leaves_out() -> None:
    """single_car parks at its target while the law still turns it: bound ii leaves those
    samples out, and its evidence gives their share and the yaw rate there; a run that never
    stands still after its start (the negative control) has a share of one sample."""
    raw = yaml.safe_load((REPO / "scenarios" / "single_car.yaml").read_text(encoding="utf-8"))
    evidence = next(c for c in run(raw)["claims"] if c["id"] == "bound_ii")["evidence"]
    assert evidence["standstill_fraction"][0] > 0.05
    assert evidence["max_standstill_yaw_rate"][0] > 0
    assert "standstill" in evidence["summary"]
    moving = next(c for c in run(straight_run({}, duration=10.0))["claims"]
                  if c["id"] == "bound_ii")["evidence"]
    assert moving["standstill_fraction"][0] < 0.01


# -- the steering limit's extra term, and a flipped range term ---------------------------------


def test_steering_limit_term_is_never_positive_and_a_wrong_side_can_be() -> None:
    """Along the steering-limited motion dL/dt gains w g2 (w' - sigma2) <= 0 (docs/math.md,
    "The steering limit"), states on, inside and at the limit; the negative control follows
    the limit on the wrong side (w' = max(sigma2, ...) on the upper limit) and turns it
    positive."""
    from lbcs_mujoco.lbcs.field import steering_limited_car_derivative

    rng = np.random.default_rng(1)
    n, kappa, half = 4000, np.full(4000, 0.4), np.full(4000, 0.8)
    cars = np.zeros((n, 5))
    cars[:, 2] = rng.uniform(-3, 3, n)
    cars[:, 3] = rng.uniform(-1, 1, n)
    bound = kappa * np.abs(cars[:, 3])
    cars[:, 4] = bound * rng.choice([-1.0, 1.0, 0.5, -0.5], n)  # on either limit, or inside
    sigma = rng.uniform(-2, 2, (n, 2))
    g2 = 1 + rng.exponential(5, n)
    w_dot = steering_limited_car_derivative(cars, sigma, half, kappa)[:, 4]
    assert np.max(cars[:, 4] * g2 * (w_dot - sigma[:, 1])) <= 0
    assert np.any(w_dot != sigma[:, 1])
    limit_rate = kappa * np.where(cars[:, 3] >= 0, sigma[:, 0], -sigma[:, 0])
    wrong = np.where(cars[:, 4] >= bound, np.maximum(sigma[:, 1], limit_rate), sigma[:, 1])
    assert np.max(cars[:, 4] * g2 * (wrong - sigma[:, 1])) > 0


def test_a_flipped_range_term_fails_the_gradient_check(monkeypatch) -> None:
    """The negative control of the ranged barrier's gradient: with the sign of -psi'(S)
    flipped in the law, the analytic gradient no longer matches finite differences of L."""
    from test_controller import (
        analytic_car_gradient,
        numeric_gradient,
        random_valid_state,
        relative_error,
    )
    from test_variants import multi

    import lbcs_mujoco.lbcs.field as controller_module
    from lbcs_mujoco.lbcs.options import ranged_reciprocal

    scenario = multi({"avoid_range": 12.0})
    cars, boids = random_valid_state(Controller(scenario), scenario, np.random.default_rng(0))

    def check() -> float:
        controller = Controller(scenario)
        ev = controller.evaluate(cars, boids)
        fd_cars, fd_boids = numeric_gradient(controller, cars, boids)
        return max(relative_error(analytic_car_gradient(ev, cars), fd_cars),
                   relative_error(ev.boid_grad, fd_boids))

    assert check() <= 1e-6

    def flipped(S, cutoff):
        psi, slope = ranged_reciprocal(S, cutoff)
        return psi, -slope

    monkeypatch.setattr(controller_module, "ranged_reciprocal", flipped)
    assert check() > 1e-3


# -- the steering limit under a held sigma (MuJoCo) ----------------------------------------------


def test_a_held_period_of_the_steering_command_keeps_within_the_limit() -> None:
    """field.held_steering_command: holding the command over T on the ideal model (v, w
    linear in time) keeps |w| <= kappa |v| at the end and at every instant between, the
    periods in which v changes sign among them (a fifth of the cars start within 0.02 of
    standstill); a command already inside whose v keeps its sign is unchanged. Negative
    controls: the law's own sigma held leaves the limit, and so does the end's clip alone in
    the periods where v changes sign."""
    from lbcs_mujoco.lbcs.field import held_steering_command

    rng = np.random.default_rng(4)
    n, T = 5000, 0.01
    kappa = np.full(n, 0.4)
    cars = np.zeros((n, 5))
    cars[:, 3] = rng.uniform(-1, 1, n)
    cars[: n // 5, 3] = rng.uniform(-0.02, 0.02, n // 5)
    cars[:, 4] = kappa * np.abs(cars[:, 3]) * rng.uniform(-1, 1, n)  # inside the limit
    sigma = rng.uniform(-3, 3, (n, 2)) * [[1.0, 20.0]]
    held = held_steering_command(cars, sigma, kappa, T)
    assert np.array_equal(held[:, 0], sigma[:, 0])
    v1 = cars[:, 3] + T * sigma[:, 0]
    reverses = cars[:, 3] * v1 < 0
    assert reverses.sum() > 300
    bound = kappa * np.abs(v1)
    end_only = np.clip(sigma[:, 1], (-bound - cars[:, 4]) / T, (bound - cars[:, 4]) / T)

    def excess(sigma2: np.ndarray) -> np.ndarray:
        """The largest |w| - kappa |v| over the period, per car."""
        s = np.linspace(0, T, 201)[:, None]
        v, w = cars[:, 3] + s * sigma[:, 0], cars[:, 4] + s * sigma2
        return np.max(np.abs(w) - kappa * np.abs(v), axis=0)

    assert np.max(excess(held[:, 1])) <= 1e-12
    assert np.max(np.abs(cars[:, 4] + T * held[:, 1]) - bound) <= 1e-12
    inside = (np.abs(cars[:, 4] + T * sigma[:, 1]) <= bound) & ~reverses
    assert inside.any() and np.array_equal(held[inside], sigma[inside])
    assert np.max(excess(sigma[:, 1])) > 0.1
    assert np.max(excess(end_only)[reverses]) > 1e-3
    assert np.max(excess(end_only)[~reverses]) <= 1e-12


@pytest.mark.parametrize("guarded", [True, False], ids=["held-limit", "negative-control"])
def test_the_robust_preset_keeps_bound_ii_on_mujoco(guarded: bool) -> None:
    """head_on under the robust preset on MuJoCo, 25 s: the command that keeps each held
    period within the steering limit keeps the car's steering ratio within 2 % of phi_max
    (measured there: 1.016, at v = 0.013 just after car A reverses, the physics not exactly
    the model; 1.001-1.018 over seeds 0:8, whole runs); without it (the negative control) the
    car turns as the law asks, at about 2 phi_max."""
    raw = yaml.safe_load((REPO / "scenarios" / "challenge" / "head_on.yaml")
                         .read_text(encoding="utf-8"))
    raw["time"]["duration"] = 25.0
    raw["controller"] = {**raw.get("controller", {}), "params": {"preset": "robust"}}
    sim = Simulation(scenario_from_dict(raw, "head_on.yaml"), "mujoco")
    if not guarded:
        sim._held_curvature = None
    while not sim.done:
        sim.step(100)
    report = build_report(sim.result(compute_reference=False))
    ratio = max(next(c for c in report["claims"] if c["id"] == "bound_ii")["evidence"]
                ["max_steer_ratio"])
    if guarded:
        assert ratio <= 1.02
    else:
        assert ratio > 1.5


def _blocked_car(half_width: float) -> tuple[Escape, np.ndarray, np.ndarray]:
    """Car A at (5, 8) aiming east at (35, 8), a square grid of boids 0.6 apart,
    `half_width` from its centre to its outermost rows, centred 5 ahead on the car's path;
    escape with `around` 1.5."""
    controller = Controller(make_scenario(**TWO_CARS))
    xs = np.arange(-half_width, half_width + 1e-9, 0.6)
    boids = np.array([[10 + x, 8 + y] for x in xs for y in xs])
    escape = Escape(controller, DT, DWELL, np.array([0.2, 0.2]), (40.0, 30.0),
                    np.full(len(boids), 0.1), around=1.5)
    return escape, boids, controller.rv


def test_escape_around_places_the_sub_goal_clear_beside_the_blocking_cluster() -> None:
    """The sub-goal lies on the car's right beside the cluster, `around` + rv clear of its
    nearest boid, level with its middle; the fixed offset (4 radii ahead and aside, the
    negative control) lands closer to the cluster than the car's own disk."""
    escape, boids, rv = _blocked_car(3.0)
    cars, target = np.array([[5.0, 8, 0, 0, 0], [5, 22, 0, 0, 0]]), np.array([35.0, 8, 0])
    goal = escape._sub_goal(0, cars, target, boids)
    clearance = np.hypot(*(boids - goal[:2]).T).min() - 0.1 - rv[0]
    assert clearance >= 1.5 - 1e-9
    assert goal[0] == pytest.approx(10.0)  # level with the cluster's median boid
    assert goal[1] - 8.0 == pytest.approx(-(3.0 + 0.1 + rv[0] + 1.5))  # on the right
    fixed = Escape(escape.controller, DT, DWELL, np.array([0.2, 0.2]), (40.0, 30.0))
    beside = fixed._sub_goal(0, cars, target, boids)
    assert np.hypot(*(boids - beside[:2]).T).min() - 0.1 - rv[0] < rv[0]


def test_blocking_cluster_takes_linked_boids_and_leaves_a_passable_gap() -> None:
    """The cluster is the boids on the path and every boid linked to them by a gap the car
    cannot pass, 2 (rv + margin); a boid beyond such a gap, or behind the car, is not in it."""
    _, boids, rv = _blocked_car(1.8)
    car, ahead = np.array([5.0, 8.0]), np.array([1.0, 0.0])
    gap = 2 * (rv[0] + 1.5)
    linked = [10.0, 8.0 + 1.8 + 0.2 + gap - 0.05]   # a gap just too narrow to pass
    apart = [10.0, 8.0 - 1.8 - 0.2 - gap - 0.05]    # a gap just wide enough
    behind = [1.0, 8.0]  # behind the car, a passable gap from the cluster
    positions = np.vstack([boids, [linked, apart, behind]])
    radii = np.full(len(positions), 0.1)
    member = blocking_cluster(positions - car, radii, rv[0], 1.5,
                              on_path(positions - car, radii, rv[0], 1.5, ahead, 30.0))
    assert member[:len(boids)].all()
    assert member[-3] and not member[-2] and not member[-1]


def test_a_stray_of_a_swarm_beside_the_lane_does_not_block_but_a_swarm_on_it_does() -> None:
    """Car A in a lane between two swarms centred 7 to either side (crowd_1000's lanes):
    a stray of one of them on the path does not block it (the stray is drawn to its swarm's
    centroid, off the path), though it keeps a car that left from returning; the negative
    controls: the same boid as a swarm of its own blocks, and so does a swarm centred on the
    path."""
    controller = Controller(make_scenario(**TWO_CARS))
    car = np.array([[5.0, 15, 0, 0.5, 0], [5, 3, 0, 0, 0]])
    target = np.array([35.0, 15, 0])
    ring = np.array([[np.cos(a), np.sin(a)] for a in np.linspace(0, 2 * np.pi, 12,
                                                                 endpoint=False)]) * 2.0
    north, south = ring + np.array([12.0, 22.0]), ring + np.array([12.0, 8.0])
    stray = np.array([[10.0, 15.2]])
    boids = np.vstack([north, south, stray])
    radii = np.full(len(boids), 0.15)

    def blocked(swarm: np.ndarray) -> bool:
        escape = Escape(controller, DT, DWELL, np.array([0.2, 0.2]), (40.0, 30.0), radii,
                        around=1.5, swarm_index=swarm)
        escape._can_block_at(car)
        return escape._blocked(0, car, target, boids)

    beside = np.array([0] * 12 + [1] * 12 + [0])  # the stray is the north swarm's
    assert not blocked(beside)
    # ... but a car that left on a block returns only on a path clear of every boid
    escape = Escape(controller, DT, DWELL, np.array([0.2, 0.2]), (40.0, 30.0), radii,
                    around=1.5, swarm_index=beside)
    escape._can_block_at(car)
    assert escape._blocked(0, car, target, boids, widen=2.0, clear=True)
    assert not escape._blocked(0, car, target, boids, widen=2.0)
    assert blocked(np.array([0] * 12 + [1] * 12 + [2]))  # a lone boid is its own centroid
    on_it = np.vstack([ring + np.array([12.0, 15.0]), south, stray])
    escape = Escape(controller, DT, DWELL, np.array([0.2, 0.2]), (40.0, 30.0), radii,
                    around=1.5, swarm_index=beside)
    escape._can_block_at(car)
    assert escape._blocked(0, car, target, on_it)


def test_escape_around_passes_an_oncoming_car_on_the_right_and_ignores_a_crossing_one() -> None:
    """Cars A (east-bound) and B (west-bound) head on, 10 apart: each path is blocked by the
    other car and each sub-goal lies on its own right (A south, B north), so they pass. The
    negative controls: B crossing A's path (moving north) does not block it, B standing does,
    and with B 30 apart (beyond CAR_LOOK LOOK_RADII radii) nothing blocks."""
    controller = Controller(make_scenario(**TWO_CARS))
    escape = Escape(controller, DT, DWELL, np.array([0.2, 0.2]), (40.0, 30.0), np.zeros(0),
                    around=1.5)
    none = np.zeros((0, 2))
    head_on = np.array([[10.0, 15, 0, 0.5, 0], [20, 15, np.pi, 0.5, 0]])
    targets = np.array([[35.0, 15, 0], [5, 15, np.pi]])
    def blocked(k: int, cars: np.ndarray, target: np.ndarray) -> bool:
        escape._can_block_at(cars)  # what `update` does at each instant first
        return escape._blocked(k, cars, target, none)

    assert blocked(0, head_on, targets[0]) and blocked(1, head_on, targets[1])
    a, b = (escape._sub_goal(k, head_on, targets[k], none) for k in (0, 1))
    assert a[1] < 15.0 - 2 * controller.rv[0] and b[1] > 15.0 + 2 * controller.rv[1]
    crossing = head_on.copy()
    crossing[1, 2] = np.pi / 2  # B moving north across A's path
    assert not blocked(0, crossing, targets[0])
    crossing[1, 3] = 0.0  # ... and standing on it
    assert blocked(0, crossing, targets[0])
    far = head_on.copy()
    far[1, 0] = 10.0 + 30.0
    assert not blocked(0, far, np.array([39.0, 15, 0]))
