"""The MuJoCo scene of a scenario: arena, cars from `models/car.xml`, boids as mocap spheres.

    scene = build_scene(load_scenario("scenarios/single_car.yaml"))
    data = mujoco.MjData(scene.model)                  # starts at the scenario's start poses
    data.ctrl[scene.drive_actuator] = force            # (m,) N along each heading, at the rear axle
    data.mocap_pos[scene.boid_mocap, :2] = boid_pos    # (n, 2)

Everything is composed with `mujoco.MjSpec` (docs/model.md, "The car"); the
only file read is the one-car template. Per-car names are prefixed `"<car name>/"` (`A/chassis`,
`A/drive`), boids are bodies `boid/<swarm>/<i>`. All index arrays of `SceneModel` are read-only
numpy arrays over cars `(m, ...)`, boids `(n,)` or geoms `(ngeom,)`.

Things to trip on:
- The free joint's qpos is `x y z qw qx qy qz` of the chassis origin = the protective-disk centre
  (at axle height, not on the ground); its qvel is the world linear velocity of that origin, then
  the angular velocity in the chassis frame (MuJoCo's free-joint convention).
- Contacts are filtered by bitmasks (`CONTYPE`): wheels touch only the ground; chassis touch
  walls, other chassis and boids; boids touch only chassis. So a contact in `data.contact` between
  two of chassis / boid / wall geoms is a collision (docs/outputs.md, "Clearance and collisions").
- Boid spheres sit at the chassis mid-height, so a sphere meets a box exactly where their
  protective footprints (disk against rectangle) meet in the plane. Mocap bodies have infinite
  mass: a boid in real contact shoves the car.
- m and I come from the compiled model (`car_mass_properties`, `mapping_terms`), never from the
  YAML, so an edit of the template cannot desync the mapping (docs/model.md, "The mappings").
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..resources import car_xml_path
from ..scenario.spec import FRONT_WHEELS, Scenario
from ._mujoco import mujoco

CAR_XML = car_xml_path()  # models/car.xml, shipped as package data (lbcs_mujoco.resources)

# Nominal sizes of models/car.xml; load_car_spec rescales from these.
NOMINAL_LENGTH = 1.6
NOMINAL_WIDTH = 1.2
NOMINAL_MASS = 1.0
NOMINAL_WHEEL_RADIUS = 0.1
NOMINAL_WHEEL_HALF_WIDTH = 0.04
NOMINAL_CHASSIS_HALF_HEIGHT = 0.1
WHEEL_MASS_FRACTION = 0.025  # each of the four wheels, of the car's total mass
WHEEL_ARMATURE = 1e-4  # at nominal mass and wheel radius
STEER_ARMATURE = 1e-3
STEER_KP = 5.0
STEER_KV = 0.2
# The Ackermann car (mapping ackermann, docs/model.md), at nominal mass and wheel radius:
ACKERMANN_STEER_KP = 10.0  # N m / rad, front steering servos
ACKERMANN_STEER_KV = 0.2  # N m s / rad
ACKERMANN_STEER_FORCE = 2.0  # N m, servo torque limit
ACKERMANN_WHEEL_TORQUE = 0.5  # N m, limit of each rear wheel motor

# Collision bitmasks (contype bit of each kind). A pair collides when
# (contype_a & conaffinity_b) or (contype_b & conaffinity_a).
GROUND_BIT, WALL_BIT, CHASSIS_BIT, BOID_BIT = 1, 2, 4, 8
CONTYPE = {  # kind: (contype, conaffinity)
    "ground": (GROUND_BIT, 0),
    "wall": (WALL_BIT, 0),
    "chassis": (CHASSIS_BIT, WALL_BIT | CHASSIS_BIT),
    "wheel": (0, GROUND_BIT),
    "boid": (0, CHASSIS_BIT),
}

# geom_role values of SceneModel.
ROLE_OTHER, ROLE_GROUND, ROLE_WALL, ROLE_CHASSIS, ROLE_WHEEL, ROLE_BOID = -1, 0, 1, 2, 3, 4

WALL_THICKNESS = 0.5
WALL_HEIGHT = 0.6
_WHEELS = {
    "caster": ("rear_left_wheel", "rear_right_wheel", "front_left_caster", "front_right_caster"),
    "steered": ("rear_left_wheel", "rear_right_wheel", "front_left_wheel", "front_right_wheel"),
}
SWARM_PALETTE = np.array([
    [0.90, 0.60, 0.00], [0.35, 0.70, 0.90], [0.00, 0.60, 0.50], [0.95, 0.90, 0.25],
    [0.00, 0.45, 0.70], [0.80, 0.40, 0.00], [0.80, 0.60, 0.70], [0.50, 0.50, 0.50],
])
CAR_PALETTE = np.array([
    [0.85, 0.25, 0.20], [0.20, 0.35, 0.85], [0.20, 0.65, 0.25], [0.60, 0.25, 0.70],
    [0.90, 0.45, 0.10], [0.15, 0.60, 0.65], [0.55, 0.35, 0.20], [0.35, 0.35, 0.35],
])


@dataclass(frozen=True)
class SceneModel:
    """A compiled scene and the indices the control loop needs (shapes in the comments)."""

    model: mujoco.MjModel
    spec: mujoco.MjSpec
    car_names: tuple[str, ...]
    front_wheels: str  # "caster" or "steered"
    drive: str  # "chassis" (drive/steer actuators on the chassis) or "wheels" (ackermann)
    chassis_body: np.ndarray  # (m,) body id of each chassis (the free body)
    qpos_adr: np.ndarray  # (m,) qpos address of each free joint: x y z qw qx qy qz
    dof_adr: np.ndarray  # (m,) qvel address of each free joint: vx vy vz (world), w (local)
    drive_actuator: np.ndarray  # (m,) actuator id: force along heading at the rear axle, -1
    steer_actuator: np.ndarray  # (m,) actuator id: torque about the vertical through the centre
    wheel_motor: np.ndarray  # (m, 2) rear left/right wheel torque motors (drive "wheels"), -1
    rear_roll_dof_adr: np.ndarray  # (m, 2) qvel address of the rear left/right rolling hinges
    steer_servo: np.ndarray  # (m, 2) left/right steering position actuators, -1 for casters
    steer_joint_qpos_adr: np.ndarray  # (m, 2) qpos address of the steering hinges, -1 for casters
    rear_axle_site: np.ndarray  # (m,) site id at the rear-axle midpoint
    centre_site: np.ndarray  # (m,) site id at the car centre (protective-disk centre)
    chassis_geom: np.ndarray  # (m,) geom id of each chassis box
    wheel_geoms: np.ndarray  # (m, 4) rear left, rear right, front left, front right
    car_geom_car_index: np.ndarray  # (ngeom,) which car a geom belongs to, -1 otherwise
    boid_body: np.ndarray  # (n,) body id of each boid
    boid_mocap: np.ndarray  # (n,) mocap index of each boid (row of data.mocap_pos)
    boid_geoms: np.ndarray  # (n,) geom id of each boid sphere
    geom_boid_index: np.ndarray  # (ngeom,) which boid a geom is, -1 otherwise
    wall_geoms: np.ndarray  # (4,) left (x = 0), bottom (y = 0), right (x = b1), top (y = b2)
    ground_geom: int
    geom_role: np.ndarray  # (ngeom,) ROLE_GROUND, ROLE_WALL, ROLE_CHASSIS, ROLE_WHEEL, ROLE_BOID
    boid_z: float  # height of the boid sphere centres (chassis mid-height)
    scenario: Scenario = field(repr=False, compare=False)  # what the scene was built from

    def __repr__(self) -> str:
        return (f"SceneModel({self.model.nbody} bodies, {self.model.ngeom} geoms, "
                f"cars={self.car_names}, boids={self.boid_count}, {self.front_wheels})")

    @property
    def car_count(self) -> int:
        return len(self.car_names)

    @property
    def boid_count(self) -> int:
        return len(self.boid_body)


@dataclass(frozen=True)
class MappingTerms:
    """Effective terms of the complete inverse-dynamics mapping, each (m,) (see mapping_terms)."""

    mass: np.ndarray  # m: whole car, wheels included
    inertia_centre: np.ndarray  # I_c: whole car about the vertical through the centre
    m_eff: np.ndarray  # m + mu_r + mu_f
    I_eff: np.ndarray  # I_c + m a^2 + sum_rear mu_i y_i^2 + sum_front mu_i (x_i^2 + y_i^2)
    I_R: np.ndarray  # I_c + m a^2 + sum_rear mu_i y_i^2: the ackermann mapping's yaw inertia
    mu_f: np.ndarray  # front rolling mass, sum over the front wheels of J / r^2
    mu_r: np.ndarray  # rear rolling mass, sum over the rear wheels of J / r^2
    coriolis: np.ndarray  # m a + sum_front mu_i x_i  (= m L/2 + mu_f P)
    rear_to_centre: np.ndarray  # a: rear axle to centre along the heading (= L/2)


# ---------------------------------------------------------------------------------------------
# Public API


def load_car_spec(length: float, width: float, wheelbase: float, mass: float,
                  front_wheels: str = "caster", friction: float = 1.0) -> mujoco.MjSpec:
    """One car: `models/car.xml` rescaled to L, l, P and total mass (docs/model.md, "The car").

    The chassis box is L x l; the rear wheels sit at x = -L/2, the front axle at -L/2 + P,
    both at y = +-(l/2 - wheel half-width), so the wheels stay inside the footprint. Wheel radius
    and chassis height keep their nominal values (0.1, 0.2) unless the car is smaller than
    nominal, then they shrink with it. Each wheel weighs 2.5 % of `mass`, the chassis the rest,
    and the chassis inertial pos is placed so that the whole car's centre of mass is the centre.
    The front axle not chosen is deleted from the spec. Angles are radians.
    """
    for label, value in (("length", length), ("width", width), ("wheelbase", wheelbase),
                         ("mass", mass), ("friction", friction)):
        if not (isinstance(value, (int, float, np.floating)) and math.isfinite(value)
                and value > 0):
            raise ValueError(f"{label} must be a finite number > 0, got {value!r}")
    if wheelbase > length:
        raise ValueError(f"wheelbase ({wheelbase:g}) must not exceed length ({length:g})")
    if front_wheels not in FRONT_WHEELS:
        raise ValueError(f"front_wheels must be one of {', '.join(FRONT_WHEELS)}, "
                         f"got {front_wheels!r}")
    length, width, wheelbase, mass = float(length), float(width), float(wheelbase), float(mass)
    scale = min(1.0, length / NOMINAL_LENGTH, width / NOMINAL_WIDTH)
    radius = NOMINAL_WHEEL_RADIUS * scale
    half_width = NOMINAL_WHEEL_HALF_WIDTH * scale
    half_height = NOMINAL_CHASSIS_HALF_HEIGHT * scale
    wheel_mass = WHEEL_MASS_FRACTION * mass
    inertia_scale = (mass / NOMINAL_MASS) * scale**2

    spec = mujoco.MjSpec.from_file(str(CAR_XML))
    spec.compiler.degree = False
    if front_wheels == "caster":
        for name in ("steer_left", "steer_right"):
            spec.delete(spec.actuator(name))
        dropped = ("front_left_wheel", "front_right_wheel")
    else:
        dropped = ("front_left_caster", "front_right_caster")
    for name in dropped:
        spec.delete(spec.body(name))

    chassis = spec.body("chassis")
    chassis.pos = [0.0, 0.0, radius]
    box = spec.geom("chassis")
    box.size = [length / 2, width / 2, half_height]
    box.pos = [0.0, 0.0, half_height]
    spec.site("centre").pos = [0.0, 0.0, 0.0]
    spec.site("rear_axle").pos = [-length / 2, 0.0, 0.0]

    rear_x, front_x, side_y = -length / 2, -length / 2 + wheelbase, width / 2 - half_width
    wheel_x = []
    for name in _WHEELS[front_wheels]:
        body = spec.body(name)
        x = rear_x if name.startswith("rear") else front_x
        y = side_y if "left" in name else -side_y
        body.pos = [x, y, 0.0]
        wheel_x.append(x)
        geom = spec.geom(name)
        geom.size = ([radius, 0.0, 0.0] if geom.type == mujoco.mjtGeom.mjGEOM_SPHERE
                     else [radius, half_width, radius])
        geom.mass = wheel_mass
        geom.friction = [friction, geom.friction[1], geom.friction[2]]
        for joint in body.joints:
            if joint.type == mujoco.mjtJoint.mjJNT_HINGE and joint.axis[2] == 1:
                joint.armature = STEER_ARMATURE * inertia_scale
            else:
                joint.armature = WHEEL_ARMATURE * inertia_scale
    for name in ("steer_left", "steer_right"):
        if front_wheels == "steered":
            servo = spec.actuator(name)
            servo.set_to_position(kp=STEER_KP * inertia_scale, kv=STEER_KV * inertia_scale)

    chassis_mass = mass - 4 * wheel_mass
    chassis.mass = chassis_mass
    chassis.explicitinertial = True
    # Whole-car centre of mass at the origin: shift the chassis against the wheels (zero if P = L).
    chassis.ipos = [-wheel_mass * sum(wheel_x) / chassis_mass, 0.0, 0.0]
    chassis.iquat = [1.0, 0.0, 0.0, 0.0]
    depth = 2 * half_height
    chassis.inertia = [chassis_mass * (width**2 + depth**2) / 12,
                       chassis_mass * (length**2 + depth**2) / 12,
                       chassis_mass * (length**2 + width**2) / 12]
    return spec


def load_ackermann_car_spec(length: float, width: float, wheelbase: float, mass: float,
                            phi_max: float, friction: float = 1.0) -> mujoco.MjSpec:
    """One car driven only through its wheels (`mapping: ackermann`, docs/model.md).

    `load_car_spec` with steered front wheels, minus the chassis' `drive` and `steer`
    actuators: nothing acts on the chassis. Added: `drive_left`, `drive_right`, torque motors
    on the rear rolling hinges (+-ACKERMANN_WHEEL_TORQUE); the steering servos get
    ACKERMANN_STEER_KP, _KV and a torque limit. Servo gains and limits scale like the car's
    inertias (mass times the squared size scale), the wheel torque limit like mass times wheel
    radius, so every size has the same servo lag kv / kp and the same launch acceleration.
    Each steering hinge's range is the inner wheel's Ackermann angle at the bicycle angle
    phi_max (`ackermann_wheel_angles`).
    """
    if not (isinstance(phi_max, (int, float, np.floating)) and 0 < phi_max < math.pi / 2):
        raise ValueError(f"phi_max must be in (0, pi/2), got {phi_max!r}")
    spec = load_car_spec(length, width, wheelbase, mass, "steered", friction)
    for name in ("drive", "steer"):
        spec.delete(spec.actuator(name))
    scale = min(1.0, length / NOMINAL_LENGTH, width / NOMINAL_WIDTH)
    inertia_scale = (mass / NOMINAL_MASS) * scale**2
    track = width - 2 * NOMINAL_WHEEL_HALF_WIDTH * scale
    inner = float(np.max(np.abs(ackermann_wheel_angles(
        np.array([math.tan(phi_max) / wheelbase]), np.array([wheelbase]), np.array([track])))))
    torque = ACKERMANN_WHEEL_TORQUE * (mass / NOMINAL_MASS) * scale
    servo_force = ACKERMANN_STEER_FORCE * inertia_scale
    for side in ("left", "right"):
        spec.joint(f"front_{side}_steer").range = [-inner, inner]
        servo = spec.actuator(f"steer_{side}")
        servo.set_to_position(kp=ACKERMANN_STEER_KP * inertia_scale,
                              kv=ACKERMANN_STEER_KV * inertia_scale)
        servo.ctrlrange = [-inner, inner]
        servo.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        servo.forcerange = [-servo_force, servo_force]
        motor = spec.add_actuator(name=f"drive_{side}", target=f"rear_{side}_roll",
                                  trntype=mujoco.mjtTrn.mjTRN_JOINT)
        motor.set_to_motor()
        motor.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        motor.ctrlrange = [-torque, torque]
        motor.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        motor.forcerange = [-torque, torque]
    return spec


def ackermann_wheel_angles(curvature: np.ndarray, wheelbase: np.ndarray,
                           track: np.ndarray) -> np.ndarray:
    """(m, 2) left/right front wheel angles for the bicycle curvature k = tan(phi) / P:
    `atan(P k / (1 - y k))` with y = +track/2 (left), -track/2 (right), so both wheels roll
    about the same centre on the rear axle line (the inner wheel turns more)."""
    y = np.stack([track / 2, -track / 2], axis=1)
    k = np.asarray(curvature)[:, None]
    return np.arctan2(wheelbase[:, None] * k, 1.0 - y * k)


def build_scene(scenario: Scenario) -> SceneModel:
    """Compile the scenario's scene: ground, four walls, one car per car, one mocap per boid.

    Walls are boxes outside [0, b1] x [0, b2] with their inner faces exactly on x = 0, x = b1,
    y = 0, y = b2. Cars start at their (x, y, theta) resting on their wheels; boids at their start
    positions. Physics options: `scenario.physics.timestep`, implicitfast, pyramidal cone.
    Cars come from `load_car_spec`, or from `load_ackermann_car_spec` for `mapping: ackermann`.
    """
    if not isinstance(scenario, Scenario):
        raise TypeError(f"build_scene expects a Scenario, got {type(scenario).__name__}")
    cars, boids, physics = scenario.cars, scenario.boids, scenario.physics
    b1, b2 = scenario.width, scenario.height

    spec = mujoco.MjSpec()
    spec.modelname = scenario.name
    spec.compiler.degree = False
    spec.option.timestep = physics.timestep
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.cone = mujoco.mjtCone.mjCONE_PYRAMIDAL
    _add_visuals(spec, b1, b2)

    ground = spec.worldbody.add_geom(name="ground", type=mujoco.mjtGeom.mjGEOM_PLANE,
                                     pos=[b1 / 2, b2 / 2, 0.0],
                                     size=[b1 / 2 + 2 * WALL_THICKNESS,
                                           b2 / 2 + 2 * WALL_THICKNESS, 0.05],
                                     material="grid", condim=3)
    ground.friction = [physics.friction, 0.005, 0.0001]
    ground.contype, ground.conaffinity = CONTYPE["ground"]

    t, h = WALL_THICKNESS, WALL_HEIGHT
    walls = (  # name, centre, half sizes
        ("wall_left", [-t / 2, b2 / 2], [t / 2, b2 / 2 + t]),
        ("wall_bottom", [b1 / 2, -t / 2], [b1 / 2, t / 2]),
        ("wall_right", [b1 + t / 2, b2 / 2], [t / 2, b2 / 2 + t]),
        ("wall_top", [b1 / 2, b2 + t / 2], [b1 / 2, t / 2]),
    )
    for name, centre, half in walls:
        wall = spec.worldbody.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_BOX,
                                       pos=[centre[0], centre[1], h / 2],
                                       size=[half[0], half[1], h / 2],
                                       rgba=[0.55, 0.55, 0.6, 1.0])
        wall.contype, wall.conaffinity = CONTYPE["wall"]

    boid_z = 0.0
    for k, name in enumerate(cars.names):
        if scenario.mapping == "ackermann":
            car = load_ackermann_car_spec(float(cars.length[k]), float(cars.width[k]),
                                          float(cars.wheelbase[k]), float(cars.mass[k]),
                                          float(cars.phi_max[k]), physics.friction)
        else:
            car = load_car_spec(float(cars.length[k]), float(cars.width[k]),
                                float(cars.wheelbase[k]), float(cars.mass[k]),
                                physics.front_wheels, physics.friction)
        car.geom("chassis").rgba = [*CAR_PALETTE[k % len(CAR_PALETTE)], 1.0]
        chassis = car.body("chassis")
        box = car.geom("chassis")
        boid_z = max(boid_z, chassis.pos[2] + box.pos[2])
        x, y, theta = (float(value) for value in cars.start[k])
        frame = spec.worldbody.add_frame(pos=[x, y, 0.0],
                                         quat=[math.cos(theta / 2), 0.0, 0.0,
                                               math.sin(theta / 2)])
        spec.attach(car, prefix=f"{name}/", frame=frame)

    swarm_rgba = [[*SWARM_PALETTE[s % len(SWARM_PALETTE)], 1.0]
                  for s in range(len(boids.swarm_names))]
    for i in range(boids.count):
        s = int(boids.swarm_index[i])
        body = spec.worldbody.add_body(name=f"boid/{boids.swarm_names[s]}/{i}", mocap=True,
                                       pos=[float(boids.start[i, 0]), float(boids.start[i, 1]),
                                            boid_z])
        geom = body.add_geom(name=f"boid/{boids.swarm_names[s]}/{i}",
                             type=mujoco.mjtGeom.mjGEOM_SPHERE,
                             size=[float(boids.radius[i]), 0.0, 0.0], rgba=swarm_rgba[s])
        geom.contype, geom.conaffinity = CONTYPE["boid"]

    model = spec.compile()
    return _index(model, spec, scenario, boid_z)


def front_axle(scenario: Scenario) -> str:
    """The front wheels a scenario's cars get: `physics.front_wheels`, always steered under
    `mapping: ackermann`."""
    return "steered" if scenario.mapping == "ackermann" else scenario.physics.front_wheels


def car_mass_properties(scene: SceneModel) -> tuple[np.ndarray, np.ndarray]:
    """(mass (m,), inertia about the vertical through the centre (m,)) of each whole car.

    Read from the compiled model at its start pose (docs/model.md, "The mappings"): the
    mass is `body_subtreemass` of the chassis; the inertia sums, over every body of the car,
    its principal inertia rotated to the world (`ximat`) plus the parallel-axis term
    `m ((x - cx)^2 + (y - cy)^2)` about the centre site. This is the car with its joints locked
    (the free joint's yaw entry of `mj_fullM`).
    """
    model = scene.model
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    mass = model.body_subtreemass[scene.chassis_body].copy()
    inertia = np.empty(scene.car_count)
    for k, chassis in enumerate(scene.chassis_body):
        centre = data.site_xpos[scene.centre_site[k]]
        total = 0.0
        for body in _subtree(model, int(chassis)):
            rot = data.ximat[body].reshape(3, 3)
            world = rot @ np.diag(model.body_inertia[body]) @ rot.T
            offset = data.xipos[body, :2] - centre[:2]
            total += world[2, 2] + model.body_mass[body] * float(offset @ offset)
        inertia[k] = total
    return _readonly(mass), _readonly(inertia)


def mapping_terms(scene: SceneModel) -> MappingTerms:
    """Effective terms of the complete inverse-dynamics mapping (docs/model.md, "The mappings").

    With v the speed of the rear axle along the heading, w the yaw rate, a the rear-axle-to-
    centre distance (= L/2, the centre of mass is the centre), and wheel i at (x_i, y_i) from
    the rear axle in the car frame, spin inertia J_i (body inertia about the rolling axis plus
    the rolling joint's armature) and rolling radius r_i, mu_i = J_i / r_i^2:

        F     = m_eff s1 - coriolis w^2         m_eff = m + mu_r + mu_f
        Gamma = I_eff s2 + coriolis v w         I_eff = I_c + m a^2 + sum_rear mu_i y_i^2
                                                              + sum_front mu_i (x_i^2 + y_i^2)
                                                coriolis = m a + sum_front mu_i x_i

    A rear wheel rolls along the heading only, so its rolling mass resists v' (and y_i w');
    a ball caster rolls in every direction, so its rolling mass acts like a point mass at the
    front axle (x_i = P), which also gives it a share of the centripetal term. With
    mu_f = 0 = mu_r this is the plain rigid-car inverse (docs/model.md). For `steered` front wheels
    the same front terms are used (exact at zero steering angle only). Neglected: the caster
    balls' spin about the vertical is free, not locked as I_c counts it (~1e-4 of I_c).
    """
    model = scene.model
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    mass, inertia = car_mass_properties(scene)
    m = scene.car_count
    mu_r, mu_f, front_moment, front_lever, rear_moment, a = (np.zeros(m) for _ in range(6))
    for k in range(m):
        rear = data.site_xpos[scene.rear_axle_site[k]]
        rot = data.xmat[scene.chassis_body[k]].reshape(3, 3)
        a[k] = float((rot.T @ (data.site_xpos[scene.centre_site[k]] - rear))[0])
        for slot, geom in enumerate(scene.wheel_geoms[k]):
            body = int(model.geom_bodyid[geom])
            x, y, _ = rot.T @ (data.xpos[body] - rear)
            mu = _spin_inertia(model, body) / _rolling_radius(model, int(geom)) ** 2
            if slot < 2:  # rear
                mu_r[k] += mu
                rear_moment[k] += mu * y**2
            else:
                mu_f[k] += mu
                front_moment[k] += mu * (x**2 + y**2)
                front_lever[k] += mu * x
    return MappingTerms(
        mass=mass,
        inertia_centre=inertia,
        m_eff=_readonly(mass + mu_r + mu_f),
        I_eff=_readonly(inertia + mass * a**2 + rear_moment + front_moment),
        I_R=_readonly(inertia + mass * a**2 + rear_moment),
        mu_f=_readonly(mu_f),
        mu_r=_readonly(mu_r),
        coriolis=_readonly(mass * a + front_lever),
        rear_to_centre=_readonly(a),
    )


def set_boid_collidable(scene: SceneModel, collidable: np.ndarray) -> None:
    """Switch boid collision detection on or off per boid, in place on `scene.model`.

    `collidable` is (n,) bool. Merely being collidable costs broadphase time: with 10 cars and
    1000 boids the broadphase took ~146 of ~291 us per step, ~12 us with only 20 boids
    collidable. A loop can enable only boids whose disk is near a car's disk and leave the rest
    off; a boid switched off never produces a contact, so cull conservatively.
    """
    collidable = np.asarray(collidable)
    if collidable.shape != (scene.boid_count,):
        raise ValueError(f"collidable must have shape ({scene.boid_count},), "
                         f"got {collidable.shape}")
    if collidable.dtype != bool:
        raise ValueError(f"collidable must be a bool array, got {collidable.dtype}")
    affinity = np.where(collidable, CONTYPE["boid"][1], 0)
    scene.model.geom_conaffinity[scene.boid_geoms] = affinity
    scene.model.body_conaffinity[scene.boid_body] = affinity


def export_xml(scene: SceneModel, path: str | Path) -> Path:
    """Write the composed scene as MJCF (`spec.to_xml()`), loadable in MuJoCo's viewer."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(scene.spec.to_xml(), encoding="utf-8")
    return path


# ---------------------------------------------------------------------------------------------
# Private helpers


def _add_visuals(spec: mujoco.MjSpec, b1: float, b2: float) -> None:
    """Offscreen buffer, skybox, grid floor material, lights and an overview camera."""
    spec.visual.global_.offwidth = 1920
    spec.visual.global_.offheight = 1080
    spec.visual.headlight.ambient = [0.3, 0.3, 0.3]
    spec.visual.headlight.diffuse = [0.5, 0.5, 0.5]
    spec.visual.quality.shadowsize = 4096
    spec.add_texture(name="skybox", type=mujoco.mjtTexture.mjTEXTURE_SKYBOX,
                     builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT, rgb1=[0.3, 0.5, 0.7],
                     rgb2=[0.0, 0.0, 0.0], width=512, height=3072)
    spec.add_texture(name="grid", type=mujoco.mjtTexture.mjTEXTURE_2D,
                     builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER, rgb1=[0.2, 0.3, 0.4],
                     rgb2=[0.1, 0.2, 0.3], mark=mujoco.mjtMark.mjMARK_EDGE,
                     markrgb=[0.8, 0.8, 0.8], width=300, height=300)
    material = spec.add_material(name="grid", texrepeat=[1.0, 1.0], texuniform=True,
                                 reflectance=0.1)
    material.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "grid"
    span = max(b1, b2)
    spec.worldbody.add_light(name="sun", pos=[b1 / 2, b2 / 2, span], dir=[0.0, 0.0, -1.0],
                             diffuse=[0.6, 0.6, 0.6], castshadow=False)
    spec.worldbody.add_camera(name="overview", pos=[b1 / 2, b2 / 2, 0.9 * span],
                              quat=[1.0, 0.0, 0.0, 0.0], fovy=60.0)


def _index(model: mujoco.MjModel, spec: mujoco.MjSpec, scenario: Scenario,
           boid_z: float) -> SceneModel:
    """Look every per-car and per-boid element up by name in the compiled model."""
    cars, boids = scenario.cars, scenario.boids
    obj = mujoco.mjtObj

    def find(kind: mujoco.mjtObj, name: str) -> int:
        index = mujoco.mj_name2id(model, kind, name)
        if index < 0:
            raise RuntimeError(f"compiled scene has no {kind.name[7:].lower()} {name!r}")
        return index

    front_wheels = front_axle(scenario)
    steered = front_wheels == "steered"
    wheels_drive = scenario.mapping == "ackermann"
    names = cars.names
    chassis_body = np.array([find(obj.mjOBJ_BODY, f"{n}/chassis") for n in names], dtype=int)
    free = [find(obj.mjOBJ_JOINT, f"{n}/free") for n in names]
    steer_servo = np.full((len(names), 2), -1, dtype=int)
    steer_qpos = np.full((len(names), 2), -1, dtype=int)
    if steered:
        for k, n in enumerate(names):
            for side, label in enumerate(("left", "right")):
                steer_servo[k, side] = find(obj.mjOBJ_ACTUATOR, f"{n}/steer_{label}")
                joint = find(obj.mjOBJ_JOINT, f"{n}/front_{label}_steer")
                steer_qpos[k, side] = model.jnt_qposadr[joint]
    wheel_geoms = np.array([[find(obj.mjOBJ_GEOM, f"{n}/{w}") for w in
                             _WHEELS[front_wheels]] for n in names], dtype=int)
    wheel_motor = np.array([[find(obj.mjOBJ_ACTUATOR, f"{n}/drive_{side}") if wheels_drive
                             else -1 for side in ("left", "right")] for n in names], dtype=int)
    rear_roll_dof = np.array([[model.jnt_dofadr[find(obj.mjOBJ_JOINT, f"{n}/rear_{side}_roll")]
                               for side in ("left", "right")] for n in names], dtype=int)
    chassis_geom = np.array([find(obj.mjOBJ_GEOM, f"{n}/chassis") for n in names], dtype=int)

    root_car = {int(body): k for k, body in enumerate(chassis_body)}
    geom_root = model.body_rootid[model.geom_bodyid]
    car_geom_car_index = np.array([root_car.get(int(r), -1) for r in geom_root], dtype=int)

    boid_body = np.array([find(obj.mjOBJ_BODY, f"boid/{boids.swarm_names[s]}/{i}")
                          for i, s in enumerate(boids.swarm_index)], dtype=int)
    boid_geoms = model.body_geomadr[boid_body].astype(int)
    geom_boid_index = np.full(model.ngeom, -1, dtype=int)
    geom_boid_index[boid_geoms] = np.arange(len(boid_geoms))
    wall_geoms = np.array([find(obj.mjOBJ_GEOM, f"wall_{side}")
                           for side in ("left", "bottom", "right", "top")], dtype=int)
    ground_geom = find(obj.mjOBJ_GEOM, "ground")

    geom_role = np.full(model.ngeom, ROLE_OTHER, dtype=int)
    geom_role[ground_geom] = ROLE_GROUND
    geom_role[wall_geoms] = ROLE_WALL
    geom_role[chassis_geom] = ROLE_CHASSIS
    geom_role[wheel_geoms.ravel()] = ROLE_WHEEL
    geom_role[boid_geoms] = ROLE_BOID

    def ro(array: np.ndarray) -> np.ndarray:
        return _readonly(np.asarray(array, dtype=int))

    return SceneModel(
        model=model,
        spec=spec,
        car_names=tuple(names),
        front_wheels=front_wheels,
        drive="wheels" if wheels_drive else "chassis",
        chassis_body=ro(chassis_body),
        qpos_adr=ro(model.jnt_qposadr[free]),
        dof_adr=ro(model.jnt_dofadr[free]),
        drive_actuator=ro([-1 if wheels_drive else find(obj.mjOBJ_ACTUATOR, f"{n}/drive")
                           for n in names]),
        steer_actuator=ro([-1 if wheels_drive else find(obj.mjOBJ_ACTUATOR, f"{n}/steer")
                           for n in names]),
        wheel_motor=ro(wheel_motor),
        rear_roll_dof_adr=ro(rear_roll_dof),
        steer_servo=ro(steer_servo),
        steer_joint_qpos_adr=ro(steer_qpos),
        rear_axle_site=ro([find(obj.mjOBJ_SITE, f"{n}/rear_axle") for n in names]),
        centre_site=ro([find(obj.mjOBJ_SITE, f"{n}/centre") for n in names]),
        chassis_geom=ro(chassis_geom),
        wheel_geoms=ro(wheel_geoms),
        car_geom_car_index=ro(car_geom_car_index),
        boid_body=ro(boid_body),
        boid_mocap=ro(model.body_mocapid[boid_body]),
        boid_geoms=ro(boid_geoms),
        geom_boid_index=ro(geom_boid_index),
        wall_geoms=ro(wall_geoms),
        ground_geom=int(ground_geom),
        geom_role=ro(geom_role),
        boid_z=float(boid_z),
        scenario=scenario,
    )


def _subtree(model: mujoco.MjModel, root: int) -> list[int]:
    """Body ids of `root` and all its descendants."""
    return [b for b in range(model.nbody) if _is_under(model, b, root)]


def _is_under(model: mujoco.MjModel, body: int, root: int) -> bool:
    while body > 0:
        if body == root:
            return True
        body = int(model.body_parentid[body])
    return False


def _spin_inertia(model: mujoco.MjModel, body: int) -> float:
    """J of a wheel body about its rolling axis: inertia tensor along the axis plus armature.

    The rolling joint is the body's last joint (a hinge about y, or the caster's ball joint,
    whose sphere is isotropic: any horizontal axis, here the body x axis).
    """
    joint = int(model.body_jntadr[body] + model.body_jntnum[body] - 1)
    if model.jnt_type[joint] == mujoco.mjtJoint.mjJNT_HINGE:
        axis = model.jnt_axis[joint]
    else:
        axis = np.array([1.0, 0.0, 0.0])
    rot = np.empty(9)
    mujoco.mju_quat2Mat(rot, model.body_iquat[body])
    rot = rot.reshape(3, 3)
    tensor = rot @ np.diag(model.body_inertia[body]) @ rot.T
    return float(axis @ tensor @ axis + model.dof_armature[model.jnt_dofadr[joint]])


def _rolling_radius(model: mujoco.MjModel, geom: int) -> float:
    """Distance from the wheel centre to its contact point below it (sphere or ellipsoid)."""
    size = model.geom_size[geom]
    if model.geom_type[geom] == mujoco.mjtGeom.mjGEOM_SPHERE:
        return float(size[0])
    return float(size[2])


def _readonly(array: np.ndarray) -> np.ndarray:
    array = np.asarray(array)
    array.setflags(write=False)
    return array
