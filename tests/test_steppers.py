"""The stepper interface (integration/stepper.py) and the tableaux (integration/runge_kutta.py):
every stepper a run can choose implements the interface of its system; the RK4 and
Dopri5 tableaux satisfy the order conditions to their order, the embedded pair to its own;
applying a tableau gives the classic formulas to the last bit. Each check has a case that
must fail beside it."""

from __future__ import annotations

import inspect
import itertools
from fractions import Fraction

import numpy as np
import pytest
from conftest import make_scenario

from lbcs_mujoco.integration import dopri5_steppers, rk4
from lbcs_mujoco.integration.runge_kutta import RK4, Dopri5, RungeKutta
from lbcs_mujoco.integration.stepper import (
    BoidSystemStepper,
    HeldSigmaSystemStepper,
    IdealSystemStepper,
    Stepper,
)
from lbcs_mujoco.kernels import adaptive_steppers, engine
from lbcs_mujoco.lbcs.field import Controller
from lbcs_mujoco.physics.ode import initial_state
from lbcs_mujoco.physics.steppers import make_steppers

# Every stepper class a run can choose, with the interface of its system.
STEPPER_CLASSES = (
    (rk4.IdealStepper, IdealSystemStepper), (rk4.HeldSigmaStepper, HeldSigmaSystemStepper),
    (rk4.BoidStepper, BoidSystemStepper),
    (engine.CompiledIdealStepper, IdealSystemStepper),
    (engine.CompiledBoidStepper, BoidSystemStepper),
    (dopri5_steppers.AdaptiveIdealStepper, IdealSystemStepper),
    (dopri5_steppers.AdaptiveHeldSigmaStepper, HeldSigmaSystemStepper),
    (dopri5_steppers.AdaptiveBoidStepper, BoidSystemStepper),
    (adaptive_steppers.CompiledAdaptiveIdealStepper, IdealSystemStepper),
    (adaptive_steppers.CompiledAdaptiveHeldSigmaStepper, HeldSigmaSystemStepper),
    (adaptive_steppers.CompiledAdaptiveBoidStepper, BoidSystemStepper),
)


def implements(cls: type, interface: type) -> bool:
    """Whether `cls` is a concrete (instantiable) stepper of `interface`."""
    return issubclass(cls, interface) and issubclass(cls, Stepper) and not inspect.isabstract(cls)


@pytest.mark.parametrize(("cls", "interface"), STEPPER_CLASSES,
                         ids=[f"{c.__module__.rsplit('.', 1)[-1]}.{c.__name__}"
                              for c, _ in STEPPER_CLASSES])
def test_every_stepper_class_implements_its_interface(cls: type, interface: type) -> None:
    assert implements(cls, interface)
    others = {IdealSystemStepper, HeldSigmaSystemStepper, BoidSystemStepper} - {interface}
    assert not any(issubclass(cls, other) for other in others)  # one system each
    assert cls.method in (RK4, Dopri5) and cls.name in ("rk4", "dopri5")


def test_a_stepper_missing_a_method_is_refused() -> None:
    class NoStep(rk4.Halving, IdealSystemStepper):  # the step control, but no step
        pass

    class NoCounts(IdealSystemStepper):  # a step, but nothing of the interface's counts
        def step(self, t, car_state, boid_pos, ev, h):
            return car_state, boid_pos, ev

    for incomplete, args in ((NoStep, (None,)), (NoCounts, ())):
        assert not implements(incomplete, IdealSystemStepper)
        with pytest.raises(TypeError, match="abstract"):
            incomplete(*args)
    assert not implements(rk4.IdealStepper, BoidSystemStepper)  # another system's interface


