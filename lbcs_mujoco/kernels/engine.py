"""The compiled engine behind the numpy reference's interface.

    controller = CompiledController(scenario)              # like controller.Controller
    ev = controller.evaluate(car_state, boid_pos)          # a controller.Evaluation
    stepper = CompiledIdealStepper(controller)             # like rk4.IdealStepper
    boids = CompiledBoidStepper(controller)                # like rk4.BoidStepper

Each call is one compiled call (evaluation.py, stepping.py) plus the wrapping of its result
arrays into the reference's types, whose arrays are views of them. Float64 arrays go to the
kernels as they are (any layout, read-only included); anything else (lists, other dtypes) is
converted first. The rare error path, naming the broken term of the domain, is the numpy
reference's own `domain_violation`, so both engines name the same term.
"""

from __future__ import annotations

import copy
import dataclasses
from collections.abc import Callable

import numpy as np
from numba import types

from ..errors import DivergenceError
from ..integration.rk4 import L_ROUNDOFF, MAX_SPLIT_DEPTH, Halving, lyapunov_checked
from ..integration.stepper import BoidSystemStepper, IdealSystemStepper
from ..lbcs.field import Controller, Evaluation
from ..scenario.spec import Scenario
from . import (
    ackermann,
    adaptive,
    apf,
    cbf,
    chassis,
    decided_periods,
    gate,
    glue,
    orca,
    periods,
    stepping,
    substeps,
)
from . import evaluation as kernels
from .background import CompileHelper
from .evaluation import (
    ALPHA,
    AVOID_RANGE,
    BAD_SHAPE,
    BAND,
    BETA,
    BOID_COLUMNS,
    CAR_COLUMNS,
    CAR_RANGE,
    CIRCULATION,
    CLIP,
    CRUISE,
    DELTA,
    ETA,
    EXACT,
    GAMMA,
    GUARD,
    GUARD_RATE,
    HALF_LENGTH,
    HEIGHT,
    KAPPA,
    RADIUS,
    RB,
    RV,
    SCALARS,
    SIGMA,
    SWARM_WEIGHT,
    TARGET,
    TAU,
    V_MAX_SQ,
    VARPHI,
    W_CP,
    W_MAX_SQ,
    WEIGHT_FLOOR,
    WIDTH,
    XI,
    pack,
    row_offsets,
)
from .jit import ensure_compiled

_F2, _F1, _I1 = types.float64[:, ::1], types.float64[::1], types.int64[::1]
_F8, _I8, _B = types.float64, types.int64, types.boolean
# The caller's arrays (states, sigma, velocities) are taken read-only in any layout, so that
# the Simulation's read-only views, strided and Fortran arrays go in without a copy.
_IN = types.Array(types.float64, 2, "A", readonly=True)
# The entry points by what uses them, each group in dependency order (a later entry's calls
# reuse an earlier one's code): a run compiles only the groups its scenario needs
# (`kernel_groups`), so a dopri5 run never compiles RK4's steppers nor a lbcs run cbf's rows.
KERNEL_GROUPS = {
    "core": (  # the evaluation and the per-step glue: monitor, MuJoCo readout, contact
        # gate, the chassis mappings, the physics steps of a period
        (kernels.evaluate_into, (_F1, _I1, _IN, _IN, _F2, _F2, _F2)),
        (kernels.boid_velocity_into, (_F1, _I1, _IN, _IN, _F2)),
        (kernels.barriers_hold, (_F1, _I1, _IN, _IN)),
        (kernels.chain_rule_dLdt, (_F1, _I1, _IN, _IN, _IN, _IN, _IN, _IN)),
        *glue.ENTRY_POINTS,
        *gate.ENTRY_POINTS,
        *chassis.ENTRY_POINTS,
        *substeps.ENTRY_POINTS,
    ),
    "rk4": (
        (stepping.ideal_step, (_F1, _I1, _IN, _IN, _IN, _IN, _F8, _F8, _B, _I8, _F8, _F1, _F2,
                               _F2, _F2, _F2, _F2)),
        (stepping.boid_step, (_F1, _I1, _IN, _IN, _IN, _B, _F8, _I8, _F1, _F2)),
    ),
    "dopri5": (
        (adaptive.ideal_period, (_F1, _I1, _B, _B, _IN, _IN, _IN, _IN, _F8, _F8, _F1, _F1,
                                 _F2, _F2, _F2, _F2, _F2, _F2)),
        (adaptive.boid_period, (_F1, _I1, _IN, _IN, _IN, _B, _F8, _F1, _F1, _F2)),
    ),
    # the plain LbCS loop's MuJoCo periods in one call (after core and dopri5, whose code
    # it calls)
    "periods": periods.ENTRY_POINTS,
    # ... and a baseline's, its decision inside (after its own group, whose code it calls)
    "cbf_periods": decided_periods.CBF_ENTRY_POINTS,
    "orca_periods": decided_periods.ORCA_ENTRY_POINTS,
    "ackermann": ackermann.ENTRY_POINTS,  # the ackermann mapping's period
    "cbf": cbf.ENTRY_POINTS,  # the cbf baseline's QP (rows, nominal, bounds, its solver)
    "apf": apf.ENTRY_POINTS,  # the apf baseline's sigma
    "orca": orca.ENTRY_POINTS,  # the orca baseline's work around RVO2
}
ENTRY_POINTS = tuple(entry for group in KERNEL_GROUPS.values() for entry in group)
# On a cold cache the ideal stepper of the integration method (its group's first entry,
# ideal_step or ideal_period: after the evaluation it calls, the costliest compile) compiles
# in a helper process (background.py) while this one compiles the rest; the helper compiles
# the evaluation (the core's first entry) before it, as here, so it caches the same code.
HELPER_GROUPS = ("rk4", "dopri5")
# The group each batch of periods calls beside the core and dopri5.
BATCH_CALLS = {"periods": (), "cbf_periods": ("cbf",), "orca_periods": ("orca",)}
_compiled: set[str] = set()

