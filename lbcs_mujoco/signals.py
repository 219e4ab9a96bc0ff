"""SIGINT/SIGTERM as a flag the long loops poll: stop within a step, save, exit 130/143.

    with SignalFlag() as stop:
        run(..., should_stop=stop.reason)     # reason() is None, "SIGINT" or "SIGTERM"
    if stop.signal_name:
        sys.exit(EXIT_SIGNAL[stop.signal_name])
"""

from __future__ import annotations

import signal


class SignalFlag:
    """Installs handlers for SIGINT and SIGTERM that record the signal; restores on exit."""

    def __init__(self) -> None:
        self.signal_name: str | None = None
        self._previous: dict[int, object] = {}

    def __enter__(self) -> SignalFlag:
        for sig in (signal.SIGINT, signal.SIGTERM):
            self._previous[sig] = signal.signal(sig, self._handle)
        return self

    def __exit__(self, *exc: object) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)

    def _handle(self, signum: int, frame: object) -> None:
        self.signal_name = signal.Signals(signum).name

    def reason(self) -> str | None:
        return self.signal_name
