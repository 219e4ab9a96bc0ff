"""What is drawn over a run's MuJoCo scene, shared by the video (`video.py`) and the live
viewer.

    pose_scene(scene, data, boid_pos, car_state=car_state)     # ode: cars placed kinematically
    scn.ngeom = 0                                              # a user scene (the viewer's)
    add_targets(scn, scenario, car_colours(scene), arrow_z(scene))
    points, alpha = trail_points(t, cars_xy, len(t) - 1, trail_seconds(scenario))
    add_trails(scn, points, alpha, car_colours(scene), line_px=3.0)
    overlay_text(scenario.name, t_now, L)                      # "name   t = ... s   L = ..."

The markers are user geoms added to an `mjvScene` after the model's own: per car a translucent
disc of radius `target_tolerance` at its target with an arrow along the target heading, and a
trail of its path over the last `trail_seconds` as GL lines that fade with age, all in the
car's chassis colour (`car_colours`).

Things to trip on:
- `add_targets` and `add_trails` append from `scn.ngeom` and stop quietly when `scn.maxgeom` is
  reached; a scene that is refilled each frame (the viewer's `user_scn`) must be cleared first.
- `pose_scene` places an ode run's cars from (x, y, theta) at their resting height with the
  wheels at qpos0; a MuJoCo run's own `qpos` gives the real poses (wheels and all).
"""

from __future__ import annotations

import math

import numpy as np

from ..physics._mujoco import mujoco
from ..physics.scene import SceneModel
from ..scenario.spec import Scenario

TRAIL_SEGMENTS = 60
TRAIL_FRACTION = 0.25  # of the duration a trail reaches back (at least TRAIL_MIN_S)
TRAIL_MIN_S = 5.0
PATH_POINTS = 300  # points of a car's whole path drawn over a video frame
CAMERA_MARGIN = 1.0  # wall thickness and a little air around the workspace in a fitted view


def car_colours(scene: SceneModel) -> np.ndarray:
    """(m, 4) RGBA of each car's chassis: the colour of its target, arrow and trail."""
    return scene.model.geom_rgba[scene.chassis_geom].copy()


def rest_heights(scene: SceneModel) -> np.ndarray:
    """(m,) the height of each chassis origin at rest (qpos0)."""
    return scene.model.qpos0[np.asarray(scene.qpos_adr) + 2].copy()


def arrow_z(scene: SceneModel) -> float:
    """Height of the target arrows: above the chassis, so they stay visible once it arrives."""
    return 2.5 * scene.boid_z


def trail_seconds(scenario: Scenario) -> float:
    """How far back in simulated time a trail reaches."""
    return max(TRAIL_MIN_S, TRAIL_FRACTION * scenario.duration)


def max_marker_geoms(scenario: Scenario) -> int:
    """The user geoms `add_targets` and `add_trails` may add for this scenario's cars."""
    return scenario.cars.count * (TRAIL_SEGMENTS + 2)


def fit_distance(scenario: Scenario, fovy_deg: float, width: int, height: int) -> float:
    """Camera distance at which a view of aspect width:height shows the whole workspace."""
    half_v = max(scenario.height / 2, scenario.width / 2 * height / width) + CAMERA_MARGIN
    return half_v / math.tan(math.radians(fovy_deg) / 2)


def pose_scene(scene: SceneModel, data: mujoco.MjData, boid_pos: np.ndarray,
               car_state: np.ndarray | None = None, qpos: np.ndarray | None = None,
               rest_z: np.ndarray | None = None) -> None:
    """Pose `data` for drawing: `qpos` (nq,) as given, or else the cars of `car_state` (m, 5)
    placed kinematically at `rest_z` (default `rest_heights`); the boids at `boid_pos`
    (n, 2); then the kinematics, so the scene can be drawn (nothing is simulated)."""
    model = scene.model
    if qpos is not None:
        data.qpos[:] = qpos
    else:
        data.qpos[:] = model.qpos0
        adr = np.asarray(scene.qpos_adr)
        half = car_state[:, 2] / 2
        data.qpos[adr] = car_state[:, 0]
        data.qpos[adr + 1] = car_state[:, 1]
        data.qpos[adr + 2] = rest_heights(scene) if rest_z is None else rest_z
        data.qpos[adr + 3] = np.cos(half)
        data.qpos[adr + 4] = 0.0
        data.qpos[adr + 5] = 0.0
        data.qpos[adr + 6] = np.sin(half)
    if scene.boid_count:
        mocap = np.asarray(scene.boid_mocap)
        data.mocap_pos[mocap, :2] = boid_pos
        data.mocap_pos[mocap, 2] = scene.boid_z
    mujoco.mj_kinematics(model, data)
    mujoco.mj_comPos(model, data)
    mujoco.mj_camlight(model, data)


