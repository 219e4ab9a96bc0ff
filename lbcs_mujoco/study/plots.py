"""A study's PNG plots: rates with their intervals against a level, and histograms.

    plot_rates(path, [3, 10], ["3", "10"], blocks, xlabel="cars[0].gains.delta", title=...)
    plot_rate_curves(path, {"lbcs": (levels, blocks), "cbf": (levels, others)}, xlabel=...)
    plot_histogram(path, clearances, xlabel="min clearance", title=...)
    plot_success(path, ["lbcs", "cbf"], blocks, {"lbcs": [True, False], "cbf": [True, True]},
                 title=...)
    plot_paths(path, scenario, {"lbcs": [(xy, False), (xy_median, True)], ...}, title=...)
    plot_time_vs_clearance(path, {"lbcs": rows, ...}, duration=60.0, title=...)

`blocks` are `stats.outcome_rates` blocks (success rate, Wilson interval), one per level;
numeric levels are placed on a numeric axis, any others side by side under their labels.
Categories (controllers) are never joined by a line: `plot_success` shows each one's rate
with its Wilson interval beside its runs, one point per seed (success at 1, failure at 0);
`plot_paths` draws every controller's paths over one top view of the scenario, each seed
faint and the median run strong; `plot_time_vs_clearance` places each run (a compare row) by
its min clearance and time to target. Figures are matplotlib `Figure`s without pyplot (no
global figure state, and pyplot's import is not paid); files are written atomically.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ..outputs import atomic_write_file


def _axes(width: float = 6.0, height: float = 4.0) -> tuple[Any, Any]:
    """A new figure of `width` x `height` inches at 100 dpi and its one axes."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=100)
    return fig, fig.subplots()


def _save(fig: Any, path: Path) -> None:
    """Lay `fig` out tightly and write it to `path` as PNG."""
    fig.tight_layout()
    atomic_write_file(path, lambda tmp: fig.savefig(tmp, format="png"))


def plot_rates(path: Path, levels: Sequence[Any], labels: Sequence[str],
               blocks: Sequence[dict[str, Any]], *, xlabel: str, title: str) -> None:
    """The success rate of each block (its Wilson interval as error bars) against its level."""
    plot_rate_curves(path, {"": (levels, blocks)}, xlabel=xlabel, title=title, labels=labels)


def plot_rate_curves(path: Path, series: dict[str, tuple[Sequence[Any], Sequence[dict]]], *,
                     xlabel: str, title: str, labels: Sequence[str] | None = None) -> None:
    """One success-rate curve per series name (its Wilson intervals as error bars) against
    its levels; `labels` name non-numeric levels (shared by every series)."""
    fig, ax = _axes()
    for name, (levels, blocks) in series.items():
        rates, lows, highs = [], [], []
        for block in blocks:
            value = block["success_rate"] if block["success_rate"] is not None else math.nan
            low, high = block["wilson_95"] or (math.nan, math.nan)
            rates.append(value)
            lows.append(max(0.0, value - low))
            highs.append(max(0.0, high - value))
        numeric = all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in levels)
        xs = [float(x) for x in levels] if numeric else list(range(len(levels)))
        ax.errorbar(xs, rates, yerr=[lows, highs], fmt="o-" if numeric else "o", capsize=4,
                    label=name or None)
        if not numeric:
            ax.set_xticks(xs, labels or [str(x) for x in levels])
    if len(series) > 1:
        ax.legend()
    ax.set_ylim(-0.05, 1.05)
    ax.set_xlabel(xlabel)
    ax.set_ylabel("success rate (95 % Wilson interval)")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    _save(fig, path)


