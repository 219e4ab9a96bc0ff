"""The smooth boid-boid cut-off (`controller.interaction_radius`, `controller.interaction_width`).

docs/math.md, "The cut-off": with the radius r_c and the width w each boid pair term
beta_i / Q_ij of L becomes

    phi_ij = beta_i (1/Q_ij - 1/Q_c,ij) S(t_ij),   Q_c,ij = (r_c^2 - (rb_i + rb_j)^2) / 2,
    t_ij = (r_c^2 - |b_i - b_j|^2) / (r_c^2 - (r_c - w)^2), clipped to [0, 1],
    S(t) = t^3 (10 - 15 t + 6 t^2)   (the quintic smoothstep: S(0) = 0, S(1) = 1,
                                       S' = S'' = 0 at both ends)

so S = 1 for |b_i - b_j| <= r_c - w, S = 0 for |b_i - b_j| >= r_c, and L is twice continuously
differentiable. Width 0 is the shifted truncation without a switch (continuous L, a jump in
its gradient at r_c). This module holds the switch; the controller (numpy) and the kernels
(compiled) apply it; the default width is the scenario's (scenario/spec.py, `default_width`).
"""

from __future__ import annotations

import numpy as np


def band_scale(radius: float, width: float) -> float:
    """1 / (r_c^2 - (r_c - w)^2), the scale of t_ij; 0.0 for width 0 (no switch)."""
    return 1.0 / (radius ** 2 - (radius - width) ** 2) if width > 0 else 0.0


def smoothstep(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """S(t) = t^3 (10 - 15 t + 6 t^2) and S'(t) = 30 t^2 (1 - t)^2 for t in [0, 1]; exactly
    1 and 0 at t = 1, so pairs inside r_c - w keep the unswitched term bit for bit."""
    t2 = t * t
    return t2 * t * (10.0 + t * (6.0 * t - 15.0)), 30.0 * t2 * (1.0 - t) * (1.0 - t)
