"""What `compare` adds over the same runs done plainly, for one or more checkouts, interleaved.

    python benchmarks/bench_compare.py [out.json] [--checkout PATH ...] [--repeats 3]
                                       [--duration 60]      # default results/compare.json

The study: single_car cut to `duration` seconds under lbcs, cbf, orca and apf, seeds 0:2, on
MuJoCo (8 runs). Each repeat runs, for every checkout in turn (its code first on PYTHONPATH,
this venv's packages): the same 8 runs as `pipeline.simulate` calls in one fresh process,
without the ode reference, as compare makes them (the plain runs: their own wall time, and
the process's whole wall time with its start and imports),
then `python -m lbcs_mujoco compare ... --workers 1` (its whole wall time, and the rows' own
wall_s from its summary; with a core to spare the study's own process writes the kept
folders, study/batch.py). The overhead is compare's wall time over the plain runs' (the
target: 5 %), and over the plain process's; and the CPU seconds of each process tree (its
children's included), which a shared machine's load moves much less than wall time. Medians
over the repeats; the load average beside them. Every checkout's kernels are compiled before
the first timing: one plain process and one compare each, untimed, then a wait until no
kernel compile helper runs (a deferred batch's helper finishes after its run).
"""

from __future__ import annotations

import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml
from common import machine, wait_for_compile_helpers, write_results

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
KINDS, SEEDS = ("lbcs", "cbf", "orca", "apf"), 2
TARGET = 0.05

PLAIN = r"""
import json, sys, time
started = time.perf_counter()
import yaml
from lbcs_mujoco.pipeline import simulate
from lbcs_mujoco.scenario.seeding import seeded_raw
from lbcs_mujoco.scenario.spec import scenario_from_dict
raw = yaml.safe_load(open(sys.argv[1], encoding="utf-8"))
runs = 0.0
for kind in sys.argv[2].split(","):
    for seed in range(int(sys.argv[3])):
        edited = {**raw, "controller": {**raw.get("controller", {}), "kind": kind}}
        seeded, _ = seeded_raw(edited, seed, 0.0, "bench")
        tick = time.perf_counter()
        simulate(scenario_from_dict(seeded, "bench", raw["name"]), "mujoco", with_reference=False)
        runs += time.perf_counter() - tick
print(json.dumps({"runs_s": runs, "process_s": time.perf_counter() - started}))
"""


def environment(checkout: Path) -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": str(checkout), "MUJOCO_GL": "egl"}


def children_cpu() -> float:
    """CPU seconds (user + system) of the finished child processes, theirs included."""
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def plain(checkout: Path, scenario: Path) -> dict:
    started, cpu = time.perf_counter(), children_cpu()
    done = subprocess.run([sys.executable, "-c", PLAIN, str(scenario), ",".join(KINDS),
                           str(SEEDS)], env=environment(checkout), capture_output=True,
                          text=True, check=True)
    return {**json.loads(done.stdout.splitlines()[-1]),
            "process_s": time.perf_counter() - started, "cpu_s": children_cpu() - cpu}


def compare(checkout: Path, scenario: Path, folder: Path) -> dict:
    out = folder / f"out_{time.monotonic_ns()}"
    started, cpu = time.perf_counter(), children_cpu()
    subprocess.run([sys.executable, "-m", "lbcs_mujoco", "compare", str(scenario),
                    "--controllers", ",".join(KINDS), "--seeds", f"0:{SEEDS}",
                    "--backend", "mujoco", "--workers", "1", "--quiet", "--out", str(out)],
                   env=environment(checkout), capture_output=True, check=True, cwd=folder)
    total, cpu = time.perf_counter() - started, children_cpu() - cpu
    timing = json.loads((out / "summary.json").read_text(encoding="utf-8"))["timing"]
    return {"total_s": total, "cpu_s": cpu, "rows_wall_s": timing["runs_wall_s"],
            "batch_s": timing["wall_s"]}


def run(checkouts: list[Path], repeats: int, duration: float) -> dict:
    raw = yaml.safe_load((REPO / "scenarios" / "single_car.yaml").read_text(encoding="utf-8"))
    raw["name"], raw["time"]["duration"] = "bench_single_car", duration
    samples: dict[str, list[dict]] = {str(c): [] for c in checkouts}
    with tempfile.TemporaryDirectory() as name:
        folder = Path(name)
        scenario = folder / "bench_single_car.yaml"
        scenario.write_text(yaml.safe_dump(raw), encoding="utf-8")
        for checkout in checkouts:  # compile (or load) each checkout's kernels: untimed
            plain(checkout, scenario)
            compare(checkout, scenario, folder)
            wait_for_compile_helpers()
        for _ in range(repeats):
            for checkout in checkouts:
                sample = {"plain": plain(checkout, scenario),
                          "compare": compare(checkout, scenario, folder),
                          "load": os.getloadavg()[0]}
                samples[str(checkout)].append(sample)
                print(checkout, json.dumps(sample), file=sys.stderr)
    rows = []
    for checkout, runs in samples.items():
        def median(key: str, item: str, runs: list[dict] = runs) -> float:
            return statistics.median(sample[key][item] for sample in runs)

        over_runs = statistics.median(s["compare"]["total_s"] / s["plain"]["runs_s"] - 1
                                      for s in runs)
        rows.append({"checkout": checkout, "repeats": len(runs),
                     "plain_runs_s": median("plain", "runs_s"),
                     "plain_process_s": median("plain", "process_s"),
                     "compare_total_s": median("compare", "total_s"),
                     "compare_rows_wall_s": median("compare", "rows_wall_s"),
                     "overhead_over_runs": over_runs,
                     "overhead_over_process": statistics.median(
                         s["compare"]["total_s"] / s["plain"]["process_s"] - 1 for s in runs),
                     "plain_process_cpu_s": median("plain", "cpu_s"),
                     "compare_cpu_s": median("compare", "cpu_s"),
                     "cpu_overhead": statistics.median(
                         s["compare"]["cpu_s"] / s["plain"]["cpu_s"] - 1 for s in runs),
                     "loads": [s["load"] for s in runs], "samples": runs,
                     "target": TARGET, "met": over_runs <= TARGET})
    return {"machine": machine(), "runs": len(KINDS) * SEEDS, "duration_s": duration,
            "rows": rows}


if __name__ == "__main__":
    args = sys.argv[1:]
    checkouts = [Path(args[i + 1]).resolve() for i, a in enumerate(args) if a == "--checkout"]
    repeats = int(args[args.index("--repeats") + 1]) if "--repeats" in args else 3
    duration = float(args[args.index("--duration") + 1]) if "--duration" in args else 60.0
    named = {"--checkout", "--repeats", "--duration"}
    positional = [a for i, a in enumerate(args)
                  if a not in named and (i == 0 or args[i - 1] not in named)]
    out = Path(positional[0]) if positional else HERE / "results" / "compare.json"
    write_results(out, lambda: run(checkouts or [REPO], repeats, duration))