@pytest.mark.parametrize("method", ["rk4", "dopri5"])
@pytest.mark.parametrize("engine_name", ["numpy", "compiled"])
def test_make_steppers_gives_the_interfaces(method: str, engine_name: str) -> None:
    scenario = make_scenario(integration={"method": method},
                             controller={"engine": engine_name})
    field = engine.CompiledController(scenario) if engine_name == "compiled" \
        else Controller(scenario)
    steppers = make_steppers(field, scenario, engine_name)
    assert isinstance(steppers.ideal, IdealSystemStepper)
    assert isinstance(steppers.held, HeldSigmaSystemStepper)
    assert isinstance(steppers.boids, BoidSystemStepper)
    assert steppers.method == method
    assert {type(s).name for s in (steppers.ideal, steppers.held, steppers.boids)} == {method}
    summary = steppers.summary(("ideal", "held"))
    assert ("splits" in summary) == (method == "rk4")
    assert ("accepted_steps" in summary) == (method == "dopri5")


def test_reset_clears_the_counts_of_both_methods() -> None:
    """A run's counts start at zero after `reset`, rk4's halvings as dopri5's steps."""
    scenario = make_scenario(integration={"method": "rk4"})
    controller = Controller(scenario)
    cars, boids = initial_state(scenario)
    stepper = rk4.IdealStepper(controller)
    stepper._splits[0] = 3  # as after three halvings
    assert stepper.counts()["splits"] == 3  # negative control: counted before the reset
    stepper.reset()
    assert stepper.counts() == {"splits": 0, "max_split_depth": rk4.MAX_SPLIT_DEPTH}
    adaptive = dopri5_steppers.AdaptiveIdealStepper(controller, scenario.integration,
                                                    scenario.dt)
    adaptive.step(0.0, cars, boids, controller.evaluate(cars, boids), scenario.dt)
    assert adaptive.counts()["accepted_steps"] > 0
    adaptive.reset()
    assert adaptive.counts()["accepted_steps"] == 0 and adaptive.counts()["min_step"] is None


def test_combine_adds_the_counts_of_several_steppers() -> None:
    assert rk4.Halving.combine([{"splits": 2}, {"splits": 5}])["splits"] == 7
    first = {"accepted_steps": 4, "rejected_steps": 1,
             "rejected_by": {"domain": 1, "error": 0, "lyapunov": 0}, "accepted_at_floor": 0,
             "min_step": 0.25, "step_floor": 1e-6}
    second = {**first, "accepted_steps": 2, "rejected_by": {"domain": 0, "error": 3,
                                                             "lyapunov": 0},
              "min_step": None}
    both = dopri5_steppers.ErrorControlled.combine([first, second])
    assert both == {"accepted_steps": 6, "rejected_steps": 4,
                    "rejected_by": {"domain": 1, "error": 3, "lyapunov": 0},
                    "accepted_at_floor": 0, "min_step": 0.25, "step_floor": 1e-6}


# -- the order conditions -----------------------------------------------------------------------

def rooted_trees(order: int) -> list[tuple]:
    """Every rooted tree with `order` nodes, as the sorted tuple of its subtrees."""
    if order == 1:
        return [()]
    trees = set()
    for sizes in partitions(order - 1):
        for children in itertools.product(*(rooted_trees(size) for size in sizes)):
            trees.add(tuple(sorted(children)))
    return sorted(trees)


def partitions(n: int, largest: int | None = None) -> list[tuple[int, ...]]:
    """The partitions of n into parts of at most `largest`, largest part first."""
    largest = n if largest is None else largest
    if n == 0:
        return [()]
    return [(part, *rest) for part in range(min(n, largest), 0, -1)
            for rest in partitions(n - part, part)]


def density(tree: tuple) -> int:
    """gamma(t): |t| times the densities of its subtrees (Butcher)."""
    size = tree_size(tree)
    for child in tree:
        size *= density(child)
    return size


def tree_size(tree: tuple) -> int:
    return 1 + sum(tree_size(child) for child in tree)


def elementary_weights(A: list[list[Fraction]], tree: tuple) -> list[Fraction]:
    """Phi_i(t) = prod over the subtrees t_j of (A Phi(t_j))_i; 1 for a single node."""
    n = len(A)
    phi = [Fraction(1)] * n
    for child in tree:
        inner = elementary_weights(A, child)
        phi = [phi[i] * sum(A[i][j] * inner[j] for j in range(n)) for i in range(n)]
    return phi


def exact(value: float) -> Fraction:
    """The fraction a tableau entry's float rounds (every denominator here is below 10^7)."""
    return Fraction(value).limit_denominator(10 ** 7)


