"""`failure.png`: where and how a failed run failed (docs/outputs.md, "The pages").

    figure = failure_figure(scenario, trajectory, report)   # None when the run passed

One row per car that failed (at most MAX_ROWS), the worst first:

- left, the workspace zoomed on the moment that matters: the end of the run for a car that
  missed its target, the sample of its smallest clearance for a car that touched something.
  The car's final approach (the last APPROACH_FRACTION of the run, at least APPROACH_MIN_S) is
  drawn strong over its faint earlier path, with its body and protective disk; its target with
  the tolerance circle; every boid, car and wall at that instant. What holds a `held` car
  (failure_kinds.holders: boids, cars, walls) is ringed in red and labelled with its share
  of the repulsion; a run that stopped on an overlap rings the boid its stop names.
- right, the car's distance to its target over time against target_tolerance (dashed),
  the window the failure kinds look at (failure_kinds.HOLD_WINDOW_S) shaded.
"""

from __future__ import annotations

import re
from typing import Any

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Circle, Polygon

from ..outputs import OutputDir
from ..record.trajectory import Trajectory
from ..scenario import Scenario
from .failure_kinds import HOLD_WINDOW_S, describe
from .plots import boid_disks, car_color, clearances, footprint, save_figure, workspace

FAILURE_NAME = "failure.png"
MAX_ROWS = 3
APPROACH_FRACTION = 0.1
APPROACH_MIN_S = 10.0
HOLDERS_RINGED = 5
STOP_BOID = re.compile(r"\bboid (\d+)\b")


def failed_cars(scenario: Scenario, trajectory: Trajectory,
                report: dict[str, Any]) -> list[tuple[int, int]]:
    """(car index, focus sample) of each car that failed: the last sample for a car that
    missed its target, the sample of its smallest clearance for one whose clearance reached
    0; the missed ones first. Empty for a passed run."""
    if report["passed"]:
        return []
    last = len(trajectory.t) - 1
    while last > 0 and not np.all(np.isfinite(trajectory.cars[last, :, :2])):
        last -= 1
    found = [(k, last) for k, car in enumerate(report["cars"]) if not car["reached"]]
    touched = [k for k, car in enumerate(report["cars"]) if car["reached"] and any(
        car[key] is not None and car[key] <= 0 for key in
        ("min_clearance_boids", "min_clearance_cars", "min_clearance_walls"))]
    if touched:
        values = clearances(scenario, trajectory)
        closest = np.minimum(np.minimum(values["boids"], values["cars"]), values["walls"])
        for k in touched:
            series = np.where(np.isfinite(closest[:, k]), closest[:, k], np.inf)
            found.append((k, int(np.argmin(series))))
    return found[:MAX_ROWS]


def failure_figure(scenario: Scenario, trajectory: Trajectory,
                   report: dict[str, Any]) -> Figure | None:
    """The figure of the module docstring; None when no car failed."""
    rows = failed_cars(scenario, trajectory, report)
    if not rows:
        return None
    figure = Figure(figsize=(12, 4.6 * len(rows)), layout="constrained")
    axes = np.atleast_2d(figure.subplots(len(rows), 2, width_ratios=(1.0, 1.25)))
    for (k, sample), (zoom_ax, distance_ax) in zip(rows, axes, strict=True):
        car = report["cars"][k]
        _zoom(zoom_ax, scenario, trajectory, report, k, sample)
        _distance(distance_ax, scenario, trajectory, k, sample)
        kind = car.get("failure_kind")
        why = describe(kind, car["failure_detail"]) if kind else "touched something"
        zoom_ax.set_title(f"car {car['name']}: {why}", fontsize=9, loc="left", wrap=True)
    figure.suptitle(f"{scenario.name}: where and how it failed", fontsize=12)
    return figure


