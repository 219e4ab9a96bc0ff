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
batch job (SLURM, a container's cpuset) may run on a few cores of a large node. A container
may instead be given a CPU quota (`docker run --cpus 2`, a Kubernetes CPU limit: the Linux
CFS bandwidth limit of its cgroup) and see every core of the node in its mask; then the
quota, rounded up to whole cores, bounds the count (`cpu_quota`, the least quota of the
process's cgroup and the cgroups above it, cgroup v2's `cpu.max` or v1's `cpu.cfs_quota_us`
over `cpu.cfs_period_us`).
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, MutableMapping
from pathlib import Path

THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


def limit_threads(environ: MutableMapping[str, str] = os.environ) -> None:
    """Default each thread-count variable in `environ` to 1 (before numpy is imported)."""
    for variable in THREAD_VARIABLES:
        environ.setdefault(variable, "1")


def usable_cores(root: Path = Path("/")) -> int:
    """The cores this process may run on: its affinity mask (all of the machine's where the
    platform has no mask), at most its cgroup's CPU quota rounded up (`cpu_quota`; `root`:
    where the file system's / is, for a test)."""
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        cores = os.cpu_count() or 1
    quota = cpu_quota(root)
    return cores if quota is None else max(1, min(cores, math.ceil(quota)))


def cpu_quota(root: Path = Path("/")) -> float | None:
    """The CPU time per unit of wall time that this process's cgroups allow (2.0: two cores'
    worth), the least over its cgroup and each one above it that sets a limit; None where no
    cgroup limits it or none can be read (not Linux). Read from /proc/self/cgroup and the
    cgroup file systems under /sys/fs/cgroup: v2 (the `0::` line) `cpu.max` ("max 100000"
    or "200000 100000"), v1 (the line of the `cpu` controller) `cpu.cfs_quota_us` (-1: no
    limit) over `cpu.cfs_period_us`, in `cpu/` or `cpu,cpuacct/`."""
    try:
        lines = (root / "proc/self/cgroup").read_text(encoding="ascii").splitlines()
    except (OSError, UnicodeDecodeError):
        return None
    base = root / "sys/fs/cgroup"
    quotas = []
    for line in lines:
        fields = line.split(":", 2)  # hierarchy id, controllers, path
        if len(fields) != 3:
            continue
        _, controllers, path = fields
        if controllers == "":
            quotas += _quotas(base, path, _v2_quota)
        elif "cpu" in controllers.split(","):
            for mount in ("cpu", "cpu,cpuacct", "cpuacct,cpu"):
                quotas += _quotas(base / mount, path, _v1_quota)
    return min(quotas) if quotas else None


def _quotas(mount: Path, path: str, read: Callable[[Path], float | None]) -> list[float]:
    """The quotas `read` finds in the cgroup at `path` under `mount` and in each above it, up
    to the mount itself (a container sees its own cgroup at its mount's root)."""
    parts = [part for part in path.strip().split("/") if part]
    found = []
    for depth in range(len(parts), -1, -1):
        quota = read(mount.joinpath(*parts[:depth]))
        if quota is not None:
            found.append(quota)
    return found


def _read_words(path: Path) -> list[str]:
    """The file's whitespace-separated words; none where it cannot be read."""
    try:
        return path.read_text(encoding="ascii").split()
    except (OSError, UnicodeDecodeError):
        return []


def _v2_quota(folder: Path) -> float | None:
    """cgroup v2: `cpu.max` is "quota period", the quota "max" where unlimited."""
    words = _read_words(folder / "cpu.max")
    try:
        quota, period = float(words[0]), float(words[1])
    except (IndexError, ValueError):  # absent, or "max"
        return None
    return quota / period if quota > 0 and period > 0 else None


def _v1_quota(folder: Path) -> float | None:
    """cgroup v1: `cpu.cfs_quota_us` (-1 where unlimited) over `cpu.cfs_period_us`."""
    try:
        quota = float(_read_words(folder / "cpu.cfs_quota_us")[0])
        period = float(_read_words(folder / "cpu.cfs_period_us")[0])
    except (IndexError, ValueError):
        return None
    return quota / period if quota > 0 and period > 0 else None
