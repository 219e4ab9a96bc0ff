"""The compiled per-step glue (kernels/glue.py, issue 11) against the numpy code it stands in
for under `controller.engine: compiled`: the monitor (Monitor.update with its trackers and
steering angle, Monitor.sample), the MuJoCo readout with the checks it folds in (slip,
position-law residual, acceleration tracking), and the contact test; to 1e-12 relative on
random states and along short runs of two bundled scenarios on both backends. Nothing here
times anything.
"""

from __future__ import annotations

import math
from dataclasses import replace
from types import SimpleNamespace

import mujoco
import numpy as np
import pytest
from conftest import REPO, make_scenario
from scipy.spatial import cKDTree

from lbcs_mujoco.kernels import CompiledMonitor, CompiledReadout, any_collision, glue
from lbcs_mujoco.lbcs.field import Controller
from lbcs_mujoco.lbcs.kinematics import steering_angle
from lbcs_mujoco.physics.mujoco_physics import (
    CarReadout,
    ContactLog,
    MujocoPhysics,
    _AccelerationTracker,
    _position_law_residual,
)
from lbcs_mujoco.physics.ode import initial_state
from lbcs_mujoco.physics.scene import ROLE_BOID, ROLE_CHASSIS, ROLE_GROUND, ROLE_WALL, ROLE_WHEEL
from lbcs_mujoco.record.monitor import Monitor, largest_moves
from lbcs_mujoco.report.summary import build_report
from lbcs_mujoco.scenario.spec import load_scenario
from lbcs_mujoco.simulation import Simulation

TOLERANCE = 1e-12

THREE_CARS = dict(
    workspace={"width": 30, "height": 30},
    cars=[{"name": "A", "start": [6, 6, 0.3], "target": [24, 24, 0.5]},
          {"name": "B", "start": [24, 6, 2.0], "target": [6, 24, 1.0], "v_max": 1.5},
          {"name": "C", "start": [15, 26, -1.0], "target": [15, 4, -1.5], "phi_max": 0.5}],
    swarms=[{"name": "bees", "radius": 0.3, "count": 7, "center": [12, 15], "spread": 1.5,
             "seed": 4},
            {"name": "wasps", "radius": 0.5, "count": 5, "center": [18, 15], "spread": 1.5,
             "seed": 5, "gains": {"beta": 0.0, "sigma": 0.0, "eta": [0.1, 0.0, 0.3, 0.4]}}],
)
SCENARIOS = {
    "three_cars": THREE_CARS,  # m > 1, two radii, one swarm's pair terms switched off
    "zero_gains": dict(cars=[{"name": "A", "start": [8, 10, 0.0], "target": [32, 10, 0.0],
                              "gains": {"tau": [0.0, 0.05, 0.0, 0.05], "xi": [0.01, 0.0]}}],
                       swarms=[{"name": "bees", "radius": 0.3, "count": 6, "center": [20, 11],
                                "spread": 1.0, "seed": 1,
                                "gains": {"beta": 0.0, "sigma": 0.0, "gamma": 0.0}}]),
    "one_car": {},  # m = 1, n = 6
    "one_boid": dict(swarms=[{"name": "bees", "radius": 0.3, "positions": [[20.0, 11.5]]}]),
    "no_boids": dict(cars=THREE_CARS["cars"][:2], workspace=THREE_CARS["workspace"], swarms=[]),
}
# The CompiledMonitor's own buffers, beyond the reference's fields.
OWN_FIELDS = {"_moves",
              "_acc", "_counts", "_params", "_sp", "_boid_radius", "_no_command", "_steer",
              "_neighbours"}


