"""Speed on every path (issue 22): the ackermann car against inverse dynamics, contact gating on
large_swarm, the compiled steering limit, cbf's QP through daqp directly.

    python benchmarks/bench_speed.py [out.json] [--quick]     # default results/speed.json
    python benchmarks/bench_speed.py [out.json] --markdown    # the README's table from it

- `mapping`: paper and crossing on MuJoCo (controller.engine: compiled, no ode reference),
  inverse-dynamics and ackermann runs interleaved, `repeats` of each; real-time factor =
  simulated s / wall s of the run, the best of the repeats (the least disturbed on a shared
  machine) and the ratio ackermann / inverse-dynamics. Target: >= 0.8.
- `gating`: large_swarm on MuJoCo with contact gating (the default) under dopri5 (the
  default) and rk4, and under rk4 without the gate (removed); the real-time factors and,
  per control period, how many boids the gate had on (mean, 99 % quantile, max). Target
  >= 10x.
- `clip`: the steering-limited ideal run (`controller.steering_limit: clip`, an ackermann run's
  reference) of paper on the ode backend, compiled against numpy.
- `held`: the paths that step a held sigma (baselines on the ode backend, an actuation delay
  on either backend) against the plain lbcs run of the same scenario and backend: paper,
  real-time factors side by side, the ratio lbcs / other. Target: <= 1.5.
- `cbf`: cbf `act` at 100 boids and 1 car (bench_policies.crossing_scene, recorded states
  replayed): rows compiled or numpy, the QP solved by the compiled solver (with compiled rows:
  the whole period one call), by daqp called directly or through qpsolvers (numpy rows
  through qpsolvers is the path before issue 22); medians. Target <= 100 us.

Everything runs in this one process, side by side, and the load average before and after
is recorded: ratios within this run are what the numbers mean.
"""

from __future__ import annotations

import json
import os
import statistics
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
from bench_policies import crossing_scene, recorded_states
from common import machine, write_results

from lbcs_mujoco.pipeline import simulate
from lbcs_mujoco.policies.cbf import SOLVERS, CbfPolicy
from lbcs_mujoco.scenario.spec import Scenario, load_scenario
from lbcs_mujoco.simulation import Simulation

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
TARGETS = {"ackermann_over_inverse_dynamics": 0.8, "large_swarm_rtf": 10.0, "cbf_act_us": 100.0,
           "lbcs_over_held": 1.5}
DELAY_S = 0.05  # the robustness study's break point on the inverse-dynamics car


def scenario(name: str, duration: float | None = None) -> Scenario:
    loaded = load_scenario(REPO / "scenarios" / f"{name}.yaml")
    return loaded if duration is None else replace(loaded, duration=duration)


def mapping_rows(quick: bool) -> list[dict]:
    rows = []
    repeats = 1 if quick else 2
    for name in ("paper", "crossing"):
        base = scenario(name, 60.0 if quick else None)
        factors: dict[str, list[float]] = {"inverse-dynamics": [], "ackermann": []}
        for _ in range(repeats):
            for mapping in factors:
                result = simulate(base.with_mapping(mapping), "mujoco", with_reference=False)
                factors[mapping].append(result.steps * base.dt / result.wall_s)
        best = {mapping: max(values) for mapping, values in factors.items()}
        rows.append({"scenario": name, "simulated_s": base.duration, "rtf": factors,
                     "best_rtf": best,
                     "ratio": best["ackermann"] / best["inverse-dynamics"],
                     "target": TARGETS["ackermann_over_inverse_dynamics"]})
        print(f"{name}: ackermann / inverse-dynamics {rows[-1]['ratio']:.2f}", file=sys.stderr)
    return rows


