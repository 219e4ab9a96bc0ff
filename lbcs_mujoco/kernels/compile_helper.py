"""The compile helper's process (background.CompileHelper starts it): compile what
`engine.helper_entries` names for the stepper groups given on the command line, the way the
calling process would, without a notice; numba's cache keeps the result.

    python -m lbcs_mujoco.kernels.compile_helper dopri5
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

from .engine import helper_entries


def main(groups: Sequence[str]) -> int:
    for dispatcher, signature in helper_entries(list(groups)):
        dispatcher.compile(signature)
        dispatcher.disable_compile()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
