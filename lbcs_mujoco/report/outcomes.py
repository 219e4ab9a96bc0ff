"""What a run came to, from its report: the outcome studies count, and the stop that was a
collision.

    kind = run_outcome(report)        # success | collision | diverged | integrator_failure | ...
    term = collision_stop(report["stop"])   # "boid 3 - car A overlap", or None
    seen = noisy_view_stop(report["stop"])  # the term only the noisy view touched, or None
"""

from __future__ import annotations

import re

from ..record.run_result import NOISY_VIEW_STOP

# A domain term naming an overlap or a disk through a wall: the collision a stop prevented.
COLLISION_TERM = re.compile(r"(overlap|wall)$")
# ... and one naming a car's disk (`boid 3 - car A overlap`, `cars A-B overlap`, `car A left
# wall`): on ode that is the car's collision itself.
CAR_COLLISION = re.compile(r"\bcars? \S+.*\b(overlap|wall)$")

OUTCOMES = ("success", "collision", "diverged", "integrator_failure", "timeout", "other")
CLEARANCES = ("min_clearance_boids", "min_clearance_cars", "min_clearance_walls")
INTEGRATOR_STOP = "integrator:"  # the stop reason of errors.IntegratorError


def run_outcome(report: dict) -> str:
    """What one run came to: `success` (every check passed); `collision` (a MuJoCo contact,
    a protective-disk clearance <= 0, or a stop on an overlap or a wall naming a car: the ode
    backend's collision); `integrator_failure` (the integrator's step fell below its floor: the
    numerics failed, not the controller); `diverged` (stopped early for another reason: a
    speed bound crossed, non-finite physics); `timeout` (ran to the end, a car not at its
    target); `other` (another check failed)."""
    if report["passed"]:
        return "success"
    cars = report["cars"]
    stop = report["stop"]
    touched = any(car[key] is not None and car[key] <= 0 for car in cars for key in CLEARANCES)
    if report["collisions"] or touched or CAR_COLLISION.search(collision_stop(stop) or ""):
        return "collision"
    if stop is not None:
        reason = stop["reason"].rpartition("domain: ")[2]
        return "integrator_failure" if reason.startswith(INTEGRATOR_STOP) else "diverged"
    if not all(car["reached"] for car in cars):
        return "timeout"
    return "other"


def collision_stop(stop: dict | None) -> str | None:
    """The domain term a run stopped on when it names an overlap or a wall crossing (`boid 3
    - car A overlap`, `car A left wall`): the collision the stop prevented; else None. A stop
    on the noisy view's overlap (`NOISY_VIEW_STOP`) is None: the true state did not touch."""
    if stop is None:
        return None
    return stopped_on(stop["reason"])


def stopped_on(reason: str) -> str | None:
    """The collision term of a stop reason, None where it names none or only the noisy view
    touched (see `collision_stop`)."""
    if reason.startswith(NOISY_VIEW_STOP):
        return None
    term = _term(reason)
    return term if COLLISION_TERM.search(term) else None


def noisy_view_stop(stop: dict | None) -> str | None:
    """The domain term the noisy view stopped a run on (`boid 7 - car A overlap`), None for
    any other stop."""
    if stop is None or not stop["reason"].startswith(NOISY_VIEW_STOP):
        return None
    return _term(stop["reason"])


def _term(reason: str) -> str:
    """The domain term a stop reason ends with, after its last ": "."""
    return reason.rpartition(": ")[2]