def _zoom(ax: Any, scenario: Scenario, trajectory: Trajectory, report: dict[str, Any], k: int,
          sample: int) -> None:
    cars = scenario.cars
    t, xy = trajectory.t, trajectory.cars[:, :, :2]
    approach = max(APPROACH_MIN_S, APPROACH_FRACTION * float(t[sample] - t[0]))
    start = int(np.searchsorted(t, t[sample] - approach))
    workspace(ax, scenario)
    color = car_color(k)
    for j in range(cars.count):
        ax.plot(xy[: sample + 1, j, 0], xy[: sample + 1, j, 1], color=car_color(j), lw=0.8,
                alpha=0.35)
    ax.plot(xy[start: sample + 1, k, 0], xy[start: sample + 1, k, 1], color=color, lw=2.4,
            label=f"last {t[sample] - t[start]:.0f} s")
    boid_disks(ax, scenario, trajectory.boids[sample])
    for j in range(cars.count):
        x, y, theta = trajectory.cars[sample, j, :3]
        ax.add_patch(Polygon(footprint(x, y, theta, float(cars.length[j]),
                                       float(cars.width[j])), closed=True, fc=car_color(j),
                             ec="k", lw=0.6))
        ax.add_patch(Circle((x, y), float(cars.radius[j]), fc="none", ec=car_color(j),
                            lw=0.9, ls="--"))
    tx, ty, _ = cars.target[k]
    ax.plot(tx, ty, "*", color=color, ms=14, mec="k", mew=0.5, label="target")
    ax.add_patch(Circle((tx, ty), float(cars.target_tolerance[k]), fc="none", ec=color, lw=1.0,
                        ls=":"))
    points = [xy[start: sample + 1, k], [[tx, ty]]]
    for x, y, label in _holders(scenario, trajectory, report, k, sample):
        ax.add_patch(Circle((x, y), 1.9 * _boid_radius(scenario), fc="none", ec="red", lw=1.6))
        ax.annotate(label, (x, y), xytext=(12, 10), textcoords="offset points", fontsize=8,
                    color="darkred", bbox={"fc": "white", "ec": "none", "alpha": 0.75})
        points.append([[x, y]])
    box = np.concatenate([np.asarray(p, dtype=float).reshape(-1, 2) for p in points])
    box = box[np.all(np.isfinite(box), axis=1)]
    pad = max(3.0 * float(cars.radius[k]), 0.15 * float(np.ptp(box, axis=0).max()))
    (x0, y0), (x1, y1) = box.min(axis=0) - pad, box.max(axis=0) + pad
    half = max(x1 - x0, y1 - y0) / 2
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    ax.set_xlim(cx - half, cx + half)
    ax.set_ylim(cy - half, cy + half)
    ax.legend(loc="lower right", fontsize=8)
    ax.text(0.02, 0.97, f"t = {t[sample]:.4g} s", transform=ax.transAxes, ha="left", va="top",
            fontsize=10, bbox={"fc": "white", "ec": "0.6", "alpha": 0.85})


def _holders(scenario: Scenario, trajectory: Trajectory, report: dict[str, Any], k: int,
             sample: int) -> list[tuple[float, float, str]]:
    """(x, y, label) of what the failure names: the holders of a held car (boids and cars,
    HOLDERS_RINGED at most), or the boid a stop names."""
    car = report["cars"][k]
    found = []
    if car.get("failure_kind") == "held":
        for holder in car["failure_detail"]["holders"][:HOLDERS_RINGED]:
            name, share = holder["name"], holder["share"]
            label = f"{name.removeprefix('boid ')} {100 * (share or 0):.0f} %"
            if name.startswith("boid "):
                i = int(name.rpartition("/")[2])
                found.append((*trajectory.boids[sample, i], label))
            elif name.startswith("car "):
                j = list(scenario.cars.names).index(name[4:])
                found.append((*trajectory.cars[sample, j, :2], label))
    elif report.get("stop") and (match := STOP_BOID.search(report["stop"]["reason"])):
        i = int(match.group(1))
        if i < scenario.boids.count:
            found.append((*trajectory.boids[sample, i], f"boid {i}"))
    return [(float(x), float(y), label) for x, y, label in found]


def _boid_radius(scenario: Scenario) -> float:
    radius = scenario.boids.radius
    return float(np.max(radius)) if scenario.boids.count else float(scenario.cars.radius.min())


def _distance(ax: Any, scenario: Scenario, trajectory: Trajectory, k: int, sample: int) -> None:
    cars = scenario.cars
    t = trajectory.t
    distance = np.hypot(trajectory.cars[:, k, 0] - cars.target[k, 0],
                        trajectory.cars[:, k, 1] - cars.target[k, 1])
    ax.plot(t, distance, color=car_color(k), lw=1.4, label=f"car {cars.names[k]}")
    ax.axhline(float(cars.target_tolerance[k]), color="k", lw=0.9, ls="--",
               label="target_tolerance")
    ax.axvspan(max(float(t[0]), float(t[sample]) - HOLD_WINDOW_S), float(t[sample]),
               color="orange", alpha=0.25, label=f"last {HOLD_WINDOW_S:g} s")
    ax.axvline(float(t[sample]), color="0.3", lw=0.8)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("distance to target [m]")
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right", fontsize=8)
    ax.text(0.02, 0.05, f"final {distance[sample]:.3g} m", transform=ax.transAxes, fontsize=9)


def write_failure_plot(scenario: Scenario, trajectory: Trajectory, report: dict[str, Any],
                       out: OutputDir) -> str | None:
    """Write `failure.png` into `out` for a failed run; its name, or None (nothing written)."""
    figure = failure_figure(scenario, trajectory, report)
    if figure is None:
        return None
    save_figure(figure, out.file(FAILURE_NAME))
    return FAILURE_NAME
