"""Steps per second of the Gymnasium environment: one raw env and a SyncVectorEnv of two, on
both backends, under random actions in the normalised Box (normalize_actions=True).

    python benchmarks/bench_envs.py          # writes benchmarks/results/envs.json

Each measurement steps for a fixed number of steps after a warm-up (the kernels compiled or
loaded, the first episode reset); episodes that end are reset, as an agent's loop does.
"""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
if str(HERE) not in sys.path:
    sys.path.insert(0, str(HERE))

from lbcs_mujoco.threads import limit_threads  # noqa: E402 - first: before numpy loads

limit_threads()
import gymnasium  # noqa: E402
import numpy as np  # noqa: E402
from common import machine  # noqa: E402

from lbcs_mujoco.envs import CarSwarmEnv  # noqa: E402

RESULTS = HERE / "results" / "envs.json"
SCENARIO = "single_car"
STEPS = 2000


def _raw(backend: str) -> float:
    env = CarSwarmEnv(SCENARIO, backend=backend, normalize_actions=True)
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    for _ in range(50):
        env.step(rng.uniform(-1, 1, 2).astype(np.float32))
    started = time.perf_counter()
    for _ in range(STEPS):
        _, _, terminated, truncated, _ = env.step(rng.uniform(-1, 1, 2).astype(np.float32))
        if terminated or truncated:
            env.reset()
    return STEPS / (time.perf_counter() - started)


def _vector(backend: str, count: int) -> float:
    envs = gymnasium.vector.SyncVectorEnv(
        [lambda: CarSwarmEnv(SCENARIO, backend=backend, normalize_actions=True)] * count)
    rng = np.random.default_rng(0)
    envs.reset(seed=0)
    for _ in range(50):
        envs.step(rng.uniform(-1, 1, (count, 2)).astype(np.float32))
    started = time.perf_counter()
    for _ in range(STEPS // count):
        envs.step(rng.uniform(-1, 1, (count, 2)).astype(np.float32))  # autoreset inside
    return (STEPS // count) * count / (time.perf_counter() - started)


def main() -> None:
    rows = []
    for backend in ("ode", "mujoco"):
        load = os.getloadavg()[0]
        rows.append({"backend": backend, "raw_steps_per_s": _raw(backend),
                     "sync_vector_x2_steps_per_s": _vector(backend, 2),
                     "load_1min_before": load})
        print(f"{backend}: raw {rows[-1]['raw_steps_per_s']:.0f} steps/s, SyncVectorEnv x2 "
              f"{rows[-1]['sync_vector_x2_steps_per_s']:.0f} env steps/s (load {load:.1f})")
    RESULTS.parent.mkdir(exist_ok=True)
    RESULTS.write_text(json.dumps({"scenario": SCENARIO, "steps": STEPS, "rows": rows,
                                   "machine": machine()}, indent=1) + "\n")


if __name__ == "__main__":
    main()
