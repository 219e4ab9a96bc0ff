"""The composed MuJoCo scene: masses, resting contacts, bitmasks, actuator response, export."""

from __future__ import annotations

import copy
import dataclasses
from pathlib import Path

import mujoco
import numpy as np
import pytest

from lbcs_mujoco.physics import scene as lm
from lbcs_mujoco.scenario.spec import Scenario, load_scenario, parse_scenario

REPO = Path(__file__).resolve().parents[1]

TWO_CARS = """
name: two_cars
workspace: {width: 20, height: 12}
time: {duration: 5, dt: 0.01}
cars:
  - {name: A, start: [4, 4, 0.3], target: [16, 8, 0.0]}
  - name: B
    start: [14, 8, -2.0]
    target: [4, 4, 0.0]
    length: 2.0
    width: 1.0
    wheelbase: 1.5
    mass: 1.7
swarms:
  - {name: bees, radius: 0.3, positions: [[10, 6], [10, 7]]}
  - {name: wasps, radius: 0.4, positions: [[7, 2]]}
"""


def _front(scenario: Scenario, front_wheels: str) -> Scenario:
    return dataclasses.replace(scenario, physics=dataclasses.replace(
        scenario.physics, front_wheels=front_wheels))


@pytest.fixture(scope="module")
def single() -> Scenario:
    return load_scenario(REPO / "scenarios" / "single_car.yaml")


@pytest.fixture(scope="module")
def two() -> Scenario:
    return parse_scenario(TWO_CARS, "test.yaml")


@pytest.fixture(scope="module")
def single_scene(single: Scenario) -> lm.SceneModel:
    return lm.build_scene(single)


@pytest.fixture(scope="module")
def two_scene(two: Scenario) -> lm.SceneModel:
    return lm.build_scene(two)


def _settled(scene: lm.SceneModel, seconds: float = 1.0) -> mujoco.MjData:
    data = mujoco.MjData(scene.model)
    for _ in range(round(seconds / scene.model.opt.timestep)):
        mujoco.mj_step(scene.model, data)
    return data


def _contacts(scene: lm.SceneModel, data: mujoco.MjData) -> list[tuple[int, int]]:
    return [(int(c.geom1), int(c.geom2)) for c in data.contact[:data.ncon]]


# ---------------------------------------------------------------------------------------------
# Composition


@pytest.mark.parametrize("front_wheels", ["caster", "steered"])
def test_scene_compiles_with_indices(two: Scenario, front_wheels: str) -> None:
    scene = lm.build_scene(_front(two, front_wheels))
    model = scene.model
    assert scene.car_names == ("A", "B")
    assert model.nmocap == 3 and list(scene.boid_mocap) == [0, 1, 2]
    assert model.jnt_type[model.body_jntadr[scene.chassis_body]].tolist() == [
        mujoco.mjtJoint.mjJNT_FREE] * 2
    assert model.actuator_trntype[scene.drive_actuator].tolist() == [mujoco.mjtTrn.mjTRN_SITE] * 2
    np.testing.assert_array_equal(model.actuator_gear[scene.drive_actuator],
                                  [[1, 0, 0, 0, 0, 0]] * 2)
    np.testing.assert_array_equal(model.actuator_gear[scene.steer_actuator],
                                  [[0, 0, 0, 0, 0, 1]] * 2)
    assert not model.actuator_ctrllimited[scene.drive_actuator].any()
    assert not model.actuator_ctrllimited[scene.steer_actuator].any()
    assert (scene.steer_servo >= 0).all() == (front_wheels == "steered")
    for k in range(2):
        owned = np.flatnonzero(scene.car_geom_car_index == k)
        assert sorted(owned) == sorted([scene.chassis_geom[k], *scene.wheel_geoms[k]])
    assert (scene.geom_boid_index[scene.boid_geoms] == np.arange(3)).all()
    assert (scene.geom_role >= 0).all()
    # The start pose is the scenario's, resting on the wheels.
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    for k in range(2):
        x, y, theta = two.cars.start[k]
        np.testing.assert_allclose(data.site_xpos[scene.centre_site[k], :2], [x, y], atol=1e-12)
        heading = data.xmat[scene.chassis_body[k]].reshape(3, 3)[:, 0]
        np.testing.assert_allclose(heading, [np.cos(theta), np.sin(theta), 0], atol=1e-12)
        rear = data.site_xpos[scene.rear_axle_site[k]] - data.site_xpos[scene.centre_site[k]]
        np.testing.assert_allclose(rear[:2], -two.cars.length[k] / 2 * heading[:2], atol=1e-12)
    with pytest.raises(TypeError):
        lm.build_scene("scenarios/single_car.yaml")  # type: ignore[arg-type]