def gating(quick: bool) -> dict:
    """large_swarm on MuJoCo under the default dopri5 (gated) and rk4 (gated and ungated, the
    gate removed: every boid in the broad phase, as before it), the same simulated time;
    boids the gate had on per control period, boid steps per period."""
    base = scenario("large_swarm", 10.0 if quick else 40.0)
    out: dict = {"simulated_s": base.duration, "boids": base.boids.count}
    for key, method, gated in (("dopri5_gated", "dopri5", True), ("gated", "rk4", True),
                               ("ungated", "rk4", False)):
        case = replace(base, integration=replace(base.integration, method=method))
        sim = Simulation(case, "mujoco")
        if not gated:
            sim._physics.gate = None
        counts = []
        started = time.perf_counter()
        while not sim.done:
            sim.step()
            if gated:
                counts.append(int(np.count_nonzero(sim._physics.gate.on)))
        wall = time.perf_counter() - started
        boids = sim._physics.steppers.summary(("boids",))
        out[key] = {"integration": method, "rtf": sim.steps * base.dt / wall,
                    "steps": sim.steps, "collisions": len(sim.collisions),
                    "boid_steps_per_period": boids["accepted_steps"] / sim.steps
                    if "accepted_steps" in boids else 1.0}
        if gated:
            out[key]["on_per_step"] = {"mean": float(np.mean(counts)),
                                       "q99": float(np.quantile(counts, 0.99)),
                                       "max": int(np.max(counts))}
        print(f"large_swarm {key}: {out[key]['rtf']:.1f}x", file=sys.stderr)
    out["speedup"] = out["gated"]["rtf"] / out["ungated"]["rtf"]
    out["target_rtf"] = TARGETS["large_swarm_rtf"]
    return out


def clip(quick: bool) -> dict:
    base = scenario("paper", 60.0 if quick else 200.0).with_steering_limit("clip")
    out: dict = {"scenario": "paper", "simulated_s": base.duration}
    for engine in ("compiled", "numpy"):
        case = replace(base, controller=replace(base.controller, engine=engine))
        result = simulate(case, "ode")
        out[engine] = {"rtf": result.steps * base.dt / result.wall_s,
                       "engine": result.integration["engine"]}
    out["speedup"] = out["compiled"]["rtf"] / out["numpy"]["rtf"]
    return out


def held(quick: bool) -> dict:
    """paper on the ode backend (lbcs, cbf, apf, orca, lbcs delayed) and on MuJoCo (lbcs, lbcs
    delayed), no reference run; real-time factor = simulated s / wall s, best of the
    repeats."""
    base = scenario("paper", 60.0 if quick else 200.0)
    delayed = replace(base, physics=replace(
        base.physics, faults=replace(base.physics.faults, actuation_delay=DELAY_S)))
    cases = {("ode", "lbcs"): base, ("ode", "cbf"): base.with_controller("cbf"),
             ("ode", "apf"): base.with_controller("apf"),
             ("ode", "orca"): base.with_controller("orca"),
             ("ode", f"lbcs, delay {DELAY_S:g} s"): delayed,
             ("mujoco", "lbcs"): base, ("mujoco", f"lbcs, delay {DELAY_S:g} s"): delayed}
    factors: dict[tuple, list[float]] = {key: [] for key in cases}
    for _ in range(1 if quick else 2):
        for (backend, name), case in cases.items():
            result = simulate(case, backend, with_reference=False)
            factors[(backend, name)].append(result.steps * case.dt / result.wall_s)
    rows = []
    for (backend, name), values in factors.items():
        plain = max(factors[(backend, "lbcs")])
        rows.append({"backend": backend, "run": name, "rtf": values, "best_rtf": max(values),
                     "lbcs_over_this": plain / max(values)})
        print(f"{backend} {name}: {max(values):.0f}x (lbcs / this "
              f"{rows[-1]['lbcs_over_this']:.2f})", file=sys.stderr)
    return {"scenario": "paper", "simulated_s": base.duration, "rows": rows,
            "target": TARGETS["lbcs_over_held"]}


def cbf(quick: bool) -> dict:
    base = crossing_scene(1, duration=30.0).with_controller("cbf")
    states = recorded_states(base, 3000, 10 if quick else 5)
    params = dict(base.controller.params)
    policies = {f"{engine} rows, {solver}": CbfPolicy(base, params, solver=solver,
                                                      engine=engine)
                for engine in ("compiled", "numpy") for solver in SOLVERS
                if solver != "compiled" or engine == "compiled"}
    samples: dict[str, list[float]] = {name: [] for name in policies}
    for _ in range(3):  # interleaved passes; each policy replays from a reset
        for name, policy in policies.items():
            policy.reset()
            for t, cars, boids in states:
                started = time.perf_counter()
                policy.act(t, cars, boids)
                samples[name].append(time.perf_counter() - started)
    out = {name: {"median_us": 1e6 * statistics.median(values),
                  "q90_us": 1e6 * float(np.quantile(values, 0.9))}
           for name, values in samples.items()}
    return {"boids": 100, "cars": 1, "calls": len(states), "act": out,
            "qp_max_rows": policies["compiled rows, daqp"].describe()["qp"]["max_rows"],
            "target_us": TARGETS["cbf_act_us"]}


