"""Controller cost per evaluation (L, gradient, sigma, boid velocities), issue 5.

    python benchmarks/bench_controller.py [out.json]

For n = 10, 100, 1000, 5000 boids and m = 1, 10 cars: the exact all-pairs evaluation, the
`interaction_radius` (KD-tree) evaluation, and for n <= 100 the plain Python-loop
transcription (benchmarks/loop_reference.py) as the baseline, checked to the same answers to
1e-12. All in one process, side by side; medians over repeats.
"""

from __future__ import annotations

import json
import sys
from functools import partial
from pathlib import Path

import numpy as np
from common import machine, median_time, start_state, synthetic_scenario
from loop_reference import loop_controller

from lbcs_mujoco.lbcs.field import Controller

RADIUS = 3.0  # interaction_radius used for the cut-off figures


def run(quick: bool = False) -> dict:
    rows = []
    sizes = (10, 100, 1000, 5000)
    for n in sizes:
        for m in (1, 10):
            scenario = synthetic_scenario(n, m)
            cars, boids = start_state(scenario)
            exact = Controller(scenario)
            repeats = 200 if n <= 100 else (20 if n <= 1000 else 5)
            row = {"boids": n, "cars": m,
                   "exact_s": median_time(partial(exact.evaluate, cars, boids), repeats)}
            cut_scenario = synthetic_scenario(n, m, interaction_radius=RADIUS)
            cut = Controller(cut_scenario)
            row["radius_s"] = median_time(partial(cut.evaluate, cars, boids), repeats)
            ev, ev_cut = exact.evaluate(cars, boids), cut.evaluate(cars, boids)
            row["radius_dLdt_relative_change"] = abs(ev_cut.dLdt - ev.dLdt) / abs(ev.dLdt)
            row["radius_boid_velocity_max_change"] = float(np.abs(ev_cut.boid_vel
                                                                  - ev.boid_vel).max())
            if n <= 100:
                row["loop_s"] = median_time(partial(loop_controller, scenario, cars, boids),
                                            max(3, repeats // 20), warmup=1)
                sigma, velocity, _ = loop_controller(scenario, cars, boids)
                row["loop_max_relative_difference"] = float(max(
                    np.abs(ev.sigma - sigma).max() / np.abs(sigma).max(),
                    np.abs(ev.boid_vel - velocity).max() / np.abs(velocity).max()))
                row["speedup_vs_loop"] = row["loop_s"] / row["exact_s"]
            rows.append(row)
            print(f"controller n={n:5d} m={m:2d}: exact {row['exact_s'] * 1e6:9.1f} us, "
                  f"radius {row['radius_s'] * 1e6:8.1f} us"
                  + (f", loop {row['loop_s'] * 1e6:9.1f} us "
                     f"(x{row['speedup_vs_loop']:.0f}, diff "
                     f"{row['loop_max_relative_difference']:.1e})" if "loop_s" in row else ""),
                  file=sys.stderr)
    return {"interaction_radius": RADIUS, "rows": rows}


if __name__ == "__main__":
    out = Path(sys.argv[1] if len(sys.argv) > 1 else "benchmarks/results/controller.json")
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"machine": machine(), "controller": run()}, indent=2))
