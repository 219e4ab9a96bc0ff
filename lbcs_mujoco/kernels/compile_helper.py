"""The compile helper's process (background.CompileHelper starts it): compile what
`engine.helper_entries` names for the stepper groups given on the command line, the way the
calling process would, without a notice; numba's cache keeps the result.

    python -m lbcs_mujoco.kernels.compile_helper dopri5
    python -m lbcs_mujoco.kernels.compile_helper --nice 19 periods   # at that niceness
"""

from __future__ import annotations

import os
import sys
from collections.abc import Sequence

from .engine import helper_entries


def main(args: Sequence[str]) -> int:
    groups = list(args)
    if groups[:1] == ["--nice"]:
        os.nice(int(groups[1]))
        groups = groups[2:]
    for dispatcher, signature in helper_entries(groups):
        dispatcher.compile(signature)
        dispatcher.disable_compile()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
