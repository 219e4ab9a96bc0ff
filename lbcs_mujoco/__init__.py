"""lbcs_mujoco: the LbCS car-and-swarm controller (Raj et al.) put to the test in MuJoCo.

`gl.configure_gl()` runs first, before anything imports mujoco, because MuJoCo picks its OpenGL
backend from `MUJOCO_GL` once, at import (see lbcs_mujoco/gl.py).
"""

from .gl import configure_gl

configure_gl()
