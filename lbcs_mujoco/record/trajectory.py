"""The recorded run: `trajectory.npz` arrays, sampled every `record_period` (docs/outputs.md).

    recorder = Recorder(scenario)
    recorder.record(t, car_state, boid_pos, L, dLdt, sigma, steer)   # at sample times only
    trajectory = recorder.finish()
    trajectory.save("renders/paper/trajectory.npz")

Arrays: `t` (T,), `cars` (T, m, 5) as x y theta v w, `boids` (T, n, 2), `L` (T,), `dLdt` (T,),
`sigma` (T, m, 2), `steer` (T, m); all share one sample period (`record_period`, stored too).
Storage is preallocated for the whole run, so memory is flat however long it runs.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..outputs import atomic_write_npz
from ..scenario.spec import Scenario

ARRAY_NAMES = ("t", "cars", "boids", "L", "dLdt", "sigma", "steer")


@dataclass(frozen=True)
class Trajectory:
    t: np.ndarray
    cars: np.ndarray
    boids: np.ndarray
    L: np.ndarray
    dLdt: np.ndarray
    sigma: np.ndarray
    steer: np.ndarray
    record_period: float

    def save(self, path: str | Path, extra: dict[str, np.ndarray] | None = None) -> None:
        """Write all arrays (plus `extra`, e.g. MuJoCo-only series) to one .npz, atomically."""
        arrays = {name: getattr(self, name) for name in ARRAY_NAMES}
        arrays["record_period"] = np.array(self.record_period)
        arrays.update(extra or {})
        atomic_write_npz(path, arrays)

    @classmethod
    def load(cls, path: str | Path) -> Trajectory:
        with np.load(path) as data:
            return cls(**{name: data[name] for name in ARRAY_NAMES},
                       record_period=float(data["record_period"]))


class Recorder:
    """Decides the sample steps and fills preallocated arrays."""

    def __init__(self, scenario: Scenario) -> None:
        self.every = max(1, round(scenario.record_period / scenario.dt))
        samples = scenario.steps // self.every + 2
        m, n = scenario.cars.count, scenario.boids.count
        self.record_period = self.every * scenario.dt
        self._arrays = {
            "t": np.full(samples, np.nan),
            "cars": np.full((samples, m, 5), np.nan),
            "boids": np.full((samples, n, 2), np.nan),
            "L": np.full(samples, np.nan),
            "dLdt": np.full(samples, np.nan),
            "sigma": np.full((samples, m, 2), np.nan),
            "steer": np.full((samples, m), np.nan),
        }
        self.count = 0

    @property
    def capacity(self) -> int:
        return len(self._arrays["t"])

    @property
    def arrays(self) -> dict[str, np.ndarray]:
        """The preallocated series by name (t, cars, boids, L, dLdt, sigma, steer), rows
        [0, count) filled: a compiled batch of periods (kernels/periods.py) fills its rows in
        place and sets `count`."""
        return self._arrays

    def due(self, step: int) -> bool:
        """Whether control step `step` (0-based) is a sample."""
        return step % self.every == 0

    def record(self, t: float, car_state: np.ndarray, boid_pos: np.ndarray, L: float,
               dLdt: float, sigma: np.ndarray, steer: np.ndarray) -> None:
        i = self.count
        a = self._arrays
        a["t"][i], a["L"][i], a["dLdt"][i] = t, L, dLdt
        a["cars"][i], a["boids"][i] = car_state, boid_pos
        a["sigma"][i], a["steer"][i] = sigma, steer
        self.count += 1

    def finish(self) -> Trajectory:
        n = self.count
        return Trajectory(**{k: v[:n].copy() for k, v in self._arrays.items()},
                          record_period=self.record_period)
