"""How fast the command line starts: `--help`, `list` and `validate scenarios/paper.yaml`
against a process that only imports mujoco, numpy and yaml (docs/performance.md, "The
command line").

    python benchmarks/bench_cli.py [--repeats 7]   # writes benchmarks/results/cli.json

Each measurement is a fresh `python` process (wall time from start to exit, output
discarded); the commands and the baseline alternate within every repeat so that a load change
on a shared machine moves both, and the medians' ratio is what counts. The load average goes
beside the numbers.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

from common import machine, write_results

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / "benchmarks" / "results"
BASELINE = [sys.executable, "-c", "import mujoco, numpy, yaml"]
COMMANDS = {"--help": ["--help"], "list": ["list"],
            "validate": ["validate", str(REPO / "scenarios" / "paper.yaml")]}
TARGET_RATIO = 1.5


def wall_seconds(argv: list[str]) -> float:
    started = time.perf_counter()
    subprocess.run(argv, cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                   check=True)
    return time.perf_counter() - started


def measure(repeats: int) -> dict:
    cli = [sys.executable, "-m", "lbcs_mujoco"]
    samples: dict[str, list[float]] = {"baseline": [], **{name: [] for name in COMMANDS}}
    load_before = os.getloadavg()[0]
    wall_seconds(BASELINE)  # the first start reads files from disk: not counted
    for _ in range(repeats):
        samples["baseline"].append(wall_seconds(BASELINE))
        for name, args in COMMANDS.items():
            samples[name].append(wall_seconds(cli + args))
    medians = {name: statistics.median(values) for name, values in samples.items()}
    return {"machine": machine(), "repeats": repeats,
            "baseline": "python -c 'import mujoco, numpy, yaml'",
            "median_s": medians, "samples_s": samples,
            "ratio_to_baseline": {name: medians[name] / medians["baseline"]
                                  for name in COMMANDS},
            "target_ratio": TARGET_RATIO,
            "load_avg_1min": {"before": load_before, "after": os.getloadavg()[0]}}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--out", type=Path, default=RESULTS / "cli.json")
    args = parser.parse_args()
    results = write_results(args.out, lambda: measure(args.repeats))
    for name, ratio in results["ratio_to_baseline"].items():
        print(f"{name:>9}: {results['median_s'][name]:.3f} s = {ratio:.2f}x the baseline "
              f"({results['median_s']['baseline']:.3f} s)")


if __name__ == "__main__":
    main()
