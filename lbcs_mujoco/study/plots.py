"""A study's PNG plots: rates with their intervals against a level, and histograms.

    plot_rates(path, [3, 10], ["3", "10"], blocks, xlabel="cars[0].gains.delta", title=...)
    plot_rate_curves(path, {"lbcs": (levels, blocks), "cbf": (levels, others)}, xlabel=...)
    plot_histogram(path, clearances, xlabel="min clearance", title=...)

`blocks` are `stats.outcome_rates` blocks (success rate, Wilson interval), one per level;
numeric levels are placed on a numeric axis, any others side by side under their labels.
Files are written atomically.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ..outputs import atomic_write_file


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_rates(path: Path, levels: Sequence[Any], labels: Sequence[str],
               blocks: Sequence[dict[str, Any]], *, xlabel: str, title: str) -> None:
    """The success rate of each block (its Wilson interval as error bars) against its level."""
    plot_rate_curves(path, {"": (levels, blocks)}, xlabel=xlabel, title=title, labels=labels)


def plot_rate_curves(path: Path, series: dict[str, tuple[Sequence[Any], Sequence[dict]]], *,
                     xlabel: str, title: str, labels: Sequence[str] | None = None) -> None:
    """One success-rate curve per series name (its Wilson intervals as error bars) against
    its levels; `labels` name non-numeric levels (shared by every series)."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6, 4), dpi=100)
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
        ax.errorbar(xs, rates, yerr=[lows, highs], fmt="o-", capsize=4, label=name or None)
        if not numeric:
            ax.set_xticks(xs, labels or [str(x) for x in levels])
    if len(series) > 1:
        ax.legend()
    ax.set_ylim(-0.05, 1.05)
    ax.set_xlabel(xlabel)
    ax.set_ylabel("success rate (95 % Wilson interval)")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    atomic_write_file(path, lambda tmp: fig.savefig(tmp, format="png"))
    plt.close(fig)


def plot_histogram(path: Path, values: Sequence[float], *, xlabel: str, title: str) -> None:
    """A histogram of runs' `values` (5 to 30 bins), a red line at 0 (a clearance's limit)."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6, 4), dpi=100)
    if values:
        ax.hist(values, bins=min(30, max(5, len(values) // 3)))
    ax.axvline(0.0, color="red", lw=1)
    ax.set_xlabel(xlabel)
    ax.set_ylabel("runs")
    ax.set_title(title)
    fig.tight_layout()
    atomic_write_file(path, lambda tmp: fig.savefig(tmp, format="png"))
    plt.close(fig)