def test_walls_inner_faces_on_workspace_edges(two_scene: lm.SceneModel, two: Scenario) -> None:
    model = two_scene.model
    pos, size = model.geom_pos[two_scene.wall_geoms], model.geom_size[two_scene.wall_geoms]
    left, bottom, right, top = pos[:, :2] + np.array([[1, 0], [0, 1], [-1, 0], [0, -1]]) * (
        size[:, :2])
    assert left[0] == 0 and bottom[1] == 0
    assert right[0] == two.width and top[1] == two.height


def test_car_spec_rejects_bad_sizes() -> None:
    with pytest.raises(ValueError, match="wheelbase"):
        lm.load_car_spec(1.0, 1.0, 1.5, 1.0)
    with pytest.raises(ValueError, match="mass"):
        lm.load_car_spec(1.6, 1.2, 1.6, -1.0)
    with pytest.raises(ValueError, match="front_wheels"):
        lm.load_car_spec(1.6, 1.2, 1.6, 1.0, front_wheels="tank")


# ---------------------------------------------------------------------------------------------
# Mass properties


def test_mass_equals_scenario_and_com_is_centre(two_scene: lm.SceneModel, two: Scenario) -> None:
    mass, inertia = lm.car_mass_properties(two_scene)
    np.testing.assert_allclose(mass, two.cars.mass, rtol=0, atol=1e-9)
    # Car B (longer, heavier, P < L) has more inertia; its wheels are compensated.
    assert inertia[1] > inertia[0] > 0
    data = mujoco.MjData(two_scene.model)
    mujoco.mj_forward(two_scene.model, data)
    for k in range(2):
        np.testing.assert_allclose(data.subtree_com[two_scene.chassis_body[k]][:2],
                                   data.site_xpos[two_scene.centre_site[k]][:2], atol=1e-9)


def test_mass_properties_follow_length_and_mass(single: Scenario) -> None:
    def props(**car: float) -> tuple[float, float]:
        cars = dataclasses.replace(single.cars, **{k: np.array([v]) for k, v in car.items()})
        mass, inertia = lm.car_mass_properties(lm.build_scene(
            dataclasses.replace(single, cars=cars)))
        return float(mass[0]), float(inertia[0])

    m0, i0 = props()
    m1, i1 = props(length=2.0, wheelbase=2.0)
    m2, i2 = props(mass=2.5)
    assert m0 == pytest.approx(1.0, abs=1e-9) and m1 == pytest.approx(1.0, abs=1e-9)
    assert m2 == pytest.approx(2.5, abs=1e-9)
    assert i1 > i0 * 1.3
    assert i2 == pytest.approx(2.5 * i0, rel=1e-9)  # everything scales with the mass


def test_inertia_matches_mass_matrix_and_torque_response(two_scene: lm.SceneModel) -> None:
    """Free space, no gravity: w' = Gamma / I_c (measured 2.5e-4 relative: the caster balls'
    vertical spin is free, not locked); and I_c is the yaw entry of MuJoCo's mass matrix."""
    scene = two_scene
    model = _copy_model(scene)
    model.opt.gravity[:] = 0
    data = mujoco.MjData(model)
    data.qpos[scene.qpos_adr + 2] += 5.0  # lift off the ground: no contacts
    _, inertia = lm.car_mass_properties(scene)
    torque = 0.3
    data.ctrl[scene.steer_actuator] = torque
    mujoco.mj_forward(model, data)
    assert data.ncon == 0
    full = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, full)  # MuJoCo 4: takes data, no data.qM
    for k in range(scene.car_count):
        yaw = scene.dof_adr[k] + 5
        assert full[yaw, yaw] == pytest.approx(inertia[k], rel=1e-9)
        assert data.qacc[yaw] == pytest.approx(torque / inertia[k], rel=1e-3)


