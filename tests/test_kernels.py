"""The compiled engine (lbcs_mujoco/kernels) against the numpy reference (issue 11).

Every kernel is held to the numpy `Controller` / `IdealStepper` / `BoidStepper` at 1e-12
relative (max |difference| over max |reference| per array) on random in-domain states, and
whole ode runs to 1e-9. The first test of a session compiles the kernels when the cache is
cold (jit.py); nothing here times anything.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from conftest import MULTI, REPO, make_scenario

from lbcs_mujoco.errors import DivergenceError
from lbcs_mujoco.integration.rk4 import BoidStepper, HeldSigmaStepper, IdealStepper
from lbcs_mujoco.kernels import (
    CompiledBoidStepper,
    CompiledController,
    CompiledIdealStepper,
    make_engine,
)
from lbcs_mujoco.kernels.jit import (
    cache_location,
    choose_cache_dir,
    kernel_digest,
    user_cache_dir,
)
from lbcs_mujoco.lbcs.field import Controller, Evaluation
from lbcs_mujoco.physics.ode import initial_state
from lbcs_mujoco.scenario.kinds import ENGINES
from lbcs_mujoco.scenario.spec import load_scenario

TOLERANCE = 1e-12
RUN_TOLERANCE = 1e-9
ARRAYS = ("sigma", "boid_vel", "f", "g", "boid_grad", "S_raw", "M_raw")

# MULTI with terms switched off: walls of one car, car-car gain of one car (its pairs stay
# on through the others), a speed bound, a boid wall, the boid-boid and boid-car terms of
# one swarm (pairs with the other swarm stay on).
ZERO_GAINS = dict(
    workspace=MULTI["workspace"],
    cars=[
        {**MULTI["cars"][0], "gains": {"tau": [0.0, 0.07, 0.0, 0.11], "varphi": 0.0,
                                        "xi": [0.02, 0.0], "delta": [10, 12]}},
        MULTI["cars"][1],
        MULTI["cars"][2],
    ],
    swarms=[
        {**MULTI["swarms"][0], "gains": {"gamma": 0.05, "eta": [0.1, 0.0, 0.3, 0.4],
                                          "beta": 0.0, "sigma": 0.0, "alpha": [1.0, 2.0]}},
        MULTI["swarms"][1],
    ],
)
ONE_BOID = dict(swarms=[{"name": "bees", "radius": 0.3, "positions": [[20.0, 11.5]]}])
NO_BOIDS = dict(cars=MULTI["cars"][:2], workspace=MULTI["workspace"], swarms=[])
SCENARIOS = {"multi": MULTI, "zero_gains": ZERO_GAINS, "single_car_default": {},
             "one_boid": ONE_BOID, "no_boids": NO_BOIDS}


def scenario_for(name: str, radius: float | None):
    changes = dict(SCENARIOS[name])
    if radius is not None:
        changes["controller"] = {"interaction_radius": radius}
    return make_scenario(**changes)


def random_state(reference: Controller, scenario, rng: np.random.Generator):
    """Perturb the start state randomly until it lies inside the domain of L."""
    m, n = scenario.cars.count, scenario.boids.count
    for _ in range(1000):
        cars = np.zeros((m, 5))
        cars[:, :2] = scenario.cars.start[:, :2] + rng.normal(0, 2.0, (m, 2))
        cars[:, 2] = rng.uniform(-3, 3, m)
        cars[:, 3] = rng.uniform(-0.9, 0.9, m) * scenario.cars.v_max
        cars[:, 4] = rng.uniform(-0.9, 0.9, m) * scenario.cars.w_max
        boids = scenario.boids.start + rng.normal(0, 0.3, (n, 2))
        if reference.evaluate(cars, boids).in_domain:
            return cars, boids
    raise AssertionError("no valid random state found")


def relative(a: np.ndarray, b: np.ndarray) -> float:
    """max |a - b| / max |b| over the finite entries; inf where only one side is finite."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    assert a.shape == b.shape
    if not np.array_equal(np.isfinite(a), np.isfinite(b)):
        return np.inf
    finite = np.isfinite(b)
    if not finite.any():
        return 0.0 if np.array_equal(a, b) else np.inf
    scale = np.max(np.abs(b[finite]))
    return float(np.max(np.abs(a[finite] - b[finite])) / scale) if scale else \
        float(np.max(np.abs(a[finite])))


def evaluation_mismatch(ev: Evaluation, ref: Evaluation) -> dict[str, float]:
    """The fields of `ev` that differ from `ref` by more than TOLERANCE, with their error."""
    errors = {name: relative(getattr(ev, name), getattr(ref, name)) for name in ARRAYS}
    errors.update({name: relative(np.array([getattr(ev, name)]), np.array([getattr(ref, name)]))
                   for name in ("L", "dLdt", "min_Q_raw")})
    errors = {name: value for name, value in errors.items() if not value <= TOLERANCE}
    if ev.in_domain != ref.in_domain:
        errors["in_domain"] = np.inf
    return errors


