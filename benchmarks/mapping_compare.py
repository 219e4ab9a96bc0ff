"""Every mapping on every bundled scenario (issues 3 and 12): tracking against the matching ideal
run, steering, rear slip, collisions, the claims, real-time factor; and the barrier guard.

    python benchmarks/mapping_compare.py [out.json] [--scenarios=single_car,crossing]
        [--mappings=plain,inverse-dynamics,ackermann] [--no-guard] [--markdown]

`plain` and `inverse-dynamics` are compared with the ideal (ode) run of the scenario, shared by
both; `ackermann` with the steering-limited ideal run (`controller.steering_limit: clip`), and
its distance to the unlimited one is given beside it. The guard part runs inverse-dynamics with
`physics.barrier_guard` 0.001 on the same scenarios and on RIDE (a car riding the v_max
barrier, tests/test_ackermann.py), against the unguarded run: which runs it rescues, and what it
costs in time to target. `--markdown` prints the tables of docs/real-car.md from the JSON rows.
"""

from __future__ import annotations

import json
import sys
from dataclasses import replace
from pathlib import Path

from common import machine

from lbcs_mujoco.pipeline import simulate
from lbcs_mujoco.report.summary import build_report
from lbcs_mujoco.scenario.spec import MAPPINGS, Scenario, load_scenario, scenario_from_dict
from lbcs_mujoco.simulation import run_reference

REPO = Path(__file__).resolve().parents[1]
GUARD = 0.001
RIDE = {"name": "ride", "description": "delta_1 = 13.5 over 24 units: rides v_max",
        "workspace": {"width": 40, "height": 20}, "time": {"duration": 40, "dt": 0.01},
        "cars": [{"name": "A", "start": [6, 10, 0.0], "target": [30, 10, 0.0],
                  "gains": {"delta": [13.5, 2]}}]}


def row_of(scenario: Scenario, report: dict, ideal: str) -> dict:
    """The table's columns from one MuJoCo report."""
    cars, details, tracking = report["cars"], report["physics"], report["tracking"] or {}
    unlimited = tracking.get("unlimited") or {}
    return {
        "scenario": scenario.name, "mapping": scenario.mapping, "ideal": ideal,
        "barrier_guard": scenario.physics.barrier_guard, "engine": scenario.controller.engine,
        "passed": report["passed"], "complete": report["complete"], "stop": report["stop"],
        "reached": [car["reached"] for car in cars],
        "time_to_target": [car["time_to_target"] for car in cars],
        "collisions": len(report["collisions"]),
        "tracking_max": tracking.get("max_position_error"),
        "tracking_rms": tracking.get("rms_position_error"),
        "tracking_per_car": tracking.get("per_car_max"),
        "unlimited_max": unlimited.get("max_position_error"),
        "unlimited_per_car": unlimited.get("per_car_max"),
        "steer_beyond_phi_max": max(car["steer_violated_fraction"] for car in cars),
        "max_steer_ratio": max(car["max_steer_ratio"] for car in cars),
        "steer_clipped": max(details.get("steer_clipped_fraction", [0.0])),
        "traction_clipped": max(details.get("traction_clipped_fraction", [0.0])),
        "max_lateral_slip": max(car["max_lateral_slip"] for car in cars),
        "max_wheel_spin": max(details["max_wheel_spin"]) if "max_wheel_spin" in details
        else None,
        "max_position_law_residual": max(details["max_position_law_residual"]),
        "v_relative_rms": details["acceleration_tracking"]["v_relative_rms"],
        "w_relative_rms": details["acceleration_tracking"]["w_relative_rms"],
        "claims": {claim["id"]: claim["held"] for claim in report["claims"]},
        "max_speed_ratio": max(car["max_speed_ratio"] for car in cars),
        "steps_per_s": report["timing"]["steps_per_s"],
        "realtime_factor": report["timing"]["realtime_factor"],
    }


