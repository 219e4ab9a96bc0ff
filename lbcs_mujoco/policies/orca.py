"""The ORCA baseline: RVO2 (van den Berg et al. 2011, through `pyrvo`) picks a velocity for each
car's disk centre; the shared tracking law turns it into sigma.

    policy = OrcaPolicy(scenario, params)      # controller.kind: orca (needs [baselines])
    sigma = policy.act(t, car_state, boid_pos)

Each control step: every car is an RVO2 agent (radius rv + margin, max speed v_cap, preferred
velocity the tracking law's attraction to its target, current velocity p' of eq. (1)); the
boids near a car (centre distance below neighbor_dist) are RVO2 agents driven from outside:
their position, velocity (estimated from consecutive positions) and preferred velocity (the
same) are overwritten, their maxNeighbors is 0 and their obstacle horizon ~0 (they plan
nothing, not even against the walls) and their max speed is unbounded, so RVO2 moves them
exactly as they were moving. The walls are four static RVO2
obstacles. The velocity RVO2 gives each car is its desired centre velocity u_k.

Two RVO2s. The numpy engine drives pyrvo (RVO2's C++) as above, the reference. The compiled
engine (the default) runs the whole step in one kernels.orca call: the inputs and the tracking
law (numpy's numbers) around our port of RVO2's ORCA (kernels.rvo2: the same agents and walls,
the same neighbour selection and order, the same linear programs, in RVO2's float32), no pyrvo.
tests/test_orca_kernel.py holds the port's sigma within 1e-4 relative (float32 round-off) of
pyrvo's on the states of recorded runs (a crossing through a swarm, two cars head on, two cars
passing along a wall) and its velocities on random crowds against the walls, and whole runs to
the same verdicts; on all of them the two are in fact the same bit for bit (only neighbours at
exactly equal distances could be taken in another order than RVO2's k-D tree takes them).

Half the avoidance. RVO2 builds every agent-agent ORCA half-plane for reciprocity: it
assumes the other agent takes half of the velocity change u that avoids the collision
(`line.point = velocity + 0.5 u`, fixed in its C++). The boids do not cooperate in ORCA's sense,
so a car that takes half a boid's avoidance takes half of what it must. The fix here: RVO2 is
solved PASSES times per control step, each pass starting from the velocities the last pass
chose (positions reset). A pass from velocity v takes half of the change still needed from v,
so after K passes the car has taken 1 - 2^-K of it against a boid; between two cars, which
both move each pass, the first pass already takes the full change and the later ones keep it.
The fixed point of the passes is a velocity outside the boid's velocity obstacle, i.e. full
responsibility. `margin` inflates the car's radius on top.

What RVO2 cannot know: the car is not holonomic. Its centre moves sideways at most (L/2) w_cap
and the tracking law needs time to reach a velocity (gain_v, gain_w), so the velocity the car
realises lags the one RVO2 chose (NH-ORCA would plan with that error bound; this is plain ORCA).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np
import pyrvo

from ..scenario.spec import Scenario
from .base import Policy
from .clock import ActClock
from .tracking import BoidVelocityEstimate, TrackingLaw, centre_velocity

if TYPE_CHECKING:
    from ..kernels.period_batch import PeriodDecision

PASSES = 3  # RVO2 solves per control step (module docstring: 1 - 2^-3 of a boid's avoidance)
MAX_NEIGHBORS = 32  # nearest agents each car's ORCA considers
BOID_MAX_SPEED = 1e6  # the boids are moved by their estimated velocity, never clipped
BOID_OBSTACLE_HORIZON = 1e-9  # s: no wall ever reshapes a boid agent's velocity
PARKED = -1e6  # where unused boid agents wait, far from every car
RVO2_PORT = "kernels.rvo2 (RVO2's ORCA ported, float32; pyrvo's to 1e-4 relative)"


class OrcaPolicy(Policy):
    kind = "orca"
    passes = PASSES  # RVO2 solves per control step

    def __init__(self, scenario: Scenario, params: dict[str, float],
                 engine: str | None = None) -> None:
        """`engine` (default the scenario's `controller.engine`): "compiled" runs each step
        in one kernels.orca call, RVO2 ported (kernels.rvo2); "numpy" drives pyrvo, with
        `tracking` and `_near_boids` around it. They agree to float32 round-off (module
        docstring)."""
        self.params = dict(params)
        self.law = TrackingLaw(scenario, params)
        self.horizon, self.neighbor_dist = params["time_horizon"], params["neighbor_dist"]
        self.margin = params["margin"]
        self.dt = scenario.dt
        self.size = (scenario.width, scenario.height)
        self.half = np.asarray(scenario.cars.length, dtype=float) / 2
        self.car_radius = np.asarray(scenario.cars.radius, dtype=float) + self.margin
        self.boid_radius = np.asarray(scenario.boids.radius, dtype=float)
        self.m = scenario.cars.count
        self.boid_velocity = BoidVelocityEstimate()
        self.clock = ActClock()
        self.compiled = (engine or scenario.controller.engine) == "compiled"
        if self.compiled:
            self._compile(scenario.boids.count)
        self.reset()

    def _compile(self, n: int) -> None:
        """The compiled step's parameters and buffers (kernels.orca's and kernels.rvo2's
        layouts): the RVO2 agents' rows as pyrvo gets them in `reset` and `_assign`."""
        from ..kernels import compile_kernels, orca_step, rvo2
        from ..kernels import orca as layout

        compile_kernels("orca")
        law, m = self.law, self.m
        self._cars_p = np.empty((m, layout.CAR_PARAMS))
        columns = {layout.HALF: self.half, layout.V_CAP: law.v_cap, layout.W_CAP: law.w_cap,
                   layout.TARGET_X: law.target[:, 0], layout.TARGET_Y: law.target[:, 1],
                   layout.ATTRACTION: law.attraction_gain, layout.GAIN_V: law.gain[0],
                   layout.GAIN_W: law.gain[1]}
        for column, value in columns.items():
            self._cars_p[:, column] = value
        self._near_sq = float(self.neighbor_dist ** 2)
        self._near = np.empty(n, dtype=np.int64)
        self._world = rvo2.obstacle_world(_walls(*self.size))
        agents = np.empty((m + n, rvo2.AGENT_COLUMNS), dtype=np.float32)
        agents[:, rvo2.NEIGHBOR_DIST] = self.neighbor_dist
        agents[:, rvo2.TIME_HORIZON] = self.horizon
        agents[:m, rvo2.RADIUS], agents[:m, rvo2.MAX_SPEED] = self.car_radius, law.v_cap
        agents[:m, rvo2.MAX_NEIGHBORS] = MAX_NEIGHBORS
        agents[:m, rvo2.TIME_HORIZON_OBST] = self.horizon
        agents[m:, rvo2.RADIUS], agents[m:, rvo2.MAX_SPEED] = self.boid_radius, BOID_MAX_SPEED
        agents[m:, rvo2.MAX_NEIGHBORS] = 0
        agents[m:, rvo2.TIME_HORIZON_OBST] = BOID_OBSTACLE_HORIZON
        self._agents = agents
        self._seen, self._boid_vel = np.zeros((n, 2)), np.zeros((n, 2))
        self._orca_step = orca_step

    def reset(self) -> None:
        """A fresh RVO2 simulator: the walls, the cars; boid agents are added as needed
        (pyrvo's, under the numpy engine; the compiled step keeps only its boid estimate's
        last instant and positions between steps)."""
        self.boid_velocity.reset()
        self.clock.reset()
        self.max_near = 0
        self._seen_t: float | None = None  # the compiled estimate's last instant
        if self.compiled:
            return
        sim = pyrvo.RVOSimulator(self.dt, self.neighbor_dist, MAX_NEIGHBORS, self.horizon,
                                 self.horizon, float(self.car_radius.max()),
                                 float(self.law.v_cap.max()))
        for wall in _walls(*self.size):
            sim.add_obstacle(wall)
        sim.process_obstacles()
        for k in range(self.m):
            agent = sim.add_agent((0.0, 0.0))
            sim.set_agent_radius(agent, float(self.car_radius[k]))
            sim.set_agent_max_speed(agent, float(self.law.v_cap[k]))
        self.sim = sim
        self.slots: list[int] = []  # RVO2 agent ids of the boid agents
        self.slot_radius = np.zeros(0)  # the radius each slot has in RVO2
        self.in_use = 0  # slots holding a boid since the last step
        self.holding = np.zeros(0, dtype=np.int64)  # the boids in those slots, in order

    def act(self, t: float, car_state: np.ndarray, boid_pos: np.ndarray) -> np.ndarray:
        with self.clock:
            if self.compiled:
                return self._compiled_step(t, car_state, boid_pos)
            return self._velocity_step(t, car_state, boid_pos)

    def _compiled_step(self, t: float, car_state: np.ndarray,
                       boid_pos: np.ndarray) -> np.ndarray:
        """`_velocity_step` in one kernels.orca call, RVO2 ported (module docstring), the
        boids' velocity estimate `BoidVelocityEstimate`'s, in it."""
        out = np.empty((self.m, 2))
        count = self._orca_step(self._cars_p, self._near_sq, car_state, boid_pos,
                                self._elapsed(t), self._seen, self._boid_vel, *self._world,
                                self._agents, self.dt, self.passes, self._near, out)
        if count > self.max_near:
            self.max_near = count
        return out

    def _velocity_step(self, t: float, car_state: np.ndarray,
                       boid_pos: np.ndarray) -> np.ndarray:
        """RVO2's velocity for every car, PASSES times, through the tracking law. Each pass
        puts the agents back at their positions; the cars' velocities are set once: after a
        pass each car's velocity is the one RVO2 chose, where the next pass starts."""
        sim = self.sim
        boid_vel = self.boid_velocity.update(t, boid_pos)
        velocity, preferred, near = self._numpy_inputs(car_state, boid_pos)
        self._assign(near, boid_vel)
        cars_at, near_at = car_state[:, :2].tolist(), boid_pos[near].tolist()
        for k, (start, wanted) in enumerate(zip(velocity.tolist(), preferred.tolist(),
                                                strict=True)):
            sim.set_agent_velocity(k, start)
            sim.set_agent_pref_velocity(k, wanted)
        slots = self.slots[:len(near_at)]
        for _ in range(self.passes):
            for k, xy in enumerate(cars_at):
                sim.set_agent_position(k, xy)
            for slot, xy in zip(slots, near_at, strict=True):
                sim.set_agent_position(slot, xy)
            sim.do_step()
        chosen = [sim.get_agent_velocity(k) for k in range(self.m)]
        return self.law.sigma(car_state, np.array([[v.x, v.y] for v in chosen]))

    def period_decision(self) -> PeriodDecision | None:
        """orca_step's arrays for kernels.decided_periods.run_orca_periods, with the last
        instant (NaN for none) and the most near boids carried in a small array; None under
        the numpy engine."""
        if not self.compiled:
            return None
        from ..kernels.period_batch import PeriodDecision

        carried = np.empty(2)

        def before() -> None:
            carried[:] = math.nan if self._seen_t is None else self._seen_t, self.max_near

        def after() -> None:
            self._seen_t = None if math.isnan(carried[0]) else float(carried[0])
            self.max_near = int(carried[1])

        return PeriodDecision("orca_periods", (self._cars_p, self._near_sq, self._seen,
                                               self._boid_vel, *self._world, self._agents,
                                               self.passes, self._near, carried),
                              before, after)

    def _elapsed(self, t: float) -> float:
        """`BoidVelocityEstimate.update`'s case at time t as kernels.orca takes it: t - t_prev
        at a later instant, 0.0 at the same one, -1.0 at the first or after a jump back in
        time (a restart)."""
        last = self._seen_t
        if last is None or t < last:
            self._seen_t = t
            return -1.0
        self._seen_t = t
        return t - last

    def _numpy_inputs(self, car_state: np.ndarray, boid_pos: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(p' of eq. (1), the preferred velocity (the tracking law's attraction), the
        indices of the boids near some car) at one state."""
        return (centre_velocity(car_state, self.half), self.law.attraction(car_state),
                self._near_boids(car_state[:, :2], boid_pos))

    def _near_boids(self, p: np.ndarray, boid_pos: np.ndarray) -> np.ndarray:
        """Indices of the boids whose centre is within neighbor_dist of some car's."""
        if not len(boid_pos):
            return np.zeros(0, dtype=int)
        diff = boid_pos[:, None, :] - p[None, :, :]
        dist_sq = np.einsum("ikc,ikc->ik", diff, diff).min(axis=1)
        return np.flatnonzero(dist_sq < self.neighbor_dist ** 2)

    def _assign(self, near: np.ndarray, boid_vel: np.ndarray) -> None:
        """Give the near boids the first slots (radius, velocity, preferred velocity); park
        the slots that held a boid last step and hold none now. The radii are compared only
        when the near boids are not last step's (the slots then have their radii)."""
        sim = self.sim
        if np.array_equal(near, self.holding):
            self._move(near, boid_vel)
            return
        self.holding = near.copy()
        while len(self.slots) < len(near):
            slot = sim.add_agent((PARKED, PARKED))
            sim.set_agent_max_neighbors(slot, 0)
            sim.set_agent_max_speed(slot, BOID_MAX_SPEED)
            sim.set_agent_time_horizon_obst(slot, BOID_OBSTACLE_HORIZON)
            self.slots.append(slot)
            self.slot_radius = np.append(self.slot_radius, np.nan)  # set when first used
        radius = self.boid_radius[near]
        for j in np.flatnonzero(radius != self.slot_radius[:len(near)]).tolist():
            sim.set_agent_radius(self.slots[j], float(radius[j]))
        self.slot_radius[:len(near)] = radius
        self._move(near, boid_vel)
        for j in range(len(near), self.in_use):
            slot = self.slots[j]
            sim.set_agent_position(slot, (PARKED - 10.0 * j, PARKED))
            sim.set_agent_velocity(slot, (0.0, 0.0))
            sim.set_agent_pref_velocity(slot, (0.0, 0.0))
        self.in_use = len(near)
        self.max_near = max(self.max_near, len(near))

    def _move(self, near: np.ndarray, boid_vel: np.ndarray) -> None:
        """The near boids' slots get their velocity as velocity and preferred velocity."""
        sim = self.sim
        for slot, vel in zip(self.slots, boid_vel[near].tolist(), strict=False):
            sim.set_agent_velocity(slot, vel)
            sim.set_agent_pref_velocity(slot, vel)

    def describe(self) -> dict[str, Any]:
        return {"kind": self.kind, "params": self.params,
                "rvo2": {"passes": self.passes, "max_neighbors": MAX_NEIGHBORS,
                         "max_near_boids": self.max_near,
                         "implementation": RVO2_PORT if self.compiled else "pyrvo"},
                "act": self.clock.describe()}


def _walls(width: float, height: float, thickness: float = 1.0) -> list[list[tuple]]:
    """The four walls as RVO2 obstacles: rectangles just outside [0, width] x [0, height],
    vertices counter-clockwise."""
    a, W, H = thickness, width, height
    boxes = [(-a, -a, 0.0, H + a), (-a, -a, W + a, 0.0), (W, -a, W + a, H + a),
             (-a, H, W + a, H + a)]  # left, bottom, right, top: (x0, y0, x1, y1)
    return [[(x0, y0), (x1, y0), (x1, y1), (x0, y1)] for x0, y0, x1, y1 in boxes]