# The Evaluation is built without its frozen dataclass __init__ (1.2 us of a ~4 us call):
# the instance dict gets exactly its fields, as copy.copy would. `wrap` names them all; this
# check fails the import if the dataclass changes.
_EVALUATION_FIELDS = ("L", "dLdt", "sigma", "boid_vel", "f", "g", "boid_grad", "in_domain",
                      "S_raw", "M_raw", "min_Q_raw")
if (tuple(field.name for field in dataclasses.fields(Evaluation)) != _EVALUATION_FIELDS
        or "__slots__" in vars(Evaluation) or hasattr(Evaluation, "__post_init__")):
    raise ImportError("controller.Evaluation changed: update kernels.engine.wrap")
_new = object.__new__


def kernel_groups(scenario: Scenario) -> tuple[str, ...]:
    """The KERNEL_GROUPS a run of `scenario` calls: the core, its integration method's
    steppers, the ackermann mapping's, and a baseline's own kernels (cbf, apf, orca) when it uses
    them."""
    groups = ["core", scenario.integration.method]
    if scenario.mapping == "ackermann":
        groups.append("ackermann")
    if scenario.controller.kind in ("cbf", "apf", "orca"):
        groups.append(scenario.controller.kind)
    return tuple(groups)


def compile_kernels(*groups: str) -> float | None:
    """Compile or load the kernels of `groups` (KERNEL_GROUPS' names; all of them when none
    is named), the core first, each group once per process (jit.ensure_compiled: one line on
    stderr when it compiles; the ideal stepper in a helper process meanwhile, on two cores).
    Returns the compile time, None when cached or already done."""
    wanted = list(dict.fromkeys(name for name in ("core", *(groups or KERNEL_GROUPS))
                                if name not in _compiled))
    if not wanted:
        return None
    entries = [entry for name in wanted for entry in KERNEL_GROUPS[name]]
    aside = [name for name in wanted if name in HELPER_GROUPS]
    helper = CompileHelper(aside, [KERNEL_GROUPS[name][0] for name in aside])
    elapsed = ensure_compiled(entries, helper if aside else None)
    _compiled.update(wanted)
    return elapsed


def helper_entries(groups: list[str]) -> list[tuple]:
    """What a compile helper compiles for `groups`: for a stepper group the evaluation, then
    the group's ideal stepper; for a batch of periods every entry it calls first, in the order
    a run compiles them (the core, dopri5, a baseline's group: BATCH_CALLS), then its own."""
    entries = [KERNEL_GROUPS["core"][0]]
    for name in groups:
        if name in HELPER_GROUPS:
            entries.append(KERNEL_GROUPS[name][0])
        else:
            calls = [entry for group in BATCH_CALLS[name] for entry in KERNEL_GROUPS[group]]
            entries += [*KERNEL_GROUPS["core"][1:], *KERNEL_GROUPS["dopri5"], *calls,
                        *KERNEL_GROUPS[name]]
    return list(dict.fromkeys(entries))


