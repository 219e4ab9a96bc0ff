"""The words at the top of a run's page: why it failed, with its numbers, and which of the
paper's claims broke, with theirs (docs/outputs.md, "The pages").

    car_failures(report)    # ["car A: held by boid bees/39 (26 %, clearance 0.12), ..."]
    broken_claims(report)   # ["bound_ii: 1.22 phi_max, beyond it 5.2 % of the time"]
    CAR_LABELS["time_to_target"]   # "time to target [s]"

A car that missed its target is named with its failure kind in the console's words
(failure_kinds.describe: held by which boids or cars and their share of the repulsion, slow
with its approach speed and the time it still needs, overshoot with when and how fast,
stopped with the time and what it stopped on).
"""

from __future__ import annotations

from typing import Any

from ..failure_kinds import describe

# report.json's car fields as the Cars table names them (units in brackets).
CAR_LABELS = {
    "reached": "reached its target",
    "final_position_error": "final distance to target [m]",
    "final_heading_error": "final heading error [rad]",
    "time_to_target": "time to target [s]",
    "min_clearance_boids": "min clearance to boids [m]",
    "min_clearance_cars": "min clearance to cars [m]",
    "min_clearance_walls": "min clearance to walls [m]",
    "max_speed_ratio": "max |v| / v_max",
    "max_yaw_rate_ratio": "max |w| / w_max",
    "max_steer_ratio": "max |phi| / phi_max",
    "steer_violated_fraction": "time beyond phi_max [fraction]",
    "max_lateral_slip": "max lateral slip [m/s]",
    "max_wheel_spin": "max rear wheel spin [m/s]",
    "path_length": "path length [m]",
    "discomfort": "discomfort (time with clearance < 0.2) [fraction]",
    "stall_time": "stall time [s]",
    "control_effort": "control effort (integral of |(v', w')|^2)",
    "failure_kind": "why it missed",
    "failure_detail": "what the failure kind found",
}


def car_failures(report: dict[str, Any]) -> list[str]:
    """One line per car that missed its target: its name and failure kind with numbers."""
    return [f"car {car['name']}: {kind_words(car['failure_kind'], car.get('failure_detail'))}"
            for car in report["cars"] if car.get("failure_kind")]


def kind_words(kind: str, detail: Any) -> str:
    """failure_kinds.describe of a kind; the kind's name alone where its detail is not the
    one describe knows (a report of another version)."""
    try:
        return describe(kind, detail)
    except (KeyError, TypeError, IndexError):
        return str(kind)


def other_failures(report: dict[str, Any]) -> list[str]:
    """The report's failures that `car_failures` does not already say."""
    return [text for text in report["failures"] if " missed its target " not in text]


def broken_claims(report: dict[str, Any]) -> list[str]:
    """`id: figure` for each claim that did not hold (`claim_figure`)."""
    return [f"{claim['id']}: {claim_figure(claim)}" for claim in report["claims"]
            if claim["held"] is False]


def claim_figure(claim: dict[str, Any]) -> str:
    """The number that breaks a claim, short: `1.22 phi_max, beyond it 5.2 % of the time`;
    the evidence's summary for a claim this does not know."""
    evidence = claim["evidence"]
    figures = {
        "theorem2": lambda: f"L rose at {evidence['rises']} step(s), largest rise "
                            f"{evidence['max_increase']:.3g}",
        "bound_i": lambda: f"{max(evidence['max_speed_ratio']):.3g} v_max",
        "bound_ii": lambda: f"{max(evidence['max_steer_ratio']):.3g} phi_max, beyond it "
                            f"{100 * max(evidence['violated_fraction']):.1f} % of the time",
        "collision_free": lambda: f"min clearance {min(evidence['min_clearance']):.3g} m"
                                  + (f", {evidence['collisions']} contact(s)"
                                     if evidence.get("collisions") else "")
                                  + (f", stopped on {evidence['stopped_on']}"
                                     if evidence.get("stopped_on") else ""),
        "targets_reached": lambda: f"final distance to target "
                                   f"{max(evidence['final_position_error']):.3g} m",
        "orientations_reached": lambda: f"final heading error "
                                        f"{max(evidence['final_heading_error']):.3g} rad",
        "tracks_ideal": lambda: f"{max(evidence['per_car_max']):.3g} m from the ideal run "
                                f"(protective radius {min(evidence['radius']):.3g} m)",
    }
    try:
        return figures[claim["id"]]()
    except (KeyError, TypeError, ValueError):
        return str(evidence.get("summary", ""))