# ---------------------------------------------------------------------------------------------
# Resting on the wheels and contact filtering


@pytest.mark.parametrize("front_wheels", ["caster", "steered"])
def test_car_settles_on_four_wheels(single: Scenario, front_wheels: str) -> None:
    scene = lm.build_scene(_front(single, front_wheels))
    data = _settled(scene, 1.0)
    z1 = data.qpos[scene.qpos_adr[0] + 2]
    for _ in range(250):
        mujoco.mj_step(scene.model, data)
    z2 = data.qpos[scene.qpos_adr[0] + 2]
    assert abs(z2 - z1) < 1e-7
    assert abs(z2 - 0.1) < 1e-3  # axle height = wheel radius, minus the contact softness
    assert np.abs(data.qvel).max() < 1e-5
    pairs = _contacts(scene, data)
    wheels = set(scene.wheel_geoms[0].tolist())
    assert len(pairs) == 4
    assert {tuple(sorted(p)) for p in pairs} == {(scene.ground_geom, g) for g in wheels}
    # The chassis box is clear of the ground.
    chassis = scene.chassis_geom[0]
    bottom = data.geom_xpos[chassis][2] - scene.model.geom_size[chassis][2]
    assert bottom > 0.05


def _boid_contacts(scene: lm.SceneModel, data: mujoco.MjData) -> list[tuple[int, int]]:
    return [p for p in _contacts(scene, data) if (scene.geom_boid_index[list(p)] >= 0).any()]


def test_boids_touch_only_cars(two_scene: lm.SceneModel) -> None:
    """Two boids overlapping each other, the left wall and (below z = 0) the ground: no contact.

    Negative controls: a boid on a car touches its chassis; with permissive bitmasks a boid on a
    car also touches its wheels (ours leave that out: a boid reaching a wheel, which sits inside
    the chassis footprint, meets the chassis box first). MuJoCo 4.0.1 itself never collides two
    bodies without dofs (mocap, world), whatever the bitmasks: the last block records that.
    """
    scene = two_scene
    model = _copy_model(scene)
    data = mujoco.MjData(model)
    data.mocap_pos[scene.boid_mocap[0]] = [0.1, 6.0, scene.boid_z]
    data.mocap_pos[scene.boid_mocap[1]] = [0.3, 6.1, scene.boid_z]
    mujoco.mj_forward(model, data)
    assert model.geom_size[scene.boid_geoms[0], 0] > scene.boid_z  # reaches into the ground
    assert _boid_contacts(scene, data) == []

    # Third boid on car A's rear-left wheel.
    wheel = scene.wheel_geoms[0, 0]
    data.mocap_pos[scene.boid_mocap[2], :2] = data.geom_xpos[wheel, :2]
    mujoco.mj_forward(model, data)
    touching = {g for p in _boid_contacts(scene, data) for g in p}
    assert touching == {scene.boid_geoms[2], scene.chassis_geom[0]}

    careless = _copy_model(scene)
    careless.geom_contype[:], careless.geom_conaffinity[:] = 1, 1
    careless.body_contype[1:], careless.body_conaffinity[1:] = 1, 1
    careless_data = mujoco.MjData(careless)
    careless_data.mocap_pos[:] = data.mocap_pos
    mujoco.mj_forward(careless, careless_data)
    careless_pairs = [set(p) for p in _boid_contacts(scene, careless_data)]
    assert {scene.boid_geoms[2], wheel} in careless_pairs
    assert all((scene.car_geom_car_index[list(p)] >= 0).any() for p in careless_pairs)


