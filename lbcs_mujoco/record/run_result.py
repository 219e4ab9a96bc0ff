"""What a backend hands back: the trajectory, the running checks and how the run ended.

Both backends return a `RunResult`; `report.build_report` turns it into `report.json`.
`stop` is None for a run that reached its duration, else `{"time", "reason"}` (divergence,
interrupt), and then `complete` is False.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from ..scenario.spec import Scenario
from .trajectory import Trajectory

if TYPE_CHECKING:
    from .monitor import Monitor

# How a stop reason begins when only the controller's noisy view left the domain of L (an
# overlap or a wall crossing seen through sensor noise); the true state was inside it, so
# such a stop is not a collision (`report.outcomes.collision_stop`).
NOISY_VIEW_STOP = "sensor noise put the measured state outside the controller's domain"


@dataclass
class RunResult:
    scenario: Scenario
    backend: str
    trajectory: Trajectory
    monitor: Monitor
    final_car_state: np.ndarray
    steps: int
    wall_s: float
    stop: dict | None = None
    integration: dict[str, Any] = field(default_factory=dict)
    physics: dict[str, Any] | None = None  # MuJoCo-only: collisions, slip, tracking, mapping
    extra_arrays: dict[str, np.ndarray] = field(default_factory=dict)
    controller: dict[str, Any] | None = None  # Policy.describe(): kind, parameters, counters

    @property
    def complete(self) -> bool:
        return self.stop is None

    @property
    def simulated_time(self) -> float:
        return self.steps * self.scenario.dt
