"""One BLAS/OpenMP thread per process, set by the command line and the study workers only;
and how many cores this process may run on.

    limit_threads()        # before numpy loads: OPENBLAS/OMP/MKL_NUM_THREADS default to 1
    usable_cores()         # the study's workers, the reference's and the video's processes

The controller's matrix products are thin ((rows, n) by (n, 6)), and threads only contend:
measured at n = 1000 on 2 cores, 11 ms per evaluation on one thread against 24-28 ms on two
(benchmarks/bench_controller.py); studies parallelise over processes instead. A library must
not change its host's settings, so `import lbcs_mujoco` leaves these alone: a program that
embeds the package sets them itself (or keeps its own). A value the user set is kept.

The cores are those of the process's affinity mask, not the machine's (`os.cpu_count()`): a
batch job (SLURM, a container's cpuset) may run on a few cores of a large node.
"""

from __future__ import annotations

import os
from collections.abc import MutableMapping

THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


def limit_threads(environ: MutableMapping[str, str] = os.environ) -> None:
    """Default each thread-count variable in `environ` to 1 (before numpy is imported)."""
    for variable in THREAD_VARIABLES:
        environ.setdefault(variable, "1")


def usable_cores() -> int:
    """The cores this process may run on (its affinity mask; all of the machine's where the
    platform has no mask)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1