def mismatches(got: object, want: object, path: str = "", own: frozenset = frozenset(),
               tol: float = TOLERANCE, floor: float = 0.0) -> list[str]:
    """Where `got` differs from `want` by more than tol * max(|got|, |want|, floor) (NaN
    equals NaN, infinities must match): objects field by field (vars; `own` names fields only
    `got` may have), dicts key by key, sequences item by item, arrays element by element."""
    def recurse(a: object, b: object, where: str, own_fields: frozenset = frozenset()
                ) -> list[str]:
        return mismatches(a, b, where, own_fields, tol, floor)

    if isinstance(want, np.ndarray) or isinstance(got, np.ndarray):
        a, b = np.asarray(got), np.asarray(want)
        if a.shape != b.shape or a.dtype.kind != b.dtype.kind:
            return [f"{path}: {a.shape} {a.dtype} vs {b.shape} {b.dtype}"]
        if a.dtype.kind not in "fc":
            return [] if np.array_equal(a, b) else [f"{path}: {a} vs {b}"]
        same = (np.isnan(a) & np.isnan(b)) | (a == b)
        with np.errstate(invalid="ignore"):  # inf - inf: `same` has them
            scale = np.maximum(np.maximum(np.abs(a), np.abs(b)), floor)
            close = np.abs(a - b) <= tol * scale
        return [] if np.all(same | close) else [f"{path}: {a} vs {b}"]
    if isinstance(want, float | int) and not isinstance(want, bool) \
            and isinstance(got, float | int) and not isinstance(got, bool):
        return recurse(np.array(float(got)), np.array(float(want)), path)
    if isinstance(want, dict) and isinstance(got, dict):
        if set(got) - own != set(want):
            return [f"{path}: keys {sorted(set(got) - own)} vs {sorted(want)}"]
        return [m for key in want for m in recurse(got[key], want[key], f"{path}.{key}")]
    if isinstance(want, list | tuple) and isinstance(got, list | tuple):
        if len(got) != len(want):
            return [f"{path}: {len(got)} items vs {len(want)}"]
        return [m for i, (a, b) in enumerate(zip(got, want, strict=True))
                for m in recurse(a, b, f"{path}[{i}]")]
    if hasattr(want, "__dict__") and hasattr(got, "__dict__") and not callable(want):
        return [] if got is want else recurse(vars(got), vars(want), path, own)
    return [] if got == want else [f"{path}: {got!r} vs {want!r}"]


def monitor_mismatches(got: Monitor, want: Monitor) -> list[str]:
    """Every field (the trackers' too) and every summary of two monitors."""
    final = np.column_stack([want.scenario.cars.target, np.zeros((want.scenario.cars.count, 2))])
    summaries = [(got.car_summary(final), want.car_summary(final)),
                 (got.boid_summary(), want.boid_summary()),
                 (got.motion.summary(), want.motion.summary()),
                 (got.steering.summary(), want.steering.summary()),
                 (got.lyapunov.summary(), want.lyapunov.summary())]
    found = mismatches(got, want, "monitor", frozenset(OWN_FIELDS))
    for i, (a, b) in enumerate(summaries):
        found += mismatches(a, b, f"summary{i}")
    return found


