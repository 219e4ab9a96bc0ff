"""The report's `numerics` section and the convergence check (docs/numerics.md).

    section = numerics_section(result)                 # method, tolerances, steps, speeds
    finer = refined_scenario(scenario, backend)        # what `--convergence` runs again
    add_convergence_option(parser, "; report.json numerics.convergence says ...")  # the flag
    section["convergence"] = convergence(report, finer_report, result, finer_result)
    print(format_numerics(section))

A verdict is only worth reporting if it does not move when the numerics are refined. The
refined run takes rtol/100 and atol/100 under dopri5, or half the control period under rk4
(its only step; on MuJoCo and under held controls that also samples the controller twice as
often), and on MuJoCo half the physics timestep. `converged` is true when the outcome and
every claim's verdict are the same in both runs; the largest state differences at common
sample times are reported beside it.
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from typing import Any

import numpy as np

from ..record.run_result import RunResult
from ..scenario.spec import Scenario
from .outcomes import run_outcome

REFINE_TOLERANCE = 100.0  # rtol and atol are divided by this in the refined run


def numerics_section(result: RunResult) -> dict[str, Any]:
    """Method, tolerances, the integrator's counts, the largest speeds seen."""
    integration = result.scenario.integration
    counts = {key: value for key, value in result.integration.items() if key != "method"}
    return {"method": integration.method, "rtol": integration.rtol, "atol": integration.atol,
            **counts, **result.monitor.speeds.summary(), "convergence": None}


def add_convergence_option(parser: argparse.ArgumentParser, verdict: str) -> None:
    """--convergence: every run once more with `refined_scenario`'s numerics; `verdict` says
    where the command reports whether the outcome and claims moved."""
    parser.add_argument("--convergence", action="store_true",
                        help="run again with finer numerics (rtol/100, or dt/2 under rk4; on "
                        f"mujoco also physics.timestep/2){verdict}")


def refined_scenario(scenario: Scenario, backend: str) -> Scenario:
    """The same scenario with finer numerics (module docstring)."""
    integration = scenario.integration
    if integration.method == "rk4":
        finer = replace(scenario, dt=scenario.dt / 2)
    else:
        finer = scenario.with_integration(rtol=integration.rtol / REFINE_TOLERANCE,
                                          atol=integration.atol / REFINE_TOLERANCE)
    if backend == "mujoco":
        finer = finer.with_timestep(scenario.physics.timestep / 2)
    return finer


def convergence(report: dict, refined_report: dict, result: RunResult,
                refined: RunResult) -> dict[str, Any]:
    """Whether the outcome and the claims stay when the numerics are refined, and the largest
    car and boid position differences at the common sample times."""
    claims = {claim["id"]: claim["held"] for claim in report["claims"]}
    finer_claims = {claim["id"]: claim["held"] for claim in refined_report["claims"]}
    changed = sorted(key for key in claims if claims[key] != finer_claims.get(key))
    outcome, finer_outcome = run_outcome(report), run_outcome(refined_report)
    cars, boids = _differences(result, refined)
    return {"refined": _describe_refinement(result.scenario, refined.scenario),
            "converged": outcome == finer_outcome and not changed,
            "outcome": outcome, "refined_outcome": finer_outcome, "changed_claims": changed,
            "max_car_difference": cars, "max_boid_difference": boids}


def format_numerics(section: dict[str, Any]) -> list[str]:
    """The console lines: the integrator's work and, after --convergence, the verdict."""
    if section["method"] == "rk4":
        work = f"{section.get('splits', 0)} halvings"
    else:
        work = (f"rtol {section['rtol']:g}, atol {section['atol']:g}; "
                f"{section.get('accepted_steps', 0)} steps accepted, "
                f"{section.get('rejected_steps', 0)} rejected, smallest "
                f"{_g(section.get('min_step'))} s")
    what = " (the boids; MuJoCo moves the cars)" if section.get("cars") == "mujoco" else ""
    lines = [f"numerics: {section['method']}{what}: {work}; fastest boid "
             f"{section['max_boid_speed']:.3g}/s, fastest car {section['max_car_speed']:.3g}/s"]
    check = section.get("convergence")
    if check is not None:
        if check["converged"]:
            lines.append(f"converged: outcome and claims unchanged with {check['refined']} "
                         f"(max difference: cars {_g(check['max_car_difference'])}, boids "
                         f"{_g(check['max_boid_difference'])})")
        else:
            lines.append(f"NOT CONVERGED: with {check['refined']} the outcome goes "
                         f"{check['outcome']} -> {check['refined_outcome']}"
                         + (f", claims changed: {', '.join(check['changed_claims'])}"
                            if check["changed_claims"] else "")
                         + " - this run's verdict is an artefact of its numerics")
    return lines


def _describe_refinement(scenario: Scenario, refined: Scenario) -> str:
    parts = []
    if refined.integration.rtol != scenario.integration.rtol:
        parts.append(f"rtol {refined.integration.rtol:g}, atol {refined.integration.atol:g}")
    if refined.dt != scenario.dt:
        parts.append(f"time.dt {refined.dt:g}")
    if refined.physics.timestep != scenario.physics.timestep:
        parts.append(f"physics.timestep {refined.physics.timestep:g}")
    return ", ".join(parts)


def _differences(result: RunResult, refined: RunResult) -> tuple[float | None, float | None]:
    """Largest |position difference| of cars and of boids at the sample times both have."""
    a, b = result.trajectory, refined.trajectory
    common, ia, ib = np.intersect1d(np.round(a.t, 9), np.round(b.t, 9), return_indices=True)
    if not len(common):
        return None, None
    cars = np.linalg.norm(a.cars[ia, :, :2] - b.cars[ib, :, :2], axis=-1)
    boids = np.linalg.norm(a.boids[ia] - b.boids[ib], axis=-1)
    return (float(np.nanmax(cars)) if cars.size else None,
            float(np.nanmax(boids)) if boids.size else None)


def _g(value: float | None) -> str:
    return "-" if value is None else f"{value:.3g}"
