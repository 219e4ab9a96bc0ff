"""Statistics of any group of run rows: rates with Wilson intervals, quantiles, failure kinds.

    summarize_group(rows, car_names)   # the summary block of one group (a grid point, ...)
    outcome_rates(rows)                # runs, passed, success rate, its interval, outcomes
    wilson_interval(8, 10)             # (0.4902, 0.9433): the Wilson score interval

Rows are the CSV rows of `study.runs` (strings; "" for a missing value), whatever columns
identify them, so a study groups its rows as it likes and summarises each group here.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Sequence
from statistics import NormalDist
from typing import Any

import numpy as np

from ..report.outcomes import CAR_COLLISION, stopped_on

QUANTILES = (0.05, 0.5, 0.95)
Row = dict[str, str]


def wilson_interval(successes: int, n: int,
                    confidence: float = 0.95) -> tuple[float, float] | None:
    """The Wilson score interval of a binomial proportion p = k / n (Newcombe 1998, method
    3): centre (2 n p + z^2) / (2 (n + z^2)), half-width z sqrt(4 n p q + z^2) / (2 (n + z^2)),
    q = 1 - p, z the normal quantile at 1/2 + confidence/2; exactly 0 below k = 0 and 1
    above k = n. None when n == 0. It is scipy's `binomtest(k, n).proportion_ci(method=
    "wilson")` to round-off (tests/test_sweep.py), without importing scipy.stats."""
    if n == 0:
        return None
    p = successes / n
    z = NormalDist().inv_cdf(0.5 + 0.5 * confidence)
    denominator = 2 * (n + z * z)
    centre = (2 * n * p + z * z) / denominator
    half = z / denominator * math.sqrt(4 * n * p * (1 - p) + z * z)
    low = 0.0 if successes == 0 else centre - half
    high = 1.0 if successes == n else centre + half
    return low, high


def floats(rows: Sequence[Row], column: str) -> list[float]:
    """The column's values over the rows that have one."""
    return [float(row[column]) for row in rows if row.get(column, "") != ""]


def quantiles(values: Sequence[float],
              levels: Sequence[float] = QUANTILES) -> dict[str, float] | None:
    """{"q0.05": ..., "q0.5": ..., "q0.95": ...}; None without values."""
    if not values:
        return None
    return {f"q{q:g}": float(np.quantile(values, q)) for q in levels}


OUTCOMES = ("success", "collision", "diverged", "integrator_failure", "timeout", "other")


def outcome(row: Row) -> str:
    """What one run came to: `success` (every check passed); `collision` (a MuJoCo contact,
    a protective-disk clearance <= 0, or a stop on a term naming a car's disk: the ode
    backend's collision); `integrator_failure` (the integrator's step fell below its floor:
    the numerics failed, not the controller); `diverged` (the run stopped early: it left the
    domain of L or crashed); `timeout` (it ran to the end
    without a collision but a car is not at its target); `other` (another check failed, e.g.
    a speed bound)."""
    if row["passed"] == "true":
        return "success"
    contacts = row.get("collisions", "")
    clearance = row.get("min_clearance", "")
    reason = row.get("failure", "").partition(": ")[2] if row["complete"] != "true" else ""
    if (contacts not in ("", "0")) or (clearance != "" and float(clearance) <= 0) \
            or CAR_COLLISION.search(stopped_on(reason) or ""):
        return "collision"
    if row["complete"] != "true":
        return "integrator_failure" if "integrator:" in reason else "diverged"
    if any(key.endswith(".reached") and value == "false" for key, value in row.items()):
        return "timeout"
    return "other"


def outcome_rates(rows: Sequence[Row]) -> dict[str, Any]:
    """Runs, passed, the success rate with its 95 % Wilson interval, and the rate of each
    outcome (`outcome`): collision, diverged, timeout."""
    n = len(rows)
    passed = sum(row["passed"] == "true" for row in rows)
    interval = wilson_interval(passed, n)
    kinds = [outcome(row) for row in rows]
    block: dict[str, Any] = {"runs": n, "passed": passed,
                             "success_rate": passed / n if n else None,
                             "wilson_95": list(interval) if interval else None}
    for kind in OUTCOMES[1:5]:
        block[f"{kind}_rate"] = kinds.count(kind) / n if n else None
    block.update(convergence_counts(rows))
    return block


def failure_kinds(rows: Sequence[Row]) -> dict[str, int]:
    """How often each first failure occurs, its numbers masked as #, the most common first."""
    kinds: dict[str, int] = {}
    for row in rows:
        if row["failure"]:
            kind = failure_kind(row["failure"])
            kinds[kind] = kinds.get(kind, 0) + 1
    return dict(sorted(kinds.items(), key=lambda kv: -kv[1]))


def missed_counts(kinds: Iterable[str]) -> dict[str, int]:
    """How often a car missed its target for each reason (report.json's failure_kind: held,
    slow, overshoot, stopped, wandering; several cars' kinds of one run joined by ";"), the
    most common first."""
    counts: dict[str, int] = {}
    for cell_text in kinds:
        for kind in filter(None, cell_text.split(";")):
            counts[kind] = counts.get(kind, 0) + 1
    return dict(sorted(counts.items(), key=lambda kv: -kv[1]))


def missed_kinds(rows: Sequence[Row], car_names: Sequence[str]) -> dict[str, int]:
    """missed_counts over the per-car `NAME.failure_kind` cells of sweep and robustness rows."""
    return missed_counts(row.get(f"{name}.failure_kind", "") for row in rows
                         for name in car_names)


def failure_kind(failure: str) -> str:
    """A run's first failure with its numbers masked as # (`car A missed its target (error
    #)`): the runs that failed the same way share it."""
    return re.sub(r"(?<![A-Za-z_])[-+]?\d[\d.e+-]*", "#", failure)


def convergence_counts(rows: Sequence[Row]) -> dict[str, Any]:
    """After --convergence: how many runs were checked and how many verdicts moved when the
    numerics were refined (`not_converged`: those runs' outcome or claims are artefacts)."""
    checked = [row for row in rows if row.get("converged")]
    return {"convergence_checked": len(checked),
            "not_converged": sum(row["converged"] == "false" for row in checked)}


def summarize_group(rows: Sequence[Row], car_names: Sequence[str]) -> dict[str, Any]:
    """One group's block: outcome rates, failures, and quantiles of time to target (per car),
    min clearance, max dL/dt and tracking error."""
    block = outcome_rates(rows)
    block["failed_runs"] = block["runs"] - block["passed"]
    block["failures"] = failure_kinds(rows)
    block["missed_target"] = missed_kinds(rows, car_names)
    block["time_to_target"] = {name: quantiles(floats(rows, f"{name}.time_to_target"))
                               for name in car_names}
    for column in ("min_clearance", "max_dLdt", "tracking_error"):
        block[column] = quantiles(floats(rows, column))
    return block
