"""MuJoCo and whole-run costs (issue 5): the physics floor, the loop, the bundled scenarios.

    python benchmarks/bench_physics.py [out.json]

- `mj_step` of each bundled scenario's compiled model with no controller (the physics floor);
- the full MuJoCo loop per control step (read-out, controller, mapping, boid RK4, substeps,
  contact log, checks, recording) and so the share outside `mj_step`;
- steps per second and real-time factor of each bundled scenario on ode and mujoco, no video,
  over its first `SIM_SECONDS` of simulated time (the rate, not the whole run, is the figure).
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import replace
from pathlib import Path

import mujoco
from common import machine, median_time

from lbcs_mujoco.physics.scene import build_scene
from lbcs_mujoco.pipeline import simulate
from lbcs_mujoco.scenario.spec import load_scenario

REPO = Path(__file__).resolve().parents[1]
SIM_SECONDS = 10.0


def mj_step_seconds(scenario, steps: int = 2000) -> float:
    scene = build_scene(scenario)
    data = mujoco.MjData(scene.model)

    def block() -> None:
        for _ in range(steps):
            mujoco.mj_step(scene.model, data)

    return median_time(block, repeats=3, warmup=1) / steps


def run(quick: bool = False) -> dict:
    rows = []
    seconds = SIM_SECONDS / 2 if quick else SIM_SECONDS
    for path in sorted((REPO / "scenarios").glob("*.yaml")):
        full = load_scenario(path)
        scenario = replace(full, duration=min(full.duration, seconds))
        substeps = max(1, round(scenario.dt / scenario.physics.timestep))
        step = mj_step_seconds(scenario)
        started = time.perf_counter()
        ode = simulate(scenario, "ode")
        ode_wall = time.perf_counter() - started
        physics = simulate(scenario, "mujoco", with_reference=False)
        per_control_step = physics.wall_s / physics.steps
        floor = substeps * step
        row = {
            "scenario": full.name, "boids": full.boids.count, "cars": full.cars.count,
            "simulated_s": scenario.duration, "substeps": substeps,
            "mj_step_s": step, "mujoco_control_step_s": per_control_step,
            "outside_mj_step_fraction": 1 - floor / per_control_step,
            "mujoco_steps_per_s": physics.steps / physics.wall_s,
            "mujoco_realtime_factor": scenario.duration / physics.wall_s,
            "ode_steps_per_s": ode.steps / ode_wall,
            "ode_realtime_factor": scenario.duration / ode_wall,
            "physics_only_realtime_factor": scenario.dt / floor,
        }
        rows.append(row)
        print(f"{full.name:12s} mj_step {step * 1e6:6.1f} us, loop {per_control_step * 1e3:6.2f} "
              f"ms/step ({100 * row['outside_mj_step_fraction']:.0f} % outside mj_step), "
              f"RTF mujoco {row['mujoco_realtime_factor']:5.1f}, ode "
              f"{row['ode_realtime_factor']:5.1f}, physics alone "
              f"{row['physics_only_realtime_factor']:5.0f}", file=sys.stderr)
    return {"sim_seconds": seconds, "rows": rows}


if __name__ == "__main__":
    out = Path(sys.argv[1] if len(sys.argv) > 1 else "benchmarks/results/physics.json")
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"machine": machine(), "physics": run()}, indent=2))
