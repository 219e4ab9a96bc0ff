"""A progress bar over control steps (tqdm on stderr), or nothing.

    with progress_bar(total_steps, "paper [mujoco]") as advance:
        advance(step)      # absolute step count
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager

from tqdm import tqdm


@contextmanager
def progress_bar(total: int, label: str, enabled: bool = True) -> Iterator[Callable[[int], None]]:
    if not enabled:
        yield lambda step: None
        return
    bar = tqdm(total=total, desc=label, unit="step", unit_scale=True, leave=False,
               mininterval=0.5)
    shown = 0

    def advance(step: int) -> None:
        nonlocal shown
        if step - shown >= 200 or step == total:
            bar.update(step - shown)
            shown = step

    try:
        yield advance
    finally:
        bar.close()
