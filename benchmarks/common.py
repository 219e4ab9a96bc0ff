"""Shared pieces of the benchmark scripts: timing medians and synthetic scenarios.

    seconds = median_time(lambda: controller.evaluate(x, b), repeats=50)
    scenario = synthetic_scenario(boids=1000, cars=10)
    results = write_results(out, lambda: run(quick))   # timed, written as JSON
"""

from __future__ import annotations

import json
import platform
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from lbcs_mujoco.scenario.spec import Scenario, scenario_from_dict


def median_time(call: Callable[[], object], repeats: int, warmup: int = 2) -> float:
    """Median wall time of `call` in seconds over `repeats` runs (after `warmup`)."""
    for _ in range(warmup):
        call()
    samples = []
    for _ in range(repeats):
        started = time.perf_counter()
        call()
        samples.append(time.perf_counter() - started)
    return statistics.median(samples)


def synthetic_scenario(boids: int, cars: int, interaction_radius: float | None = None,
                       duration: float = 10.0) -> Scenario:
    """`cars` cars along the bottom heading for the top, `boids` boids in two swarms in the
    middle of a workspace that grows with the swarm (constant density)."""
    side = max(60.0, 3.0 * np.sqrt(boids))
    raw = {
        "name": f"synthetic_{boids}_{cars}",
        "workspace": {"width": side, "height": side},
        "time": {"duration": duration, "dt": 0.01},
        "controller": {"mode": "exact"},
        "cars": [{"name": f"car{k}", "start": [5.0 + k * (side - 10) / max(cars, 1), 3.0, 1.57],
                  "target": [5.0 + k * (side - 10) / max(cars, 1), side - 3.0, 1.57]}
                 for k in range(cars)],
        "swarms": [{"name": f"swarm{s}", "radius": 0.2, "count": boids // 2 + boids % 2 * (1 - s),
                    "center": [side * (0.3 + 0.4 * s), side / 2], "spread": 0.07 * side,
                    "seed": s} for s in range(2 if boids > 1 else 1)],
    }
    if interaction_radius is not None:
        raw["controller"]["interaction_radius"] = interaction_radius
    return scenario_from_dict(raw, raw["name"])


def start_state(scenario: Scenario) -> tuple[np.ndarray, np.ndarray]:
    cars = np.zeros((scenario.cars.count, 5))
    cars[:, :3] = scenario.cars.start
    cars[:, 3] = 0.5 * scenario.cars.v_max
    return cars, scenario.boids.start.copy()


def machine() -> dict:
    import os

    return {"machine": platform.machine(), "processor": platform.processor(),
            "cpus": os.cpu_count(), "python": platform.python_version(),
            "numpy": np.__version__}


def wait_for_compile_helpers(poll_s: float = 1.0) -> None:
    """Return once no kernel compile helper (kernels/background.py, e.g. a deferred batch's,
    which finishes for the next run after its run ended) runs on this machine: a timing taken
    beside one measures its compile too. Needs /proc (Linux); elsewhere returns at once."""
    proc = Path("/proc")
    while proc.is_dir():
        running = False
        for entry in proc.iterdir():
            try:
                running = b"lbcs_mujoco.kernels.compile_helper" in (entry / "cmdline").read_bytes()
            except OSError:  # not a process, or it ended meanwhile
                continue
            if running:
                break
        if not running:
            return
        time.sleep(poll_s)


def write_results(out: Path, produce: Callable[[], dict]) -> dict:
    """`produce()`'s results with their `wall_s`, written to `out` as JSON (one line on stderr
    says where)."""
    started = time.perf_counter()
    results = produce()
    results["wall_s"] = time.perf_counter() - started
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(results, indent=2) + "\n")
    print(f"wrote {out} ({results['wall_s']:.0f} s)", file=sys.stderr)
    return results