@pytest.mark.parametrize("name", list(SCENARIOS))
@pytest.mark.parametrize("radius", [None, 2.5])
@pytest.mark.parametrize("mode", ["exact", "paper"])
def test_evaluation_matches_numpy(name, radius, mode):
    scenario = scenario_for(name, radius)
    reference, compiled = Controller(scenario, mode), CompiledController(scenario, mode)
    rng = np.random.default_rng([list(SCENARIOS).index(name), radius is None, mode == "exact"])
    for _ in range(3):
        cars, boids = random_state(reference, scenario, rng)
        ev, ref = compiled.evaluate(cars, boids), reference.evaluate(cars, boids)
        assert isinstance(ev, Evaluation)
        assert ev.in_domain and ref.in_domain
        assert evaluation_mismatch(ev, ref) == {}
        assert compiled.lyapunov(cars, boids) == pytest.approx(ref.L, rel=TOLERANCE)
        velocity, ok = compiled.boid_velocity(cars, boids)
        ref_velocity, ref_ok = reference.boid_velocity(cars, boids)
        assert ok and ref_ok and relative(velocity, ref_velocity) <= TOLERANCE
        assert compiled.boid_barriers_hold(cars, boids)


@pytest.mark.parametrize("name", ["multi", "one_boid", "no_boids"])
@pytest.mark.parametrize("limit", ["none", "clip"])
def test_dLdt_under_another_sigma_matches_numpy(name, limit):
    """The chain rule along a sigma that is not the law's (a baseline's, a delayed one):
    compiled against the reference on the same evaluation, with and without the steering
    limit; along the law's own sigma it is the evaluation's dL/dt."""
    scenario = scenario_for(name, None).with_steering_limit(limit)
    reference, compiled = Controller(scenario), CompiledController(scenario)
    rng = np.random.default_rng([list(SCENARIOS).index(name), limit == "clip"])
    for _ in range(3):
        cars, boids = random_state(reference, scenario, rng)
        ev = compiled.evaluate(cars, boids)
        sigma = rng.normal(0, 1.0, (scenario.cars.count, 2))
        assert compiled.dLdt_under(cars, ev, sigma) == pytest.approx(
            reference.dLdt_under(cars, ev, sigma), rel=TOLERANCE, abs=1e-12)
        assert compiled.dLdt_under(cars, ev, ev.sigma) == pytest.approx(ev.dLdt, rel=1e-12)
    with pytest.raises(ValueError, match="sigma"):
        compiled.dLdt_under(cars, ev, np.zeros((scenario.cars.count + 1, 2)))


def test_cut_off_pairs_straddle_the_radius():
    """The cut-off comparisons above mean something: some boid pairs of MULTI's random states
    are inside the radius and some outside, and the cut-off changes the laws."""
    scenario = scenario_for("multi", 2.5)
    reference = Controller(scenario)
    cars, boids = random_state(reference, scenario, np.random.default_rng(1))
    gaps = np.linalg.norm(boids[:, None] - boids[None], axis=2)[np.triu_indices(len(boids), 1)]
    assert (gaps < 2.5).any() and (gaps > 2.5).any()
    all_pairs = CompiledController(scenario_for("multi", None)).evaluate(cars, boids)
    cut = CompiledController(scenario).evaluate(cars, boids)
    assert relative(cut.boid_vel, all_pairs.boid_vel) > 1e-6


def test_negative_control_a_perturbed_gain_fails_the_comparison():
    """The 1e-12 comparison can fail: beta off by one part in 1e9 is caught."""
    scenario = scenario_for("multi", None)
    perturbed = dict(MULTI)
    perturbed["swarms"] = [{**MULTI["swarms"][0], "gains": {**MULTI["swarms"][0]["gains"],
                                                            "beta": 0.2 * (1 + 1e-9)}},
                           MULTI["swarms"][1]]
    reference = Controller(scenario)
    compiled = CompiledController(make_scenario(**perturbed))
    cars, boids = random_state(reference, scenario, np.random.default_rng(2))
    mismatch = evaluation_mismatch(compiled.evaluate(cars, boids), reference.evaluate(cars, boids))
    assert {"boid_vel", "boid_grad", "dLdt"} <= set(mismatch)


@pytest.mark.parametrize("radius", [None, 2.5])
def test_pair_sums_do_not_depend_on_the_boid_order(radius):
    """The same boids listed in reverse order: the results are the same, permuted, to
    round-off (the grid and the tiles visit the pairs in another order)."""
    lattice = np.stack(np.meshgrid(np.arange(6.0), np.arange(5.0)), axis=-1).reshape(-1, 2)
    positions = [14, 8] + 1.1 * lattice + np.random.default_rng(6).uniform(-0.2, 0.2, (30, 2))
    controller = {"interaction_radius": radius} if radius else {}
    evaluations = []
    for order in (positions, positions[::-1]):
        scenario = make_scenario(controller=controller, swarms=[
            {"name": "bees", "radius": 0.2, "positions": order.tolist(),
             "gains": {"beta": 0.3, "sigma": 2.0}}])
        cars, boids = initial_state(scenario)
        evaluations.append(CompiledController(scenario).evaluate(cars, boids))
    forward, backward = evaluations
    assert forward.in_domain and backward.in_domain
    for name in ("boid_vel", "boid_grad", "S_raw"):
        assert relative(getattr(backward, name)[::-1], getattr(forward, name)) <= TOLERANCE
    for name in ("sigma", "f"):
        assert relative(getattr(backward, name), getattr(forward, name)) <= TOLERANCE
    assert backward.L == pytest.approx(forward.L, rel=TOLERANCE)
    assert backward.min_Q_raw == forward.min_Q_raw