def run(quick: bool = False) -> dict:
    load = {"before": os.getloadavg()}
    results = {"machine": machine(), "quick": quick, "mapping": mapping_rows(quick),
               "gating": gating(quick), "clip": clip(quick), "held": held(quick),
               "cbf": cbf(quick)}
    load["after"] = os.getloadavg()
    results["load_average"] = load
    return results


def markdown(results: dict) -> str:
    """The README's table: each measurement beside its target."""
    lines = ["| measurement | this run | target |", "|---|---|---|"]
    for row in results["mapping"]:
        best = row["best_rtf"]
        lines.append(f"| {row['scenario']} on MuJoCo: ackermann / inverse-dynamics real-time "
                     f"factor | {best['ackermann']:.1f}x / {best['inverse-dynamics']:.1f}x = "
                     f"{row['ratio']:.2f} | >= {row['target']} |")
    gate = results["gating"]
    on = gate["gated"]["on_per_step"]
    dopri5 = gate["dopri5_gated"]
    lines.append(f"| large_swarm on MuJoCo ({gate['simulated_s']:g} s), gated: dopri5 (the "
                 f"default) / rk4; rk4 ungated | {dopri5['rtf']:.1f}x "
                 f"({dopri5['boid_steps_per_period']:.2f} boid steps per period) / "
                 f"{gate['gated']['rtf']:.1f}x; {gate['ungated']['rtf']:.1f}x (gate x"
                 f"{gate['speedup']:.2f}); boids on per period: mean {on['mean']:.1f}, 99 % "
                 f"{on['q99']:.0f}, max {on['max']} of {gate['boids']} | >= "
                 f"{gate['target_rtf']:g}x |")
    clip_row = results["clip"]
    lines.append(f"| paper's steering-limited ode run ({clip_row['simulated_s']:g} s), compiled "
                 f"/ numpy | {clip_row['compiled']['rtf']:.0f}x / {clip_row['numpy']['rtf']:.1f}x "
                 f"(x{clip_row['speedup']:.0f}) | - |")
    held_runs = results["held"]
    for row in held_runs["rows"]:
        if row["run"] != "lbcs":
            plain = row["best_rtf"] * row["lbcs_over_this"]
            lines.append(f"| paper on {row['backend']} ({held_runs['simulated_s']:g} s): lbcs / "
                         f"{row['run']} real-time factor | {plain:.0f}x / {row['best_rtf']:.0f}x"
                         f" = {row['lbcs_over_this']:.2f} | <= {held_runs['target']} |")
    act = results["cbf"]["act"]
    lines.append("| cbf act, 100 boids, 1 car (median): compiled period (the compiled solver) / "
                 "compiled rows + daqp / numpy rows + daqp / numpy rows + qpsolvers (before) | "
                 f"{act['compiled rows, compiled']['median_us']:.0f} / "
                 f"{act['compiled rows, daqp']['median_us']:.0f} / "
                 f"{act['numpy rows, daqp']['median_us']:.0f} / "
                 f"{act['numpy rows, qpsolvers']['median_us']:.0f} us | <= "
                 f"{results['cbf']['target_us']:g} us |")
    load = results["load_average"]
    lines.append("")
    lines.append(f"Load average (1 min) {load['before'][0]:.1f} before, {load['after'][0]:.1f} "
                 f"after, on {results['machine']['cpus']} cores.")
    return "\n".join(lines)


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    out = Path(args[0] if args else HERE / "results" / "speed.json")
    if "--markdown" in sys.argv:
        print(markdown(json.loads(out.read_text())))
        sys.exit(0)
    print(markdown(write_results(out, lambda: run("--quick" in sys.argv))))
