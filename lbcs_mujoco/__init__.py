"""lbcs_mujoco: the LbCS car-and-swarm controller (Raj et al.) put to the test in MuJoCo.

    import lbcs_mujoco
    scenario = lbcs_mujoco.load_scenario("scenarios/paper.yaml")
    sim = lbcs_mujoco.Simulation(scenario, backend="mujoco")   # step it yourself
    report, arrays = lbcs_mujoco.run(scenario, backend="ode")  # or run it to the end

Importing the package changes nothing in the process: no environment variable is set and
numpy, numba and mujoco load only when a name below is first used. Two settings are made
later, where they are needed:
- `MUJOCO_GL` is chosen (physics.gl.configure_gl, honouring the user's) just before the package
  first imports mujoco, which reads it once, at import.
- BLAS/OpenMP threads are limited to one only by the command line and in study worker
  processes (threads.py); a program embedding the package keeps its own thread settings.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {"RunOutput": ".api", "run": ".api", "Controller": ".lbcs.field",
            "Scenario": ".scenario", "load_scenario": ".scenario", "Simulation": ".simulation"}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    """The public names, imported on first use (PEP 562)."""
    if name not in _EXPORTS:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(_EXPORTS[name], __name__), name)
    globals()[name] = value
    return value