def row_sums_in_order(positions: np.ndarray, rb: float, Rb: np.ndarray,
                      order: range) -> np.ndarray:
    """Per boid i, in plain Python floats and j taken in `order` (i itself apart): sum 1/Q,
    sum c dx, sum c dy, sum c R_j dx, sum c R_j dy with c = 1/Q^2 (evaluation._add_pair)."""
    sums = np.zeros((len(positions), 5))
    for i, (xi, yi) in enumerate(positions.tolist()):
        acc = [0.0] * 5
        for j in order:
            if j == i:
                continue
            dx, dy = xi - float(positions[j, 0]), yi - float(positions[j, 1])
            rs = rb + rb
            q = 0.5 * ((dx * dx + dy * dy) - rs * rs)
            inv = 1.0 / q
            c = inv * inv
            for a, term in enumerate((inv, c * dx, c * dy, (c * float(Rb[j])) * dx,
                                      (c * float(Rb[j])) * dy)):
                acc[a] += term
        sums[i] = acc
    return sums


@pytest.mark.parametrize("n", [5, 16, 17, 20, 37])
def test_all_pair_sums_run_over_j_in_order_bit_for_bit(n):
    """Without a cut-off each boid's pair sums are taken over j = 0, 1, ... in order, in full
    tiles and in the last, partial one alike: bit for bit a plain loop in that order.
    Negative control: the same loop with j in reverse order differs."""
    from lbcs_mujoco.kernels import evaluation as kernel

    rng = np.random.default_rng(n)
    positions = np.array([14.0, 8.0]) + 1.1 * rng.permutation(
        np.stack(np.meshgrid(np.arange(7.0), np.arange(6.0)), axis=-1).reshape(-1, 2))[:n] \
        + rng.uniform(-0.2, 0.2, (n, 2))
    scenario = make_scenario(swarms=[{"name": "bees", "radius": 0.2,
                                      "positions": positions.tolist(),
                                      "gains": {"beta": 0.3, "sigma": 2.0}}])
    controller = CompiledController(scenario)
    cars, boids = initial_state(scenario)
    assert controller.evaluate(cars, boids).in_domain
    floats, ints = controller.packed
    part = {w: floats[ints[w]:ints[w + 1]] for w in (kernel.W_INV_SUM, kernel.W_PLAIN,
                                                      kernel.W_WEIGHTED, kernel.W_RB_BETA)}
    got = np.column_stack([part[kernel.W_INV_SUM], part[kernel.W_PLAIN].reshape(n, 2),
                           part[kernel.W_WEIGHTED].reshape(n, 2)])
    Rb = part[kernel.W_RB_BETA]
    np.testing.assert_array_equal(got, row_sums_in_order(boids, 0.2, Rb, range(n)))
    assert not np.array_equal(got, row_sums_in_order(boids, 0.2, Rb, range(n - 1, -1, -1)))


def grid_sums_in_order(x, y, rb, Rb, on, r, band, grouped=True) -> tuple:
    """The cut-off grid's pair sums in plain Python floats, in the order the kernel promises
    (evaluation._near_pairs): cells of side >= r numbered row by row (`_build_grid`), each
    cell's boids in turn, each against the later boids of its own cell, then of the cells
    (1, 0), (-1, 1), (0, 1), (1, 1); a boid's own sums added cell by cell (`grouped`; False:
    once over all its stencil, the negative control). Returns ((n, 5) sums, min Q on, min Q)."""
    from lbcs_mujoco.kernels import evaluation as kernel

    n = len(x)
    order, cell_of, start = (np.zeros(n, np.int64), np.zeros(n, np.int64),
                             np.zeros(2 * n + 17, np.int64))
    nx, ny = kernel._build_grid(n, x, y, r, order, cell_of, start)
    acc = [[0.0] * 5 for _ in range(n)]
    min_q = min_raw = np.inf
    for c in range(nx * ny):
        cx, cy = c % nx, c // nx
        cells = [(c, True)] + [((cy + oy) * nx + cx + ox, False)
                               for ox, oy in ((1, 0), (-1, 1), (0, 1), (1, 1))
                               if 0 <= cx + ox < nx and cy + oy < ny]
        for a in range(int(start[c]), int(start[c + 1])):
            i = int(order[a])
            whole = [0.0] * 5
            for cell, own in cells:
                part = [0.0] * 5
                for bb in range(a + 1 if own else int(start[cell]), int(start[cell + 1])):
                    j = int(order[bb])
                    dx, dy = float(x[i]) - float(x[j]), float(y[i]) - float(y[j])
                    if dx * dx + dy * dy > r * r:
                        continue
                    rs = float(rb[i]) + float(rb[j])
                    q = 0.5 * ((dx * dx + dy * dy) - rs * rs)
                    min_raw = min(min_raw, q)
                    if not on[i] + on[j] > 0:
                        continue
                    min_q = min(min_q, q)
                    inv = 1.0 / q
                    shifted, cq = inv - 2.0 / (r * r - rs * rs), inv * inv
                    if band > 0:
                        t = min(1.0, (r * r - (dx * dx + dy * dy)) * band)
                        t2 = t * t
                        switch = t2 * t * (10.0 + t * (6.0 * t - 15.0))
                        slope = 30.0 * t2 * (1.0 - t) * (1.0 - t)
                        cq = switch * cq + (2.0 * band) * slope * shifted
                        shifted = switch * shifted
                    cdx, cdy = cq * dx, cq * dy
                    for k, term in enumerate((shifted, cdx, cdy, float(Rb[j]) * cdx,
                                              float(Rb[j]) * cdy)):
                        part[k] += term
                    for k, term in enumerate((shifted, -cdx, -cdy, -(float(Rb[i]) * cdx),
                                              -(float(Rb[i]) * cdy))):
                        acc[j][k] += term
                for k in range(5):
                    if grouped:
                        acc[i][k] += part[k]
                    else:
                        whole[k] += part[k]
            if not grouped:
                for k in range(5):
                    acc[i][k] += whole[k]
    return np.array(acc), min_q, min_raw


