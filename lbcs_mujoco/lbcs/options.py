"""The LbCS options beyond the paper (`controller.params` of the `lbcs` kind), all off by
default so that the paper's scheme stays the default, bit for bit.

    options = LbcsOptions.of(scenario)          # all zero unless controller.kind is lbcs
    options.avoid_range, options.car_range      # changes of L (docs/math.md)
    options.weight_floor                        # a change of L
    options.circulation                         # a change of the car laws that keeps dL/dt
    options.delay                               # the sampled law: prediction over the delay
    options.speed_guard                         # sigma limited on the side of the motion
    options.delta_auto                          # delta_1 from the start-target distance
    options.cruise                              # a saturated attraction (a change of L)
    options.escape                              # switched sub-goals for held cars
    options.escape_around                       # ... placed beside the blocking cluster

Each option and its proof sketch (dL/dt <= 0, or where it does not hold) is in docs/math.md,
"Options beyond the paper"; the parameters and their docs are declared in scenario/kinds.py.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

CRITICAL_DAMPING = 2.0  # delta_1 / sqrt(k) of the critically damped x'' + delta_1 x' + k x


@dataclass(frozen=True)
class LbcsOptions:
    avoid_range: float = 0.0  # clearance beyond which car-boid S terms vanish (C2)
    car_range: float = 0.0  # clearance beyond which car-car M terms vanish (C2)
    weight_floor: float = 0.0  # r0: boid avoidance weight R_i + r0
    circulation: float = 0.0  # c: sigma += c (-w / g1, v / g2)
    delay: float = 0.0  # known actuation delay, s
    speed_guard: float = 0.0  # g: the predicted end-of-period speed within (1 - g) v_max
    delta_auto: float = 0.0  # f: delta_1 = max(2, |start - target| / (f v_max))
    cruise: float = 0.0  # f: pseudo-Huber V and G of scale c = 2 f v_max, critically damped
    escape: float = 0.0  # dwell T, s: switched sub-goals for held cars
    escape_around: float = 0.0  # a: escape's sub-goals beside the blocking cluster, a clear

    @classmethod
    def of(cls, scenario) -> LbcsOptions:
        """The options of `scenario` (its lbcs `controller.params`), all off for another kind."""
        if scenario.controller.kind != "lbcs":
            return cls()
        params = dict(scenario.controller.params)
        return cls(**{f.name: float(params.get(f.name, 0.0)) for f in fields(cls)})

    @property
    def sampled(self) -> bool:
        """Whether the law needs the commands it issued (the delay prediction): then it is a
        sampled controller whose sigma is held over each control period. Every other option
        is a state feedback (escape's within each mode), integrated continuously on the ideal
        backend (docs/math.md, "Sampled and continuous laws")."""
        return self.delay > 0


def auto_delta(delta: np.ndarray, start: np.ndarray, target: np.ndarray, v_max: np.ndarray,
               fraction: float) -> np.ndarray:
    """(m, 2) delta with delta_1 = max(2, d_0 / (fraction v_max)), d_0 = |start - target| of
    each car's disk centre (docs/math.md, "delta auto"): the cruise speed at which the damping
    delta_1 v balances the attraction (about d_0 early on) stays below fraction * v_max, and
    never below the critical damping 2 of the linearised approach x'' + delta_1 x' + x = 0.
    `fraction` 0 returns `delta` itself."""
    if fraction <= 0:
        return delta
    d0 = np.hypot(*(start[:, :2] - target[:, :2]).T)
    chosen = delta.copy()
    chosen[:, 0] = np.maximum(CRITICAL_DAMPING, d0 / (fraction * v_max))
    chosen.setflags(write=False)
    return chosen


def cruise_damping(delta: np.ndarray, K_target: np.ndarray) -> np.ndarray:
    """(m, 2) delta with delta_1 = 2 sqrt(1 + K_k) under `cruise` (docs/math.md, "Cruise"):
    near the target both V_k and G_k are d^2 / 2, so the approach linearises to
    x'' + delta_1 x' + (1 + K_k) x = 0, critically damped at delta_1 = 2 sqrt(1 + K_k);
    `K_target` (m,) is K_k at the cars' targets, at rest."""
    chosen = delta.copy()
    chosen[:, 0] = CRITICAL_DAMPING * np.sqrt(1.0 + K_target)
    chosen.setflags(write=False)
    return chosen


def speed_guard_caps(guard: float, v_max: np.ndarray, w_max: np.ndarray) -> np.ndarray | None:
    """(m, 2) the caps (1 - g) (v_max, w_max) of `speed_guard` g; None for g = 0 (off)."""
    if guard <= 0:
        return None
    caps = np.stack([(1.0 - guard) * v_max, (1.0 - guard) * w_max], axis=1)
    caps.setflags(write=False)
    return caps


def guard_sigma(sigma: np.ndarray, speeds: np.ndarray, caps: np.ndarray,
                rate: float) -> np.ndarray:
    """(m, 2) sigma limited on the side of the motion (docs/math.md, "Speed guard"): for
    s = v (or w) >= 0, sigma <= (c - s) rate; for s < 0, sigma >= (-c - s) rate (c the cap,
    rate = 1/dt, so s + sigma dt stays within c over a held period). The change adds
    s g (sigma_guarded - sigma) <= 0 to dL/dt, for g = g1 (or g2) >= 1."""
    upper = np.where(speeds >= 0, (caps - speeds) * rate, np.inf)
    lower = np.where(speeds < 0, (-caps - speeds) * rate, -np.inf)
    return np.minimum(np.maximum(sigma, lower), upper)


def ranged_reciprocal(S: np.ndarray, cutoff: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(psi(S), -psi'(S)) of the ranged barrier psi(S) = u^3 / S, u = max(0, 1 - S / S_c)
    (docs/math.md, "Avoidance with a range"): 1/S near contact, exactly 0 from S_c on, C2
    there. S = inf (a switched-off term) gives 0, 0."""
    u = np.maximum(0.0, 1.0 - S / cutoff)
    inside = u > 0
    safe = np.where(inside, S, 1.0)
    psi = np.where(inside, u ** 3 / safe, 0.0)
    slope = np.where(inside, (u * u) / (safe * safe) * (u + 3.0 * safe / cutoff), 0.0)
    return psi, slope


def range_cutoff(radius_sum: np.ndarray, avoid_range: float) -> np.ndarray:
    """S_c = ((rs + a)^2 - rs^2) / 2 = a (2 rs + a) / 2: the S (or M) of two disks whose
    clearance is the range a, rs the sum of their radii."""
    return 0.5 * avoid_range * (2.0 * radius_sum + avoid_range)
