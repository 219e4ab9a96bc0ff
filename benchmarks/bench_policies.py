"""Controller step time of every kind at 100 boids, and what `compare` adds over its runs
(issue 13).

    python benchmarks/bench_policies.py [out.json] [--quick]     # default results/policies.json

Step time: each kind drives m = 1 or 10 cars straight through one swarm of 100 boids
(`crossing_scene`: nearly parked boids, alpha 0.05, so that the boids' own integration stays
stable when a car rides close) on the ode backend, its states (t, cars, boids) are recorded,
and a fresh policy of that kind replays them: `act` is timed call by call (median, 90 %
quantile, mean). Replaying the states the controller itself visited gives the realistic number
of nearby boids (the QP rows, the RVO2 agents). lbcs is the LbCS evaluation (its act), for
scale. Targets: cbf and apf <= 100 us, orca <= 300 us at 100 boids.

Compare overhead: the same MuJoCo runs once as plain `pipeline.simulate` calls in this process
(the runs themselves), once as `python -m lbcs_mujoco compare --workers 1` (a spawned worker,
the CSV store, the summary, tables and plots). Target: compare adds <= 5 %. The fixed cost
(starting the worker process, importing) is reported apart from the per-run cost (the rows'
own wall_s, which include validating the scenario and building the report).
"""

from __future__ import annotations

import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml
from common import machine, write_results

from lbcs_mujoco.lbcs.field import Controller
from lbcs_mujoco.pipeline import simulate
from lbcs_mujoco.policies import make_policy
from lbcs_mujoco.scenario.seeding import seeded_raw
from lbcs_mujoco.scenario.spec import Scenario, scenario_from_dict
from lbcs_mujoco.simulation import Simulation

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
TARGET_US = {"cbf": 100.0, "apf": 100.0, "orca": 300.0}
KINDS = ("cbf", "orca", "apf", "lbcs")


def crossing_scene(cars: int, duration: float) -> Scenario:
    """`cars` cars 4 units apart driving 52 units in +x through one swarm of 100 boids."""
    lanes = [30.0 + 4.0 * (k - (cars - 1) / 2) for k in range(cars)]
    raw = {"name": f"crossing_{cars}", "workspace": {"width": 60, "height": 60},
           "time": {"duration": duration, "dt": 0.01},
           "cars": [{"name": f"car{k}", "start": [4, y, 0.0], "target": [56, y, 0.0]}
                    for k, y in enumerate(lanes)],
           "swarms": [{"name": "crowd", "radius": 0.15, "count": 100, "center": [30, 30],
                       "spread": 5.0 if cars > 1 else 2.5, "seed": 3,
                       "gains": {"gamma": 0.05, "sigma": 0.5, "alpha": 0.05}}]}
    return scenario_from_dict(raw, raw["name"])


def recorded_states(scenario: Scenario, steps: int, every: int) -> list[tuple]:
    """(t, cars, boids) every `every` control steps of a run of `scenario` under its kind."""
    sim = Simulation(scenario, "ode")
    states = []
    while not sim.done and sim.steps < steps:
        if sim.steps % every == 0:
            states.append((sim.t, sim.car_state.copy(), sim.boid_pos.copy()))
        sim.step()
    return states


def step_times(scenario: Scenario, states: list[tuple]) -> dict:
    """A fresh policy replays `states` twice (the first pass warms caches); the second pass's
    per-call times."""
    policy = make_policy(scenario, Controller(scenario))
    for t, cars, boids in states:
        policy.act(t, cars, boids)
    policy.reset()
    samples = []
    for t, cars, boids in states:
        started = time.perf_counter()
        policy.act(t, cars, boids)
        samples.append(time.perf_counter() - started)
    described = policy.describe()
    return {"median_us": 1e6 * statistics.median(samples),
            "q90_us": 1e6 * float(np.quantile(samples, 0.9)),
            "mean_us": 1e6 * statistics.fmean(samples), "calls": len(samples),
            **({"qp_max_rows": described["qp"]["max_rows"]} if "qp" in described else {}),
            **({"rvo2_max_near_boids": described["rvo2"]["max_near_boids"]}
               if "rvo2" in described else {})}


def policy_rows(quick: bool) -> list[dict]:
    rows = []
    steps, every = (3000, 10) if quick else (6000, 6)
    for cars in (1, 10):
        base = crossing_scene(cars, duration=steps * 0.01)
        for kind in KINDS:
            scenario = base.with_controller(kind)
            states = recorded_states(scenario, steps, every)
            row = {"kind": kind, "boids": 100, "cars": cars,
                   "recorded_s": states[-1][0], **step_times(scenario, states)}
            if kind in TARGET_US:
                row["target_us"] = TARGET_US[kind]
                row["met"] = row["median_us"] <= TARGET_US[kind]
            rows.append(row)
            print(f"{kind} m={cars}: median {row['median_us']:.0f} us", file=sys.stderr)
    return rows


def compare_overhead(quick: bool) -> dict:
    """The runs of a small comparison, plain and through `compare --workers 1`."""
    raw = yaml.safe_load((REPO / "scenarios" / "single_car.yaml").read_text(encoding="utf-8"))
    raw["name"] = "bench_single_car"
    raw["time"]["duration"] = 20.0 if quick else 60.0
    kinds, seeds = ("lbcs", "cbf", "orca", "apf"), range(2)
    plain = 0.0
    for kind in kinds:
        for seed in seeds:
            edited = {**raw, "controller": {**raw.get("controller", {}), "kind": kind}}
            seeded, _ = seeded_raw(edited, seed, 0.0, "bench")
            started = time.perf_counter()
            simulate(scenario_from_dict(seeded, "bench", raw["name"]), "mujoco",
                     with_reference=False)
            plain += time.perf_counter() - started
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "bench_single_car.yaml"
        path.write_text(yaml.safe_dump(raw), encoding="utf-8")
        started = time.perf_counter()
        subprocess.run([sys.executable, "-m", "lbcs_mujoco", "compare", str(path),
                        "--controllers", ",".join(kinds), "--seeds", f"0:{len(seeds)}",
                        "--backend", "mujoco", "--workers", "1", "--quiet",
                        "--out", str(Path(folder) / "out")], check=True,
                       capture_output=True)
        total = time.perf_counter() - started
        summary = json.loads((Path(folder) / "out" / "summary.json").read_text())
    rows_wall = summary["timing"]["runs_wall_s"]
    return {"runs": len(kinds) * len(seeds), "simulated_s_per_run": raw["time"]["duration"],
            "plain_runs_s": plain, "compare_total_s": total, "compare_rows_wall_s": rows_wall,
            "overhead_total": total / plain - 1,
            "overhead_per_run": rows_wall / plain - 1,
            "fixed_s": total - rows_wall, "target": 0.05,
            "met": total / plain - 1 <= 0.05}


def run(quick: bool = False) -> dict:
    return {"machine": machine(), "quick": quick, "policies": policy_rows(quick),
            "compare": compare_overhead(quick)}


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if a != "--quick"]
    out = Path(args[0] if args else HERE / "results" / "policies.json")
    write_results(out, lambda: run("--quick" in sys.argv))