@pytest.mark.parametrize("shape", ["swarms", "one_row", "one_column", "two_columns"])
def test_cut_off_grid_sums_in_the_promised_order_bit_for_bit(shape):
    """The cut-off grid's pair sums (switched, some boids off) are bit for bit a plain loop in
    the order `_near_pairs` states, on clustered swarms and on grids one row, one column
    and two columns wide (where the stencil's neighbours are missing). Negative control: each
    boid's own sums added once instead of cell by cell differ."""
    from lbcs_mujoco.kernels import evaluation as kernel

    rng = np.random.default_rng(len(shape))
    r, n = 2.0, 160
    if shape == "swarms":
        centres = rng.uniform(5, 45, (8, 2))
        pos = centres[rng.integers(0, 8, n)] + rng.normal(0, 1.2, (n, 2))
    elif shape == "one_row":
        pos = np.column_stack([rng.uniform(0, 60, n), rng.uniform(0, 1.5, n)])
    elif shape == "one_column":
        pos = np.column_stack([rng.uniform(0, 1.5, n), rng.uniform(0, 60, n)])
    else:
        pos = np.column_stack([rng.uniform(0, 3.5, n), rng.uniform(0, 60, n)])
    x, y = pos[:, 0].copy(), pos[:, 1].copy()
    rb, Rb = rng.uniform(0.05, 0.15, n), rng.uniform(0.5, 2.0, n)
    on = (rng.random(n) > 0.1).astype(float)
    band = 1.0 / (r * r - (r - 0.6) ** 2)
    work = (np.zeros(n, np.int64), np.zeros(n, np.int64), np.zeros(2 * n + 17, np.int64),
            np.zeros(n, np.int64), np.zeros(10 * n))
    inv_sum, plain, weighted = np.zeros(n), np.zeros(2 * n), np.zeros(2 * n)
    min_q, min_raw = kernel._near_pairs(n, x, y, rb, Rb, on, r, band, *work, inv_sum, plain,
                                        weighted)
    got = np.column_stack([inv_sum, plain.reshape(n, 2), weighted.reshape(n, 2)])
    want, want_q, want_raw = grid_sums_in_order(x, y, rb, Rb, on, r, band)
    assert (got != 0).any(axis=0).all()  # every sum has close pairs in it
    np.testing.assert_array_equal(got, want)
    assert (min_q, min_raw) == (want_q, want_raw)
    assert not np.array_equal(got, grid_sums_in_order(x, y, rb, Rb, on, r, band, False)[0])


def same_evaluation(a: Evaluation, b: Evaluation) -> bool:
    """Every array and scalar of two evaluations bit for bit."""
    return all(np.array_equal(getattr(a, name), getattr(b, name)) for name in ARRAYS) and \
        (a.L, a.dLdt, a.min_Q_raw) == (b.L, b.dLdt, b.min_Q_raw)


@pytest.mark.parametrize("radius", [None, 2.5])
def test_kept_pair_sums_are_those_of_the_very_same_positions(radius):
    """The pair sums an evaluation keeps (evaluation._boid_terms) serve only the very same
    boid positions: along boid law, barrier check and evaluation calls at one state, at that
    state with one boid moved by one ulp, and back, every evaluation is bit for bit a fresh
    controller's. The kept sums are really used: poisoned in the work after a boid law at a
    state, the evaluation at that state returns the poison. Negative control: the poison with
    the flag forced on at another state shows up too, so the position check is what keeps
    the results right."""
    from lbcs_mujoco.kernels import evaluation as kernel

    scenario = scenario_for("multi", radius)
    controller = CompiledController(scenario)
    cars, boids = random_state(Controller(scenario), scenario, np.random.default_rng(3))
    nudged = boids.copy()
    nudged[4, 1] = np.nextafter(nudged[4, 1], np.inf)
    fresh = {key: CompiledController(scenario).evaluate(cars, b)
             for key, b in (("start", boids), ("nudged", nudged))}
    assert not same_evaluation(fresh["start"], fresh["nudged"])
    for key, b in (("start", boids), ("start", boids), ("nudged", nudged), ("start", boids)):
        controller.boid_velocity(cars, b)
        assert same_evaluation(controller.evaluate(cars, b), fresh[key])
        controller.boid_barriers_hold(cars, b)
        assert same_evaluation(controller.evaluate(cars, b), fresh[key])
    floats, ints = controller.packed
    inv_sum = floats[ints[kernel.W_INV_SUM]:ints[kernel.W_INV_SUM + 1]]
    controller.boid_velocity(cars, boids)
    inv_sum[:] = 1e3
    poisoned = controller.evaluate(cars, boids)
    assert not same_evaluation(poisoned, fresh["start"])
    controller.evaluate(cars, boids)
    inv_sum[:] = 1e3
    ints[kernel.KEPT_AT] = 1
    assert same_evaluation(controller.evaluate(cars, nudged), fresh["nudged"])
    controller.evaluate(cars, boids)
    inv_sum[:] = 1e3
    floats[ints[kernel.W_X] + 4] = nudged[4, 0]  # the control: x, y claimed for `nudged`
    floats[ints[kernel.W_Y] + 4] = nudged[4, 1]
    assert not same_evaluation(controller.evaluate(cars, nudged), fresh["nudged"])


