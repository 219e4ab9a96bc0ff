"""The boid-boid cut-off's numerics (docs/math.md, "The cut-off"): how far a cut-off run is
from the all-pairs run, and how often L rises along the ideal (ode) run, for the shifted
truncation (interaction_width 0) and the smooth switch.

    python benchmarks/cutoff_study.py                  # writes benchmarks/results/cutoff.json
    python benchmarks/cutoff_study.py --quick          # shorter runs (a smoke test)
    python benchmarks/cutoff_study.py --part rises --widths 0 0.425 --dts 0.01

`rises`: large_swarm (or `--scenario`) on ode under fixed-step RK4 (`--method dopri5`: the
error-controlled integrator), per width and dt: the control periods in which L rose
(L_k > L_{k-1}), the largest rise and its time, the integrator's splits (rk4) or rejected
steps (dopri5), and how many close pairs sit within 0.01 of r_c at the end.
`--check-lyapunov` also turns on the exact mode's "L must not rise" step acceptance (the
stepper's own check), to see whether the cut-off run can live with it.

`distance`: large_swarm's cars among its first five swarms (250 boids), all pairs against
r_c = 2 with each width: the largest distance between the boid positions and between the
cars' positions at the record times, and each car's time to target.

`speed`: one compiled evaluation (the cell-list kernel) at large_swarm's state after 30 s,
for each width, the median of interleaved repeats: what the switch costs.
"""

from __future__ import annotations

import argparse
import copy
import json
import time
from pathlib import Path

import numpy as np
from common import machine, median_time

from lbcs_mujoco.kernels.adaptive import CHECK_L
from lbcs_mujoco.resources import resolve_scenario
from lbcs_mujoco.scenario.spec import Scenario, default_width, load_scenario, scenario_from_dict
from lbcs_mujoco.simulation import Simulation

RESULTS = Path(__file__).resolve().parent / "results" / "cutoff.json"
NEAR_KINK = 0.01  # a close pair within this of r_c "sits on the kink"


def variant(name: str, width: float | None, dt: float, duration: float | None = None,
            swarms: int | None = None, radius: float | None = 2.0,
            method: str = "rk4") -> Scenario:
    """Bundled scenario `name` with the cut-off's width (None: the default), dt, duration,
    its first `swarms` swarms, or all pairs (radius None), integrated with `method`."""
    raw = copy.deepcopy(load_scenario(resolve_scenario(name)).raw)
    raw["time"]["dt"] = dt
    raw["integration"] = {**raw.get("integration", {}), "method": method}
    if duration is not None:
        raw["time"]["duration"] = duration
    if swarms is not None:
        raw["swarms"] = raw["swarms"][:swarms]
    raw["controller"].pop("interaction_radius", None)
    if radius is not None:
        raw["controller"]["interaction_radius"] = radius
        if width is not None:
            raw["controller"]["interaction_width"] = width
    return scenario_from_dict(raw, name)


def run_rises(scenario: Scenario, check_lyapunov: bool) -> dict:
    """Step `scenario` on ode, recording L at each control step."""
    sim = Simulation(scenario, backend="ode")
    stepper = sim._physics.stepper
    if check_lyapunov and hasattr(stepper, "control"):  # dopri5 (compiled)
        stepper.control.tol[CHECK_L] = 1.0
    elif check_lyapunov:  # rk4
        stepper.check_lyapunov = True
    L = [sim.evaluation.L]
    started = time.perf_counter()
    while not sim.done:
        sim.step()
        L.append(sim.evaluation.L)
    wall = time.perf_counter() - started
    L = np.array(L)
    rise = np.diff(L)
    worst = int(np.argmax(rise))
    boids, r = sim.boid_pos, scenario.interaction_radius
    gaps = np.linalg.norm(boids[:, None] - boids[None], axis=2)[np.triu_indices(len(boids), 1)]
    close = gaps[gaps < r]
    steps = stepper.control.summary() if hasattr(stepper, "control") else None
    return {"width": scenario.interaction_width, "dt": scenario.dt,
            "method": scenario.integration.method, "steps": steps,
            "check_lyapunov": check_lyapunov, "t_end": sim.t, "stop": sim.stop_reason,
            "periods": len(rise), "rises": int((rise > 0).sum()),
            "max_rise": float(rise[worst]), "max_rise_t": (worst + 1) * scenario.dt,
            "L_start": float(L[0]), "L_end": float(L[-1]), "splits": stepper.splits,
            "close_pairs_end": len(close),
            "near_kink_end": int((close > r - NEAR_KINK).sum()), "wall_s": wall}


def trajectory(scenario: Scenario) -> dict:
    sim = Simulation(scenario, backend="ode")
    stride = max(1, round(scenario.record_period / scenario.dt))
    cars, boids = [sim.car_state.copy()], [sim.boid_pos.copy()]
    while not sim.done:
        sim.step()
        if sim.steps % stride == 0:
            cars.append(sim.car_state.copy())
            boids.append(sim.boid_pos.copy())
    return {"cars": np.array(cars), "boids": np.array(boids), "stop": sim.stop_reason,
            "t_end": sim.t}


