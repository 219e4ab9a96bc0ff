"""PNG figures of a run (matplotlib, Agg, no pyplot state), written beside the video.

    names = write_plots(scenario, trajectory, extra, out)   # out: an OutputDir
    # ["topview.png", "lyapunov.png", "bounds.png", "clearance.png", "tracking.png"]

- `topview.png`: the paper-style top view (Raj et al., Figs. 2 to 5), one panel per instant
  0, 0.2, 0.8 and 1.0 x duration: workspace and walls, every car's path (travelled solid, still
  to come faint), start, target with its heading, the car's footprint and protective disk at
  that instant, and the boids coloured by swarm.
- `lyapunov.png`: L(t) and dL/dt (which Theorem 2 says stays <= 0).
- `bounds.png`: v, w and the steering angle phi against +-v_max, +-w_max, +-phi_max; phi is
  left out (a gap) where the car stands still, |v| < monitor.STANDSTILL_SPEED, where
  atan(P w / v) does not say how its wheels are turned.
- `clearance.png`: car-boid, car-car and car-wall clearance (protective disks) against zero
  (a panel only for the pairs the scenario has: a single car has no car-car panel).
- `tracking.png`, MuJoCo runs only (`ode_cars` and `slip` in `extra`): the MuJoCo path over the
  ideal ode path, the position error between them, and the rear axle's lateral slip.

`failure.png` (a failed run only, `report/failure_plot.py`) shows where and how it failed.
`CAPTIONS` gives each figure the sentence the run's page shows under it.

Clearances are recomputed from the recorded samples, so they can miss a minimum between two
samples; `report.json` has the per-step minima (monitor.py).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import numpy as np
from matplotlib.collections import EllipseCollection
from matplotlib.figure import Figure
from matplotlib.patches import Circle, Polygon, Rectangle
from matplotlib.ticker import FixedLocator, NullLocator

from ..outputs import OutputDir, atomic_write_file
from ..physics.scene import CAR_PALETTE, SWARM_PALETTE, WALL_THICKNESS
from ..record.monitor import STANDSTILL_SPEED, pair_clearance, wall_clearance
from ..record.trajectory import Trajectory
from ..scenario.spec import Scenario

PLOT_NAMES = ("topview.png", "lyapunov.png", "bounds.png", "clearance.png")
TRACKING_NAME = "tracking.png"
INSTANTS = (0.0, 0.2, 0.8, 1.0)  # fractions of the duration (the paper: t = 0, 100, 400, 500)
DPI = 120
CLEARANCE_CHUNK = 256  # samples per vectorised pass of `clearances` (bounded memory)
CAPTIONS = {
    "topview.png": "Top view at 0, 20, 80 and 100 % of the run: paths (travelled solid, still "
                   "to come faint), start (o), target (star, heading arrow, tolerance circle), "
                   "each car's body and protective disk, the boids coloured by swarm.",
    "lyapunov.png": "The Lyapunov function L(t) and its sampled rate dL/dt, which Theorem 2 "
                    "says stays <= 0 (dashed line).",
    "bounds.png": "Speed v, yaw rate w and steering angle phi of each car against their bounds "
                  "+-v_max, +-w_max, +-phi_max (dashed); phi is left out where the car "
                  "stands still.",
    "clearance.png": "Clearance between protective disks, car to boid, car to car and car to "
                     "wall: a collision below 0.",
    "tracking.png": "The MuJoCo path over the ideal model's path, the distance between them "
                    "and the rear axle's lateral slip.",
    "failure.png": "Where and how the run failed: the end of the run zoomed on each car that "
                   "failed, what holds it ringed with its share of the repulsion, the final "
                   "approach drawn strong; right, its distance to the target over time.",
}


def write_plots(scenario: Scenario, trajectory: Trajectory, extra: dict[str, np.ndarray],
                out: OutputDir) -> list[str]:
    """Write every figure of the run into `out` (atomically); returns the file names."""
    figures: list[tuple[str, Callable[[], Figure]]] = [
        ("topview.png", lambda: topview_figure(scenario, trajectory)),
        ("lyapunov.png", lambda: lyapunov_figure(scenario, trajectory)),
        ("bounds.png", lambda: bounds_figure(scenario, trajectory)),
        ("clearance.png", lambda: clearance_figure(scenario, trajectory)),
    ]
    if "ode_cars" in extra and "slip" in extra:
        figures.append((TRACKING_NAME, lambda: tracking_figure(scenario, trajectory,
                                                               extra["ode_cars"],
                                                               extra["slip"])))
    names = []
    for name, make in figures:
        figure = make()
        save_figure(figure, out.file(name))
        names.append(name)
    return names


def clearances(scenario: Scenario, trajectory: Trajectory) -> dict[str, np.ndarray]:
    """(T, m) car-boid, car-car and car-wall clearances at the samples (inf where none),
    CLEARANCE_CHUNK samples at a time."""
    cars, boids = scenario.cars, scenario.boids
    p = trajectory.cars[:, :, :2]
    T, m = p.shape[:2]
    walls = wall_clearance(p.reshape(-1, 2), np.tile(cars.radius, T), scenario.width,
                           scenario.height).reshape(T, m)
    to_boids = np.full((T, m), np.inf)
    to_cars = np.full((T, m), np.inf)
    other = ~np.eye(m, dtype=bool)
    for start in range(0, T, CLEARANCE_CHUNK):
        at = slice(start, start + CLEARANCE_CHUNK)
        if boids.count:
            to_boids[at] = pair_clearance(p[at], cars.radius, trajectory.boids[at],
                                          boids.radius).min(axis=2)
        if m > 1:
            cc = pair_clearance(p[at], cars.radius, p[at], cars.radius)
            to_cars[at] = np.where(other, cc, np.inf).min(axis=2)
    return {"boids": to_boids, "cars": to_cars, "walls": walls}


# ---------------------------------------------------------------------------------------------
# Figures


def topview_figure(scenario: Scenario, trajectory: Trajectory) -> Figure:
    b1, b2 = scenario.width, scenario.height
    panel_w = 6.0
    panel_h = panel_w * b2 / b1 + 0.5
    figure = Figure(figsize=(2 * panel_w, 2 * panel_h), layout="constrained")
    axes = figure.subplots(2, 2).ravel()
    t = trajectory.t
    for ax, fraction in zip(axes, INSTANTS, strict=True):
        i = int(np.argmin(np.abs(t - fraction * scenario.duration)))
        workspace(ax, scenario)
        _paths(ax, scenario, trajectory, i)
        boid_disks(ax, scenario, trajectory.boids[i])
        ax.text(0.02, 0.97, f"t = {t[i]:.4g} s", transform=ax.transAxes, ha="left",
                va="top", fontsize=11, bbox={"fc": "white", "ec": "0.6", "alpha": 0.85})
    figure.suptitle(f"{scenario.name}: top view", fontsize=13)
    return figure


def lyapunov_figure(scenario: Scenario, trajectory: Trajectory) -> Figure:
    figure = Figure(figsize=(9, 6), layout="constrained")
    top, bottom = figure.subplots(2, 1, sharex=True)
    t = trajectory.t
    top.plot(t, trajectory.L, color="k", lw=1.2)
    top.set_ylabel("L")
    L = trajectory.L[np.isfinite(trajectory.L)]
    if len(L) and L.min() > 0 and L.max() / L.min() > 100:
        top.set_yscale("log")
    bottom.plot(t, trajectory.dLdt, color="tab:blue", lw=1.0)
    bottom.axhline(0.0, color="k", lw=0.8, ls="--")
    linthresh = symlog_linthresh(trajectory.dLdt)
    bottom.set_yscale("symlog", linthresh=linthresh)
    bottom.yaxis.set_major_locator(FixedLocator(symlog_ticks(trajectory.dLdt, linthresh)))
    bottom.yaxis.set_minor_locator(NullLocator())
    finite = trajectory.dLdt[np.isfinite(trajectory.dLdt)]
    if len(finite):  # no empty positive half when dL/dt stays below 0
        bottom.set_ylim(top=1.5 * max(float(finite.max()), 0.0) + 3 * linthresh)
    bottom.set_ylabel("dL/dt")
    bottom.set_xlabel("t [s]")
    positive = int(np.sum(trajectory.dLdt > 0))
    bottom.set_title(f"max dL/dt = {np.nanmax(trajectory.dLdt):.3g}  "
                     f"({positive} of {len(t)} samples > 0)", fontsize=10)
    figure.suptitle(f"{scenario.name}: Lyapunov function", fontsize=12)
    for ax in (top, bottom):
        ax.grid(alpha=0.3)
    return figure


def bounds_figure(scenario: Scenario, trajectory: Trajectory) -> Figure:
    cars = scenario.cars
    figure = Figure(figsize=(9, 8), layout="constrained")
    axes = figure.subplots(3, 1, sharex=True)
    t = trajectory.t
    standstill = np.abs(trajectory.cars[:, :, 3]) < STANDSTILL_SPEED
    series = (("v [m/s]", trajectory.cars[:, :, 3], cars.v_max),
              ("w [rad/s]", trajectory.cars[:, :, 4], cars.w_max),
              (f"steering phi [rad] (|v| >= {STANDSTILL_SPEED:g})",
               np.where(standstill, np.nan, trajectory.steer), cars.phi_max))
    for ax, (label, values, bound) in zip(axes, series, strict=True):
        for k, name in enumerate(cars.names):
            color = car_color(k)
            ax.plot(t, values[:, k], color=color, lw=1.1, label=name)
            for sign in (1, -1):
                ax.axhline(sign * float(bound[k]), color=color, lw=0.9, ls="--")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=8, ncols=min(cars.count, 6))
    axes[-1].set_xlabel("t [s]")
    figure.suptitle(f"{scenario.name}: speed, yaw rate and steering against their bounds "
                    "(dashed)", fontsize=12)
    return figure


def clearance_figure(scenario: Scenario, trajectory: Trajectory) -> Figure:
    cars = scenario.cars
    values = clearances(scenario, trajectory)
    labels = {"boids": "car-boid", "cars": "car-car", "walls": "car-wall"}
    keys = [key for key in labels if np.isfinite(values[key]).any()]
    figure = Figure(figsize=(9, 1.2 + 2.3 * len(keys)), layout="constrained")
    axes = np.atleast_1d(figure.subplots(len(keys), 1, sharex=True))
    t = trajectory.t
    for ax, key in zip(axes, keys, strict=True):
        series = values[key]
        for k, name in enumerate(cars.names):
            ax.plot(t, series[:, k], color=car_color(k), lw=1.1, label=name)
        low = float(np.nanmin(np.where(np.isfinite(series), series, np.nan)))
        ax.set_title(f"min {low:.3g}", fontsize=9, loc="right")
        ax.axhline(0.0, color="k", lw=1.0)
        ax.set_ylabel(f"{labels[key]} [m]")
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=8, ncols=min(cars.count, 6))
    axes[-1].set_xlabel("t [s]")
    figure.suptitle(f"{scenario.name}: clearance between protective disks (collision below 0)",
                    fontsize=12)
    return figure


def tracking_figure(scenario: Scenario, trajectory: Trajectory, ode_cars: np.ndarray,
                    slip: np.ndarray) -> Figure:
    cars = scenario.cars
    figure = Figure(figsize=(13, 6), layout="constrained")
    grid = figure.add_gridspec(2, 2, width_ratios=(1.2, 1.0))
    path_ax = figure.add_subplot(grid[:, 0])
    error_ax = figure.add_subplot(grid[0, 1])
    slip_ax = figure.add_subplot(grid[1, 1], sharex=error_ax)
    workspace(path_ax, scenario)
    t = trajectory.t
    error = np.linalg.norm(trajectory.cars[:, :, :2] - ode_cars[:, :, :2], axis=2)  # (T, m)
    for k, name in enumerate(cars.names):
        color = car_color(k)
        path_ax.plot(trajectory.cars[:, k, 0], trajectory.cars[:, k, 1], color=color, lw=2.5,
                     label=f"{name} (MuJoCo)")
        path_ax.plot(ode_cars[:, k, 0], ode_cars[:, k, 1], color="k", lw=0.9, ls="--",
                     label="ideal (ode)" if k == 0 else None)
        error_ax.plot(t, error[:, k], color=color, lw=1.1, label=name)
        slip_ax.plot(t, slip[:, k], color=color, lw=1.1, label=name)
    path_ax.legend(loc="upper right", fontsize=8)
    path_ax.set_title("MuJoCo path over the ideal path", fontsize=10)
    error_ax.set_ylabel("|p_mujoco - p_ode| [m]")
    slip_ax.axhline(0.0, color="k", lw=0.8)
    slip_ax.set_ylabel("lateral slip [m/s]")
    slip_ax.set_xlabel("t [s]")
    for ax in (error_ax, slip_ax):
        ax.grid(alpha=0.3)
    figure.suptitle(f"{scenario.name}: MuJoCo against the ideal model", fontsize=12)
    return figure


# ---------------------------------------------------------------------------------------------
# Private helpers


def save_figure(figure: Figure, path: Path) -> None:
    atomic_write_file(path, lambda tmp: figure.savefig(tmp, dpi=DPI, format="png"))


def car_color(k: int) -> tuple[float, ...]:
    return tuple(CAR_PALETTE[k % len(CAR_PALETTE)])


def workspace(ax, scenario: Scenario) -> None:
    b1, b2, w = scenario.width, scenario.height, WALL_THICKNESS
    for x, y, dx, dy in ((-w, -w, w, b2 + 2 * w), (b1, -w, w, b2 + 2 * w),
                         (0, -w, b1, w), (0, b2, b1, w)):
        ax.add_patch(Rectangle((x, y), dx, dy, color="0.55", lw=0))
    ax.set_xlim(-2 * w, b1 + 2 * w)
    ax.set_ylim(-2 * w, b2 + 2 * w)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(alpha=0.2)


def _paths(ax, scenario: Scenario, trajectory: Trajectory, i: int) -> None:
    cars = scenario.cars
    xy = trajectory.cars[:, :, :2]
    arrow = 0.04 * max(scenario.width, scenario.height)
    for k, name in enumerate(cars.names):
        color = car_color(k)
        ax.plot(xy[:, k, 0], xy[:, k, 1], color=color, lw=0.8, alpha=0.3)
        ax.plot(xy[: i + 1, k, 0], xy[: i + 1, k, 1], color=color, lw=1.6, label=name)
        sx, sy, _ = cars.start[k]
        ax.plot(sx, sy, "o", mfc="none", mec=color, ms=7)
        tx, ty, th = cars.target[k]
        ax.plot(tx, ty, "*", color=color, ms=12, mec="k", mew=0.5)
        ax.add_patch(Circle((tx, ty), float(cars.target_tolerance[k]), fc="none", ec=color,
                            lw=0.8, ls=":"))
        ax.annotate("", xy=(tx + arrow * math.cos(th), ty + arrow * math.sin(th)),
                    xytext=(tx, ty), arrowprops={"arrowstyle": "->", "color": color, "lw": 1.2})
        x, y, theta = trajectory.cars[i, k, :3]
        ax.add_patch(Polygon(footprint(x, y, theta, float(cars.length[k]),
                                        float(cars.width[k])), closed=True, fc=color, ec="k",
                             lw=0.6))
        ax.add_patch(Circle((x, y), float(cars.radius[k]), fc="none", ec=color, lw=0.8,
                            ls="--"))
    if cars.count <= 8:
        ax.legend(loc="upper right", fontsize=7)


def boid_disks(ax, scenario: Scenario, positions: np.ndarray) -> None:
    boids = scenario.boids
    if not boids.count:
        return
    colors = SWARM_PALETTE[boids.swarm_index % len(SWARM_PALETTE)]
    diameter = 2 * boids.radius
    ax.add_collection(EllipseCollection(diameter, diameter, np.zeros(boids.count), units="xy",
                                        offsets=positions, offset_transform=ax.transData,
                                        facecolors=colors, edgecolors="k", linewidths=0.3))


def footprint(x: float, y: float, theta: float, length: float, width: float) -> np.ndarray:
    """(4, 2) corners of the L x l car body centred at (x, y), heading theta."""
    c, s = math.cos(theta), math.sin(theta)
    local = np.array([[length / 2, width / 2], [-length / 2, width / 2],
                      [-length / 2, -width / 2], [length / 2, -width / 2]])
    return local @ np.array([[c, s], [-s, c]]) + [x, y]


def symlog_ticks(values: np.ndarray, linthresh: float, per_side: int = 4) -> list[float]:
    """Ticks of a symlog axis that do not crowd its linear band around 0: 0 and +-10^k for
    decades beyond 10 linthresh, at most `per_side` on each side (every other decade, or
    sparser, where the data span more)."""
    finite = values[np.isfinite(values)]
    ticks = [0.0]
    for sign, extent in ((1, finite.max(initial=0.0)), (-1, -finite.min(initial=0.0))):
        if extent <= 10 * linthresh:
            continue
        low, high = math.ceil(math.log10(10 * linthresh)), math.floor(math.log10(extent))
        step = max(1, math.ceil((high - low + 1) / per_side))
        ticks += [sign * 10.0 ** k for k in range(high, low - 1, -step)]
    return sorted(ticks)


def symlog_linthresh(values: np.ndarray) -> float:
    finite = np.abs(values[np.isfinite(values) & (values != 0)])
    if not len(finite):
        return 1e-6
    return float(max(np.percentile(finite, 5), finite.max() * 1e-6, 1e-12))
