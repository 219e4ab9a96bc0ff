"""`report.json` and the console summary of a run (docs/outputs.md, "report.json").

    report = build_report(result)        # a JSON-ready dict; report["passed"]
    print(format_summary(report))

A run passes when it completed, every car reached its target, every clearance stayed
positive, the speed and yaw-rate bounds held (ratio <= 1) and MuJoCo recorded no collision.
The steering-angle ratio is reported but not a pass criterion: eq. (1) bounds the yaw rate,
not phi = atan(P w / v), which any car exceeds when it turns while almost stopped (steps at
|v| < monitor.STANDSTILL_SPEED count for neither the ratio nor bound_ii: docs/math.md).
A car that missed its target says why in `failure_kind` and `failure_detail`
(failure_kinds.py: stopped, overshoot, held, slow, wandering; docs/failures.md).
Fields only the MuJoCo backend fills (collisions, tracking, lateral slip) are null for `ode`.
Each car's row also says how it moved: path_length, discomfort, stall_time, control_effort
(`monitor.MotionTracker`).

`claims` checks the paper's promises on the run, each `{"id", "statement", "held",
"evidence"}` (`held` is null where a claim does not apply): theorem2 (dL/dt <= 0; on MuJoCo
also no rise of L along the measured states), bound_i (|v| < v_max), bound_ii (|phi| <=
phi_max, i.e. |w| <= |v| tan(phi_max) / P), collision_free, targets_reached,
orientations_reached (final heading within `heading_tolerance`, wrapped to (-pi, pi]) and, on
MuJoCo, tracks_ideal (every car within its protective radius of its ideal run, so the ideal
model's clearance argument carries over). A claim does not change `passed`; `run --strict`
exits 1 on a violated one. Under `mapping: ackermann` the ideal run is the steering-limited
one, and `tracking.unlimited` gives the distance to the paper's unlimited ideal run.
"""

from __future__ import annotations

import math
import platform
from typing import Any

import numpy as np

from ..lbcs.options import LbcsOptions
from ..record.monitor import STANDSTILL_SPEED, STEER_TOLERANCE
from ..record.run_result import RunResult
from .failure_kinds import classify, describe
from .numerics import format_numerics, numerics_section
from .outcomes import collision_stop, noisy_view_stop

REPORT_VERSION = 2  # 2: theorem2 judged on L itself, the numerics section
# The console's line above the claims table: what decides the exit status (cli.cmd_run).
CHECKED_CLAIMS = ("targets_reached", "collision_free", "bound_i")  # also checks (`failures`)
CLAIMS_HEADER = (f"claims: a NO sets exit status 1 only with --strict; {', '.join(CHECKED_CLAIMS)}"
                 " have checks of their own (FAILED below), which always do")


