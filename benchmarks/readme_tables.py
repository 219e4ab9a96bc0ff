"""docs/performance.md's tables, made from the benchmark JSON (never typed by hand).

    python benchmarks/readme_tables.py [results/kernels.json] [results/loop.json]

Prints two Markdown tables: one evaluation and one ideal / boid step, numpy against compiled
(bench_kernels.py), and the control loop of each scenario against its physics floor, both
engines (bench_loop.py).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent


def _us(seconds: float) -> str:
    us = 1e6 * seconds
    return f"{us:,.0f} µs" if us >= 100 else f"{us:.1f} µs"


def kernel_table(kernels: dict) -> str:
    lines = ["| what | numpy | compiled | speed-up | issue 11's target | max relative difference |",
             "|---|---|---|---|---|---|"]
    for row in kernels["evaluations"]:
        radius = row["interaction_radius"]
        what = (f"one evaluation, {row['boids']} boids x {row['cars']} car"
                + ("s" if row["cars"] > 1 else "")
                + (f", cut-off {radius:g}" if radius else ", all pairs"))
        target = f"<= {_us(row['target_s'])} " + ("(met)" if row["meets_target"] else "(missed)")
        lines.append(f"| {what} | {_us(row['numpy_s'])} | {_us(row['compiled_s'])} | "
                     f"x{row['speedup']:.0f} | {target} | {row['max_relative_difference']:.0e} |")
    for row in kernels["steps"]:
        what = {"ideal_step": "one ideal RK4 control period", "boid_step": "one boid RK4 "
                "period (cars held)"}.get(row["what"], row["what"])
        lines.append(f"| {what} ({row['scenario']}) | {_us(row['numpy_s'])} | "
                     f"{_us(row['compiled_s'])} | x{row['speedup']:.0f} | - | "
                     f"{row['max_relative_difference']:.0e} |")
    jit = kernels["jit"]
    lines.append(f"| JIT: compile (first run) / load from the cache | - | "
                 f"{jit['cold']['compile_or_load_s']:.1f} s / "
                 f"{jit['cached']['compile_or_load_s']:.2f} s | - | - | - |")
    return "\n".join(lines)


def loop_table(loop: dict) -> str:
    lines = ["| scenario | engine | integration | physics floor (`mj_step` x 5) | MuJoCo control "
             "step | step / floor | real-time factor, MuJoCo | real-time factor, ode |",
             "|---|---|---|---|---|---|---|---|"]
    for row in loop["rows"]:
        lines.append(f"| {row['scenario']} | {row['engine']} | {row.get('method', 'rk4')} | "
                     f"{_us(row['floor_s'])} | "
                     f"{_us(row['mujoco_step_s'])} | {row['ratio_to_floor']:.2f} | "
                     f"{row['mujoco_realtime_factor']:.1f} | {row['ode_realtime_factor']:.1f} |")
    return "\n".join(lines)


def main(argv: list[str]) -> None:
    kernels_path = Path(argv[0]) if argv else HERE / "results" / "kernels.json"
    loop_path = Path(argv[1]) if len(argv) > 1 else HERE / "results" / "loop.json"
    print(kernel_table(json.loads(kernels_path.read_text())["kernels"]))
    print()
    print(loop_table(json.loads(loop_path.read_text())["loop"]))


if __name__ == "__main__":
    main(sys.argv[1:])
