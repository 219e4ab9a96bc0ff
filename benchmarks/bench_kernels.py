"""The compiled engine against the numpy reference (issue 11), side by side in one process.

    python benchmarks/bench_kernels.py [out.json] [--quick]

Medians over repeats of: one evaluation at 20 x 1, 100 x 1, 100 x 10, 1000 x 10 (boids x
cars, all pairs) and 5000 x 10 with the cut-off radius 3 (cell list / KD-tree); one ideal
RK4 step and one boid step of the paper scenario; each checked to the same answers
(`max_relative_difference`). The JIT figures come from fresh processes: `cold` compiles into
an empty cache, `cached` loads that cache (`import_numba_s` is numba's own import).
Issue 11's targets are in each row (`target_s`) for the evaluations.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from functools import partial
from pathlib import Path

HERE = Path(__file__).resolve().parent
if str(HERE) not in sys.path:
    sys.path.insert(0, str(HERE))

from lbcs_mujoco.threads import limit_threads  # noqa: E402 - first: before numpy loads

limit_threads()
import numpy as np  # noqa: E402
from common import machine, median_time, start_state, synthetic_scenario  # noqa: E402

from lbcs_mujoco.integration.rk4 import BoidStepper, IdealStepper  # noqa: E402
from lbcs_mujoco.kernels import (  # noqa: E402
    CompiledBoidStepper,
    CompiledController,
    CompiledIdealStepper,
)
from lbcs_mujoco.lbcs.field import Controller  # noqa: E402
from lbcs_mujoco.physics.ode import initial_state  # noqa: E402
from lbcs_mujoco.scenario.spec import load_scenario  # noqa: E402

RADIUS = 3.0
# (boids, cars, interaction_radius, issue 11's target in seconds)
EVALUATIONS = ((20, 1, None, 5e-6), (100, 1, None, 20e-6), (100, 10, None, 20e-6),
               (1000, 10, None, 1.5e-3), (5000, 10, RADIUS, 1.5e-3))

JIT_PROBE = """
import json, sys, time
started = time.perf_counter()
import numba  # noqa: F401
imported = time.perf_counter()
from lbcs_mujoco.kernels import compile_kernels
loaded = time.perf_counter()
compile_kernels()
done = time.perf_counter()
print(json.dumps({"import_numba_s": imported - started, "import_kernels_s": loaded - imported,
                  "compile_or_load_s": done - loaded}))
"""


def difference(a: np.ndarray, b: np.ndarray) -> float:
    """max |a - b| / max |b| (0 for empty arrays)."""
    return float(np.abs(a - b).max() / np.abs(b).max()) if b.size else 0.0


def evaluation_rows(quick: bool) -> list[dict]:
    rows = []
    for n, m, radius, target in EVALUATIONS:
        scenario = synthetic_scenario(n, m, interaction_radius=radius)
        cars, boids = start_state(scenario)
        numpy_ctrl, compiled = Controller(scenario), CompiledController(scenario)
        repeats = 2000 if n <= 100 else (30 if n <= 1000 else 10)
        if quick:
            repeats = max(3, repeats // 10)
        row = {"boids": n, "cars": m, "interaction_radius": radius, "target_s": target,
               "numpy_s": median_time(partial(numpy_ctrl.evaluate, cars, boids),
                                      max(3, repeats // 10)),
               "compiled_s": median_time(partial(compiled.evaluate, cars, boids), repeats)}
        ev, ref = compiled.evaluate(cars, boids), numpy_ctrl.evaluate(cars, boids)
        row["max_relative_difference"] = max(difference(ev.sigma, ref.sigma),
                                             difference(ev.boid_vel, ref.boid_vel),
                                             difference(np.array([ev.L]), np.array([ref.L])))
        row["speedup"] = row["numpy_s"] / row["compiled_s"]
        row["meets_target"] = row["compiled_s"] <= target
        rows.append(row)
        print(f"evaluation n={n:5d} m={m:2d} r={radius}: numpy {row['numpy_s'] * 1e6:9.1f} us, "
              f"compiled {row['compiled_s'] * 1e6:8.2f} us (x{row['speedup']:.0f}, target "
              f"{target * 1e6:g} us, diff {row['max_relative_difference']:.1e})",
              file=sys.stderr)
    return rows


def step_rows(quick: bool) -> list[dict]:
    """One control period of the paper scenario: the ode loop's ideal RK4 step and the MuJoCo
    loop's boid step (its evaluation's velocity reused), from the start state."""
    scenario = load_scenario(HERE.parent / "scenarios" / "paper.yaml")
    cars, boids = initial_state(scenario)
    dt = scenario.dt
    repeats = 100 if quick else 1000
    rows = []
    for what, numpy_cls, compiled_cls in (("ideal_step", IdealStepper, CompiledIdealStepper),
                                          ("boid_step", BoidStepper, CompiledBoidStepper)):
        results, row = [], {"scenario": "paper", "what": what}
        for engine, ctrl, cls in (("numpy", Controller(scenario), numpy_cls),
                                  ("compiled", CompiledController(scenario), compiled_cls)):
            stepper, ev = cls(ctrl), ctrl.evaluate(cars, boids)
            if what == "ideal_step":
                call = partial(stepper.step, 0.0, cars, boids, ev, dt)
                results.append(call()[0])
            else:
                call = partial(stepper.step, 0.0, cars, boids, dt, ev.boid_vel)
                results.append(call())
            row[f"{engine}_s"] = median_time(call, repeats // 10 if engine == "numpy"
                                             else repeats)
        row["max_relative_difference"] = difference(results[1], results[0])
        row["speedup"] = row["numpy_s"] / row["compiled_s"]
        rows.append(row)
        print(f"{what} (paper): numpy {row['numpy_s'] * 1e6:.1f} us, compiled "
              f"{row['compiled_s'] * 1e6:.2f} us (x{row['speedup']:.0f}, diff "
              f"{row['max_relative_difference']:.1e})", file=sys.stderr)
    return rows


def jit_times() -> dict:
    """Compile into an empty cache, then load it, each in a fresh process."""
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        runs = {}
        for label in ("cold", "cached"):
            done = subprocess.run([sys.executable, "-c", JIT_PROBE], env=env, check=True,
                                  capture_output=True, text=True, timeout=600)
            runs[label] = json.loads(done.stdout)
            print(f"jit {label}: {runs[label]['compile_or_load_s']:.2f} s "
                  f"(import numba {runs[label]['import_numba_s']:.2f} s)", file=sys.stderr)
    return runs


def run(quick: bool = False) -> dict:
    return {"interaction_radius": RADIUS, "evaluations": evaluation_rows(quick),
            "steps": step_rows(quick), "jit": jit_times()}


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if a != "--quick"]
    out = Path(args[0] if args else HERE / "results" / "kernels.json")
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"machine": machine(), "kernels": run("--quick" in sys.argv)},
                              indent=2) + "\n")
