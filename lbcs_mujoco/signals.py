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
import threading
import time
from collections.abc import Iterator

from .errors import EXIT_SIGNAL

END_LINE = "error: still running {after:g} s after {name}; ended here, every thread's stack below"
_HELD = threading.Event()  # set inside deadline_held()
WATCH_S = 0.05  # how often the end-after-signal thread looks
WRITE_S = 2.0  # at most this long for END_LINE and the stacks before the end


class SignalFlag:
    """Installs handlers for SIGINT and SIGTERM that record the signal; restores on exit.
    With `end_within_s`, a thread started on entry ends the process that long after the
    first signal (`_end_after_signal`, module docstring)."""

    def __init__(self, end_within_s: float | None = None) -> None:
        self.signal_name: str | None = None
        self.signalled_at: float | None = None  # time.monotonic() of the first signal
        self.end_within_s = end_within_s
        self.closed = False  # the block is over: a watcher that saw no signal ends
        self._previous: dict[int, object] = {}

    def __enter__(self) -> SignalFlag:
        for sig in (signal.SIGINT, signal.SIGTERM):
            self._previous[sig] = signal.signal(sig, self._handle)
        if self.end_within_s is not None:
            threading.Thread(target=_end_after_signal, args=(self, self.end_within_s),
                             name="end-after-signal", daemon=True).start()
        return self

    def __exit__(self, *exc: object) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
        self.closed = True

    def _handle(self, signum: int, frame: object) -> None:
        # only attribute writes: a handler runs between any two bytecodes of the main thread,
        # which may hold a lock that starting a thread would take
        self.signal_name = signal.Signals(signum).name
        if self.signalled_at is None:
            self.signalled_at = time.monotonic()

    def reason(self) -> str | None:
        return self.signal_name


def _end_after_signal(flag: SignalFlag, seconds: float) -> None:
    """(a daemon thread) If this process still runs `seconds` after `flag`'s first signal,
    write END_LINE and every thread's stack (faulthandler) on stderr and end the process at
    once with that signal's exit status (EXIT_SIGNAL). A `deadline_held()` block pushes the
    end to `seconds` after the block. Without a signal the thread ends with the flag's block;
    a process that ends first ends it."""
    end = None
    while True:
        time.sleep(WATCH_S)
        now = time.monotonic()
        if flag.signalled_at is None:
            if flag.closed:
                return
            continue
        end = flag.signalled_at + seconds if end is None else end
        if _HELD.is_set():
            end = max(end, now + seconds)
        elif now >= end:
            break
    name = flag.signal_name or "SIGTERM"
    # written to fd 2 by a thread of its own, given WRITE_S: a main thread blocked writing to a
    # full stderr pipe holds sys.stderr's lock, and the end must come all the same
    writer = threading.Thread(target=_write_end, args=(seconds, name), daemon=True)
    writer.start()
    writer.join(timeout=WRITE_S)
    os._exit(EXIT_SIGNAL.get(name, 1))


def _write_end(seconds: float, name: str) -> None:
    """END_LINE and every thread's stack, straight to file descriptor 2."""
    os.write(2, (END_LINE.format(after=seconds, name=name) + "\n").encode())
    faulthandler.dump_traceback(file=2, all_threads=True)


@contextlib.contextmanager
def deadline_held() -> Iterator[None]:
    """Inside this block a signal's end does not come (module docstring)."""
    _HELD.set()
    try:
        yield
    finally:
        _HELD.clear()