def build_report(result: RunResult) -> dict[str, Any]:
    scenario, monitor = result.scenario, result.monitor
    cars = monitor.car_summary(result.final_car_state)
    physics = result.physics or {}
    for row, slip in zip(cars, physics.get("max_lateral_slip", [None] * len(cars)), strict=False):
        row["max_lateral_slip"] = slip
    spin = (physics.get("details") or {}).get("max_wheel_spin")
    if spin is not None:  # the wheel-driven car (mapping ackermann)
        for row, value in zip(cars, spin, strict=True):
            row["max_wheel_spin"] = value
    for row, motion in zip(cars, monitor.motion.summary(), strict=True):
        row.update(motion)  # path_length, discomfort, stall_time, control_effort
    for k, row in enumerate(cars):  # why a car missed (failure_kinds.py); null if it arrived
        row["failure_kind"], row["failure_detail"] = classify(
            scenario, result.trajectory, k, result.stop, row["reached"])
    collisions = physics.get("collisions") if result.physics is not None else None
    boids = monitor.boid_summary()
    failures = _failures(result, cars, boids, collisions)
    steering = monitor.steering.summary()
    for row, violated in zip(cars, steering["violated_fraction"], strict=True):
        row["steer_violated_fraction"] = violated
    tracking = physics.get("tracking")
    if tracking is not None and "ode_unlimited_cars" in result.extra_arrays:
        tracking = {**tracking, "reference": "steering-limited ideal run",
                    "unlimited": _distance(result.trajectory.cars,
                                           result.extra_arrays["ode_unlimited_cars"])}
    simulated = result.simulated_time
    # What the controller costs per call depends on the machine: it goes under `timing`, so
    # everything outside `timing` is the same for the same scenario and seed.
    controller = dict(result.controller or {})
    controller_timing = controller.pop("act", None)
    report: dict[str, Any] = {
        "version": REPORT_VERSION,
        "scenario": scenario.name,
        "source": scenario.source,
        "backend": result.backend,
        "mode": scenario.mode,
        "controller": controller,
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
        "numerics": numerics_section(result),
        "tracking": tracking,
        "claims": claims(result, cars, boids, collisions, tracking),
        "physics": physics.get("details"),
        "timing": {
            "wall_s": result.wall_s,
            "steps": result.steps,
            "simulated_s": simulated,
            "steps_per_s": result.steps / result.wall_s if result.wall_s > 0 else None,
            "realtime_factor": simulated / result.wall_s if result.wall_s > 0 else None,
            "controller_act": controller_timing,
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
                            f"(error {row['final_position_error']:.3f}): {row['failure_kind']}")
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


def claims(result: RunResult, cars: list[dict], boids: dict, collisions: list | None,
           tracking: dict | None) -> list[dict[str, Any]]:
    """The paper's claims checked on the run (module docstring), in a fixed order."""
    scenario, lyapunov = result.scenario, result.monitor.lyapunov.summary()
    mujoco = result.backend == "mujoco"
    steering = result.monitor.steering.summary()
    found = [_theorem2(lyapunov, mujoco, scenario.steering_limit, _sigma_held_by(result),
                       (result.controller or {}).get("escape"))]
    stopped_on = collision_stop(result.stop)
    seen = noisy_view_stop(result.stop)
    speed = [row["max_speed_ratio"] for row in cars]
    found.append(_claim("bound_i", "|v| < v_max for every car (the speed barrier U_k1)",
                        all(r < 1 for r in speed), f"max |v|/v_max {max(speed):.4f}",
                        max_speed_ratio=speed))
    steer = [row["max_steer_ratio"] for row in cars]
    violated = steering["violated_fraction"]
    standstill, standstill_yaw = _standstill(result.trajectory.cars)
    found.append(_claim(
        "bound_ii", "|w| <= |v| tan(phi_max) / P for every car: the steering angle "
        f"atan(P w / v) within phi_max (+{100 * STEER_TOLERANCE:g} %)",
        all(f == 0 for f in violated),
        f"beyond phi_max {100 * max(violated):.2f} % of the time, max ratio {max(steer):.3f}; "
        f"standstill (|v| < {STANDSTILL_SPEED:g}, left out) {100 * max(standstill):.1f} % of "
        f"the samples, yaw rate there up to {max(standstill_yaw):.3g} rad/s",
        violated_fraction=violated, max_steer_ratio=steer, standstill_fraction=standstill,
        max_standstill_yaw_rate=standstill_yaw,
        max_yaw_rate_ratio=[row["max_yaw_rate_ratio"] for row in cars]))
    clearance = [min(v for k, v in row.items() if k.startswith("min_clearance_") and v is not None)
                 for row in cars]
    contacts = len(collisions) if collisions is not None else None
    clear = all(c > 0 for c in clearance) and not contacts and boids["overlaps"] == 0 \
        and all(boids[k] is None or boids[k] > 0 for k in ("min_clearance_boids",
                                                            "min_clearance_walls")) \
        and stopped_on is None
    found.append(_claim(
        "collision_free", "no two protective disks overlap, no disk crosses a wall"
        + (", and MuJoCo records no contact between cars, boids and walls" if mujoco else "")
        + "; a run stopped on an overlap or a wall has collided (not one stopped on the "
        "noisy view's: the true state is judged)",
        clear, f"min clearance {min(clearance):.3f}"
        + (f", {contacts} contact(s)" if mujoco else "")
        + f", {boids['overlaps']} boid overlap(s)"
        + (f", stopped on {stopped_on}" if stopped_on else "")
        + (", stopped on the noisy view's " + seen if seen else ""),
        min_clearance=clearance, collisions=contacts, boid_overlaps=boids["overlaps"],
        stopped_on=stopped_on))
    errors = [row["final_position_error"] for row in cars]
    found.append(_claim(
        "targets_reached", "every car ends within target_tolerance of its target position",
        all(row["reached"] for row in cars), f"max final position error {max(errors):.3f}",
        final_position_error=errors, target_tolerance=scenario.cars.target_tolerance.tolist()))
    heading = [abs(_wrap(row["final_heading_error"])) for row in cars]
    tolerance = scenario.cars.heading_tolerance
    found.append(_claim(
        "orientations_reached", "every car ends within heading_tolerance of its target "
        "orientation (Assumption 1)", all(h <= t for h, t in zip(heading, tolerance, strict=True)),
        f"max final heading error {max(heading):.3f} rad",
        final_heading_error=heading, heading_tolerance=tolerance.tolist()))
    if mujoco:
        found.append(_tracks_ideal(scenario, tracking))
    return found


def _standstill(cars: np.ndarray) -> tuple[list[float], list[float]]:
    """Per car, over the recorded samples (T, m, 5): the fraction at |v| < STANDSTILL_SPEED,
    which bound ii leaves out (docs/math.md, "The steering angle at standstill"), and the
    largest |w| there: the yaw rate the car turns at while it cannot steer."""
    if not len(cars):
        return [0.0] * cars.shape[1], [0.0] * cars.shape[1]
    still = np.abs(cars[:, :, 3]) < STANDSTILL_SPEED
    yaw = np.where(still, np.abs(cars[:, :, 4]), 0.0)
    return still.mean(axis=0).tolist(), yaw.max(axis=0).tolist()


def _sigma_held_by(result: RunResult) -> str | None:
    """What holds the cars' sigma over each control period on the ideal backend, which then
    gives up the continuous-time argument of Theorem 2 (docs/math.md, "Sampled and
    continuous laws"): `delay`, or a fault on the controller's view or the actuators. None
    where the lbcs law is integrated continuously, for other kinds (not LbCS laws) and on
    MuJoCo, whose actuators always hold it (the claim says so on its own)."""
    scenario = result.scenario
    if result.backend == "mujoco" or scenario.controller.kind != "lbcs":
        return None
    if scenario.physics.faults.sampled:
        return "physics.faults (a noisy view or actuators, or an actuation delay)"
    if LbcsOptions.of(scenario).delay > 0:
        return "controller.params.delay"
    return None


def _theorem2(lyapunov: dict, mujoco: bool, steering_limit: str, held_by: str | None,
              escape: dict | None) -> dict[str, Any]:
    """L does not rise from one control step to the next by more than its tolerance
    (`monitor.LyapunovTracker`), judged on L itself on both backends; the sampled dL/dt is
    evidence. Under `escape` it is judged on the L of the modes in force, period by period
    between switches (Theorem 2 per mode, `policies.mode_lyapunov`); the scenario's L is
    evidence. On MuJoCo L is evaluated at the measured states, so a rise there comes from the
    physics (sample-and-hold controls, contacts, the real car), not from the law; where sigma
    is held on the ideal backend (`held_by`) the statement says that no theorem covers it."""
    rises, tolerance = lyapunov["rises"], lyapunov["rise_tolerance"]
    held = rises == 0 and lyapunov["L_initial"] is not None
    per_mode: dict[str, Any] = {}
    if escape is not None:
        modes = escape["mode_lyapunov"]
        held = modes["rises"] == 0 and lyapunov["L_initial"] is not None
        per_mode = {"mode_rises": modes["rises"], "mode_max_increase": modes["max_increase"],
                    "mode_first_rise_time": modes["first_rise_time"],
                    "switches": escape["switches"],
                    "switches_per_car": {car: row["switches"]
                                         for car, row in escape["per_car"].items()}}
    summary = "" if escape is None else (
        f"L of the modes in force rose at {per_mode['mode_rises']} period(s) between "
        f"{escape['switches']} switch(es) (largest {per_mode['mode_max_increase']:.3g}); "
        "the scenario's L: ")
    summary += (f"L rose at {rises} control step(s) by more than {tolerance:g} relative"
               + (f", first at t = {lyapunov['first_rise_time']:.2f}" if rises else "")
               + f"; largest rise {lyapunov['max_increase']:.3g}"
               + (f" at t = {lyapunov['max_increase_time']:.2f}"
                  if lyapunov["max_increase_time"] is not None else "")
               + f"; sampled dL/dt max {_num(lyapunov['max_dLdt'], 0, 4)} (positive at "
               f"{100 * (lyapunov['positive_dLdt_fraction'] or 0):.1f} % of steps)")
    statement = "L does not rise along the run (Theorem 2: dL/dt <= 0)" if escape is None \
        else ("the L of the modes in force does not rise between switches (Theorem 2 per "
              "mode, escape's switched targets)")
    if held_by is not None:
        statement += (f"; sigma held over each control period by {held_by}: no theorem "
                      "covers a held sigma, so this is measured only")
    if mujoco:
        statement += ", L evaluated at MuJoCo's measured states"
        if rises:
            summary += " (on MuJoCo: sample-and-hold controls and contact forces, not the law)"
    if steering_limit == "clip":
        statement += " (along the steering-limited motion)"
    return _claim("theorem2", statement, held, summary, **per_mode, held_by=held_by,
                  rises=rises,
                  rise_tolerance=tolerance, first_rise_time=lyapunov["first_rise_time"],
                  max_increase=lyapunov["max_increase"],
                  max_increase_time=lyapunov["max_increase_time"],
                  max_dLdt=lyapunov["max_dLdt"],
                  positive_dLdt_fraction=lyapunov["positive_dLdt_fraction"],
                  first_positive_dLdt_time=lyapunov["first_positive_dLdt_time"])


def _tracks_ideal(scenario: Any, tracking: dict | None) -> dict[str, Any]:
    """Every car's maximum distance to its ideal run within its protective radius rv."""
    statement = "every car stays within its protective radius of its ideal run"
    radius = scenario.cars.radius.tolist()
    per_car = tracking.get("per_car_max") if tracking else None
    if not per_car:
        return _claim("tracks_ideal", statement, None, "no ideal run to compare with",
                      radius=radius)
    held = all(e <= r for e, r in zip(per_car, radius, strict=True))
    reference = tracking.get("reference", "ideal run")
    return _claim("tracks_ideal", statement, held,
                  f"max distance {max(per_car):.3f} to the {reference} (radius "
                  f"{min(radius):.3f})", per_car_max=per_car, radius=radius, reference=reference,
                  reference_complete=tracking.get("reference_complete"))


def _claim(claim_id: str, statement: str, held: bool | None, summary: str,
           **evidence: Any) -> dict[str, Any]:
    return {"id": claim_id, "statement": statement, "held": held,
            "evidence": {"summary": summary, **evidence}}


def _distance(cars: np.ndarray, ideal: np.ndarray) -> dict[str, Any]:
    """Position error of `cars` (T, m, 5) against `ideal` at the same samples (NaN: none)."""
    error = np.linalg.norm(cars[:, :, :2] - ideal[:, :, :2], axis=2)
    error = error[np.all(np.isfinite(error), axis=1)]
    if not len(error):
        return {"max_position_error": None, "rms_position_error": None, "per_car_max": []}
    return {"max_position_error": float(error.max()),
            "rms_position_error": float(np.sqrt(np.mean(error ** 2))),
            "per_car_max": error.max(axis=0).tolist()}


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2 * math.pi) - math.pi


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
    for row in report["cars"]:
        if row.get("failure_kind"):
            lines.append(f"car {row['name']} missed: "
                         + describe(row["failure_kind"], row["failure_detail"]))
    lyapunov = report["lyapunov"]
    collisions = report["collisions"]
    lines.append(f"collisions: {'n/a (ode)' if collisions is None else len(collisions)}; "
                 f"boid overlaps: {report['boids']['overlaps']}")
    lines.append(f"L: {_num(lyapunov['L_initial'], 0, 3)} -> {_num(lyapunov['L_final'], 0, 3)}; "
                 + ("never rose" if not lyapunov["rises"] else
                    f"ROSE at {lyapunov['rises']} step(s), first at t = "
                    f"{lyapunov['first_rise_time']:.2f}, largest {lyapunov['max_increase']:.3g}")
                 + f" (sampled dL/dt max {_num(lyapunov['max_dLdt'], 0, 4)}, "
                 f"positive at {100 * (lyapunov['positive_dLdt_fraction'] or 0):.1f} % of steps)")
    lines.extend(format_numerics(report["numerics"]))
    tracking = report["tracking"]
    if tracking:
        lines.append(f"tracking vs ode: max {_num(tracking['max_position_error'], 0, 3)}, "
                     f"rms {_num(tracking['rms_position_error'], 0, 3)}")
        if tracking.get("unlimited"):
            lines[-1] = lines[-1].replace("vs ode", "vs the steering-limited ode run")
            lines.append(f"distance to the unlimited ode run: max "
                         f"{_num(tracking['unlimited']['max_position_error'], 0, 3)}")
    details = report["physics"] or {}
    if "max_wheel_spin" in details:
        lines.append(f"rear wheel spin: max {max(details['max_wheel_spin']):.3f} m/s; traction "
                     f"clipped {100 * max(details['traction_clipped_fraction']):.1f} %, "
                     f"steering clipped {100 * max(details['steer_clipped_fraction']):.1f} % "
                     "of the control periods")
    lines.append(CLAIMS_HEADER)
    lines.append(f"{'claim':<21} {'held':<5} evidence")
    for claim in report["claims"]:
        held = {True: "yes", False: "NO", None: "-"}[claim["held"]]
        lines.append(f"{claim['id']:<21} {held:<5} {claim['evidence']['summary']}")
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
