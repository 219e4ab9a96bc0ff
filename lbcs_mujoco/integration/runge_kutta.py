"""Explicit Runge-Kutta methods as their Butcher tableaux (docs/numerics.md, "The methods").

    y_i = RK4.stage(y, h, slopes, i)    # y + h sum_j A[i][j] k_j: where stage i's slope is taken
    y_new = RK4.result(y, h, slopes)    # y + (h / B_DENOMINATOR) sum_i B[i] k_i
    err = Dopri5.error(h, slopes)       # h sum_i E[i] k_i: 5th- minus embedded 4th-order result

The shape of scipy.integrate's `RungeKutta` family: `RungeKutta` applies a tableau, and each
method is a small subclass holding its data as class attributes, `C` (the nodes), `A`
(row i: stage i's weights of the slopes before it), `B` (the result's weights, as numerators
over `B_DENOMINATOR`), `E` (the error weights over the n_stages + 1 slopes, the last one the
slope at the result, FSAL), `order`, `error_estimator_order` and `n_stages`.

Sums run in index order, left to right (the compiled kernels' order too, kernels/adaptive.py).
A zero entry of A is a slope the stage does not use and is skipped; B and E are summed in full.
So RK4's result is y + (h / 6) (k1 + 2 k2 + 2 k3 + k4) and its stages y + (h / 2) k, as the
classic scheme writes them, to the last bit.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import ClassVar

import numpy as np


def weighted_sum(weights: Sequence[float], slopes: Sequence[np.ndarray]) -> np.ndarray:
    """sum_i weights[i] slopes[i] over the first len(weights) slopes, in index order."""
    total = weights[0] * slopes[0]
    for weight, slope in zip(weights[1:], slopes[1:len(weights)], strict=False):
        total = total + weight * slope
    return total


class RungeKutta:
    """An explicit Runge-Kutta method given by its tableau (module docstring)."""

    C: ClassVar[tuple[float, ...]]
    A: ClassVar[tuple[tuple[float, ...], ...]]
    B: ClassVar[tuple[float, ...]]
    B_DENOMINATOR: ClassVar[float] = 1.0
    E: ClassVar[tuple[float, ...] | None] = None
    order: ClassVar[int]
    error_estimator_order: ClassVar[int | None] = None
    n_stages: ClassVar[int]

    @classmethod
    def stage(cls, y: np.ndarray, h: float, slopes: Sequence[np.ndarray], i: int
              ) -> np.ndarray:
        """Where stage i (1 .. n_stages - 1) takes its slope: y + h sum_j A[i][j] k_j over
        the nonzero A[i][j]."""
        used = [j for j, weight in enumerate(cls.A[i]) if weight != 0.0]
        return y + h * weighted_sum([cls.A[i][j] for j in used], [slopes[j] for j in used])

    @classmethod
    def result(cls, y: np.ndarray, h: float, slopes: Sequence[np.ndarray]) -> np.ndarray:
        """The step's result, y + (h / B_DENOMINATOR) sum_i B[i] k_i."""
        return y + (h / cls.B_DENOMINATOR) * weighted_sum(cls.B, slopes)

    @classmethod
    def error(cls, h: float, slopes: Sequence[np.ndarray]) -> np.ndarray:
        """The embedded pair's estimate of the step's local error, h sum_i E[i] k_i."""
        if cls.E is None:
            raise TypeError(f"{cls.__name__} has no embedded error estimate")
        return h * weighted_sum(cls.E, slopes)


class RK4(RungeKutta):
    """The classic fourth-order method (Kutta 1901); its step control is halving (rk4.py)."""

    C = (0.0, 1 / 2, 1 / 2, 1.0)
    A = ((), (1 / 2,), (0.0, 1 / 2), (0.0, 0.0, 1.0))
    B = (1.0, 2.0, 2.0, 1.0)
    B_DENOMINATOR = 6.0
    order = 4
    n_stages = 4


class Dopri5(RungeKutta):
    """The Dormand-Prince 5(4) pair (Dormand and Prince 1980), as scipy.integrate's RK45
    prints it; its step control is the error estimate (dopri5.py)."""

    C = (0.0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1.0)
    A = (
        (),
        (1 / 5,),
        (3 / 40, 9 / 40),
        (44 / 45, -56 / 15, 32 / 9),
        (19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729),
        (9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656),
    )
    B = (35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84)
    E = (-71 / 57600, 0.0, 71 / 16695, -71 / 1920, 17253 / 339200, -22 / 525, 1 / 40)
    order = 5
    error_estimator_order = 4
    n_stages = 6