def _as_input(value: object) -> np.ndarray:
    """A float64 array of `value`."""
    return np.asarray(value, dtype=np.float64)


def _call(kernel: Callable, packed: tuple, inputs: tuple, rest: tuple) -> object:
    """kernel(*packed, *inputs, *rest); when numba rejects an input's type (a list, another
    dtype), once more with the inputs converted."""
    try:
        return kernel(*packed, *inputs, *rest)
    except TypeError:
        return kernel(*packed, *(_as_input(a) for a in inputs), *rest)


class CompiledController:
    """`controller.Controller` compiled: same constructor, same evaluations to round-off."""

    def __init__(self, scenario: Scenario, mode: str | None = None) -> None:
        compile_kernels(*kernel_groups(scenario))  # all a run of it calls: one compile notice
        self.reference = Controller(scenario, mode)
        ref = self.reference
        self.mode = ref.mode
        self.interaction_radius = ref.interaction_radius
        self.interaction_width = ref.interaction_width
        self.half_length = ref.half_length
        self.m, self.n = ref.m, ref.n
        self.car_names = ref.car_names
        self.steering_limit, self.max_curvature = ref.steering_limit, ref.max_curvature
        self.options, self.v_max, self.w_max = ref.options, ref.v_max, ref.w_max
        self.rv = ref.rv
        car_p = np.zeros((self.m, CAR_COLUMNS))
        car_p[:, RV], car_p[:, V_MAX_SQ], car_p[:, W_MAX_SQ] = ref.rv, ref.v_max_sq, ref.w_max_sq
        car_p[:, TAU:TAU + 4], car_p[:, VARPHI], car_p[:, XI:XI + 2] = ref.tau, ref.varphi, ref.xi
        car_p[:, DELTA:DELTA + 2], car_p[:, TARGET:TARGET + 3] = ref.delta, ref.target
        car_p[:, HALF_LENGTH] = ref.half_length
        if ref.max_curvature is not None:  # controller.steering_limit: clip
            car_p[:, KAPPA] = ref.max_curvature
        if ref.cruise_scale is not None:
            car_p[:, CRUISE] = ref.cruise_scale
        if ref.guard_caps is not None:
            car_p[:, GUARD:GUARD + 2], car_p[:, GUARD_RATE] = ref.guard_caps, ref.guard_rate
        boid_p = np.zeros((self.n, BOID_COLUMNS))
        boid_p[:, RB], boid_p[:, GAMMA], boid_p[:, ETA:ETA + 4] = ref.rb, ref.gamma, ref.eta
        boid_p[:, BETA], boid_p[:, SIGMA] = ref.beta, ref.sigma_gain
        boid_p[:, ALPHA:ALPHA + 2] = ref.alpha
        boid_p[:, SWARM_WEIGHT] = 1.0 / ref.swarm_count[ref.swarm_index]
        scalars = np.zeros(SCALARS)
        scalars[WIDTH], scalars[HEIGHT] = scenario.width, scenario.height
        scalars[RADIUS] = self.interaction_radius or 0.0
        scalars[EXACT] = 1.0 if self.mode == "exact" else 0.0
        scalars[BAND] = ref.band_scale
        scalars[CLIP] = 1.0 if ref.max_curvature is not None else 0.0
        options = ref.options
        scalars[AVOID_RANGE], scalars[WEIGHT_FLOOR] = options.avoid_range, options.weight_floor
        scalars[CIRCULATION], scalars[CAR_RANGE] = options.circulation, options.car_range
        self.packed = pack(car_p, boid_p, scalars, ref.swarm_index,
                           len(scenario.boids.swarm_names))
        m, n = self.m, self.n
        self._rows = row_offsets(n, m)
        self._shapes = ((self._rows[-1], 2), (m, 3), (n + m, m))

    # -- the reference's interface --------------------------------------------------------------

    def evaluate(self, car_state: np.ndarray, boid_pos: np.ndarray) -> Evaluation:
        """L, gradient, controls and dL/dt at one state (docs/math.md, every section)."""
        rows_shape, f_shape, nm_shape = self._shapes  # the hot path: _call and
        rows, f, nm = np.empty(rows_shape), np.empty(f_shape), np.empty(nm_shape)  # inlined
        floats, ints = self.packed
        try:
            ok = kernels.evaluate_into(floats, ints, car_state, boid_pos, rows, f, nm)
        except TypeError:
            ok = kernels.evaluate_into(floats, ints, _as_input(car_state), _as_input(boid_pos),
                                       rows, f, nm)
        if not ok:
            raise ValueError(self._shape_error(car_state, boid_pos))
        return self.wrap(rows, f, nm)

    @property
    def target(self) -> np.ndarray:
        """(m, 3) the cars' targets (the reference's)."""
        return self.reference.target

    def retargeted(self, target: np.ndarray) -> CompiledController:
        """This controller with the cars' targets (m, 3) replaced (`escape`): its own packed
        parameters and work, the reference retargeted alike."""
        twin = copy.copy(self)
        twin.reference = self.reference.retargeted(target)
        floats, ints = self.packed[0].copy(), self.packed[1].copy()
        car_p = floats[ints[W_CP]:ints[W_CP + 1]].reshape((self.m, CAR_COLUMNS))
        car_p[:, TARGET:TARGET + 3] = twin.reference.target
        twin.packed = (floats, ints)
        return twin

    def lyapunov(self, car_state: np.ndarray, boid_pos: np.ndarray) -> float:
        """L alone (docs/math.md, "The Lyapunov function"); NaN outside the domain."""
        ev = self.evaluate(car_state, boid_pos)
        return ev.L if ev.in_domain else float("nan")

    def boid_velocity(self, car_state: np.ndarray,
                      boid_pos: np.ndarray) -> tuple[np.ndarray, bool]:
        """Boid velocity law vb = -alpha Lx with the cars held at `car_state` (eq. 3), and
        whether the boids' own barriers (WB, Q, S) hold there; the cars' terms are ignored."""
        velocity = np.empty((self.n, 2))
        code = _call(kernels.boid_velocity_into, self.packed, (car_state, boid_pos), (velocity,))
        if code == BAD_SHAPE:
            raise ValueError(self._shape_error(car_state, boid_pos))
        return velocity, code > 0

    def boid_barriers_hold(self, car_state: np.ndarray, boid_pos: np.ndarray) -> bool:
        """Whether WB, Q and S (the boids' own barriers) are all > 0; NaN counts as broken."""
        code = _call(kernels.barriers_hold, self.packed, (car_state, boid_pos), ())
        if code == BAD_SHAPE:
            raise ValueError(self._shape_error(car_state, boid_pos))
        return code > 0

    def domain_violation(self, car_state: np.ndarray, boid_pos: np.ndarray,
                         boids_only: bool = False) -> str | None:
        """The numpy reference's name for the first broken term of the domain of L."""
        return self.reference.domain_violation(car_state, boid_pos, boids_only)

    def car_motion(self, car_state: np.ndarray, sigma: np.ndarray) -> np.ndarray:
        """(m, 5) the cars' state derivative under sigma, the numpy reference's: eq. (1), or
        the steering-limited motion with `steering_limit: clip` (the compiled ideal stepper
        has its own, kernels.steering)."""
        return self.reference.car_motion(car_state, sigma)

    def dLdt_under(self, car_state: np.ndarray, ev: Evaluation, sigma: np.ndarray) -> float:
        """dL/dt at the state of `ev` when the cars follow `sigma` (m, 2), not the law's own
        (the reference's chain rule, compiled; the boids under their law)."""
        dLdt = _call(kernels.chain_rule_dLdt, self.packed, (car_state, ev.f, ev.g,
                                                             ev.boid_grad, sigma, ev.boid_vel),
                     ())
        if dLdt != dLdt and (np.shape(car_state), np.shape(sigma)) != ((self.m, 5), (self.m, 2)):
            raise ValueError(f"expected car_state ({self.m}, 5) and sigma ({self.m}, 2), got "
                             f"{np.shape(car_state)} and {np.shape(sigma)}")
        return float(dLdt)

    def project_steering(self, car_state: np.ndarray) -> np.ndarray:
        """The numpy reference's `project_steering`: w clipped to |w| <= kappa_max |v| with
        `steering_limit: clip`, `car_state` itself without."""
        return self.reference.project_steering(car_state)

    # -- for the steppers -----------------------------------------------------------------------

    def new_evaluation(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Fresh (rows, f, nm) arrays for one evaluation's results."""
        rows_shape, f_shape, nm_shape = self._shapes
        return np.empty(rows_shape), np.empty(f_shape), np.empty(nm_shape)

    def wrap(self, rows: np.ndarray, f: np.ndarray, nm: np.ndarray) -> Evaluation:
        """The Evaluation whose arrays are row slices of a kernel's (rows, f, nm)."""
        sigma, vel, g, grad, end = self._rows
        (L, dLdt), (min_Q_raw, in_domain) = rows[:2].tolist()
        ev = _new(Evaluation)
        ev.__dict__.update(L=L, dLdt=dLdt, sigma=rows[sigma:vel], boid_vel=rows[vel:g], f=f,
                           g=rows[g:grad], boid_grad=rows[grad:end], in_domain=in_domain > 0,
                           S_raw=nm[:self.n], M_raw=nm[self.n:], min_Q_raw=min_Q_raw)
        return ev

    def _shape_error(self, car_state: object, boid_pos: object) -> str:
        return (f"expected car_state ({self.m}, 5) and boid_pos ({self.n}, 2), got "
                f"{np.shape(car_state)} and {np.shape(boid_pos)}")


class CompiledIdealStepper(Halving, IdealSystemStepper):
    """`rk4.IdealStepper` with each control period one compiled call."""

    def __init__(self, controller: CompiledController) -> None:
        compile_kernels("rk4")
        super().__init__(controller)
        self.check_lyapunov = lyapunov_checked(controller)
        self._work = np.zeros(stepping.ideal_work_size(controller.n, controller.m))

    def step(self, t: float, car_state: np.ndarray, boid_pos: np.ndarray, ev: Evaluation,
             h: float) -> tuple[np.ndarray, np.ndarray, Evaluation]:
        """One control period; `ev` is the evaluation at the current state (it is RK4's k1)."""
        ctrl = self.controller
        cars, boids = np.empty((ctrl.m, 5)), np.empty((ctrl.n, 2))
        rows, f, nm = ctrl.new_evaluation()
        status, splits = _call(stepping.ideal_step, ctrl.packed,
                               (car_state, boid_pos, ev.sigma, ev.boid_vel),
                               (float(ev.L), float(h), self.check_lyapunov, MAX_SPLIT_DEPTH,
                                L_ROUNDOFF, self._work, cars, boids, rows, f, nm))
        if status == BAD_SHAPE:
            raise ValueError(ctrl._shape_error(car_state, boid_pos) + " (or a wrong ev)")
        self._splits[0] += splits
        if status == stepping.FAILED:
            term = ctrl.domain_violation(cars, boids)
            raise DivergenceError(t, term or "the state left the domain of L")
        return cars, boids, ctrl.wrap(rows, f, nm)


class CompiledBoidStepper(Halving, BoidSystemStepper):
    """`rk4.BoidStepper` with each control period one compiled call."""

    def __init__(self, controller: CompiledController) -> None:
        compile_kernels("rk4")
        super().__init__(controller)
        self._work = np.zeros(stepping.boid_work_size(controller.n))

    def _step_impl(self, t: float, car_state: np.ndarray, boid_pos: np.ndarray, h: float,
                   velocity: np.ndarray | None) -> np.ndarray:
        """The boids' step as one call of `stepping.boid_step`."""
        ctrl = self.controller
        out = np.empty((ctrl.n, 2))
        known = velocity is not None
        status, splits = _call(stepping.boid_step, ctrl.packed,
                               (car_state, boid_pos, velocity if known else out),
                               (known, float(h), MAX_SPLIT_DEPTH, self._work, out))
        if status == BAD_SHAPE:
            raise ValueError(ctrl._shape_error(car_state, boid_pos) + " (or a wrong velocity)")
        self._splits[0] += splits
        if status == stepping.FAILED:
            term = ctrl.domain_violation(car_state, out, boids_only=True)
            raise DivergenceError(t, term or "boid integration left the domain of L")
        return out
