"""A quick exit for the command line and its worker processes: no collection of every object.

    skip_final_collection()     # once, early in a program that ends by exiting

When the interpreter ends it runs the cyclic garbage collector over every object still
alive. After the compiled kernels have loaded that is hundreds of thousands of objects (numba's
and LLVM's), and the collection alone took 0.7-1.5 s per process on the 2-core machine
(compile_kernels("core") then exit: 0.80-1.01 s, against 0.09-0.10 s with this), paid by
every `run` and its ode reference's process, every study and each of its workers.
`gc.freeze()` moves every object to the permanent generation, which no collection visits. It
runs as an exit handler: every other handler still runs, and nothing the program wrote is left
unwritten. Memory goes back to the system with the process. Objects that die by reference
count (files closed in a `with`, every output here) are finalized as before. A library must
not change its host's exit, so `import lbcs_mujoco` alone does not call this.
"""

from __future__ import annotations

import atexit
import gc


def skip_final_collection() -> None:
    """At exit, freeze every object so that no final collection visits them (module
    docstring)."""
    atexit.register(gc.freeze)
