"""The compiled kernels of two checkouts timed against each other, interleaved A, B, A, B, ...

    python benchmarks/ab_kernels.py TREE_A TREE_B [rounds] [out.json]
    python benchmarks/ab_kernels.py --one TREE        # one round of one tree (a child process)

Each round runs one fresh process per tree, in turn, with PYTHONPATH set to that tree (the
checkout's own kernels and numba cache; warm the caches first: a process that compiles is
timed like any other). A process times the compiled evaluation at 100 x 10 and 1000 x 10
(boids x cars, all pairs) and 5000 x 10 (cut-off 3), and one control period of the paper
scenario by the compiled RK4 ideal and boid steppers and the dopri5 ones. The result holds
per figure and tree the median over the rounds of each process's median call and the
minimum over the rounds of each process's fastest call, and B's over A's: on a loaded
machine a call of milliseconds is often preempted, and the fastest call is the steadier
figure. Default: 15 rounds, benchmarks/results/ab_kernels.json.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path

HERE = Path(__file__).resolve().parent


def call_times(call: Callable[[], object], repeats: int, warmup: int = 2) -> dict:
    """The median and the fastest of `repeats` timed calls (seconds), after `warmup`."""
    for _ in range(warmup):
        call()
    samples = []
    for _ in range(repeats):
        started = time.perf_counter()
        call()
        samples.append(time.perf_counter() - started)
    return {"median": statistics.median(samples), "min": min(samples)}


def one_round(tree: Path) -> dict:
    """The figures of `tree`'s kernels (seconds), in this process."""
    sys.path.insert(0, str(tree / "benchmarks"))
    from lbcs_mujoco.threads import limit_threads

    limit_threads()
    from common import start_state, synthetic_scenario

    import lbcs_mujoco
    from lbcs_mujoco.kernels import (
        CompiledAdaptiveBoidStepper,
        CompiledAdaptiveIdealStepper,
        CompiledBoidStepper,
        CompiledController,
        CompiledIdealStepper,
    )
    from lbcs_mujoco.physics.ode import initial_state
    from lbcs_mujoco.scenario import load_scenario

    if not Path(lbcs_mujoco.__file__).resolve().is_relative_to(tree.resolve()):
        raise SystemExit(f"imported {lbcs_mujoco.__file__}, not {tree}'s")
    out = {}
    for n, m, radius, repeats in ((100, 10, None, 400), (1000, 10, None, 60),
                                  (5000, 10, 3.0, 30)):
        scenario = synthetic_scenario(n, m, interaction_radius=radius)
        cars, boids = start_state(scenario)
        controller = CompiledController(scenario)
        out[f"evaluate_{n}x{m}"] = call_times(partial(controller.evaluate, cars, boids),
                                                repeats)
    scenario = load_scenario(tree / "scenarios" / "paper.yaml")
    cars, boids = initial_state(scenario)
    controller = CompiledController(scenario)
    ev, dt = controller.evaluate(cars, boids), scenario.dt
    ideal, boid = CompiledIdealStepper(controller), CompiledBoidStepper(controller)
    out["rk4_ideal_step"] = call_times(partial(ideal.step, 0.0, cars, boids, ev, dt), 200)
    out["rk4_boid_step"] = call_times(partial(boid.step, 0.0, cars, boids, dt, ev.boid_vel),
                                       200)
    for name, cls, args in (("dopri5_ideal_step", CompiledAdaptiveIdealStepper, (ev, dt)),
                            ("dopri5_boid_step", CompiledAdaptiveBoidStepper,
                             (dt, ev.boid_vel))):
        stepper = cls(controller, scenario.integration, dt)

        def period(stepper=stepper, args=args) -> None:
            stepper.control.reset()  # each period from the same start: no carried proposal
            stepper.step(0.0, cars, boids, *args)

        out[name] = call_times(period, 200)
    return out


def compare(tree_a: Path, tree_b: Path, rounds: int) -> dict:
    runs: dict[str, list[dict]] = {"A": [], "B": []}
    for _ in range(rounds):
        for label, tree in (("A", tree_a), ("B", tree_b)):
            env = {**os.environ, "PYTHONPATH": str(tree)}
            done = subprocess.run([sys.executable, __file__, "--one", str(tree)], env=env,
                                  check=True, capture_output=True, text=True, timeout=600)
            runs[label].append(json.loads(done.stdout))
    figures = {}
    for key in runs["A"][0]:
        row = {}
        for label in ("A", "B"):
            row[f"{label}_median_s"] = statistics.median(r[key]["median"] for r in runs[label])
            row[f"{label}_min_s"] = min(r[key]["min"] for r in runs[label])
        row["B_over_A_median"] = row["B_median_s"] / row["A_median_s"]
        row["B_over_A_min"] = row["B_min_s"] / row["A_min_s"]
        figures[key] = row
        print(f"{key:18s} A {row['A_min_s'] * 1e6:9.2f} us  B {row['B_min_s'] * 1e6:9.2f} us "
              f"(min)  B/A {row['B_over_A_min']:.3f} min, {row['B_over_A_median']:.3f} median",
              file=sys.stderr)
    return {"A": str(tree_a), "B": str(tree_b), "rounds": rounds, "figures": figures}


def main() -> None:
    if sys.argv[1] == "--one":
        print(json.dumps(one_round(Path(sys.argv[2]))))
        return
    sys.path.insert(0, str(HERE))
    from common import machine, write_results

    tree_a, tree_b = Path(sys.argv[1]), Path(sys.argv[2])
    rounds = int(sys.argv[3]) if len(sys.argv) > 3 else 15
    out = Path(sys.argv[4]) if len(sys.argv) > 4 else HERE / "results" / "ab_kernels.json"
    write_results(out, lambda: {"machine": machine(), **compare(tree_a, tree_b, rounds)})


if __name__ == "__main__":
    main()
