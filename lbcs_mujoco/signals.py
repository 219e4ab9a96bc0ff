"""SIGINT/SIGTERM as a flag the long loops poll: stop within a step, save, exit 130/143.

    with SignalFlag() as stop:
        run(..., should_stop=stop.reason)     # reason() is None, "SIGINT" or "SIGTERM"
    if stop.signal_name:
        sys.exit(EXIT_SIGNAL[stop.signal_name])

A stop whose saving is short and known (a study: its rows are on disk as they come) may also
bound how long the process lives after the signal: `SignalFlag(end_within_s=30)` ends it
then with the signal's exit status, after writing on stderr where each of its threads stood
(`END_LINE` first), so that a stop that hangs is ended, and seen. Work that a signal does not
stop (a study whose every row came in writes its outputs) runs under `deadline_held()`: the
end then comes no sooner than that many seconds after the block.

    with deadline_held():
        write_outputs()
"""

from __future__ import annotations

import contextlib
import faulthandler
import os
import signal
import sys
import threading
import time
from collections.abc import Iterator

from .errors import EXIT_SIGNAL

END_LINE = "error: still running {after:g} s after {name}; ended here, every thread's stack below"
_HELD = threading.Event()  # set inside deadline_held()


class SignalFlag:
    """Installs handlers for SIGINT and SIGTERM that record the signal; restores on exit.
    With `end_within_s`, the first signal also starts `end_after` (module docstring)."""

    def __init__(self, end_within_s: float | None = None) -> None:
        self.signal_name: str | None = None
        self.end_within_s = end_within_s
        self._previous: dict[int, object] = {}

    def __enter__(self) -> SignalFlag:
        for sig in (signal.SIGINT, signal.SIGTERM):
            self._previous[sig] = signal.signal(sig, self._handle)
        return self

    def __exit__(self, *exc: object) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)

    def _handle(self, signum: int, frame: object) -> None:
        first = self.signal_name is None
        self.signal_name = signal.Signals(signum).name
        if first and self.end_within_s is not None:
            end_after(self.end_within_s, self.signal_name)

    def reason(self) -> str | None:
        return self.signal_name


def end_after(seconds: float, name: str) -> None:
    """A daemon thread that, if this process still runs `seconds` from now, writes END_LINE
    and every thread's stack (faulthandler) on stderr and ends the process at once with the
    exit status of the signal `name` (EXIT_SIGNAL). A `deadline_held()` block pushes that
    end to `seconds` after the block. A process that ends first ends the thread."""

    def watch() -> None:
        end = time.monotonic() + seconds
        while (now := time.monotonic()) < end or _HELD.is_set():
            if _HELD.is_set():
                end = now + seconds
            time.sleep(min(0.05, max(0.0, end - now)))
        sys.stderr.write(END_LINE.format(after=seconds, name=name) + "\n")
        sys.stderr.flush()
        faulthandler.dump_traceback(file=sys.stderr, all_threads=True)
        os._exit(EXIT_SIGNAL.get(name, 1))

    threading.Thread(target=watch, name="end-after-stop", daemon=True).start()


@contextlib.contextmanager
def deadline_held() -> Iterator[None]:
    """Inside this block `end_after` does not end the process (module docstring)."""
    _HELD.set()
    try:
        yield
    finally:
        _HELD.clear()
