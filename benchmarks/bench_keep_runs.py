"""What keeping a study's run folder costs, against the run itself (docs/outputs.md, "The
pages"): the folder as studies keep it now (trajectory.npz, report.json, report.html with its
embedded plots over time; failure.png for a failed run) and as `run --no-video` writes one
(the four PNG plots besides).

    .venv/bin/python benchmarks/bench_keep_runs.py benchmarks/results/keep_runs.json [--quick]

For `crossing` on the ideal backend (180 s) and the same cut to 20 s (so that it fails) it
times the simulation, then each way of writing the folder (median of `--repeats`), and
records the folder's size in bytes. The ratios (folder / simulation) are what to quote: the
absolute seconds depend on the machine and its load.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from benchmarks.common import write_results  # noqa: E402
from lbcs_mujoco.outputs import OutputDir  # noqa: E402
from lbcs_mujoco.pipeline import RunOptions, simulate, write_outputs  # noqa: E402
from lbcs_mujoco.report.pages.run_page import RunPage  # noqa: E402
from lbcs_mujoco.report.summary import build_report  # noqa: E402
from lbcs_mujoco.scenario import load_scenario, scenario_from_dict  # noqa: E402

WAYS = {"kept_now": RunOptions(backend="ode", video=False, plots=False, failure_plot=True,
                               progress=False),
        "with_png_plots": RunOptions(backend="ode", video=False, progress=False)}


def measure(scenario, repeats: int) -> dict:
    started = time.perf_counter()
    result = simulate(scenario, "ode")
    simulate_s = time.perf_counter() - started
    found = {"scenario": scenario.name, "duration": scenario.duration,
             "passed": build_report(result)["passed"], "simulate_s": simulate_s}
    page = RunPage(scenario.description, "scenario", "", "python -m lbcs_mujoco run x",
                   index="../../index.html")
    for name, options in WAYS.items():
        seconds, size = [], 0
        for _ in range(repeats):
            with tempfile.TemporaryDirectory() as scratch:
                out = OutputDir.prepare(Path(scratch) / "run")
                tick = time.perf_counter()
                write_outputs(result, out, options, page=page)
                seconds.append(time.perf_counter() - tick)
                size = sum(p.stat().st_size for p in out.path.iterdir())
        seconds.sort()
        found[name] = {"median_s": seconds[len(seconds) // 2], "bytes": size,
                       "of_simulation": seconds[len(seconds) // 2] / simulate_s}
    return found


def run(quick: bool, repeats: int) -> dict:
    full = load_scenario(REPO / "scenarios" / "crossing.yaml")
    raw = dict(full.raw, time={**full.raw["time"], "duration": 20})
    cut = scenario_from_dict(raw, full.source, "crossing_20s")
    cases = [cut] if quick else [cut, full]
    return {"cases": [measure(scenario, 1 if quick else repeats) for scenario in cases],
            "note": "one 2-core machine shared with other work: quote the ratios"}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path)
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    results = write_results(args.out, lambda: run(args.quick, args.repeats))
    for case in results["cases"]:
        print(case["scenario"], {k: v for k, v in case.items() if k != "scenario"})


if __name__ == "__main__":
    main()
