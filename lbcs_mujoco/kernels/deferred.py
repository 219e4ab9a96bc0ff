"""Kernel groups a run can go without until they are compiled (docs/performance.md, "Periods
in one call"): on a cold cache a helper process compiles them at the lowest priority (nice
19: it takes only what the busier processes, this run and its ode reference, leave of the
cores) while the run goes on without them, and the run loads them from numba's cache once the
helper is done. A helper still working when the run ends finishes on its own, for the next
run.

    later = DeferredKernels(["periods"])   # a helper starts if they are not cached (2 cores)
    if later.ready(): ...                  # now loaded: False while the helper still works

With one core, or when they are cached, `ready` compiles or loads them in this process at its
first call; a helper that failed costs time, never a kernel (they are compiled here then).
"""

from __future__ import annotations

from collections.abc import Sequence

from .background import CompileHelper
from .engine import KERNEL_GROUPS, compile_kernels
from .jit import in_cache

LOWEST_PRIORITY = 19  # the deferred helper's niceness


class DeferredKernels:
    """`groups` (engine.KERNEL_GROUPS' names) compiled aside (module docstring)."""

    def __init__(self, groups: Sequence[str]) -> None:
        self.groups = list(groups)
        entries = [entry for name in self.groups for entry in KERNEL_GROUPS[name]]
        self._helper: CompileHelper | None = None
        self._loaded = False
        if not all(in_cache(dispatcher, signature) for dispatcher, signature in entries):
            helper = CompileHelper(self.groups, entries, nice=LOWEST_PRIORITY)
            self._helper = helper if helper.start() else None

    def ready(self) -> bool:
        """Whether the groups are loaded: loads them once the helper is done (or at once
        without one); False while it is still compiling."""
        if self._loaded:
            return True
        if self._helper is not None and self._helper.running():
            return False
        self._helper = None
        compile_kernels(*self.groups)
        self._loaded = True
        return True
