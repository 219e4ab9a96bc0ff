"""Progress bars (tqdm on stderr), or nothing: the one place that decides whether to draw them.

    with progress_bar(total_steps, "paper [mujoco]") as advance:
        advance(step)      # absolute step count

`enabled=None` (the default) draws only when stderr is a terminal, so a pipe or a log file gets
no carriage-return updates; True forces a bar (`run --progress`), False drops it (`--quiet`).
Every command that draws bars takes that pair of options (`add_progress_options`), read by
`progress_choice(args)`.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager

from tqdm import tqdm


def progress_enabled(enabled: bool | None = None) -> bool:
    """`enabled` when given; None: whether stderr is a terminal."""
    if enabled is not None:
        return enabled
    return sys.stderr is not None and sys.stderr.isatty()


def add_progress_options(parser: argparse.ArgumentParser, quiet_help: str) -> None:
    """--quiet (`quiet_help`) or --progress (a bar even off a terminal), not both."""
    bars = parser.add_mutually_exclusive_group()
    bars.add_argument("--quiet", action="store_true", help=quiet_help)
    bars.add_argument("--progress", action="store_true",
                      help="draw the progress bar even when stderr is not a terminal "
                      "(default: only on a terminal)")


def progress_choice(args: argparse.Namespace) -> bool | None:
    """--quiet: no bar; --progress: a bar even off a terminal; else None (only on a
    terminal)."""
    return False if args.quiet else (True if args.progress else None)


@contextmanager
def progress_bar(total: int, label: str, enabled: bool | None = None, unit: str = "step",
                 every: int = 200, initial: int = 0) -> Iterator[Callable[[int], None]]:
    """A bar over `total` units, `initial` of them already done (a resumed study);
    `advance(done)` takes the absolute count and redraws at most once per `every` units (and
    at the end)."""
    if not progress_enabled(enabled):
        yield lambda done: None
        return
    bar = tqdm(total=total, initial=initial, desc=label, unit=unit, unit_scale=True,
               leave=False, mininterval=0.5, file=sys.stderr, smoothing=0.1)
    shown = initial

    def advance(done: int) -> None:
        nonlocal shown
        if done - shown >= every or done == total:
            bar.update(done - shown)
            shown = done

    try:
        yield advance
    finally:
        bar.close()
