"""`python -m lbcs_mujoco`: see `lbcs_mujoco.cli`."""

import sys

from .cli import main

sys.exit(main())
