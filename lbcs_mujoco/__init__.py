"""lbcs_mujoco: the LbCS car-and-swarm controller (Raj et al.) put to the test in MuJoCo.

    import lbcs_mujoco
    scenario = lbcs_mujoco.load_scenario("scenarios/paper.yaml")
    sim = lbcs_mujoco.Simulation(scenario, backend="mujoco")   # step it yourself
    report, arrays = lbcs_mujoco.run(scenario, backend="ode")  # or run it to the end

Two things happen at import, before numpy or mujoco load, each respecting what the user set:
- BLAS/OpenMP threads default to 1: the controller's matrix products are thin ((rows, n) by
  (n, 6)), and threads only contend; measured at n = 1000 on 2 cores, 11 ms per evaluation on
  one thread against 24-28 ms on two (benchmarks/bench_controller.py). Sweeps parallelise over
  processes instead.
- `gl.configure_gl()` picks the OpenGL backend, because MuJoCo reads `MUJOCO_GL` once, at
  import (see lbcs_mujoco/gl.py).
"""

import os

for _variable in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_variable, "1")

from .gl import configure_gl  # noqa: E402

configure_gl()

from .api import RunOutput, run  # noqa: E402
from .controller import Controller  # noqa: E402
from .scenario import Scenario, load_scenario  # noqa: E402
from .simulation import Simulation  # noqa: E402

__all__ = ["Controller", "RunOutput", "Scenario", "Simulation", "load_scenario", "run"]
