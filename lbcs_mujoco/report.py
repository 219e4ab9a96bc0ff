"""`report.json` and the console summary of a run (architecture.md, "Run outputs").

    report = build_report(result)        # a JSON-ready dict; report["passed"]
    print(format_summary(report))

A run passes when it completed, every car reached its target, every clearance stayed
positive, the speed and yaw-rate bounds held (ratio <= 1) and MuJoCo recorded no collision.
The steering-angle ratio is reported but not a pass criterion: eq. (1) bounds the yaw rate,
not phi = atan(P w / v), which any car exceeds when it turns while almost stopped.
Fields only the MuJoCo backend fills (collisions, tracking, lateral slip) are null for `ode`.
Each car's row also says how it moved: path_length, discomfort, stall_time, control_effort
(`monitor.MotionTracker`).
"""

from __future__ import annotations

import math
import platform
from typing import Any

from .run_result import RunResult

REPORT_VERSION = 1


def build_report(result: RunResult) -> dict[str, Any]:
    scenario, monitor = result.scenario, result.monitor
    cars = monitor.car_summary(result.final_car_state)
    physics = result.physics or {}
    for row, slip in zip(cars, physics.get("max_lateral_slip", [None] * len(cars)), strict=False):
        row["max_lateral_slip"] = slip
    for row, motion in zip(cars, monitor.motion.summary(), strict=True):
        row.update(motion)  # path_length, discomfort, stall_time, control_effort
    collisions = physics.get("collisions") if result.physics is not None else None
    boids = monitor.boid_summary()
    failures = _failures(result, cars, boids, collisions)
    simulated = result.simulated_time
    report: dict[str, Any] = {
        "version": REPORT_VERSION,
        "scenario": scenario.name,
        "source": scenario.source,
        "backend": result.backend,
        "mode": scenario.mode,
        "controller": result.controller,
        "faults": scenario.physics.faults.in_force(),
        "mapping": scenario.mapping if result.backend == "mujoco" else None,
        "complete": result.complete,
        "stop": result.stop,
        "passed": not failures,
        "failures": failures,
        "cars": cars,
        "boids": boids,
        "collisions": collisions,
        "boid_overlaps": monitor.boid_overlaps,
        "lyapunov": monitor.lyapunov.summary(),
        "integration": result.integration,
        "tracking": physics.get("tracking"),
        "physics": physics.get("details"),
        "timing": {
            "wall_s": result.wall_s,
            "steps": result.steps,
            "simulated_s": simulated,
            "steps_per_s": result.steps / result.wall_s if result.wall_s > 0 else None,
            "realtime_factor": simulated / result.wall_s if result.wall_s > 0 else None,
            "machine": platform.machine(),
            "python": platform.python_version(),
        },
    }
    return _json_safe(report)


def _failures(result: RunResult, cars: list[dict], boids: dict,
              collisions: list | None) -> list[str]:
    failures = []
    if result.stop is not None:
        failures.append(f"stopped at t = {result.stop['time']:.4f}: {result.stop['reason']}")
    for row in cars:
        name = row["name"]
        if not row["reached"]:
            failures.append(f"car {name} missed its target "
                            f"(error {row['final_position_error']:.3f})")
        for key in ("min_clearance_boids", "min_clearance_cars", "min_clearance_walls"):
            if row[key] is not None and row[key] <= 0:
                failures.append(f"car {name} {key} = {row[key]:.4f}")
        for key in ("max_speed_ratio", "max_yaw_rate_ratio"):
            if row[key] > 1:
                failures.append(f"car {name} {key} = {row[key]:.4f} > 1")
    for key in ("min_clearance_boids", "min_clearance_walls"):
        if boids[key] is not None and boids[key] <= 0:
            failures.append(f"boids {key} = {boids[key]:.4f}")
    if collisions:
        first = collisions[0]
        failures.append(f"{len(collisions)} collision(s), first at t = {first['time']:.3f}: "
                        f"{first['body1']} - {first['body2']}")
    return failures


def format_summary(report: dict[str, Any]) -> str:
    """A small table: per car, then collisions, L monotonic, tracking; then the verdict."""
    header = (f"{'car':<8} {'reached':<7} {'time':>8} {'error':>7} {'heading':>8} "
              f"{'clear':>7} {'v/vmax':>7} {'w/wmax':>7} {'phi/max':>7} {'slip':>7}")
    lines = [f"{report['scenario']} ({report['backend']}, {report['mode']}"
             + (f", {report['mapping']}" if report["mapping"] else "") + ")", header]
    if report.get("faults"):
        lines.insert(1, "faults in force: " + ", ".join(f"{key} {value}" for key, value
                                                        in report["faults"].items()))
    for row in report["cars"]:
        clearances = [row[k] for k in ("min_clearance_boids", "min_clearance_cars",
                                       "min_clearance_walls") if row[k] is not None]
        lines.append(
            f"{row['name']:<8} {('yes' if row['reached'] else 'NO'):<7} "
            f"{_num(row['time_to_target'], 8, 2)} {_num(row['final_position_error'], 7, 3)} "
            f"{_num(row['final_heading_error'], 8, 3)} {_num(min(clearances), 7, 3)} "
            f"{_num(row['max_speed_ratio'], 7, 3)} {_num(row['max_yaw_rate_ratio'], 7, 3)} "
            f"{_num(row['max_steer_ratio'], 7, 3)} {_num(row['max_lateral_slip'], 7, 3)}")
    lyapunov = report["lyapunov"]
    collisions = report["collisions"]
    lines.append(f"collisions: {'n/a (ode)' if collisions is None else len(collisions)}; "
                 f"boid overlaps: {report['boids']['overlaps']}")
    monotonic = (lyapunov["max_dLdt"] is not None and lyapunov["max_dLdt"] <= 0)
    lines.append(f"L: {_num(lyapunov['L_initial'], 0, 3)} -> {_num(lyapunov['L_final'], 0, 3)}; "
                 f"dL/dt <= 0 {'held' if monotonic else 'BROKEN'} "
                 f"(max {_num(lyapunov['max_dLdt'], 0, 4)}, "
                 f"positive at {100 * (lyapunov['positive_dLdt_fraction'] or 0):.1f} % of steps)")
    tracking = report["tracking"]
    if tracking:
        lines.append(f"tracking vs ode: max {_num(tracking['max_position_error'], 0, 3)}, "
                     f"rms {_num(tracking['rms_position_error'], 0, 3)}")
    timing = report["timing"]
    lines.append(f"{timing['steps']} steps in {timing['wall_s']:.2f} s "
                 f"({_num(timing['steps_per_s'], 0, 0)} steps/s, "
                 f"{_num(timing['realtime_factor'], 0, 1)}x real time)")
    if report["passed"]:
        lines.append("PASSED")
    else:
        lines.append("FAILED: " + "; ".join(report["failures"]))
    return "\n".join(lines)


def _num(value: float | None, width: int, digits: int) -> str:
    text = "-" if value is None else f"{value:.{digits}f}"
    return f"{text:>{width}}" if width else text


def _json_safe(value: Any) -> Any:
    """Plain floats and lists; non-finite numbers become null (JSON has no NaN)."""
    if isinstance(value, dict):
        return {key: _json_safe(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(item) for item in value]
    if hasattr(value, "item") and callable(value.item):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value