def test_cut_off_grid_coarsens_for_a_sparse_swarm():
    """Boids spread over a 1000 x 1000 workspace with r_c = 1: a grid of cells of side r_c
    would have ~1e6 cells for 4 boids; the grid doubles its cell side to stay small, and the
    close pairs (two pairs here) are still all found."""
    positions = [[10.0, 10.0], [10.5, 10.3], [990.0, 990.0], [990.2, 989.5]]
    scenario = make_scenario(
        workspace={"width": 1000, "height": 1000}, controller={"interaction_radius": 1.0},
        cars=[{"name": "A", "start": [500, 500, 0.0], "target": [600, 500, 0.0]}],
        swarms=[{"name": "bees", "radius": 0.1, "positions": positions}])
    reference, compiled = Controller(scenario), CompiledController(scenario)
    cars, boids = initial_state(scenario)
    ev, ref = compiled.evaluate(cars, boids), reference.evaluate(cars, boids)
    assert ref.in_domain and evaluation_mismatch(ev, ref) == {}
    assert np.isfinite(ev.min_Q_raw)  # the close pairs were found


def broken_states(scenario):
    """(what, cars, boids) for MULTI start states each outside the domain of L by one term."""
    cars = np.zeros((3, 5))
    cars[:, :3] = scenario.cars.start
    boids = scenario.boids.start.copy()
    cases = []
    for what, change in (
            ("speed", lambda x, b: x.__setitem__((1, 3), scenario.cars.v_max[1])),
            ("yaw rate", lambda x, b: x.__setitem__((2, 4), -scenario.cars.w_max[2])),
            ("car wall", lambda x, b: x.__setitem__((0, 0), 0.5)),
            ("cars overlap", lambda x, b: x.__setitem__((1, slice(0, 2)), x[0, :2] + 0.5)),
            ("boid wall", lambda x, b: b.__setitem__((4, 1), 29.9)),
            ("boids overlap", lambda x, b: b.__setitem__(3, b[5] + 0.01)),
            ("boid on a car", lambda x, b: b.__setitem__(2, x[0, :2])),
            ("car not finite", lambda x, b: x.__setitem__((2, 3), np.nan)),
            ("boid not finite", lambda x, b: b.__setitem__((6, 0), np.inf))):
        x, b = cars.copy(), boids.copy()
        change(x, b)
        cases.append((what, x, b))
    return cases


@pytest.mark.parametrize("radius", [None, 2.5])
def test_out_of_domain_states_agree(radius):
    scenario = scenario_for("multi", radius)
    reference, compiled = Controller(scenario), CompiledController(scenario)
    for what, cars, boids in broken_states(scenario):
        ev, ref = compiled.evaluate(cars, boids), reference.evaluate(cars, boids)
        assert not ref.in_domain, what
        assert not ev.in_domain, what
        term = reference.domain_violation(cars, boids)
        assert term is not None and compiled.domain_violation(cars, boids) == term, what
        boid_term = reference.domain_violation(cars, boids, boids_only=True)
        assert compiled.domain_violation(cars, boids, boids_only=True) == boid_term, what
        assert compiled.boid_barriers_hold(cars, boids) == \
            reference.boid_barriers_hold(cars, boids), what
        assert compiled.boid_velocity(cars, boids)[1] == \
            reference.boid_velocity(cars, boids)[1], what
        assert np.isnan(compiled.lyapunov(cars, boids)), what


def test_zero_gain_overlap_is_inside_the_domain_for_both():
    """A boid overlapping a car whose sigma is 0, boids of a beta = 0 swarm overlapping:
    switched-off terms are not part of the domain, yet S_raw and min_Q_raw still show them."""
    scenario = scenario_for("zero_gains", None)
    reference, compiled = Controller(scenario), CompiledController(scenario)
    cars = np.zeros((3, 5))
    cars[:, :3] = scenario.cars.start
    boids = scenario.boids.start.copy()
    bees = np.flatnonzero(scenario.boids.swarm_index == 0)
    boids[bees[0]] = cars[1, :2]  # on car B; sigma = 0 for bees
    boids[bees[2]] = boids[bees[1]] + 0.05  # two bees overlapping; beta = 0 for bees
    ev, ref = compiled.evaluate(cars, boids), reference.evaluate(cars, boids)
    assert ref.in_domain and ev.in_domain
    assert evaluation_mismatch(ev, ref) == {}
    assert ev.S_raw[bees[0], 1] < 0 and ev.min_Q_raw < 0


