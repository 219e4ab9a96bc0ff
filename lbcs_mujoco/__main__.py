"""`python -m lbcs_mujoco` and the `lbcs-mujoco` script: see `lbcs_mujoco.cli`.

The command line is a program of its own, so it sets the thread limits (threads.py) before
numpy loads; `import lbcs_mujoco` alone leaves the environment as it found it.
"""

import sys

from .shutdown import skip_final_collection
from .threads import limit_threads


def entry() -> int:
    """Limit BLAS threads and skip the collection at exit (shutdown.py), then run the
    command line."""
    limit_threads()
    skip_final_collection()
    from .cli import main

    return main()


if __name__ == "__main__":
    sys.exit(entry())
