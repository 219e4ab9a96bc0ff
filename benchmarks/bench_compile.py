"""Cold compile of the LbCS kernels: each entry point's compile time in a fresh process with an
empty numba cache, the warm (cached) load, and the number of specialisations compiled, for
every kernel group and for the groups the paper scenario calls (a run compiles only those:
kernels.kernel_groups), one entry after the other and as a run compiles them (on two cores a
helper process compiles the ideal stepper meanwhile: kernels/background.py); then
the README's first run (`run paper`, MuJoCo, its ode reference in a second process) cold and
warm, and cold with the old behaviour (both processes compile at once) for the ratio.

    python benchmarks/bench_compile.py            # writes benchmarks/results/compile.json
    python benchmarks/bench_compile.py --video    # the run with its video, as the README's
                                                  # (results/compile_video.json)

Every measurement runs in its own subprocess with its own empty NUMBA_CACHE_DIR, so nothing
compiled earlier in this process or on this machine counts. The load average goes beside each
number: on a shared 2-core machine the absolute times move with it.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / "benchmarks" / "results"  # compile.json, compile_video.json with --video

# Run in the child: compile every entry point in order, timing each, then count what numba
# compiled (specialisations of every dispatcher in the kernels package, helpers included).
CHILD = r"""
import json, sys, time
started = time.perf_counter()
from lbcs_mujoco.kernels import engine
import numba.core.registry
imported = time.perf_counter() - started
groups = list(engine.KERNEL_GROUPS) if sys.argv[1] == "all" else sys.argv[1].split(",")
times = []
for dispatcher, signature in [entry for name in groups for entry in engine.KERNEL_GROUPS[name]]:
    t0 = time.perf_counter()
    dispatcher.compile(signature)
    dispatcher.disable_compile()
    times.append([dispatcher.py_func.__module__ + "." + dispatcher.__name__,
                  time.perf_counter() - t0])
import importlib, pkgutil
from numba.core.registry import CPUDispatcher
import lbcs_mujoco.kernels as package
specialisations = {}
for info in pkgutil.iter_modules(package.__path__):
    module = importlib.import_module(f"{package.__name__}.{info.name}")
    for name, value in vars(module).items():
        if isinstance(value, CPUDispatcher) and value.py_func.__module__ == module.__name__:
            count = len(value.overloads)
            if count:
                specialisations[module.__name__.rsplit(".", 1)[1] + "." + name] = count
print(json.dumps({"groups": groups, "import_s": imported, "entry_points": times,
                  "total_s": time.perf_counter() - started,
                  "specialisations": specialisations}))
"""


# Run in the child: compile_kernels of the groups as a run does (the ideal stepper in a helper
# process on two cores).
AS_A_RUN = r"""
import json, sys, time
started = time.perf_counter()
from lbcs_mujoco.kernels import engine
engine.compile_kernels(*sys.argv[1].split(","))
print(json.dumps({"groups": sys.argv[1].split(","), "total_s": time.perf_counter() - started}))
"""


def _measure(cache_dir: str, groups: str, script: str = CHILD) -> dict:
    """`script` (CHILD or AS_A_RUN) for `groups` in a fresh process with its own cache."""
    env = {**os.environ, "NUMBA_CACHE_DIR": cache_dir}
    load_before = os.getloadavg()[0]
    out = subprocess.run([sys.executable, "-c", script, groups], env=env, capture_output=True,
                         text=True, check=True).stdout
    return {**json.loads(out.strip().splitlines()[-1]), "load_1min_before": load_before,
            "load_1min_after": os.getloadavg()[0]}


# `python -m lbcs_mujoco run paper` into a temporary folder; OLD undoes the parent's compile
# (simulation.prepare_engine), so the reference's process compiles beside the main one.
RUN = """
import sys
from lbcs_mujoco import pipeline
if sys.argv[1] == "OLD":
    pipeline.prepare_engine = lambda scenario: None
from lbcs_mujoco.__main__ import entry
sys.argv = ["lbcs-mujoco", "run", "paper", "--quiet", "--out", sys.argv[2], *sys.argv[3:]]
sys.exit(entry())
"""


def _run(cache_dir: str, out: str, mode: str, video: bool) -> dict:
    env = {**os.environ, "NUMBA_CACHE_DIR": cache_dir}
    extra = [] if video else ["--no-video"]
    load_before = os.getloadavg()[0]
    started = time.perf_counter()
    done = subprocess.run([sys.executable, "-c", RUN, mode, out, *extra], env=env,
                          capture_output=True, text=True)
    wall = time.perf_counter() - started
    notices = done.stderr.count("compiling the LbCS kernels")
    return {"mode": mode, "video": video, "wall_s": wall, "exit": done.returncode,
            "compile_notices": notices, "load_1min_before": load_before,
            "load_1min_after": os.getloadavg()[0]}


def main() -> None:
    video = "--video" in sys.argv[1:]
    with tempfile.TemporaryDirectory() as cache:
        cold = _measure(cache, "all")
        warm = _measure(cache, "all")
    from lbcs_mujoco.kernels.engine import kernel_groups
    from lbcs_mujoco.scenario.spec import load_scenario

    paper_groups = ",".join(kernel_groups(load_scenario(REPO / "scenarios" / "paper.yaml")))
    with tempfile.TemporaryDirectory() as cache:
        paper = _measure(cache, paper_groups)
    with tempfile.TemporaryDirectory() as cache:
        paper_as_a_run = _measure(cache, paper_groups, AS_A_RUN)
    runs = []
    with tempfile.TemporaryDirectory() as work:
        for mode in ("NEW", "OLD"):
            cache = os.path.join(work, f"cache-{mode}")
            runs.append({**_run(cache, os.path.join(work, mode), mode, video), "cache": "cold"})
        runs.append({**_run(os.path.join(work, "cache-NEW"), os.path.join(work, "NEW"), "NEW",
                            video), "cache": "warm"})
    new, old = runs[:2]
    result = {"cold": cold, "warm": warm, "paper_cold": paper,
              "paper_cold_as_a_run": paper_as_a_run, "runs": runs,
              "cold_run_ratio_old_over_new": old["wall_s"] / new["wall_s"],
              "cpu_count": os.cpu_count(), "python": sys.version.split()[0]}
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / ("compile_video.json" if video else "compile.json")).write_text(
        json.dumps(result, indent=1) + "\n")
    print(f"cold {cold['total_s']:.1f} s (load {cold['load_1min_before']:.1f}), "
          f"warm {warm['total_s']:.2f} s; entry points:")
    for name, seconds in cold["entry_points"]:
        print(f"  {seconds:7.2f} s  {name}")
    print("specialisations:", cold["specialisations"])
    print(f"the paper run's groups ({paper_groups}) cold: {paper['total_s']:.1f} s one entry "
          f"after the other, {paper_as_a_run['total_s']:.1f} s as a run compiles them")
    for run in runs:
        print(f"run paper ({run['cache']} cache, {run['mode']}): {run['wall_s']:.1f} s, "
              f"{run['compile_notices']} compile notice(s), load "
              f"{run['load_1min_before']:.1f}")
    print(f"cold run, old / new: {result['cold_run_ratio_old_over_new']:.2f}")


if __name__ == "__main__":
    main()
