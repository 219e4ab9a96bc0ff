"""Soak: the paper scenario on the ode backend for many times its duration (issue 7, item 6).

    .venv/bin/python benchmarks/soak.py [OUT.json] [--factor 10]

Runs `scenarios/paper.yaml` with `time.duration` multiplied by `--factor` (default 10; its
`record_period` is kept, so the recording is decimated and preallocated) and reports:
- peak RSS (`resource.getrusage`, the high-water mark) and current RSS (/proc/self/statm) at
  10 %, 50 % and 100 % of the steps, and their growth from 10 % to 100 %;
- the per-step cost of the first and of the last 1000 steps (timed through the `progress`
  callback of `pipeline.simulate`, which comes every few steps: each window and mark starts
  at the first call at or past its step), and their ratio.
Writes JSON to OUT.json (default benchmarks/results/soak.json) and prints it.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import sys
import time
from pathlib import Path

import yaml

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from lbcs_mujoco.outputs import atomic_write_json  # noqa: E402
from lbcs_mujoco.pipeline import simulate  # noqa: E402
from lbcs_mujoco.scenario.spec import scenario_from_dict  # noqa: E402

PAPER = REPO / "scenarios" / "paper.yaml"
WINDOW = 1000  # steps timed at the start and at the end


def peak_rss_mb() -> float:
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # KiB on Linux, bytes on macOS
    return peak / (1024 * 1024) if sys.platform == "darwin" else peak / 1024


def current_rss_mb() -> float | None:
    try:
        pages = int(Path("/proc/self/statm").read_text().split()[1])
    except (OSError, IndexError, ValueError):
        return None
    return pages * os.sysconf("SC_PAGE_SIZE") / (1024 * 1024)


def soak(factor: float = 10.0, window: int = WINDOW) -> dict:
    raw = yaml.safe_load(PAPER.read_text(encoding="utf-8"))
    base_duration = float(raw["time"]["duration"])
    raw["time"]["duration"] = base_duration * factor
    scenario = scenario_from_dict(raw, str(PAPER), default_name="paper")
    steps = scenario.steps
    window = max(1, min(window, steps // 4))
    marks = {round(steps * f): f"{round(100 * f)}%" for f in (0.1, 0.5, 1.0)}
    rss: dict[str, dict] = {}
    stamps: dict[str, tuple[int, float]] = {}  # name: (steps done, time)
    last_window_start = steps - window

    def stamp(name: str, step: int) -> None:
        stamps.setdefault(name, (step, time.perf_counter()))

    def progress(step: int) -> None:
        # Called every few steps (pipeline.STEPS_PER_CALL) with the number of steps done:
        # each mark is taken at the first call at or past it, with its own step count. The
        # first window starts at the first call, after the run's set-up (its kernels).
        stamp("first_start", step)
        if step >= stamps["first_start"][0] + window:
            stamp("first_end", step)
        if step >= last_window_start:
            stamp("last_start", step)
        if step >= steps:
            stamp("last_end", step)
        for at, label in marks.items():
            if step >= at and label not in rss:
                rss[label] = {"step": step, "peak_rss_mb": peak_rss_mb(),
                              "current_rss_mb": current_rss_mb()}

    rss_before = {"peak_rss_mb": peak_rss_mb(), "current_rss_mb": current_rss_mb()}
    started = time.perf_counter()
    result = simulate(scenario, "ode", on_step=progress)
    wall = time.perf_counter() - started

    def per_step(start: str, end: str) -> float | None:
        if start not in stamps or end not in stamps or stamps[end][0] <= stamps[start][0]:
            return None
        return (stamps[end][1] - stamps[start][1]) / (stamps[end][0] - stamps[start][0])

    first = per_step("first_start", "first_end")
    last = per_step("last_start", "last_end")
    growth = (rss["100%"]["peak_rss_mb"] - rss["10%"]["peak_rss_mb"]
              if "100%" in rss and "10%" in rss else None)
    current_growth = None
    if "100%" in rss and "10%" in rss and rss["10%"]["current_rss_mb"] is not None:
        current_growth = rss["100%"]["current_rss_mb"] - rss["10%"]["current_rss_mb"]
    return {
        "scenario": str(PAPER.relative_to(REPO)),
        "backend": "ode",
        "factor": factor,
        "duration": scenario.duration,
        "dt": scenario.dt,
        "record_period": scenario.record_period,
        "steps": steps,
        "steps_done": result.steps,
        "complete": result.complete,
        "stop": result.stop,
        "samples_recorded": len(result.trajectory.t),
        "wall_s": wall,
        "steps_per_s": result.steps / wall if wall > 0 else None,
        "rss_before_run": rss_before,
        "rss": rss,
        "peak_rss_growth_10_to_100_mb": growth,
        "current_rss_growth_10_to_100_mb": current_growth,
        "window_steps": window,
        "per_step_ms_first": 1000 * first if first is not None else None,
        "per_step_ms_last": 1000 * last if last is not None else None,
        "last_over_first": last / first if last is not None and first else None,
        "integration_splits": result.integration.get("splits"),
        "machine": platform.machine(),
        "cpus": os.cpu_count(),
        "python": platform.python_version(),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", nargs="?", default=str(REPO / "benchmarks" / "results" /
                                                      "soak.json"))
    parser.add_argument("--factor", type=float, default=10.0,
                        help="multiple of the paper scenario's duration (10)")
    args = parser.parse_args(argv)
    result = soak(args.factor)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_json(out, result)
    print(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