def time_to_target(cars: np.ndarray, scenario: Scenario) -> list[float | None]:
    """Per car, the first record time its disk centre is within its target tolerance."""
    dist = np.linalg.norm(cars[:, :, :2] - scenario.cars.target[None, :, :2], axis=2)
    times = []
    for k in range(scenario.cars.count):
        inside = np.flatnonzero(dist[:, k] <= scenario.cars.target_tolerance[k])
        times.append(float(inside[0] * scenario.record_period) if len(inside) else None)
    return times


def distance(widths: list[float | None], duration: float, swarms: int) -> dict:
    reference_scenario = variant("large_swarm", None, 0.01, duration, swarms, radius=None)
    reference = trajectory(reference_scenario)
    rows = [{"width": "all pairs", "stop": reference["stop"],
             "time_to_target": time_to_target(reference["cars"], reference_scenario)}]
    for width in widths:
        scenario = variant("large_swarm", width, 0.01, duration, swarms)
        run = trajectory(scenario)
        steps = min(len(run["boids"]), len(reference["boids"]))
        boid_gap = np.linalg.norm(run["boids"][:steps] - reference["boids"][:steps], axis=2)
        car_gap = np.linalg.norm(run["cars"][:steps, :, :2] - reference["cars"][:steps, :, :2],
                                 axis=2)
        rows.append({"width": scenario.interaction_width, "stop": run["stop"],
                     "max_boid_distance": float(boid_gap.max()),
                     "median_final_boid_distance": float(np.median(boid_gap[-1])),
                     "max_car_distance": float(car_gap.max()),
                     "time_to_target": time_to_target(run["cars"], scenario)})
    return {"scenario": f"large_swarm, first {swarms} swarms ({swarms * 50} boids), ode, "
                        f"{duration:g} s, dt 0.01, r_c 2", "rows": rows}


def speed(widths: list[float], settle: float, repeats: int) -> dict:
    """Median seconds of one compiled evaluation per width at one settled state."""
    sim = Simulation(variant("large_swarm", None, 0.01, settle), backend="ode")
    while not sim.done:
        sim.step()
    cars, boids = sim.car_state.copy(), sim.boid_pos.copy()
    fields = {w: Simulation(variant("large_swarm", w, 0.01, 1.0), backend="ode").field
              for w in widths}
    samples: dict[float, list[float]] = {w: [] for w in widths}
    for _ in range(5):  # interleaved, so a change in the machine's load hits every width
        for w, field in fields.items():
            samples[w].append(median_time(lambda f=field: f.evaluate(cars, boids), repeats))
    return {"state": f"large_swarm (1000 boids, r_c 2) after {settle:g} s on ode",
            "rows": [{"width": w, "evaluate_us": 1e6 * float(np.median(samples[w]))}
                     for w in widths]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--part", choices=("rises", "distance", "speed", "all"), default="all")
    parser.add_argument("--widths", type=float, nargs="*", default=None,
                        help="interaction_width values (default: 0 and the default width)")
    parser.add_argument("--dts", type=float, nargs="*", default=[0.01, 0.005])
    parser.add_argument("--duration", type=float, default=None)
    parser.add_argument("--check-lyapunov", action="store_true")
    parser.add_argument("--method", choices=("rk4", "dopri5"), default="rk4",
                        help="integration.method of the `rises` runs (rk4: fixed-step RK4)")
    parser.add_argument("--scenario", default="large_swarm",
                        help="bundled scenario of the `rises` part (e.g. challenge/crowd_1000)")
    parser.add_argument("--out", type=Path, default=RESULTS)
    args = parser.parse_args()
    widths = args.widths if args.widths is not None else [0.0, default_width(2.0, 0.15)]
    results = {"machine": machine()}
    if args.part in ("rises", "all"):
        duration = args.duration or (10.0 if args.quick else None)
        results["rises"] = {"scenario": f"{args.scenario}, ode, exact, r_c 2", "rows": [
            run_rises(variant(args.scenario, w, dt, duration, method=args.method),
                      args.check_lyapunov)
            for w in widths for dt in args.dts]}
        for row in results["rises"]["rows"]:
            print(json.dumps(row), flush=True)
    if args.part in ("distance", "all"):
        results["distance"] = distance(widths, args.duration or (10.0 if args.quick else 60.0),
                                       swarms=5)
        print(json.dumps(results["distance"], indent=1), flush=True)
    if args.part in ("speed", "all"):
        results["speed"] = speed(widths, 5.0 if args.quick else 30.0, 20 if args.quick else 200)
        print(json.dumps(results["speed"], indent=1), flush=True)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(results, indent=1) + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
