"""Theorem 2 per mode under `escape` (docs/math.md, "Leaving equilibria"): the L of the mode
in force, compared from one sample instant to the next while the modes stay the same.

    modes = ModeLyapunov(rtol)
    modes.update(t, L_end)            # at each sample instant: the ending period's L there
    modes.update(t, L_end, L_start)   # ... where the modes switch: and the new modes' L
    modes.summary()                   # rises, largest rise, switches seen

A rise is a period whose L at its end exceeds its L at its start by more than
rtol max(1, |L_start|), the rule (`monitor.RiseCount`) the scenario's L is judged by.
At a switch the two L differ (another target); the comparison restarts from the new mode's L.
"""

from __future__ import annotations

from typing import Any

from ..record.monitor import RiseCount


class ModeLyapunov:
    """Rises of the active mode's L over the periods between switches."""

    def __init__(self, tolerance: float) -> None:
        self.tolerance = tolerance
        self.reset()

    def reset(self) -> None:
        self.count = RiseCount(self.tolerance)
        self.periods = 0
        self.mode_changes = 0
        self._start: float | None = None

    def update(self, t: float, L_end: float, L_start: float | None = None) -> None:
        """`L_end`: the L of the modes of the period that ends at t, at the state at t;
        `L_start`: where the modes switch at t, the new modes' L at the same state."""
        if self._start is not None:
            self.periods += 1
            self.count.fold(t, self._start, L_end)
        if L_start is not None:
            self.mode_changes += 1
        self._start = L_end if L_start is None else L_start

    def summary(self) -> dict[str, Any]:
        return {**self.count.summary(), "periods": self.periods,
                "mode_changes": self.mode_changes}