def as_fractions(method: type[RungeKutta]) -> tuple[list, list, list]:
    """The tableau (A square, b = B / B_DENOMINATOR, C) as exact fractions."""
    n = method.n_stages
    A = [[Fraction(0)] * n for _ in range(n)]
    for i, row in enumerate(method.A):
        for j, weight in enumerate(row):
            A[i][j] = exact(weight)
    return (A, [exact(w) / exact(method.B_DENOMINATOR) for w in method.B],
            [exact(c) for c in method.C])


def order_satisfied(A: list, b: list, c: list) -> int:
    """The highest p (up to 6) such that every tree of order <= p has b . Phi(t) = 1/gamma(t),
    with the row sums c_i = sum_j a_ij (which the trees assume)."""
    assert all(c[i] == sum(A[i]) for i in range(len(A)))
    for p in range(1, 7):
        for tree in rooted_trees(p):
            phi = elementary_weights(A, tree)
            if sum(bi * fi for bi, fi in zip(b, phi, strict=True)) != Fraction(1, density(tree)):
                return p - 1
    return 6


def test_there_are_as_many_trees_as_butcher_counts() -> None:
    assert [len(rooted_trees(p)) for p in range(1, 6)] == [1, 1, 2, 4, 9]


@pytest.mark.parametrize("method", [RK4, Dopri5])
def test_the_tableau_has_its_order(method: type[RungeKutta]) -> None:
    assert order_satisfied(*as_fractions(method)) == method.order
    assert len(method.A) == len(method.C) == len(method.B) == method.n_stages
    assert all(len(row) == i for i, row in enumerate(method.A))  # explicit


def test_a_perturbed_weight_breaks_the_order() -> None:
    for method in (RK4, Dopri5):
        A, b, c = as_fractions(method)
        b[0] += Fraction(1, 1000)
        b[-1] -= Fraction(1, 1000)  # still sum b = 1: order 1 holds, sum b c = 1/2 fails
        assert order_satisfied(A, b, c) == 1
    A, b, c = as_fractions(RK4)
    c[1] += Fraction(1, 10)  # nodes that are not the row sums are refused
    with pytest.raises(AssertionError):
        order_satisfied(A, b, c)


def test_the_embedded_pair_has_its_order() -> None:
    """Dopri5's E is the 5th-order result minus the embedded 4th-order one, over the six
    stages and the slope at the result (FSAL: A's seventh row is B)."""
    n = Dopri5.n_stages
    A, b, c = as_fractions(Dopri5)
    A7 = [[*row, Fraction(0)] for row in A] + [[*b, Fraction(0)]]
    c7 = [*c, Fraction(1)]
    e = [exact(w) for w in Dopri5.E]
    embedded = [bi - ei for bi, ei in zip([*b, Fraction(0)], e, strict=True)]
    assert order_satisfied(A7, embedded, c7) == Dopri5.error_estimator_order
    assert order_satisfied(A7, [*b, Fraction(0)], c7) == Dopri5.order
    assert len(Dopri5.E) == n + 1
    with pytest.raises(TypeError, match="no embedded error"):
        RK4.error(0.1, [np.zeros(1)] * 4)


# -- applying a tableau, to the bit ------------------------------------------------------------

def test_rk4_applies_the_classic_formula_to_the_last_bit() -> None:
    rng = np.random.default_rng(7)
    y, h = rng.normal(size=(40, 5)), 0.0137
    k = [rng.normal(size=(40, 5)) for _ in range(4)]
    np.testing.assert_array_equal(RK4.result(y, h, k),
                                  y + (h / 6.0) * (k[0] + 2 * k[1] + 2 * k[2] + k[3]))
    for stage, weight in ((1, 0.5), (2, 0.5), (3, 1.0)):
        np.testing.assert_array_equal(RK4.stage(y, h, k, stage), y + weight * h * k[stage - 1])
    # negative control: the same sum in another order is not the same to the bit
    reordered = y + (h / 6.0) * (k[3] + 2 * k[2] + 2 * k[1] + k[0])
    assert not np.array_equal(RK4.result(y, h, k), reordered)
