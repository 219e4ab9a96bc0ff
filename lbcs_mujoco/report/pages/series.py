"""The data a run's page draws its own plots from: the time series and the paths, small enough
to embed (docs/outputs.md, "The pages").

    data = page_series(scenario, trajectory, video_speed=12.0)   # JSON-ready dict
    text = series_json(data)                                     # for <script type=...json>

The page's script (`templates/explore.js`) draws from it the top view (walls, every car's path,
its start, target and tolerance, the boids at the end) and the panels L, dL/dt, clearance,
speed and steering angle, all on one time axis with a cursor that follows the video. A run of
T samples is cut to at most MAX_POINTS points: buckets of ceil(T / MAX_POINTS) samples, each
shown by its first sample, except the clearance (the bucket's minimum) and dL/dt (its
maximum), so neither a touch nor a rise of L falls between two points. Values keep 4
significant digits; a missing value (non-finite, or phi where the car stands still) is null.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from ...physics.scene import SWARM_PALETTE
from ...record.monitor import STANDSTILL_SPEED
from ...record.trajectory import Trajectory
from ...scenario import Scenario
from ..plots import car_color, clearances, symlog_linthresh

MAX_POINTS = 1500
PATH_POINTS = 600  # points per car path in the top view


def page_series(scenario: Scenario, trajectory: Trajectory,
                video_speed: float | None = None) -> dict[str, Any]:
    """The embedded data of the module docstring; `video_speed`: simulated seconds per video
    second of the page's video (None: no video)."""
    cars = scenario.cars
    T = len(trajectory.t)
    size = max(1, math.ceil(T / MAX_POINTS))
    starts = np.arange(0, T, size)

    def first(values: np.ndarray) -> np.ndarray:
        return values[starts]

    def reduce(values: np.ndarray, how: Any) -> np.ndarray:
        finite = np.where(np.isfinite(values), values, np.nan)
        with np.errstate(all="ignore"):
            return how.reduceat(finite, starts, axis=0) if len(starts) else finite[:0]

    closest = clearances(scenario, trajectory)
    nearest = np.minimum(np.minimum(closest["boids"], closest["cars"]), closest["walls"])
    standstill = np.abs(trajectory.cars[:, :, 3]) < STANDSTILL_SPEED
    steer = np.where(standstill, np.nan, trajectory.steer)
    L = first(trajectory.L)
    finite_L = L[np.isfinite(L)]
    log_L = bool(len(finite_L) and finite_L.min() > 0 and finite_L.max() / finite_L.min() > 100)
    names = list(cars.names)
    colors = [_hex(car_color(k)) for k in range(cars.count)]

    def per_car(values: np.ndarray) -> list[dict[str, Any]]:
        return [{"name": name, "color": colors[k], "y": _rounded(values[:, k])}
                for k, name in enumerate(names)]

    def bounds(values: np.ndarray) -> list[dict[str, Any]]:
        return [{"y": sign * float(values[k]), "color": colors[k]}
                for k in range(cars.count) for sign in (1, -1)]

    panels = [
        {"id": "L", "title": "Lyapunov function L", "scale": "log" if log_L else "linear",
         "series": [{"name": "L", "color": "#1b1f24", "y": _rounded(L)}], "lines": []},
        {"id": "dLdt", "title": "dL/dt (Theorem 2: <= 0; the largest in each point's span)",
         "scale": "symlog", "linthresh": symlog_linthresh(trajectory.dLdt),
         "series": [{"name": "dL/dt", "color": "#0969da",
                     "y": _rounded(reduce(trajectory.dLdt, np.fmax))}],
         "lines": [{"y": 0.0, "color": "#1b1f24"}]},
        {"id": "clearance", "title": "clearance [m] to the closest boid, car or wall "
         "(collision below 0; the smallest in each point's span)", "scale": "linear",
         "series": per_car(reduce(nearest, np.fmin)),
         "lines": [{"y": 0.0, "color": "#cf222e"}]},
        {"id": "speed", "title": "speed v [m/s] against +-v_max (dashed)", "scale": "linear",
         "series": per_car(first(trajectory.cars[:, :, 3])), "lines": bounds(cars.v_max)},
        {"id": "steering", "title": f"steering angle phi [rad] against +-phi_max (dashed; "
         f"none where |v| < {STANDSTILL_SPEED:g} m/s)", "scale": "linear",
         "series": per_car(first(steer)), "lines": bounds(cars.phi_max)},
    ]
    return {"t": _rounded(first(trajectory.t)), "video_speed": video_speed,
            "panels": panels, "top": _top(scenario, trajectory, names, colors)}


def series_json(data: dict[str, Any]) -> str:
    """Compact JSON, safe inside a <script> element (no `</`)."""
    return json.dumps(data, separators=(",", ":"), allow_nan=False).replace("</", "<\\/")


def _top(scenario: Scenario, trajectory: Trajectory, names: list[str],
         colors: list[str]) -> dict[str, Any]:
    cars, boids = scenario.cars, scenario.boids
    T = len(trajectory.t)
    last = T - 1
    while last > 0 and not np.all(np.isfinite(trajectory.cars[last, :, :2])):
        last -= 1
    step = max(1, math.ceil(T / PATH_POINTS))
    index = np.unique(np.append(np.arange(0, last + 1, step), last))
    swarm = [_hex(SWARM_PALETTE[s % len(SWARM_PALETTE)]) for s in boids.swarm_index]
    return {
        "width": float(scenario.width), "height": float(scenario.height),
        "t": _rounded(trajectory.t[index]),
        "cars": [{"name": name, "color": colors[k],
                  "x": _rounded(trajectory.cars[index, k, 0]),
                  "y": _rounded(trajectory.cars[index, k, 1]),
                  "start": _rounded(cars.start[k]), "target": _rounded(cars.target[k]),
                  "tolerance": float(cars.target_tolerance[k]),
                  "radius": float(cars.radius[k])} for k, name in enumerate(names)],
        "boids": {"x": _rounded(trajectory.boids[last, :, 0]),
                  "y": _rounded(trajectory.boids[last, :, 1]),
                  "r": _rounded(boids.radius), "color": swarm,
                  "t": float(trajectory.t[last])},
    }


def _rounded(values: np.ndarray) -> list[float | None]:
    return [float(f"{v:.4g}") if math.isfinite(v) else None
            for v in np.asarray(values, dtype=float).ravel()]


def _hex(rgb: Sequence[float]) -> str:
    return "#" + "".join(f"{round(255 * float(c)):02x}" for c in rgb[:3])