def random_states(scenario, rng: np.random.Generator, steps: int):
    """(t, cars, boids, command) along `steps` random control steps: cars anywhere in (and a
    little beyond) the workspace, some parked on their target, some stopped (|v| below the
    steering hold speed, or 0), boids scattered about their start, some commands not finite;
    t advances by dt, sometimes not at all."""
    m, n = scenario.cars.count, scenario.boids.count
    cars = scenario.cars
    t = 0.0
    for step in range(steps):
        state = np.zeros((m, 5))
        state[:, 0] = rng.uniform(-0.5, scenario.width + 0.5, m)
        state[:, 1] = rng.uniform(-0.5, scenario.height + 0.5, m)
        park = rng.random(m) < 0.3
        state[park, :2] = cars.target[park, :2] + rng.normal(0, 0.2, (park.sum(), 2))
        state[:, 2] = rng.uniform(-4, 4, m)
        state[:, 3] = rng.uniform(-1.2, 1.2, m) * cars.v_max
        slow = rng.random(m) < 0.25
        state[slow, 3] = rng.choice([0.0, 5e-4, -0.02, 0.04], slow.sum())
        state[:, 4] = rng.uniform(-1.5, 1.5, m) * cars.w_max
        boids = scenario.boids.start + rng.normal(0, 0.5, (n, 2))
        command = rng.normal(0, 1, (m, 2))
        if step % 7 == 3:
            command[rng.integers(m), rng.integers(2)] = np.nan
        if step % 5 != 4:
            t += scenario.dt
        yield t, state, boids, command


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_monitor_matches_reference_on_random_states(name):
    scenario = make_scenario(**SCENARIOS[name])
    controller = Controller(scenario)
    reference, by_update, by_observe = Monitor(scenario), CompiledMonitor(scenario), \
        CompiledMonitor(scenario)
    rng = np.random.default_rng(list(SCENARIOS).index(name))
    was_inside = False
    for t, cars, boids, command in random_states(scenario, rng, 60):
        ev = controller.evaluate(cars, boids)
        steer = steering_angle(cars, scenario.cars.wheelbase)
        reference.update(t, cars, boids, steer, ev)
        reference.lyapunov.update(t, ev.L, ev.dLdt)
        by_update.update(t, cars, boids, steer, ev)
        by_update.lyapunov.update(t, ev.L, ev.dLdt)
        got_steer, finite = by_observe.observe(t, cars, boids, ev, command)
        by_observe.lyapunov.update(t, ev.L, ev.dLdt)
        assert mismatches(got_steer, steer, "steer") == []
        assert finite == bool(np.all(np.isfinite(command)))
        reference.sample(boids)
        by_update.sample(boids)
        by_observe.sample(boids)
        was_inside |= bool(np.isfinite(reference.inside_since).any())
    assert monitor_mismatches(by_update, reference) == []
    assert monitor_mismatches(by_observe, reference) == []
    # The states reached the branches: a car parked inside its tolerance, stopped, at or
    # beyond phi_max, too close to something; a car outside a wall.
    assert was_inside
    assert (reference.steering.at_limit > 0).any() and (reference.motion.stall_time > 0).any()
    assert (reference.min_clearance_walls < 0).any()


def test_monitor_overlap_episodes_match_reference():
    """Boid-boid and boid-wall overlaps open, continue and close episodes the same way: the
    compiled call hands them to the reference's scan."""
    scenario = make_scenario(swarms=[{"name": "bees", "radius": 0.3, "positions": [
        [10.0, 14.0], [12.0, 14.0], [14.0, 14.0], [16.0, 14.0]]}])
    controller = Controller(scenario)
    reference, compiled = Monitor(scenario), CompiledMonitor(scenario)
    cars = np.array([[8.0, 10.0, 0.0, 0.5, 0.0]])
    apart = scenario.boids.start.copy()
    overlap = apart.copy()
    overlap[1] = overlap[0] + [0.4, 0.0]  # two boids of radius 0.3 overlap by 0.2
    on_wall = overlap.copy()
    on_wall[2] = [0.2, 5.0]  # a boid of radius 0.3 through the left wall
    on_top = apart.copy()
    on_top[0] = [10.0, 19.8]  # the first boid through the top wall
    for step, boids in enumerate([apart, overlap, overlap, on_wall, apart, overlap, apart,
                                  on_top, apart]):
        ev = controller.evaluate(cars, boids)
        steer = steering_angle(cars, scenario.cars.wheelbase)
        reference.update(step * 0.01, cars, boids, steer, ev)
        compiled.update(step * 0.01, cars, boids, steer, ev)
        assert compiled._overlapping == reference._overlapping
    assert len(reference.boid_overlaps) == 4  # two boid-boid episodes, two boid-wall
    assert monitor_mismatches(compiled, reference) == []


