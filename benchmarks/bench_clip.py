"""The steering limit's cost on the ideal backend: crossing4 under the robust preset with
`controller.steering_limit: clip` against the same run with `none` (docs/numerics.md, "The
steering limit as a switched system").

    python benchmarks/bench_clip.py LABEL [--duration 10] [--engines compiled,numpy]
        # writes results/clip_LABEL.json

For each engine the unlimited run and the clipped run of challenge/crossing4 with
`controller.params: {preset: robust}` on ode (dopri5 defaults, the first `--duration`
simulated seconds; the preset's own steering limit replaced by each) are run in this one
process, interleaved,
`--repeats` times each: accepted and rejected steps, the smallest step, the mode switches of
the switched integration where it reports them, and the wall time of each repeat (the median
is what the ratio uses). LABEL names the code measured (e.g. the commit).
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from pathlib import Path

import yaml
from common import machine, write_results

from lbcs_mujoco.scenario.spec import scenario_from_dict
from lbcs_mujoco.simulation import Simulation, prepare_engine

HERE = Path(__file__).resolve().parent
SCENE = HERE.parent / "scenarios" / "challenge" / "crossing4.yaml"


def one_run(limit: str, engine: str, duration: float) -> dict:
    raw = yaml.safe_load(SCENE.read_text())
    raw["controller"] = {**raw.get("controller", {}), "params": {"preset": "robust"},
                         "steering_limit": limit, "engine": engine}
    raw["time"] = {**raw["time"], "duration": duration}
    scenario = scenario_from_dict(raw, "crossing4")
    prepare_engine(scenario)
    started = time.perf_counter()
    sim = Simulation(scenario, "ode")
    while not sim.done:
        sim.step(n=1000)
    wall = time.perf_counter() - started
    result = sim.result()
    numerics = result.integration
    return {"wall_s": wall, "steps": sim.steps, "stop": sim.stop_reason,
            **{key: numerics.get(key) for key in ("accepted_steps", "rejected_steps",
                                                   "rejected_by", "min_step",
                                                   "mode_switches")}}


def measure(engines: list[str], duration: float, repeats: int) -> dict:
    load_before = os.getloadavg()
    rows = {}
    for engine in engines:
        runs: dict[str, list[dict]] = {"none": [], "clip": []}
        for _ in range(repeats):
            for limit in ("none", "clip"):
                runs[limit].append(one_run(limit, engine, duration))
        summary = {}
        for limit, done in runs.items():
            summary[limit] = {**{k: v for k, v in done[-1].items() if k != "wall_s"},
                              "wall_s": [r["wall_s"] for r in done],
                              "wall_median_s": statistics.median(r["wall_s"] for r in done)}
        summary["clip_over_none"] = summary["clip"]["wall_median_s"] / \
            summary["none"]["wall_median_s"]
        rows[engine] = summary
    return {"scene": "challenge/crossing4", "duration_s": duration, "repeats": repeats,
            "engines": rows, "load_before": load_before, "load_after": os.getloadavg(),
            **machine()}


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("label")
    parser.add_argument("--duration", type=float, default=10.0)
    parser.add_argument("--engines", default="compiled")
    parser.add_argument("--repeats", type=int, default=1)
    args = parser.parse_args()
    out = HERE / "results" / f"clip_{args.label}.json"
    write_results(out, lambda: {"label": args.label,
                                **measure(args.engines.split(","), args.duration,
                                          args.repeats)})


if __name__ == "__main__":
    main()
