"""The baselines' boid velocity estimate, compiled: the twin of
`policies.tracking.BoidVelocityEstimate.update`, which cbf's and orca's compiled steps share.

    boid_velocity_update(boid_pos, seen, velocity, elapsed)

One case of the reference at a time, named by `elapsed`: > 0, a later instant (t - t_prev):
`velocity` (n, 2) = (boid_pos - seen) / elapsed; < 0, the first instant or a jump back in
time (a restart): `velocity` = 0; in both, boid_pos is kept in `seen` (n, 2). 0, the same
instant: both stay as they are. The operations are the reference's, so the estimate is its
bit for bit.
"""

from __future__ import annotations

from numba import njit

from .jit import INLINE


@njit(**INLINE)
def boid_velocity_update(boid_pos, seen, velocity, elapsed) -> None:
    """The estimate at one instant into `velocity`, the positions into `seen` (module
    docstring)."""
    if elapsed == 0.0:
        return
    for i in range(boid_pos.shape[0]):
        for c in range(2):
            velocity[i, c] = (boid_pos[i, c] - seen[i, c]) / elapsed if elapsed > 0.0 else 0.0
            seen[i, c] = boid_pos[i, c]
