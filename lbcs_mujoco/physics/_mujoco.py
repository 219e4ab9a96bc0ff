"""`mujoco`, imported only after gl.configure_gl() chose MUJOCO_GL (MuJoCo reads it once, at
import). Every module of the package imports mujoco through here:

    from ._mujoco import mujoco
"""

from .gl import configure_gl

configure_gl()

import mujoco  # noqa: E402

__all__ = ["mujoco"]