def test_inputs_are_converted_and_shapes_checked():
    scenario = scenario_for("multi", None)
    reference, compiled = Controller(scenario), CompiledController(scenario)
    cars, boids = random_state(reference, scenario, np.random.default_rng(3))
    frozen = boids.copy()
    frozen.flags.writeable = False
    for x, b in ((cars.tolist(), boids), (cars, frozen), (np.asfortranarray(cars), boids[::1])):
        assert evaluation_mismatch(compiled.evaluate(x, b), reference.evaluate(cars, boids)) == {}
    with pytest.raises(ValueError, match="expected car_state"):
        compiled.evaluate(cars[:2], boids)
    with pytest.raises(ValueError, match="expected car_state"):
        compiled.boid_velocity(cars, boids[:-1])


# -- steppers ---------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["multi", "zero_gains", "one_boid", "no_boids"])
@pytest.mark.parametrize("radius", [None, 2.5])
@pytest.mark.parametrize("mode", ["exact", "paper"])
def test_one_step_matches_numpy(name, radius, mode):
    scenario = scenario_for(name, radius)
    reference, compiled = Controller(scenario, mode), CompiledController(scenario, mode)
    cars, boids = random_state(reference, scenario, np.random.default_rng(4))
    ref_stepper, stepper = IdealStepper(reference), CompiledIdealStepper(compiled)
    for h in (0.01, 0.2):  # the long step splits near the barriers
        ev_ref, ev = reference.evaluate(cars, boids), compiled.evaluate(cars, boids)
        x_ref, b_ref, ev_ref = ref_stepper.step(0.0, cars, boids, ev_ref, h)
        x, b, ev = stepper.step(0.0, cars, boids, ev, h)
        assert relative(x, x_ref) <= TOLERANCE and relative(b, b_ref) <= TOLERANCE
        assert evaluation_mismatch(ev, ev_ref) == {}
        assert stepper.splits == ref_stepper.splits
    boid_ref, boid_stepper = BoidStepper(reference), CompiledBoidStepper(compiled)
    for velocity in (None, compiled.boid_velocity(cars, boids)[0]):
        for h in (0.01, 0.3):
            expected = boid_ref.step(0.0, cars, boids, h, velocity)
            assert relative(boid_stepper.step(0.0, cars, boids, h, velocity), expected) \
                <= TOLERANCE
            assert boid_stepper.splits == boid_ref.splits


def test_steps_split_the_same_way():
    """A car close to its speed bound with a long step: both steppers halve, equally often."""
    scenario = scenario_for("multi", None)
    reference, compiled = Controller(scenario), CompiledController(scenario)
    cars = np.zeros((3, 5))
    cars[:, :3] = scenario.cars.start
    cars[0, 3] = 0.999 * scenario.cars.v_max[0]
    boids = scenario.boids.start.copy()
    ref_stepper, stepper = IdealStepper(reference), CompiledIdealStepper(compiled)
    x_ref, b_ref, _ = ref_stepper.step(0.0, cars, boids, reference.evaluate(cars, boids), 0.5)
    x, b, _ = stepper.step(0.0, cars, boids, compiled.evaluate(cars, boids), 0.5)
    assert ref_stepper.splits > 0 and stepper.splits == ref_stepper.splits
    assert relative(x, x_ref) <= TOLERANCE and relative(b, b_ref) <= TOLERANCE


def test_divergence_names_the_same_term():
    """Starting outside the domain, no halving helps: both raise DivergenceError at the same
    time naming the same term, after the same number of halvings."""
    scenario = scenario_for("multi", None)
    reference, compiled = Controller(scenario), CompiledController(scenario)
    _, cars, boids = broken_states(scenario)[6]  # a boid on car A
    errors, splits = [], []
    for ctrl, cls in ((reference, BoidStepper), (compiled, CompiledBoidStepper)):
        stepper = cls(ctrl)
        with pytest.raises(DivergenceError) as raised:
            stepper.step(1.5, cars, boids, 0.01)
        errors.append((raised.value.t, raised.value.term))
        splits.append(stepper.splits)
    assert errors[0] == errors[1] and errors[0][1] == "boid 2 - car A overlap"
    assert splits[0] == splits[1] > 0
    fast = np.zeros((3, 5))
    fast[:, :3] = scenario.cars.start
    fast[1, 3] = 0.9999 * scenario.cars.v_max[1]
    fast[1, 4] = 0.0
    boids = scenario.boids.start.copy()
    errors = []
    for ctrl, cls in ((reference, IdealStepper), (compiled, CompiledIdealStepper)):
        ev = ctrl.evaluate(fast, boids)
        sigma = ev.sigma.copy()
        sigma[1, 0] += 1e3  # a k1 that drives car B through its speed bound at any step
        with pytest.raises(DivergenceError) as raised:
            cls(ctrl).step(2.0, fast, boids, Evaluation(**{**ev.__dict__, "sigma": sigma}), 0.01)
        errors.append((raised.value.t, raised.value.term))
    assert errors[0] == errors[1] and errors[0][1] == "car B speed bound"


