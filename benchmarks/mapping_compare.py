"""Both force mappings on every bundled scenario (issue 3's note): tracking error against the
ode reference, rear-axle slip, eq. (1) residual, acceleration tracking, steps per second.

    python benchmarks/mapping_compare.py [out.json] [--scenarios single_car,crossing]

One ode reference per scenario, shared by both mappings (same scenario, same controller).
"""

from __future__ import annotations

import json
import sys
from dataclasses import replace
from pathlib import Path

from common import machine

from lbcs_mujoco.pipeline import simulate
from lbcs_mujoco.report import build_report
from lbcs_mujoco.scenario import load_scenario

REPO = Path(__file__).resolve().parents[1]


def run(names: list[str] | None = None) -> list[dict]:
    rows = []
    for path in sorted((REPO / "scenarios").glob("*.yaml")):
        if names and path.stem not in names:
            continue
        scenario = load_scenario(path)
        reference = simulate(scenario, "ode")
        for mapping in ("plain", "inverse-dynamics"):
            result = simulate(replace(scenario, mapping=mapping), "mujoco", reference=reference)
            report = build_report(result)
            details = report["physics"]
            row = {
                "scenario": scenario.name, "mapping": mapping, "passed": report["passed"],
                "complete": report["complete"], "stop": report["stop"],
                "reached": [car["reached"] for car in report["cars"]],
                "collisions": len(report["collisions"]),
                "tracking_max": report["tracking"]["max_position_error"],
                "tracking_rms": report["tracking"]["rms_position_error"],
                "max_lateral_slip": max(car["max_lateral_slip"] for car in report["cars"]),
                "max_position_law_residual": max(details["max_position_law_residual"]),
                "v_relative_rms": details["acceleration_tracking"]["v_relative_rms"],
                "w_relative_rms": details["acceleration_tracking"]["w_relative_rms"],
                "steps_per_s": report["timing"]["steps_per_s"],
                "realtime_factor": report["timing"]["realtime_factor"],
            }
            rows.append(row)
            print(json.dumps(row), file=sys.stderr, flush=True)
    return rows


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    chosen = next((a.split("=", 1)[1].split(",") for a in sys.argv[1:]
                   if a.startswith("--scenarios=")), None)
    out = Path(args[0] if args else REPO / "benchmarks" / "results" / "mapping.json")
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"machine": machine(), "rows": run(chosen)}, indent=2) + "\n")
