"""The controller kinds a scenario may name (`controller.kind`) and their parameters.

    KINDS["lbcs"].params      # LbCS takes its gains from the cars and swarms; its params are
                              # the options beyond the paper, all off by default (docs/math.md)
    KINDS["lbcs"].presets["robust"]   # a named set of params: `controller.params: {preset: robust}`
    KINDS["lbcs"].preset_steering["robust"]   # its `controller.steering_limit` (clip)
    check_params("cbf", {...}) # validated in scenario/spec.py, so a bad key exits 2 naming its path

Pure data: importing this module imports no solver, so a scenario validates without the
optional extras. Each kind's implementation lives in its own module of this package and is
imported only when a simulation is built (`policies.make_policy`).
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class Param:
    """One numeric parameter: its default and the smallest value allowed."""

    default: float
    minimum: float = 0.0
    strict: bool = False  # True: the value must exceed `minimum`
    doc: str = ""
    below: float = float("inf")  # the value must be below this


@dataclass(frozen=True)
class Kind:
    name: str
    doc: str
    params: dict[str, Param] = field(default_factory=dict)
    extra: str | None = None  # the pip extra it needs, e.g. "baselines"
    modules: tuple[str, ...] = ()  # the importable modules that extra provides
    # Named parameter sets (`controller.params: {preset: NAME}`, other keys override them).
    presets: dict[str, dict[str, float]] = field(default_factory=dict)
    # The `controller.steering_limit` a preset sets where the file names none.
    preset_steering: dict[str, str] = field(default_factory=dict)


# The velocity-level baselines share these (policies/tracking.py): the cars' bounds scaled by
# speed_fraction, the tracking gains and the attraction to the target.
_TRACKING = {
    "speed_fraction": Param(0.95, 0.0, strict=True, doc="run at this fraction of v_max and "
                            "w_max (>= 1 lets a car reach the speed barrier, which ends the run)"),
    "gain_v": Param(5.0, 0.0, strict=True, doc="sigma1 = gain_v (v_d - v), 1/s"),
    "gain_w": Param(5.0, 0.0, strict=True, doc="sigma2 = gain_w (w_d - w), 1/s"),
    "attraction": Param(0.5, 0.0, strict=True, doc="desired centre velocity attraction "
                        "(target - p), 1/s, capped at the speed bound"),
}

# The LbCS options beyond the paper (docs/math.md, "Options beyond the paper"): each 0 is the
# paper's scheme, bit for bit.
_LBCS = {
    "avoid_range": Param(0.0, 0.0, doc="disk clearance beyond which a car-boid term 1/S_ik "
                         "vanishes (a C2 cut-off); 0: no range (the paper)"),
    "car_range": Param(0.0, 0.0, doc="disk clearance beyond which a car-car term 1/M_kl "
                       "vanishes (a C2 cut-off); 0: no range (the paper)"),
    "weight_floor": Param(0.0, 0.0, doc="r0: boid i's avoidance terms weighted by R_i + r0 "
                          "instead of R_i, so a boid at its centroid is avoided; 0: the paper"),
    "circulation": Param(0.0, 0.0, doc="c: sigma += c (-w / g1, v / g2), a turn that leaves "
                         "dL/dt unchanged; 0: off"),
    "delay": Param(0.0, 0.0, doc="known actuation delay, s: the law is evaluated at the car "
                   "state predicted over it under the commands in flight; 0: off"),
    "speed_guard": Param(0.0, 0.0, below=1.0, doc="g < 1: sigma limited on the side of the "
                         "motion so that v + sigma1 dt and w + sigma2 dt stay within (1 - g) "
                         "v_max and w_max (a term <= 0 in dL/dt); 0: off"),
    "cruise": Param(0.0, 0.0, below=1.0, doc="f: the distance d^2 / 2 in V and G becomes "
                    "c^2 (sqrt(1 + d^2 / c^2) - 1), c = 2 f v_max, with delta_1 = "
                    "2 sqrt(1 + K) at the target: far from it the car cruises at about "
                    "(1 + K) f v_max and it ends critically damped; 0: off"),
    "escape": Param(0.0, 0.0, doc="dwell T, s: a car held T seconds short of its target "
                    "switches to a sub-goal beside its path, and back, at most 4 times per car "
                    "(docs/math.md); 0: off"),
    "escape_around": Param(0.0, 0.0, doc="a: escape also leaves when boids block the car's "
                           "path within 8 radii, for a sub-goal beside the blocking cluster, a "
                           "clear of its outermost boid, and returns once the path is clear "
                           "(needs escape); 0: held cars only, 4 radii ahead and 4 aside"),
    "delta_auto": Param(0.0, 0.0, doc="f: delta_1 set to max(2, |start - target| / (f v_max)), "
                        "so the car cruises below f v_max, off its speed barrier; 0: off"),
}
# The combination measured best on the challenge set (docs/variants.md, which says what of
# the paper's claims it keeps), with the steering limit that keeps bound ii.
ROBUST = {"avoid_range": 1.5, "weight_floor": 0.1, "cruise": 0.8, "escape": 3.0,
          "escape_around": 1.5, "speed_guard": 0.05}
ROBUST_STEERING = "clip"

KINDS: dict[str, Kind] = {
    "lbcs": Kind("lbcs", "the Lyapunov-based control scheme of the paper (sigma from L)",
                 _LBCS, presets={"robust": ROBUST}, preset_steering={"robust": ROBUST_STEERING}),
    "cbf": Kind("cbf", "CBF-QP: the tracking law to the target filtered by one joint QP with "
                "exponential CBFs (boids, cars, walls) and hard speed rows", {
                    **_TRACKING,
                    "decay": Param(1.0, 0.0, strict=True, doc="lambda of h'' + 2 lambda h' + "
                                   "lambda^2 h >= 0, 1/s"),
                    "margin": Param(0.05, 0.0, doc="added to the sum of the radii in h"),
                    "sensing_range": Param(5.0, 0.0, strict=True, doc="rows for boids and cars "
                                           "whose disk clearance is below this"),
                    "speed_decay": Param(5.0, 0.0, strict=True, doc="1/s of the speed rows "
                                         "sigma1 <= speed_decay (v_cap - v), ..."),
                }, extra="baselines", modules=("qpsolvers", "daqp")),
    "orca": Kind("orca", "ORCA (RVO2: ported and compiled, pyrvo under the numpy engine) for the "
                 "disk centre, through the tracking law; boids are RVO2 agents driven from "
                 "outside", {
                     **_TRACKING,
                     "time_horizon": Param(2.0, 0.0, strict=True, doc="RVO2 timeHorizon, s"),
                     "neighbor_dist": Param(5.0, 0.0, strict=True, doc="RVO2 neighborDist"),
                     "margin": Param(0.05, 0.0, doc="added to each car's RVO2 radius"),
                 }, extra="baselines", modules=("pyrvo",)),
    "apf": Kind("apf", "artificial potential field: attraction capped at the speed bound plus "
                "repulsion within an influence distance, through the tracking law", {
                    **_TRACKING,
                    "repulsion": Param(1.0, 0.0, doc="k of k (1/d - 1/d0) / d^2, m^3/s"),
                    "influence": Param(2.0, 0.0, strict=True, doc="d0: disk clearance beyond "
                                       "which an obstacle does not repel"),
                }),
}

# Named rows of `compare --controllers`: a kind with one of its presets.
VARIANTS: dict[str, tuple[str, str]] = {"lbcs-robust": ("lbcs", "robust")}

ENGINES = ("numpy", "compiled")  # numpy: the readable reference; compiled: numba kernels
DEFAULT_ENGINE = "compiled"