def ode_run(controller, stepper_cls, scenario, steps: int) -> tuple[np.ndarray, int]:
    """The ode loop: evaluate once, then step; (per step cars, boids, L, dL/dt), splits."""
    stepper = stepper_cls(controller)
    cars, boids = initial_state(scenario)
    ev = controller.evaluate(cars, boids)
    rows = []
    for step in range(steps):
        cars, boids, ev = stepper.step(step * scenario.dt, cars, boids, ev, scenario.dt)
        rows.append(np.concatenate([cars.ravel(), boids.ravel(), [ev.L, ev.dLdt]]))
    return np.array(rows), stepper.splits


def boid_run(controller, stepper_cls, scenario, steps: int) -> tuple[np.ndarray, int]:
    """The MuJoCo loop's boid half: cars moved along their heading, boids stepped with the
    evaluation's velocity every other step (the loop's reuse) and without it otherwise."""
    stepper = stepper_cls(controller)
    cars, boids = initial_state(scenario)
    rows = []
    for step in range(steps):
        cars = cars.copy()
        cars[:, 0] += 0.02 * np.cos(cars[:, 2])
        cars[:, 1] += 0.02 * np.sin(cars[:, 2])
        velocity = controller.evaluate(cars, boids).boid_vel if step % 2 else None
        boids = stepper.step(step * scenario.dt, cars, boids, scenario.dt, velocity)
        rows.append(boids.ravel().copy())
    return np.array(rows), stepper.splits


@pytest.mark.parametrize("name, steps", [("paper", 200), ("crossing", 200), ("large_swarm", 15)])
def test_runs_match_numpy(name, steps):
    scenario = load_scenario(REPO / "scenarios" / f"{name}.yaml")
    reference, compiled = Controller(scenario), CompiledController(scenario)
    expected, ref_splits = ode_run(reference, IdealStepper, scenario, steps)
    got, splits = ode_run(compiled, CompiledIdealStepper, scenario, steps)
    assert splits == ref_splits
    assert relative(got, expected) <= RUN_TOLERANCE
    expected, ref_splits = boid_run(reference, BoidStepper, scenario, steps)
    got, splits = boid_run(compiled, CompiledBoidStepper, scenario, steps)
    assert splits == ref_splits
    assert relative(got, expected) <= RUN_TOLERANCE


def test_numpy_held_sigma_stepper_drives_the_compiled_controller():
    """ode.OdePhysics steps a held sigma with integrate.HeldSigmaStepper on whichever
    controller the engine made: on the compiled one it gives the numpy one's step."""
    scenario = scenario_for("multi", None)
    reference, compiled = Controller(scenario), CompiledController(scenario)
    cars, boids = random_state(reference, scenario, np.random.default_rng(8))
    sigma = np.array([[0.3, -0.1], [-0.2, 0.05], [0.1, 0.2]])
    x_ref, b_ref, ev_ref = HeldSigmaStepper(reference).step(0.0, cars, boids, sigma, 0.05)
    x, b, ev = HeldSigmaStepper(compiled).step(0.0, cars, boids, sigma, 0.05)
    assert relative(x, x_ref) <= TOLERANCE and relative(b, b_ref) <= TOLERANCE
    assert evaluation_mismatch(ev, ev_ref) == {}


def test_no_boids_boid_step_returns_the_input():
    scenario = scenario_for("no_boids", None)
    compiled = CompiledController(scenario)
    cars, boids = initial_state(scenario)
    assert CompiledBoidStepper(compiled).step(0.0, cars, boids, 0.01) is boids


# -- determinism, cache, registration ---------------------------------------------------------

DIGEST_SCRIPT = textwrap.dedent("""
    import hashlib, sys
    import numpy as np
    from lbcs_mujoco.kernels import CompiledController, CompiledIdealStepper, CompiledBoidStepper
    from lbcs_mujoco.physics.ode import initial_state
    from lbcs_mujoco.scenario.spec import load_scenario

    def digest(repo):
        digest = hashlib.sha256()
        for name in ("paper", "large_swarm"):
            scenario = load_scenario(repo + "/scenarios/" + name + ".yaml")
            controller = CompiledController(scenario)
            stepper = CompiledIdealStepper(controller)
            boid_stepper = CompiledBoidStepper(controller)
            cars, boids = initial_state(scenario)
            ev = controller.evaluate(cars, boids)
            for step in range(20):
                cars, boids, ev = stepper.step(step * 0.01, cars, boids, ev, 0.01)
                for array in (cars, boids, ev.sigma, ev.boid_vel, ev.f, ev.S_raw,
                              np.array([ev.L, ev.dLdt])):
                    digest.update(np.ascontiguousarray(array).tobytes())
                digest.update(boid_stepper.step(0.0, cars, boids, 0.01).tobytes())
        return digest.hexdigest()

    if __name__ == "__main__":
        print(digest(sys.argv[1]))
""")


def test_bit_identical_across_processes():
    """Two fresh processes (the kernels loaded from the cache) and this one give the same
    bytes for 20 ode steps and boid steps of two bundled scenarios."""
    digests = [subprocess.run([sys.executable, "-c", DIGEST_SCRIPT, str(REPO)],
                              capture_output=True, text=True, timeout=300, check=True
                              ).stdout.strip() for _ in range(2)]
    assert len(digests[0]) == 64 and digests[0] == digests[1]
    namespace: dict = {"__name__": "digest"}
    exec(compile(DIGEST_SCRIPT, "digest", "exec"), namespace)
    assert namespace["digest"](str(REPO)) == digests[0]


