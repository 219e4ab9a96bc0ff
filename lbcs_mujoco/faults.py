"""Faults injected into a run (`physics.faults`): what the paper's proof assumes away.

    faults = scenario.physics.faults          # all off by default
    faults.active                              # False: the run is the fault-free run, bit for bit
    injector = FaultInjector(faults, m, n)
    seen_cars, seen_boids = injector.observe(car_state, boid_pos)   # what the controller sees
    applied = injector.actuate(sigma)          # what the actuators get

- `sensor_noise: {position, heading, speed, yaw_rate, boids}`: Gaussian standard deviations,
  drawn every control step, added to what the controller sees (x and y of each car, theta,
  v, w, and the x and y of each boid). The checks, the boids' law and the physics use the true
  state.
- `actuation_delay`: seconds, a multiple of `physics.timestep`; the actuators get the command
  of that long ago (zero before the first one arrives).
- `actuation_noise`: relative; each commanded sigma1, sigma2 is multiplied by (1 + N(0, s²))
  every control step.
- `mass_error`, `inertia_error`: relative; the MJCF car is heavier (or its inertia tensors
  larger) than the controller's and the mapping's model by this factor (MuJoCo only).
- `friction`: the ground's sliding friction (MuJoCo only; the default is the model's 1).
- `boid_speed_factor`: the boids move this many times faster than their law says (their alpha
  is scaled: the cars' laws do not depend on alpha, so only the boids change).
- `seed`: the noise stream; a study sets it to the run's seed. Same seed, same draws.

Any fault that changes what the controller sees or what the actuators get (noise, delay) makes
the ideal backend hold sigma over each control period, as a sampled controller does.
"""

from __future__ import annotations

from collections import deque
from dataclasses import asdict, dataclass, field

import numpy as np

SENSOR_CHANNELS = ("position", "heading", "speed", "yaw_rate", "boids")


@dataclass(frozen=True)
class SensorNoise:
    """Standard deviations of the Gaussian noise on what the controller sees."""

    position: float = 0.0
    heading: float = 0.0
    speed: float = 0.0
    yaw_rate: float = 0.0
    boids: float = 0.0

    @property
    def active(self) -> bool:
        return any(getattr(self, name) > 0 for name in SENSOR_CHANNELS)


@dataclass(frozen=True)
class Faults:
    sensor_noise: SensorNoise = field(default_factory=SensorNoise)
    actuation_delay: float = 0.0
    actuation_noise: float = 0.0
    mass_error: float = 0.0
    inertia_error: float = 0.0
    friction: float | None = None
    boid_speed_factor: float = 1.0
    seed: int = 0

    @property
    def active(self) -> bool:
        return bool(self.in_force())

    @property
    def sampled(self) -> bool:
        """Whether the controller's view or the actuators' input differ from the truth."""
        return self.sensor_noise.active or self.actuation_noise > 0 or self.actuation_delay > 0

    def in_force(self) -> dict:
        """The faults that are on, as the report states them ({} for a fault-free run)."""
        on: dict = {}
        noise = {k: v for k, v in asdict(self.sensor_noise).items() if v > 0}
        if noise:
            on["sensor_noise"] = noise
        for name, off in (("actuation_delay", 0.0), ("actuation_noise", 0.0),
                          ("mass_error", 0.0), ("inertia_error", 0.0), ("friction", None),
                          ("boid_speed_factor", 1.0)):
            if getattr(self, name) != off:
                on[name] = getattr(self, name)
        if on and self.sampled:
            on["seed"] = self.seed
        return on


class FaultInjector:
    """Draws the noise of one run, control step by control step, from `faults.seed`."""

    def __init__(self, faults: Faults, m: int, n: int) -> None:
        self.faults = faults
        self.rng = np.random.default_rng(faults.seed)
        noise = faults.sensor_noise
        self._car_sigma = np.array([noise.position, noise.position, noise.heading, noise.speed,
                                    noise.yaw_rate])
        self._boid_sigma = noise.boids
        self.m, self.n = m, n

    def observe(self, car_state: np.ndarray,
                boid_pos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(cars (m, 5), boids (n, 2)) as the controller's sensors report them."""
        if not self.faults.sensor_noise.active:
            return car_state, boid_pos
        cars = car_state + self.rng.standard_normal((self.m, 5)) * self._car_sigma
        boids = boid_pos + self.rng.standard_normal((self.n, 2)) * self._boid_sigma
        return cars, boids

    def actuate(self, sigma: np.ndarray) -> np.ndarray:
        """The sigma the actuators are asked for: relative noise on each component."""
        if self.faults.actuation_noise <= 0:
            return sigma
        return sigma * (1.0 + self.faults.actuation_noise * self.rng.standard_normal(sigma.shape))


class DelayLine:
    """A first-in first-out delay of `length` slots: `push(x)` returns what was pushed
    `length` pushes ago (`initial` until then); length 0 returns x itself."""

    def __init__(self, length: int, initial: np.ndarray) -> None:
        self.length = length
        self._slots: deque[np.ndarray] = deque(initial.copy() for _ in range(length))

    def push(self, value: np.ndarray) -> np.ndarray:
        if self.length == 0:
            return value
        self._slots.append(value.copy())
        return self._slots.popleft()


def delay_slots(delay_s: float, slot_s: float) -> int:
    """How many slots of `slot_s` seconds make `delay_s` (validated to be a multiple)."""
    return round(delay_s / slot_s)


def scaled_alpha(alpha: np.ndarray, faults: Faults) -> np.ndarray:
    """The boids' alpha under `boid_speed_factor` (vb = -alpha Lx, eq. 3)."""
    return alpha * faults.boid_speed_factor
