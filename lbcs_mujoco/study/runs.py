"""One run of a study: a raw scenario dict on a backend -> its metric cells, as CSV strings.

    row = {"point": "0", "seed": "3", **run_cells(raw, "f.yaml", "ode")}

Every study's row holds these cells after its own identity columns (`run_columns` names them
in order, `wall_s` last: the only cell that depends on the machine). A run that raises is a
failed run, reported in its cells, never an exception out of a worker.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from typing import Any

from ..scenario import Scenario, scenario_from_dict

CAR_FIELDS = ("reached", "time_to_target", "min_clearance_boids", "min_clearance_cars",
              "min_clearance_walls")


def run_columns(car_names: Sequence[str]) -> list[str]:
    """The metric columns of a run whose scenarios name these cars, in CSV order."""
    cars = [f"{name}.{item}" for name in car_names for item in CAR_FIELDS]
    return ["passed", "complete", *cars, "min_clearance", "collisions", "max_dLdt",
            "tracking_error", *NUMERICS_COLUMNS, "failure", "wall_s"]


NUMERICS_COLUMNS = ("max_boid_speed", "L_rises", "converged")


def run_report(scenario: Scenario, backend: str, convergence: bool = False,
               with_reference: bool = True) -> dict:
    """The run's report.json dict; with `convergence` the run is repeated with finer
    numerics and the report's numerics.convergence filled (numerics.py)."""
    from ..numerics import convergence as check
    from ..numerics import refined_scenario
    from ..pipeline import simulate
    from ..report import build_report

    result = simulate(scenario, backend, with_reference=with_reference)
    report = build_report(result)
    if convergence:
        finer = simulate(refined_scenario(scenario, backend), backend,
                         with_reference=with_reference)
        report["numerics"]["convergence"] = check(report, build_report(finer), result, finer)
    return report


def numerics_cells(report: dict) -> dict[str, str]:
    """The NUMERICS_COLUMNS of a report: the fastest boid, how often L rose, and (after the
    convergence check) whether the verdicts stayed."""
    numerics = report["numerics"]
    check = numerics.get("convergence")
    return {"max_boid_speed": cell(numerics["max_boid_speed"]),
            "L_rises": cell(report["lyapunov"]["rises"]),
            "converged": cell(None if check is None else check["converged"])}


def run_cells(raw: dict, source: str, backend: str,
              convergence: bool = False) -> dict[str, str]:
    """Run the scenario `raw` (validated by `scenario_from_dict`) and return its cells."""
    start = time.perf_counter()
    try:
        scenario: Scenario = scenario_from_dict(raw, source, raw.get("name", "scenario"))
        report = run_report(scenario, backend, convergence)
    except Exception as err:  # a run that crashed is a failed run, reported in its row
        return {"passed": "false", "complete": "false",
                "failure": f"error: {type(err).__name__}: {err}".splitlines()[0],
                "wall_s": cell(time.perf_counter() - start)}
    row = {"passed": cell(report["passed"]), "complete": cell(report["complete"])}
    clearances = []
    for car in report["cars"]:
        for item in CAR_FIELDS:
            row[f"{car['name']}.{item}"] = cell(car[item])
        clearances += [car[k] for k in CAR_FIELDS[2:] if car[k] is not None]
    row["min_clearance"] = cell(min(clearances) if clearances else None)
    collisions = report["collisions"]
    row["collisions"] = cell(None if collisions is None else len(collisions))
    row["max_dLdt"] = cell(report["lyapunov"]["max_dLdt"])
    row["tracking_error"] = cell((report["tracking"] or {}).get("max_position_error"))
    row.update(numerics_cells(report))
    row["failure"] = report["failures"][0] if report["failures"] else ""
    row["wall_s"] = cell(report["timing"]["wall_s"])
    return row


def cell(value: Any) -> str:
    """A value as its CSV cell: "" for None and non-finite floats, true/false, repr of floats."""
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ""
    return str(value)