def test_set_boid_collidable_switches_contacts(two: Scenario) -> None:
    scene = lm.build_scene(two)
    data = mujoco.MjData(scene.model)
    mujoco.mj_forward(scene.model, data)
    data.mocap_pos[scene.boid_mocap[2], :2] = data.site_xpos[scene.centre_site[0], :2]
    mujoco.mj_forward(scene.model, data)
    assert _boid_contacts(scene, data)
    lm.set_boid_collidable(scene, np.array([True, True, False]))
    mujoco.mj_forward(scene.model, data)
    assert _boid_contacts(scene, data) == []
    lm.set_boid_collidable(scene, np.ones(3, dtype=bool))
    mujoco.mj_forward(scene.model, data)
    assert _boid_contacts(scene, data)
    with pytest.raises(ValueError, match="shape"):
        lm.set_boid_collidable(scene, np.ones(2, dtype=bool))


def test_cars_collide_with_walls_and_each_other(two_scene: lm.SceneModel) -> None:
    scene = two_scene
    model = _copy_model(scene)
    data = mujoco.MjData(model)
    qa, qb = scene.qpos_adr
    data.qpos[qa:qa + 2] = [0.5, 6.0]  # A's chassis (half length 0.8) pushed into the left wall
    data.qpos[qb:qb + 2] = [10.0, 6.0]
    data.qpos[qa + 3:qa + 7] = data.qpos[qb + 3:qb + 7] = [1, 0, 0, 0]
    mujoco.mj_forward(model, data)
    pairs = {tuple(sorted(p)) for p in _contacts(scene, data)}
    assert tuple(sorted((scene.wall_geoms[0], scene.chassis_geom[0]))) in pairs
    data.qpos[qa:qa + 2] = [9.0, 6.0]  # now A overlaps B
    mujoco.mj_forward(model, data)
    pairs = {tuple(sorted(p)) for p in _contacts(scene, data)}
    assert tuple(sorted(scene.chassis_geom)) in pairs
    roles = scene.geom_role
    for g1, g2 in pairs:  # wheels only ever touch the ground
        if lm.ROLE_WHEEL in (roles[g1], roles[g2]):
            assert {roles[g1], roles[g2]} == {lm.ROLE_WHEEL, lm.ROLE_GROUND}


# ---------------------------------------------------------------------------------------------
# Actuator response on flat ground


def test_drive_force_gives_F_over_m_eff(single_scene: lm.SceneModel) -> None:
    """F = 0.5 N along the heading for 1 s from rest: v' = F / m_eff within 0.1 % (measured
    -0.023 %); F / m (plain mapping) is 7.4 % high because of the wheels' rolling mass."""
    scene = single_scene
    terms = lm.mapping_terms(scene)
    data = _settled(scene, 0.5)
    force = 0.5
    data.ctrl[scene.drive_actuator[0]] = force
    dof, start = scene.dof_adr[0], data.time
    for _ in range(round(1.0 / scene.model.opt.timestep)):
        mujoco.mj_step(scene.model, data)
    heading = data.xmat[scene.chassis_body[0]].reshape(3, 3)[:, 0]
    speed = float(data.qvel[dof:dof + 3] @ heading)
    accel = speed / (data.time - start)
    assert accel == pytest.approx(force / terms.m_eff[0], rel=1e-3)
    assert accel == pytest.approx(force / terms.mass[0], rel=0.1)
    assert abs(accel - force / terms.mass[0]) > 0.05 * force / terms.mass[0]
    assert abs(data.qvel[dof + 5]) < 1e-6  # no yaw from a straight push


