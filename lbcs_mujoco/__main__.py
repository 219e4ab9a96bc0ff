"""`python -m lbcs_mujoco`: see `lbcs_mujoco.cli`."""

import sys

from .cli import main

if __name__ == "__main__":
    sys.exit(main())