def add_targets(scn: mujoco.MjvScene, scenario: Scenario, car_rgba: np.ndarray,
                arrow_height: float) -> None:
    """Per car a translucent disc of radius target_tolerance and an arrow along the target
    heading at `arrow_height`, in the car's colour (`car_rgba` (m, 4))."""
    cars = scenario.cars
    span = max(scenario.width, scenario.height)
    eye = np.eye(3).ravel()
    for k in range(cars.count):
        if scn.ngeom + 2 > scn.maxgeom:
            return
        x, y, heading = (float(v) for v in cars.target[k])
        rgba = car_rgba[k].astype(np.float32)
        disc = scn.geoms[scn.ngeom]
        mujoco.mjv_initGeom(disc, mujoco.mjtGeom.mjGEOM_CYLINDER,
                            np.array([float(cars.target_tolerance[k]), 0.005, 0.0]),
                            np.array([x, y, 0.006]), eye,
                            np.array([rgba[0], rgba[1], rgba[2], 0.45], dtype=np.float32))
        scn.ngeom += 1
        arrow = scn.geoms[scn.ngeom]
        length = max(1.5 * float(cars.length[k]), span / 15)
        mujoco.mjv_initGeom(arrow, mujoco.mjtGeom.mjGEOM_ARROW, np.zeros(3), np.zeros(3),
                            eye, np.array([rgba[0], rgba[1], rgba[2], 0.9], dtype=np.float32))
        mujoco.mjv_connector(arrow, mujoco.mjtGeom.mjGEOM_ARROW, 0.1 * length,
                             np.array([x, y, arrow_height]),
                             np.array([x + length * math.cos(heading),
                                       y + length * math.sin(heading), arrow_height]))
        scn.ngeom += 1


def nearest_samples(t: np.ndarray, times: np.ndarray) -> np.ndarray:
    """(F,) index of the sample of `t` (sorted) nearest to each of `times`."""
    right = np.clip(np.searchsorted(t, times), 1, len(t) - 1) if len(t) > 1 else None
    if right is None:
        return np.zeros(len(times), dtype=int)
    left = right - 1
    return np.where(np.abs(times - t[left]) <= np.abs(t[right] - times), left, right)


def trail_points(t: np.ndarray, cars_xy: np.ndarray, sample: int,
                 trail_s: float) -> tuple[np.ndarray, np.ndarray] | None:
    """The trail ending at sample `sample` of the series `t` (T,), `cars_xy` (T, m, 2):
    (points (P, m, 2) from now back, alpha (P,) fading with age), or None if it is too short."""
    t_now = float(t[sample])
    ages = np.linspace(0.0, trail_s, TRAIL_SEGMENTS + 1)
    times = t_now - ages
    times = times[times >= t[0]]
    if len(times) < 2:
        return None
    index = nearest_samples(t, times)
    index[0] = sample
    alpha = 0.85 * (1.0 - ages[: len(times)] / trail_s)
    return cars_xy[index], alpha


def path_points(xy: np.ndarray, sample: int, most: int = PATH_POINTS) -> np.ndarray:
    """(P, 2) one car's path from the first sample to `sample` of `xy` (T, 2), at most `most`
    points (every k-th sample and `sample` itself), non-finite samples left out."""
    step = max(1, math.ceil((sample + 1) / most))
    points = xy[np.unique(np.append(np.arange(0, sample + 1, step), sample))]
    return points[np.all(np.isfinite(points), axis=1)]


def add_trails(scn: mujoco.MjvScene, points: np.ndarray, alpha: np.ndarray,
               car_rgba: np.ndarray, line_px: float) -> None:
    """GL lines of width `line_px` along each car's trail (`trail_points`), fading with age."""
    eye = np.eye(3).ravel()
    zeros = np.zeros(3)
    # GL lines, not capsules: 60 capsule meshes per car cost ~30 % of a frame on llvmpipe
    for k in range(points.shape[1]):
        rgba = car_rgba[k].astype(np.float32)
        for j in range(len(points) - 1):
            a, b = points[j, k], points[j + 1, k]
            if abs(a[0] - b[0]) + abs(a[1] - b[1]) < 1e-6:
                continue
            if scn.ngeom >= scn.maxgeom:
                return
            geom = scn.geoms[scn.ngeom]
            mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_LINE, zeros, zeros, eye,
                                np.array([rgba[0], rgba[1], rgba[2], alpha[j + 1]],
                                         dtype=np.float32))
            mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_LINE, line_px,
                                 np.array([a[0], a[1], 0.02]), np.array([b[0], b[1], 0.02]))
            scn.ngeom += 1


def overlay_text(name: str, t: float, L: float) -> str:
    """The status line over a run: the scenario's name, the simulated time and L."""
    return f"{name}   t = {t:7.1f} s   L = {L:.4g}"