def test_steer_torque_yaws_without_rear_slip(single_scene: lm.SceneModel) -> None:
    """Gamma = 0.1 N m from rest: after the 0.1 s contact transient w' = Gamma / I_eff within
    0.5 % (measured 0.03 %), and the rear axle's lateral slip speed stays below 1 mm/s (measured
    0.24 mm/s, while the centre swings sideways at (L/2) w ~ 70 mm/s)."""
    scene = single_scene
    terms = lm.mapping_terms(scene)
    data = _settled(scene, 0.5)
    torque = 0.1
    data.ctrl[scene.steer_actuator[0]] = torque
    dof, step = scene.dof_adr[0], scene.model.opt.timestep
    velocity = np.zeros(6)
    slip = 0.0
    for i in range(round(1.0 / step)):
        mujoco.mj_step(scene.model, data)
        if i == round(0.1 / step):
            w0, t0 = data.qvel[dof + 5], data.time
        mujoco.mj_objectVelocity(scene.model, data, mujoco.mjtObj.mjOBJ_SITE,
                                 scene.rear_axle_site[0], velocity, 1)
        slip = max(slip, abs(velocity[4]))
    yaw_accel = (data.qvel[dof + 5] - w0) / (data.time - t0)
    assert yaw_accel == pytest.approx(torque / terms.I_eff[0], rel=5e-3)
    assert slip < 1e-3
    assert data.qvel[dof + 5] * terms.rear_to_centre[0] > 0.05


def test_mapping_terms_reduce_to_math_note(single_scene: lm.SceneModel,
                                           single: Scenario) -> None:
    terms = lm.mapping_terms(single_scene)
    L, P = single.cars.length[0], single.cars.wheelbase[0]
    assert terms.rear_to_centre[0] == pytest.approx(L / 2, abs=1e-12)
    assert terms.m_eff[0] == pytest.approx(terms.mass[0] + terms.mu_r[0] + terms.mu_f[0])
    assert terms.coriolis[0] == pytest.approx(terms.mass[0] * L / 2 + terms.mu_f[0] * P)
    assert terms.I_eff[0] > terms.inertia_centre[0] + terms.mass[0] * L**2 / 4
    # Four wheels, mass 0.025 and radius 0.1: J / r^2 = 0.4 m + armature / r^2 = 0.02 each.
    assert terms.mu_r[0] == pytest.approx(0.04, rel=1e-9)
    assert terms.mu_f[0] == pytest.approx(0.04, rel=1e-9)


def test_steering_servos_track(single: Scenario) -> None:
    scene = lm.build_scene(_front(single, "steered"))
    data = _settled(scene, 0.2)
    data.ctrl[scene.steer_servo[0]] = 0.3
    for _ in range(250):
        mujoco.mj_step(scene.model, data)
    np.testing.assert_allclose(data.qpos[scene.steer_joint_qpos_adr[0]], 0.3, atol=0.01)


# ---------------------------------------------------------------------------------------------
# Export


def test_export_round_trips(two_scene: lm.SceneModel, tmp_path: Path) -> None:
    path = lm.export_xml(two_scene, tmp_path / "scene.xml")
    reloaded = mujoco.MjModel.from_xml_path(str(path))
    model = two_scene.model
    for field in ("nbody", "ngeom", "nu", "nv", "nmocap"):
        assert getattr(reloaded, field) == getattr(model, field)
    for field in ("body_mass", "body_inertia", "body_ipos", "geom_size", "geom_contype",
                  "geom_conaffinity", "qpos0", "actuator_gear", "dof_armature"):
        # to_xml writes 6 significant digits: the box inertias come back to ~3e-6 relative.
        np.testing.assert_allclose(getattr(reloaded, field), getattr(model, field), rtol=1e-5,
                                   atol=1e-12)
    np.testing.assert_allclose(reloaded.body_subtreemass, model.body_subtreemass, rtol=1e-9)
    assert reloaded.opt.timestep == model.opt.timestep
    assert reloaded.vis.global_.offwidth == 1920


def test_template_loads_alone() -> None:
    """models/car.xml on its own (both front axles, six wheels) compiles: a viewer can open it."""
    model = mujoco.MjModel.from_xml_path(str(lm.CAR_XML))
    assert model.nu == 4 and model.nbody == 8
    assert model.body_subtreemass[1] == pytest.approx(0.9 + 6 * 0.025)


def _copy_model(scene: lm.SceneModel) -> mujoco.MjModel:
    """A private copy of the compiled model, so a test may edit it."""
    return copy.deepcopy(scene.model)