def plot_histogram(path: Path, values: Sequence[float], *, xlabel: str, title: str) -> None:
    """A histogram of runs' `values` (5 to 30 bins), a red line at 0 (a clearance's limit)."""
    fig, ax = _axes()
    if values:
        ax.hist(values, bins=min(30, max(5, len(values) // 3)))
    ax.axvline(0.0, color="red", lw=1)
    ax.set_xlabel(xlabel)
    ax.set_ylabel("runs")
    ax.set_title(title)
    _save(fig, path)


def plot_success(path: Path, categories: Sequence[str], blocks: Sequence[dict[str, Any]],
                 runs: dict[str, Sequence[bool]], *, title: str) -> None:
    """Per category: its runs as points (success at 1, failure at 0, spread sideways) and its
    success rate with the 95 % Wilson interval as error bars beside them; no lines."""
    fig, ax = _axes()
    for x, (name, block) in enumerate(zip(categories, blocks, strict=True)):
        color = f"C{x}"
        outcomes = list(runs.get(name, []))
        spread = [x - 0.28 + 0.16 * ((i * 0.618) % 1) for i in range(len(outcomes))]
        ax.scatter(spread, [1.0 if ok else 0.0 for ok in outcomes], s=16, color=color,
                   alpha=0.55, lw=0, label="one run (seed)" if x == 0 else None)
        rate = block["success_rate"]
        if rate is None:
            continue
        low, high = block["wilson_95"] or (rate, rate)
        ax.errorbar([x + 0.12], [rate], yerr=[[rate - low], [high - rate]], fmt="D",
                    color=color, capsize=5, ms=7, label="success rate, 95 % Wilson"
                    if x == 0 else None)
        ax.annotate(f"{100 * rate:.0f} %", (x + 0.12, rate), xytext=(8, 0),
                    textcoords="offset points", va="center", fontsize=9)
    ax.set_xticks(range(len(categories)), list(categories))
    ax.set_xlim(-0.6, len(categories) - 0.4)
    ax.set_ylim(-0.08, 1.08)
    ax.set_ylabel("success (runs at 0 or 1; rate with interval)")
    ax.set_title(title)
    ax.grid(alpha=0.3, axis="y")
    ax.legend(fontsize=8, loc="center right")
    _save(fig, path)


def plot_paths(path: Path, scenario: Any, paths: dict[str, Sequence[tuple[Any, bool]]], *,
               title: str) -> None:
    """One top view of `scenario` (walls, each car's start and target) with every
    controller's car paths: `paths[controller]` holds (xy (T, m, 2), is_median) per run, the
    median run drawn strong, every other seed faint."""
    from ..report.plots import workspace

    side = 6.5
    fig, ax = _axes(side, side * scenario.height / scenario.width + 0.6)
    workspace(ax, scenario)
    for x, (name, runs) in enumerate(paths.items()):
        color = f"C{x}"
        for xy, median in runs:
            for k in range(xy.shape[1]):
                ax.plot(xy[:, k, 0], xy[:, k, 1], color=color, lw=2.2 if median else 0.8,
                        alpha=1.0 if median else 0.3, zorder=3 if median else 2,
                        label=f"{name} (median run strong)" if median and k == 0 else None)
    cars = scenario.cars
    ax.plot(cars.start[:, 0], cars.start[:, 1], "o", mfc="none", mec="k", ms=7,
            label="start", zorder=4)
    ax.plot(cars.target[:, 0], cars.target[:, 1], "*", color="gold", mec="k", ms=13,
            label="target", zorder=4)
    ax.set_title(title)
    ax.legend(fontsize=8, loc="upper right")
    _save(fig, path)


def plot_time_vs_clearance(path: Path, groups: dict[str, list[dict[str, str]]], *,
                           duration: float, title: str) -> None:
    """Each run of `groups` (compare rows per controller): min clearance (x) against time to
    target (y); runs where a car did not arrive sit on the dashed line at the scenario's
    `duration`, marked x."""
    fig, ax = _axes()
    for i, (kind, rows) in enumerate(groups.items()):
        color = f"C{i}"
        arrived = [r for r in rows if r.get("time_to_target") and r.get("min_clearance")]
        missed = [r for r in rows if not r.get("time_to_target") and r.get("min_clearance")]
        ax.scatter([float(r["min_clearance"]) for r in arrived],
                   [float(r["time_to_target"]) for r in arrived], s=18, color=color,
                   label=kind)
        ax.scatter([float(r["min_clearance"]) for r in missed], [duration] * len(missed),
                   s=24, color=color, marker="x")
    ax.axhline(duration, color="grey", lw=0.8, ls="--")
    ax.axvline(0.0, color="red", lw=1)
    ax.set_xlabel("min clearance over the run (protective disks)")
    ax.set_ylabel("time to target, s (x at the duration: not arrived)")
    ax.set_title(title)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    _save(fig, path)