def test_cache_dir_choice(tmp_path):
    package = tmp_path / "kernels"
    package.mkdir()
    assert choose_cache_dir(package, {}) is None  # writable: numba's own __pycache__
    assert choose_cache_dir(package, {"NUMBA_CACHE_DIR": "/somewhere"}) == "/somewhere"
    blocked = tmp_path / "a_file"
    blocked.write_text("not a directory")  # nothing can be created below it, even as root
    environ = {"XDG_CACHE_HOME": str(tmp_path / "xdg"), "HOME": str(tmp_path / "home")}
    assert choose_cache_dir(blocked, environ) == str(tmp_path / "xdg" / "lbcs_mujoco" / "numba")
    assert user_cache_dir({"HOME": str(tmp_path / "home")}) == \
        tmp_path / "home" / ".cache" / "lbcs_mujoco" / "numba"


def test_cache_location_is_restored(tmp_path, monkeypatch):
    """A read-only package directory: the kernels decorated inside the block cache into the
    user cache dir; numba's own setting is back afterwards."""
    from numba.core import config

    saved = config.CACHE_DIR
    blocked = tmp_path / "a_file"
    blocked.write_text("")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    with cache_location(blocked):
        assert config.CACHE_DIR == str(tmp_path / "lbcs_mujoco" / "numba"
                                       / f"lbcs_kernels-{kernel_digest(blocked)}")
    assert config.CACHE_DIR == saved


def test_the_cache_folder_follows_every_kernel_file(tmp_path, monkeypatch):
    """numba checks only a function's own file: a change to any kernel file must move the
    cache to a new folder (a stale inlined evaluation would otherwise be loaded)."""
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    package = tmp_path / "kernels"
    package.mkdir()
    (package / "evaluation.py").write_text("x = 1\n")
    (package / "stepping.py").write_text("y = 2\n")
    first = kernel_digest(package)
    assert kernel_digest(package) == first  # negative control: nothing changed, same folder
    (package / "evaluation.py").write_text("x = 3\n")
    assert kernel_digest(package) != first
    (tmp_path / "integration").mkdir()  # a constant the kernels bake in from outside
    second = kernel_digest(package)
    (tmp_path / "integration" / "dopri5.py").write_text("SAFETY = 0.9\n")
    assert kernel_digest(package) != second
    third = kernel_digest(package)
    (tmp_path / "integration" / "runge_kutta.py").write_text("B = (1.0, 2.0, 2.0, 1.0)\n")
    assert kernel_digest(package) != third  # the tableaux the kernels read
    assert kernel_digest(package) == kernel_digest(package)
    with cache_location(package):
        from numba.core import config

        assert config.CACHE_DIR.startswith(str(package / "__pycache__" / "lbcs_kernels-"))


NOTICE_SCRIPT = textwrap.dedent("""
    import sys
    sys.path.insert(0, sys.argv[1])
    from numba import njit, types
    from lbcs_mujoco.kernels.jit import ensure_compiled
    import tiny
    print(ensure_compiled([(tiny.twice, (types.float64,))]) is None)
    print(tiny.twice(2.0))
""")


def test_compile_notice_only_when_compiling(tmp_path):
    """First run with an empty cache: one stderr line with the time; second: silence."""
    (tmp_path / "tiny.py").write_text(
        "from numba import njit\n\n@njit(cache=True)\ndef twice(x):\n    return 2 * x\n")
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}
    runs = [subprocess.run([sys.executable, "-c", NOTICE_SCRIPT, str(tmp_path)], env=env,
                           capture_output=True, text=True, timeout=120, check=True)
            for _ in range(2)]
    first, second = runs
    assert first.stdout.split() == ["False", "4.0"]
    assert first.stderr.count("\n") == 1
    assert first.stderr.startswith("compiling the LbCS kernels (first run, cached afterwards)...")
    assert first.stderr.rstrip().endswith(" s")
    assert second.stdout.split() == ["True", "4.0"] and second.stderr == ""


def test_engine_registered_and_made():
    assert ENGINES == ("numpy", "compiled")
    scenario = scenario_for("multi", None)
    controller, ideal, boid = make_engine(scenario, "compiled")
    assert isinstance(controller, CompiledController)
    assert (ideal, boid) == (CompiledIdealStepper, CompiledBoidStepper)
    controller, ideal, boid = make_engine(scenario, "numpy", mode="paper")
    assert isinstance(controller, Controller) and controller.mode == "paper"
    assert (ideal, boid) == (IdealStepper, BoidStepper)
    with pytest.raises(ValueError, match="engine"):
        make_engine(scenario, "fortran")


def test_controller_attributes_match_the_reference():
    scenario = scenario_for("multi", 2.5)
    reference, compiled = Controller(scenario, "paper"), CompiledController(scenario, "paper")
    for name in ("mode", "interaction_radius", "interaction_width", "m", "n", "car_names",
                 "steering_limit", "max_curvature"):
        assert getattr(compiled, name) == getattr(reference, name)
    np.testing.assert_array_equal(compiled.half_length, reference.half_length)
