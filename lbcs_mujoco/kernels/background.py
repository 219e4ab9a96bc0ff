"""A cold compile on two cores: one helper process compiles some kernels into numba's cache
while the calling process compiles the others, and the caller then loads those from the
cache.

    helper = CompileHelper(["dopri5"], entries)   # entries: its (dispatcher, signature) pairs;
                                                  # nice=19: a helper that yields the cores
    if helper.start(): ...                        # False on one core: compile everything here
    helper.wait()                                 # after the caller's own part; True if it ran

The helper process is `python -m lbcs_mujoco.kernels.compile_helper GROUP...`; for the
stepper groups `engine.helper_entries` names what it compiles: the evaluation, then the
ideal stepper that calls it, as the caller would, so the code it caches is what a serial
compile builds (the tests compare trajectories bit for bit). It shares the
caller's environment, hence its cache folder (jit.cache_location). Whatever happens to it,
the caller compiles or loads every entry itself afterwards: a helper that failed costs
time, never a kernel.

A process starts one helper per set of groups at a time: a second request while the first
still runs shares its process (every MuJoCo run of a process asks for the deferred batch's
kernels, and a benchmark, an environment's resets or a loop of runs makes many). Helpers
of other processes wait for each other (compile_helper.one_at_a_time).
"""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path

from ..threads import usable_cores

# The helper process this process last started for each set of groups.
_STARTED: dict[tuple[str, ...], subprocess.Popen] = {}


class CompileHelper:
    """A helper process compiling `groups` (engine.KERNEL_GROUPS' names), whose entries are
    `entries`."""

    def __init__(self, groups: Sequence[str], entries: Sequence[tuple], nice: int = 0) -> None:
        self.groups = list(groups)
        self.entries = list(entries)
        self.nice = nice  # the helper's niceness: > 0 leaves the cores to busier processes
        self._process: subprocess.Popen | None = None

    def start(self) -> bool:
        """Start the helper when there is a second core for it, or share the one this process
        started for the same groups while it still runs; whether there is one."""
        if not self.groups or usable_cores() < 2:
            return False
        running = _STARTED.get(tuple(self.groups))
        if running is not None and running.poll() is None:
            self._process = running
            return True
        # the folder holding this package first on the path, however the caller found it
        root = str(Path(__file__).resolve().parents[2])
        path = os.environ.get("PYTHONPATH")
        env = {**os.environ, "PYTHONPATH": root + (os.pathsep + path if path else "")}
        try:
            self._process = subprocess.Popen(
                [sys.executable, "-m", "lbcs_mujoco.kernels.compile_helper",
                 *(["--nice", str(self.nice)] if self.nice else []), *self.groups],
                env=env, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL)
        except OSError:
            return False
        _STARTED[tuple(self.groups)] = self._process
        return True

    def running(self) -> bool:
        """Whether the helper was started and has not ended yet."""
        return self._process is not None and self._process.poll() is None

    def wait(self) -> bool:
        """Wait for the helper; whether it compiled its groups."""
        return self._process is not None and self._process.wait() == 0

    def stop(self) -> None:
        """End the helper now (the caller was interrupted or failed)."""
        if self._process is not None and self._process.poll() is None:
            self._process.kill()
            self._process.wait()
