"""The compile helper's process (background.CompileHelper starts it): compile what
`engine.helper_entries` names for the stepper groups given on the command line, the way the
calling process would, without a notice; numba's cache keeps the result.

    python -m lbcs_mujoco.kernels.compile_helper dopri5
    python -m lbcs_mujoco.kernels.compile_helper --nice 19 periods   # at that niceness

One helper of the same groups compiles at a time, whichever process started it (the study's
workers each start their own on a cold cache): the compile holds an exclusive lock on a file
beside the cache (`lock_path`), and a second helper waits there, then loads what the first
cached instead of compiling it again.
"""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Iterator, Sequence
from pathlib import Path

from .engine import helper_entries

try:
    import fcntl
except ImportError:  # not POSIX: no lock, each helper compiles
    fcntl = None


def lock_path(entries: Sequence[tuple], groups: Sequence[str]) -> Path | None:
    """The lock file of a helper of `groups`, in the cache folder of its first entry (None
    without entries or a cache)."""
    cache = getattr(entries[0][0], "_cache", None) if entries else None
    folder = getattr(cache, "_cache_path", None)
    return None if folder is None else Path(folder) / f"compiling-{'-'.join(groups)}.lock"


@contextlib.contextmanager
def one_at_a_time(path: Path | None) -> Iterator[None]:
    """Hold an exclusive lock on `path` (made if missing) for the block, waiting for whoever
    holds it; no lock where there is no path, no fcntl, no file to be had or no lock on
    that file system."""
    try:
        if path is None or fcntl is None:
            raise OSError
        path.parent.mkdir(parents=True, exist_ok=True)
        handle = path.open("a")
    except OSError:
        yield
        return
    with handle:
        with contextlib.suppress(OSError):  # a file system without locks: go on unlocked
            fcntl.flock(handle, fcntl.LOCK_EX)  # released when the file is closed
        yield


def main(args: Sequence[str]) -> int:
    groups = list(args)
    if groups[:1] == ["--nice"]:
        os.nice(int(groups[1]))
        groups = groups[2:]
    entries = helper_entries(groups)
    with one_at_a_time(lock_path(entries, groups)):
        for dispatcher, signature in entries:
            dispatcher.compile(signature)
            dispatcher.disable_compile()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