def run(names: list[str] | None, mappings: tuple[str, ...], guard: bool) -> dict:
    rows, guard_rows = [], []
    scenarios = [load_scenario(path) for path in sorted((REPO / "scenarios").glob("*.yaml"))
                 if not names or path.stem in names]
    for scenario in scenarios:
        ideal = simulate(scenario, "ode")
        for mapping in mappings:
            case = scenario.with_mapping(mapping)
            reference = run_reference(case) if mapping == "ackermann" else ideal
            report = build_report(simulate(case, "mujoco", reference=reference))
            rows.append(row_of(case, report, "steering-limited" if mapping == "ackermann"
                               else "ideal"))
            print(json.dumps(rows[-1]), file=sys.stderr, flush=True)
    if guard:
        ride = scenario_from_dict(RIDE, "ride.yaml")
        for scenario in [ride, *scenarios]:
            case = scenario.with_mapping("inverse-dynamics")
            ideal = simulate(case, "ode")
            for value in (0.0, GUARD):
                guarded = replace(case, physics=replace(case.physics, barrier_guard=value))
                report = build_report(simulate(guarded, "mujoco", reference=ideal))
                guard_rows.append(row_of(guarded, report, "ideal"))
                print(json.dumps(guard_rows[-1]), file=sys.stderr, flush=True)
    return {"machine": machine(), "rows": rows, "guard_rows": guard_rows}


def markdown(results: dict) -> str:
    """docs/real-car.md's scenario x mapping table and the guard table."""
    lines = ["| scenario | mapping | reached (time to target) | tracking vs its ideal run "
             "(max, per car) | to the unlimited ideal run | beyond phi_max / clipped | rear "
             "slip | wheel spin | collisions | claims not held | real time |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for row in results["rows"]:
        reached = ", ".join(f"{t:.1f}" if t is not None else "NO" for t in row["time_to_target"])
        per_car = " / ".join(f"{e:.3f}" for e in row["tracking_per_car"] or [])
        unlimited = " / ".join(f"{e:.3f}" for e in row["unlimited_per_car"] or []) or "-"
        steer = f"{100 * row['steer_beyond_phi_max']:.1f} %"
        if row["mapping"] == "ackermann":
            steer += f" / {100 * row['steer_clipped']:.1f} %"
        spin = f"{row['max_wheel_spin']:.3f}" if row["max_wheel_spin"] is not None else "-"
        broken = ", ".join(k for k, held in row["claims"].items() if held is False) or "none"
        lines.append(f"| {row['scenario']} | {row['mapping']} | {reached} | {per_car} "
                     f"({row['ideal']}) | {unlimited} | {steer} | "
                     f"{row['max_lateral_slip']:.1e} | {spin} | {row['collisions']} | {broken} "
                     f"| {row['realtime_factor']:.1f}x |")
    if results.get("guard_rows"):
        lines += ["", "| scenario (inverse-dynamics) | barrier_guard | outcome | time to target "
                  "| max v/v_max | tracking max |", "|---|---|---|---|---|---|"]
        for row in results["guard_rows"]:
            outcome = "complete" if row["complete"] else f"stopped at {row['stop']['time']:.2f}"
            times = ", ".join(f"{t:.2f}" if t is not None else "-"
                              for t in row["time_to_target"])
            tracking = f"{row['tracking_max']:.3f}" if row["tracking_max"] is not None else "-"
            lines.append(f"| {row['scenario']} | {row['barrier_guard']:g} | {outcome} | {times} "
                         f"| {row['max_speed_ratio']:.5f} | {tracking} |")
    return "\n".join(lines)


def _option(name: str) -> str | None:
    return next((a.split("=", 1)[1] for a in sys.argv[1:] if a.startswith(f"--{name}=")), None)


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    out = Path(args[0] if args else REPO / "benchmarks" / "results" / "mapping.json")
    if "--markdown" in sys.argv:
        print(markdown(json.loads(out.read_text())))
        sys.exit(0)
    chosen = _option("scenarios")
    mappings = tuple((_option("mappings") or ",".join(MAPPINGS)).split(","))
    out.parent.mkdir(parents=True, exist_ok=True)
    results = run(chosen.split(",") if chosen else None, mappings, "--no-guard" not in sys.argv)
    out.write_text(json.dumps(results, indent=2) + "\n")
    print(markdown(results))