@pytest.mark.parametrize("n", [1, 2, 5, 9, 10, 40, 300])
def test_sample_matches_the_kd_tree(n):
    """The grid's k nearest neighbours give the KD-tree's clearance, mixed radii and
    overlapping boids included, for boids spread out, in tight clusters and on a line; a
    non-finite position folds nothing in either."""
    rng = np.random.default_rng(n)
    columns = math.ceil(math.sqrt(n))
    side = 2.0 * columns + 2
    lattice = [[2.0 + 2 * (i % columns), 2.0 + 2 * (i // columns)] for i in range(n)]
    swarms = [{"name": "s0", "radius": 0.3, "positions": lattice[:n - n // 2]}]
    if n // 2:
        swarms.append({"name": "s1", "radius": 0.6, "positions": lattice[n - n // 2:]})
    scenario = make_scenario(workspace={"width": side + 30, "height": side},
                             cars=[{"name": "A", "start": [side + 15, side / 2, 0.0],
                                    "target": [side + 25, side / 2, 0.0]}], swarms=swarms)
    reference, compiled = Monitor(scenario), CompiledMonitor(scenario)
    centres = rng.uniform(0, side, (3, 2))
    spreads = [rng.uniform(0, side, (n, 2)),  # overlaps allowed: sample only measures
               centres[rng.integers(3, size=n)] + rng.normal(0, 0.5, (n, 2)),
               np.column_stack([rng.uniform(0, side, n), np.full(n, side / 2)])]
    for boids in spreads * 2:
        boids = boids + rng.normal(0, 0.05, boids.shape)
        reference.sample(boids)
        compiled.sample(boids)
        assert mismatches(compiled.boid_min_clearance_boids,
                          reference.boid_min_clearance_boids) == []
    broken = boids.copy()
    broken[-1, 0] = np.nan
    before = compiled.boid_min_clearance_boids
    reference.sample(broken - 1.0)
    compiled.sample(broken - 1.0)
    assert compiled.boid_min_clearance_boids == before == reference.boid_min_clearance_boids
    assert math.isfinite(before) == (n >= 2)


@pytest.mark.parametrize("seed", range(8))
def test_a_sample_of_equal_radii_is_the_closest_pair_bit_for_bit(seed):
    """Boids of one radius: the closest pair's clearance is the k nearest neighbours' on the
    grid to the last bit (spread out, clustered, on a vertical line, on a coarse lattice with
    ties and coincident boids), and the KD-tree's within TOLERANCE; the 1000-boid scenes'
    start states too. One radius a ulp larger takes the grid of the k nearest, still equal."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 400))
    layouts = [rng.uniform(0, 50, (n, 2)),
               rng.uniform(0, 30, (3, 2))[rng.integers(3, size=n)] + rng.normal(0, 0.3, (n, 2)),
               np.column_stack([np.full(n, 5.0), rng.uniform(0, 50, n)]),
               np.round(rng.uniform(0, 10, (n, 2)), 1)]
    for name in ("large_swarm.yaml", "challenge/crowd_1000.yaml"):
        layouts.append(initial_state(load_scenario(REPO / "scenarios" / name))[1])
    for positions in layouts:
        count = len(positions)
        k = min(count, 9) - 1
        dist, clear = np.empty(k), np.empty(k)
        radius = np.full(count, rng.uniform(0.05, 0.5))
        got = glue.nearest_clearance(positions, radius, k, dist, clear)
        assert got == glue._knn_clearance(positions, radius, k, dist, clear)
        distance, _ = cKDTree(positions).query(positions, k=k + 1)
        assert mismatches(got, float((distance[:, 1:] - 2 * radius[0]).min())) == []
        uneven = radius.copy()
        uneven[-1] = np.nextafter(uneven[-1], 1.0)
        assert glue.nearest_clearance(positions, uneven, k, dist, clear) == \
            glue._knn_clearance(positions, uneven, k, dist, clear)


@pytest.mark.parametrize("seed", range(30))
def test_sample_counts_only_the_k_nearest(seed):
    """Two big boids 1.2 apart, each with eight small ones at 1.0 on its far side: each big
    boid is the other's ninth nearest, so the big pair, the closest by clearance, is not in
    the KD-tree's answer; the grid must find every one of the eight and skip the pair too
    (a missed neighbour lets the big pair in). Small boids farther out change the grid."""
    rng = np.random.default_rng(seed)
    half = np.linspace(np.pi / 2, 3 * np.pi / 2, 8)
    far_side = np.column_stack([np.cos(half), np.sin(half)])  # around A, away from B
    gap = 1.2
    positions = np.vstack([[0.0, 0.0], [gap, 0.0], far_side, [gap, 0.0] - far_side])
    extra = rng.uniform(-6, 6, (rng.integers(0, 30), 2))
    extra = extra[np.minimum(np.linalg.norm(extra, axis=1),
                             np.linalg.norm(extra - [gap, 0.0], axis=1)) > 1.5]
    positions = np.vstack([positions, extra])
    n = len(positions)
    turn = rng.uniform(0, 2 * np.pi)
    rotation = np.array([[np.cos(turn), -np.sin(turn)], [np.sin(turn), np.cos(turn)]])
    positions = positions @ rotation.T + 10 + rng.normal(0, 0.01, (n, 2))
    scenario = make_scenario(workspace={"width": 60, "height": 40}, swarms=[
        {"name": "big", "radius": 2.0, "positions": [[10.0, 4.0], [20.0, 4.0]]},
        {"name": "small", "radius": 0.01,
         "positions": [[4.0 + 0.5 * (i % 40), 30.0 + 0.5 * (i // 40)] for i in range(n - 2)]}],
        cars=[{"name": "A", "start": [45, 10, 0.0], "target": [55, 10, 0.0]}])
    reference, compiled = Monitor(scenario), CompiledMonitor(scenario)
    reference.sample(positions)
    compiled.sample(positions)
    radius = scenario.boids.radius
    gaps = np.linalg.norm(positions[:, None] - positions[None], axis=2)
    clearance = gaps - (radius[:, None] + radius[None])
    all_pairs = clearance[np.triu_indices(n, 1)].min()
    assert reference.boid_min_clearance_boids > all_pairs + 1.0
    assert mismatches(compiled.boid_min_clearance_boids,
                      reference.boid_min_clearance_boids) == []


def random_mujoco_state(data: mujoco.MjData, scene, rng: np.random.Generator) -> None:
    """Random poses (unit quaternions) and velocities of every car's free joint."""
    for a, d in zip(scene.qpos_adr, scene.dof_adr, strict=True):
        quaternion = rng.normal(size=4)
        data.qpos[a:a + 3] = rng.normal(0, 3, 3)
        data.qpos[a + 3:a + 7] = quaternion / np.linalg.norm(quaternion)
        data.qvel[d:d + 6] = rng.normal(0, 1, 6)


@pytest.mark.parametrize("name", ["paper", "crossing"])
def test_readout_matches_reference_on_random_states(name):
    """CompiledReadout.read against CarReadout.read followed by MujocoPhysics' folding
    (observe's max slip and residual, the acceleration tracker), over successive reads (the
    yaw unwrapping carries over) including yaw jumps across +-pi; a non-finite qpos reads and
    folds nothing."""
    scenario = load_scenario(REPO / "scenarios" / f"{name}.yaml")
    physics = MujocoPhysics(scenario, Controller(scenario), 10)
    scene, data, m = physics.scene, physics.data, scenario.cars.count
    half = scenario.cars.length / 2
    reference = CarReadout(scene, scenario.cars.start[:, 2])
    want = {"max_slip": np.zeros(m), "max_residual": np.zeros(m),
            "accel": _AccelerationTracker(m)}
    got = {"max_slip": np.zeros(m), "max_residual": np.zeros(m),
           "accel": _AccelerationTracker(m)}
    compiled = CompiledReadout(CarReadout(scene, scenario.cars.start[:, 2]), half,
                               got["max_slip"], got["max_residual"], got["accel"])
    rng = np.random.default_rng(3)
    previous, turned = None, 0.0
    for step in range(40):
        random_mujoco_state(data, scene, rng)
        sigma = rng.normal(0, 1, (m, 2))
        state, slip = reference.read(data)
        np.maximum(want["max_slip"], np.abs(slip), out=want["max_slip"])
        residual = _position_law_residual(reference.centre_velocity(data), state, half)
        np.maximum(want["max_residual"], residual, out=want["max_residual"])
        if previous is not None:
            want["accel"].update(previous, state, sigma, 0.01)
        got_state, got_slip = compiled.read(data, previous, None if previous is None else sigma,
                                            0.01)
        assert mismatches(got_state, state, f"state {step}") == []
        assert mismatches(got_slip, slip, f"slip {step}") == []
        previous, turned = state, max(turned, np.abs(reference.theta).max())
    assert mismatches(compiled.theta, reference.theta) == []
    assert turned > 2 * math.pi  # the unwrapping was exercised
    assert mismatches(got, want) == []
    data.qpos[3] = np.inf
    frozen = {key: np.copy(value) for key, value in vars(got["accel"]).items()}
    theta, slip_max = compiled.theta.copy(), got["max_slip"].copy()
    assert compiled.read(data, previous, sigma, 0.01) is None
    assert np.array_equal(compiled.theta, theta) and np.array_equal(got["max_slip"], slip_max)
    assert mismatches(vars(got["accel"]), frozen) == []


def test_contact_test_matches_the_numpy_scan():
    """ContactLog with the compiled test of the common case logs the same episodes as the
    numpy scan, over a scripted sequence of contacts (wheel-ground only, a chassis-wall
    episode opening, deepening and closing, a chassis-boid one, none at all)."""
    scenario = load_scenario(REPO / "scenarios" / "crossing.yaml")
    scene = MujocoPhysics(scenario, Controller(scenario), 10).scene
    role = np.asarray(scene.geom_role)

    def geom(kind: int, which: int = 0) -> int:
        return int(np.flatnonzero(role == kind)[which])

    ground, wheel, chassis = geom(ROLE_GROUND), geom(ROLE_WHEEL), geom(ROLE_CHASSIS)
    wall, boid = geom(ROLE_WALL), geom(ROLE_BOID)
    wheels = [(wheel, ground), (geom(ROLE_WHEEL, 1), ground)]
    script = [wheels, [*wheels, (wall, chassis)], [(chassis, wall), *wheels], wheels, [],
              [*wheels, (boid, chassis), (wall, chassis)], [(boid, chassis)], [], wheels]
    logs = ContactLog(scene), ContactLog(scene, any_collision)
    for step, pairs in enumerate(script):
        geoms = np.array(pairs, dtype=np.int32).reshape(-1, 2)
        data = SimpleNamespace(ncon=len(pairs), contact=SimpleNamespace(
            geom=geoms, dist=-0.01 * (step + 1) * np.ones(len(pairs))))
        expected = any(role[a] != ROLE_GROUND and role[b] != ROLE_GROUND for a, b in pairs)
        assert any_collision(geoms, np.asarray(role != ROLE_GROUND)) == expected
        for log in logs:
            log.update(step * 0.002, data)
        assert logs[1]._open.keys() == logs[0]._open.keys()
    assert len(logs[0].events) == 3
    assert mismatches(logs[1].events, logs[0].events) == []


class TeeMonitor:
    """Drives a Simulation as monitor.Monitor does, and hands every call to a CompiledMonitor
    too, whose steering angle and command check must agree at every step."""

    def __init__(self, scenario, rise_tolerance: float | None = None) -> None:
        self.reference = Monitor(scenario, rise_tolerance)
        self.compiled = CompiledMonitor(scenario, rise_tolerance)
        self.lyapunov = self.reference.lyapunov  # not compiled: the Simulation updates it
        self.compiled.lyapunov = self.lyapunov
        self.speeds = self.compiled.speeds = self.reference.speeds

    def track_speeds(self, t, cars_before, cars_after, boids_before, boids_after):
        arrays = [np.asarray(a, dtype=float) for a in (cars_before, cars_after, boids_before,
                                                       boids_after)]
        expected, got = largest_moves(*arrays), np.empty(3)
        glue.largest_moves(*arrays, got)
        assert (got[0], int(got[1]), got[2]) == expected, t
        self.reference.track_speeds(t, cars_before, cars_after, boids_before, boids_after)

    def observe(self, t, car_state, boid_pos, ev, command):
        steer = steering_angle(car_state, self.reference.scenario.cars.wheelbase)
        self.reference.update(t, car_state, boid_pos, steer, ev)
        got, finite = self.compiled.observe(t, car_state, boid_pos, ev, command)
        assert mismatches(got, steer, f"steer at {t}") == []
        assert finite == bool(np.all(np.isfinite(command)))
        return steer, finite

    def sample(self, boid_pos) -> None:
        self.reference.sample(boid_pos)
        self.compiled.sample(boid_pos)


def engine_scenario(name: str, engine: str = "compiled", duration: float = 2.0):
    scenario = load_scenario(REPO / "scenarios" / f"{name}.yaml")
    return replace(scenario, duration=duration,
                   controller=replace(scenario.controller, engine=engine))


def shadow_run(name: str, backend: str):
    """2 s of a bundled scenario driven by the numpy glue (on the compiled LbCS kernels),
    with the compiled glue fed the same calls alongside: the monitor (TeeMonitor), and on
    MuJoCo a CompiledReadout after every control period (its state checked against the
    reference's there) and a ContactLog with the compiled test after every physics step.
    Returns (result, the compiled monitor, the MuJoCo shadow's arrays or None)."""
    sim = Simulation(engine_scenario(name), backend)
    sim._monitor_class, sim._monitor_observes = TeeMonitor, True
    shadow = None
    if backend == "mujoco":
        physics = sim._physics
        physics.engine = "numpy"
        sim.reset()
        m, scenario = sim.scenario.cars.count, sim.scenario
        shadow = {"max_slip": np.zeros(m), "max_residual": np.zeros(m),
                  "accel": _AccelerationTracker(m),
                  "contacts": ContactLog(physics.scene, any_collision)}
        readout = CompiledReadout(CarReadout(physics.scene, scenario.cars.start[:, 2]),
                                  scenario.cars.length / 2, shadow["max_slip"],
                                  shadow["max_residual"], shadow["accel"])
        readout.read(physics.data, None, None, 0.0)
        advance, update = physics.advance, physics.contacts.update

        def shadowed_advance(t, car_state, boid_pos, ev, sigma, continuous):
            out = advance(t, car_state, boid_pos, ev, sigma, continuous)
            state, slip = readout.read(physics.data, car_state, sigma, scenario.dt)
            assert mismatches([state, slip], [out[0], physics.slip], f"readout at {t}") == []
            return out

        def shadowed_update(t, data):
            update(t, data)
            shadow["contacts"].update(t, data)

        physics.advance, physics.contacts.update = shadowed_advance, shadowed_update
    else:
        sim.reset()
    while not sim.done:
        sim.step(n=50)
    result = sim.result(compute_reference=False)
    assert result.complete
    return result, sim.monitor.compiled, shadow


@pytest.mark.parametrize("backend", ["ode", "mujoco"])
@pytest.mark.parametrize("name", ["crossing", "paper"])
def test_compiled_glue_shadows_a_run(name, backend):
    """Along 2 s of a bundled scenario, the compiled glue fed what the numpy glue is fed ends
    with every Monitor field and summary, every MuJoCo check (slip, residual, acceleration
    tracking, contacts) and the report (its per-car rows included) the same to 1e-12."""
    result, compiled, shadow = shadow_run(name, backend)
    reference = result.monitor.reference
    assert monitor_mismatches(compiled, reference) == []
    physics = result.physics
    if shadow is not None:
        physics = {**physics, "collisions": shadow["contacts"].events,
                   "max_lateral_slip": shadow["max_slip"].tolist(),
                   "details": {**physics["details"],
                               "max_position_law_residual": shadow["max_residual"].tolist(),
                               "acceleration_tracking": shadow["accel"].summary()}}
        assert mismatches(physics, result.physics) == []
        assert min(result.physics["max_lateral_slip"]) > 0
    got = build_report(replace(result, monitor=compiled, physics=physics))
    want = build_report(replace(result, monitor=reference))
    assert mismatches(got, want, "report") == []
    assert want["cars"][0]["path_length"] > 0.1  # the cars moved


@pytest.mark.parametrize("backend", ["ode", "mujoco"])
@pytest.mark.parametrize("name", ["crossing", "paper"])
def test_compiled_glue_drives_runs_like_the_numpy_glue(name, backend):
    """The Simulation on the compiled glue against the same one on the numpy glue (both on
    the compiled LbCS kernels): the monitor, the recorded arrays, the physics section and the
    report agree to 1e-12 on ode, where the glue only observes. On MuJoCo the readout feeds
    the controller, so its last-bit differences (numpy's SIMD atan2) travel along the
    trajectory: 1e-9 of max(1, |value|) there."""
    tolerance = {"tol": 1e-12} if backend == "ode" else {"tol": 1e-9, "floor": 1.0}
    runs = []
    for reference_glue in (False, True):
        sim = Simulation(engine_scenario(name), backend)
        if reference_glue:
            sim._monitor_class, sim._monitor_observes = Monitor, False
            if backend == "mujoco":
                sim._physics.engine = "numpy"
            sim.reset()
        while not sim.done:
            sim.step(n=50)
        runs.append((sim, sim.result(compute_reference=False)))
    (sim, result), (ref_sim, ref) = runs
    assert type(sim.monitor) is CompiledMonitor and type(ref_sim.monitor) is Monitor
    if backend == "mujoco":
        assert sim._physics._compiled_readout is not None
        assert sim._physics.contacts._any_collision is any_collision
        assert ref_sim._physics._compiled_readout is None
    found = mismatches(sim.monitor, ref_sim.monitor, "monitor", frozenset(OWN_FIELDS),
                       **tolerance)
    found += mismatches(vars(result.trajectory), vars(ref.trajectory), "trajectory", **tolerance)
    found += mismatches(result.extra_arrays, ref.extra_arrays, "extra", **tolerance)
    found += mismatches(result.physics, ref.physics, "physics", **tolerance)
    report, ref_report = build_report(result), build_report(ref)
    del report["timing"], ref_report["timing"]
    found += mismatches(report, ref_report, "report", **tolerance)
    assert found == []


def test_numpy_engine_keeps_the_numpy_glue():
    scenario = replace(make_scenario(), controller=replace(make_scenario().controller,
                                                           engine="numpy"))
    sim = Simulation(scenario, "mujoco")
    assert type(sim.monitor) is Monitor
    assert sim._physics._compiled_readout is None and sim._physics.contacts._any_collision \
        is None


def test_negative_control_the_comparison_fails():
    """The comparisons above can fail: one state off by 1e-9 in one car's x (seen in the
    path length and its summary), and a field only the reference has (an accumulator added
    to Monitor that the compiled one would miss)."""
    scenario = make_scenario(**SCENARIOS["three_cars"])
    controller = Controller(scenario)
    reference, twin, moved = Monitor(scenario), CompiledMonitor(scenario), \
        CompiledMonitor(scenario)
    for step, (t, cars, boids, _) in enumerate(random_states(scenario,
                                                             np.random.default_rng(9), 5)):
        ev = controller.evaluate(cars, boids)
        steer = steering_angle(cars, scenario.cars.wheelbase)
        reference.update(t, cars, boids, steer, ev)
        twin.update(t, cars, boids, steer, ev)
        off = cars.copy()
        off[0, 0] += 1e-9 if step == 2 else 0.0
        moved.update(t, off, boids, steer, ev)
    assert monitor_mismatches(twin, reference) == []
    found = monitor_mismatches(moved, reference)
    assert any("path_length" in line for line in found)
    assert any("summary" in line for line in found)
    reference.new_accumulator = np.zeros(3)
    assert any("keys" in line for line in monitor_mismatches(twin, reference))
