"""The faults of a scenario (`physics.faults`): what the paper's proof assumes away, as data.

    faults = scenario.physics.faults          # all off by default
    faults.active                              # False: the run is the fault-free run, bit for bit

The runtime side (the noise drawn step by step, the delay line) is physics/faults.py.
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

from dataclasses import asdict, dataclass, field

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
