"""How many cores a process may use: its affinity mask, bounded by its cgroup's CPU quota
(threads.usable_cores, threads.cpu_quota), on file trees laid out as Linux lays them."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from lbcs_mujoco.threads import cpu_quota, usable_cores


def _tree(root: Path, cgroup: str, files: dict[str, str]) -> Path:
    """A fake / with /proc/self/cgroup holding `cgroup` and each of `files` (a path below
    /sys/fs/cgroup: its text)."""
    (root / "proc/self").mkdir(parents=True)
    (root / "proc/self/cgroup").write_text(cgroup, encoding="ascii")
    for name, text in files.items():
        path = root / "sys/fs/cgroup" / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="ascii")
    return root


def _mask() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else \
        os.cpu_count() or 1


@pytest.mark.parametrize(("cgroup", "files", "quota"), [
    # cgroup v2, a container's own cgroup at the mount's root: two cores' worth
    ("0::/\n", {"cpu.max": "200000 100000\n"}, 2.0),
    # v2 unlimited
    ("0::/\n", {"cpu.max": "max 100000\n"}, None),
    # v2, nested: the parent's 1.5 cores bound the child's 4
    ("0::/jobs/one\n", {"jobs/cpu.max": "150000 100000\n",
                         "jobs/one/cpu.max": "400000 100000\n"}, 1.5),
    # v1 with the cpu controller beside cpuacct, a docker path above the container's mount
    ("4:cpu,cpuacct:/docker/abc\n3:memory:/docker/abc\n",
     {"cpu,cpuacct/cpu.cfs_quota_us": "50000\n", "cpu,cpuacct/cpu.cfs_period_us": "100000\n"},
     0.5),
    # v1 unlimited (-1), as on this project's machines
    ("1:cpu:/\n", {"cpu/cpu.cfs_quota_us": "-1\n", "cpu/cpu.cfs_period_us": "100000\n"}, None),
    # no cgroup files at all
    ("0::/\n", {}, None),
])
def test_the_cpu_quota_is_read_from_the_cgroup_files(tmp_path: Path, cgroup: str,
                                                      files: dict[str, str],
                                                      quota: float | None) -> None:
    assert cpu_quota(_tree(tmp_path, cgroup, files)) == quota


def test_a_quota_bounds_the_cores_rounded_up(tmp_path: Path) -> None:
    """A container given 1.5 CPUs on a machine of more cores gets 2 workers' worth, one given
    half a CPU gets 1; without a quota the mask counts (the control: the count before the
    quota was read)."""
    mask = _mask()
    half = _tree(tmp_path / "half", "0::/\n", {"cpu.max": "50000 100000\n"})
    assert usable_cores(half) == 1
    unlimited = _tree(tmp_path / "none", "0::/\n", {"cpu.max": "max 100000\n"})
    assert usable_cores(unlimited) == mask
    if mask >= 2:
        one_and_a_half = _tree(tmp_path / "1.5", "0::/\n", {"cpu.max": "150000 100000\n"})
        assert usable_cores(one_and_a_half) == 2
    assert usable_cores(tmp_path / "no_such_root") == mask
