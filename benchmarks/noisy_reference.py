"""The cost of the paper scenario's steering-limited ideal reference under a held, noisy
command (docs/numerics.md, "The steering limit under a held sigma"): the 500 s run on ode
(compiled, dopri5 defaults) with `steering_limit: clip` at sensor position noise 0.3, 0.1 and
0 (fault seed 1), and its unlimited twin at 0.3; per row the accepted and rejected steps (load
independent), the mode switches and the CPU seconds of the run (one process, one after the
other).

    python benchmarks/noisy_reference.py [out.json] [--quick]
                      # default results/noisy_reference.json; --quick: the first 200 s
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import yaml
from common import machine, write_results

from lbcs_mujoco.scenario.spec import scenario_from_dict
from lbcs_mujoco.simulation import Simulation

HERE = Path(__file__).resolve().parent
PAPER = HERE.parent / "scenarios" / "paper.yaml"
ROWS = ((0.3, "clip"), (0.1, "clip"), (0.0, "clip"), (0.3, None))  # noise, steering limit


def reference(noise: float, limit: str | None, duration: float | None) -> dict:
    raw = yaml.safe_load(PAPER.read_text(encoding="utf-8"))
    if limit is not None:
        raw.setdefault("controller", {})["steering_limit"] = limit
    if noise > 0:
        raw.setdefault("physics", {})["faults"] = {"sensor_noise": {"position": noise},
                                                   "seed": 1}
    if duration is not None:
        raw["time"]["duration"] = duration
    scenario = scenario_from_dict(raw, "paper")
    sim = Simulation(scenario, "ode")
    started = time.process_time()
    sim.step(n=scenario.steps)
    cpu = time.process_time() - started
    steps = sim._physics.integration()
    return {"position_noise": noise, "steering_limit": limit, "periods": sim.steps,
            "stop": sim.stop_reason, "accepted_steps": steps["accepted_steps"],
            "rejected_steps": steps["rejected_steps"],
            "mode_switches": steps.get("mode_switches"), "min_step": steps["min_step"],
            "cpu_s": cpu}


def run(quick: bool) -> dict:
    duration = 200.0 if quick else None
    rows = [reference(noise, limit, duration) for noise, limit in ROWS]
    for row in rows:
        print(f"noise {row['position_noise']:.1f} {row['steering_limit'] or 'none':4s}: "
              f"{row['accepted_steps']} accepted, {row['rejected_steps']} rejected, "
              f"{row['cpu_s']:.1f} CPU-s", file=sys.stderr)
    return {"machine": machine(), "quick": quick, "rows": rows}


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if a != "--quick"]
    out = Path(args[0]) if args else HERE / "results" / "noisy_reference.json"
    write_results(out, lambda: run("--quick" in sys.argv))
