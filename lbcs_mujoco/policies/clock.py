"""The wall time a policy spends in `act`: its compute per control step, for the report.

    with self.clock:              # around the body of act
        ...
    self.clock.describe()         # {"calls": ..., "wall_s": ..., "per_call_s": ...}

Under lbcs on the ideal backend the law is integrated at every integrator stage (the simulation's
continuous law), and on MuJoCo the plain lbcs loop, and cbf and orca under the compiled engine,
run several periods per compiled call, their decisions inside (kernels/periods.py,
kernels/decided_periods.py), so `act` runs at a few steps only, not once per step, and
`per_call_s` is not a compute per step; the compare study leaves it out there.
"""

from __future__ import annotations

import time
from typing import Any


class ActClock:
    """Counts `with` blocks and sums their wall time (perf_counter)."""

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        self.calls = 0
        self.wall_s = 0.0
        self._start = 0.0

    def __enter__(self) -> ActClock:
        self._start = time.perf_counter()
        return self

    def __exit__(self, *exc: object) -> None:
        self.wall_s += time.perf_counter() - self._start
        self.calls += 1

    def describe(self) -> dict[str, Any]:
        return {"calls": self.calls, "wall_s": self.wall_s,
                "per_call_s": self.wall_s / self.calls if self.calls else None}
