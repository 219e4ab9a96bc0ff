"""Contact gating: boids out of reach of every car take no part in MuJoCo's collision
detection, and are switched back on before they can touch one.

    gate = ContactGate(scene, engine="numpy")    # every boid collidable, as the model is built
    gate.update(car_state, boid_pos, sigma, boid_vel)   # each time the boids are written
    gate.on                                      # (n,) bool: which boids collide this period

Under `controller.engine: compiled` the decision is one compiled call (kernels.gate), the
same rule with the same operations; `update` below is the readable reference.

A boid sphere (radius rb_i) can touch car k's chassis only within the car's reach R_k of its
centre, R_k = max(rv_k, the chassis box's circumradius in the plane): the protective disk,
which contains the box. Over one control period the boids stand at the positions just
written (mocap) while each car's centre moves at |p'| = sqrt(v^2 + (L/2 w)^2) (eq. 1), with
v, w growing by at most |sigma| dt. So boid i is switched on for the period when, for some
car k,

    |b_i - p_k| <= R_k + rb_i + margin,
    margin = SAFETY dt (max_k hypot(|v_k| + |sigma1_k| dt, L_k/2 (|w_k| + |sigma2_k| dt))
                        + max_i |vb_i|),

the largest closing speed over the period (the cars' speed and the boids' law, re-read every
period) times dt, times a safety factor (under `physics.boid_coupling: substep` the boids are
written, and the gate decides, at every physics step, with the same period-long margin);
every other boid gets conaffinity 0 (its contype is 0 already: a boid only ever collides with
a chassis). A switched-off boid is out of reach
for the whole period, so it could not have touched a car: MuJoCo's contacts, and hence the
collisions and the physics, are those of the ungated model. Only the broad phase shrinks
(with 1000 boids it was about half of each mj_step).
"""

from __future__ import annotations

import numpy as np

from .scene import CONTYPE, SceneModel

SAFETY = 2.0  # margin over the largest closing distance of one control period
MIN_BOIDS = 50  # below this many boids the broad phase is cheap: no gating


class ContactGate:
    """Which boids take part in collision detection, decided once per control period."""

    def __init__(self, scene: SceneModel, safety: float = SAFETY, engine: str = "numpy") -> None:
        scenario, model = scene.scenario, scene.model
        self.model = model
        self.geoms = np.array(scene.boid_geoms, dtype=np.int64)  # writable: the kernel's type
        self.bodies = np.array(scene.boid_body, dtype=np.int64)
        self._kernel = None
        if engine == "compiled":
            from ..kernels import compile_kernels, gate_update

            compile_kernels("core")
            self._kernel = gate_update
        self.affinity = int(CONTYPE["boid"][1])
        self.safety = safety
        self.dt = scenario.dt
        self.half_length = scenario.cars.length / 2
        chassis = np.asarray(scene.chassis_geom)
        circumradius = np.linalg.norm(model.geom_pos[chassis, :2], axis=1) \
            + np.hypot(model.geom_size[chassis, 0], model.geom_size[chassis, 1])
        self.car_reach = np.maximum(scenario.cars.radius, circumradius)  # (m,) R_k
        self.rb = scenario.boids.radius
        self.on = np.ones(len(self.geoms), dtype=bool)
        self.steps = 0
        self.on_total = 0
        self.on_max = 0

    @property
    def kernel_arrays(self) -> tuple:
        """(car reach, half length, rb, safety, on, the model's geom and body conaffinity,
        geoms, bodies, affinity): gate_update's arguments but the state, sigma, the boid law
        and dt, in its order (kernels/periods.py takes them so)."""
        return (self.car_reach, self.half_length, self.rb, self.safety, self.on,
                self.model.geom_conaffinity, self.model.body_conaffinity, self.geoms,
                self.bodies, self.affinity)

    def reset(self) -> None:
        """Every boid collidable again (the model as built) and the counters at zero."""
        self._write(np.ones(len(self.geoms), dtype=bool))
        self.steps = self.on_total = self.on_max = 0

    def margin(self, car_state: np.ndarray, sigma: np.ndarray, boid_vel: np.ndarray) -> float:
        """SAFETY times the largest closing distance over one period (module docstring)."""
        dt = self.dt
        v = np.abs(car_state[:, 3]) + np.abs(sigma[:, 0]) * dt
        w = np.abs(car_state[:, 4]) + np.abs(sigma[:, 1]) * dt
        car_speed = float(np.max(np.hypot(v, self.half_length * w)))
        boid_speed = float(np.sqrt(np.max(np.sum(boid_vel * boid_vel, axis=1)))) \
            if len(boid_vel) else 0.0
        return self.safety * dt * (car_speed + boid_speed)

    def update(self, car_state: np.ndarray, boid_pos: np.ndarray, sigma: np.ndarray,
               boid_vel: np.ndarray) -> None:
        """Switch on the boids within reach of a car for the coming period, off the rest."""
        if self._kernel is not None:
            count = self._kernel(self.car_reach, self.half_length, self.rb, self.dt,
                                 self.safety, car_state, boid_pos, sigma, boid_vel, self.on,
                                 self.model.geom_conaffinity, self.model.body_conaffinity,
                                 self.geoms, self.bodies, self.affinity)
        else:
            reach = self.car_reach[None, :] + self.rb[:, None] \
                + self.margin(car_state, sigma, boid_vel)  # (n, m)
            offset = boid_pos[:, None, :] - car_state[None, :, 0:2]
            distance_sq = offset[..., 0] ** 2 + offset[..., 1] ** 2
            self._write(np.any(distance_sq <= reach * reach, axis=1))
            count = int(np.count_nonzero(self.on))
        self.steps += 1
        self.on_total += count
        self.on_max = max(self.on_max, count)

    def summary(self) -> dict:
        """Boids switched on per control period: mean and max over the periods so far."""
        return {"boids": len(self.geoms), "steps": self.steps,
                "mean_on": self.on_total / self.steps if self.steps else None,
                "max_on": self.on_max}

    def _write(self, on: np.ndarray) -> None:
        """conaffinity of the boids whose switch changed (geom and body, as the broad phase
        filters bodies first)."""
        changed = on != self.on
        if changed.any():
            affinity = np.where(on[changed], self.affinity, 0)
            self.model.geom_conaffinity[self.geoms[changed]] = affinity
            self.model.body_conaffinity[self.bodies[changed]] = affinity
        self.on[:] = on  # in place: the compiled kernel updates the same array
