"""Controllers of the cars behind one interface (`base.Policy`); `controller.kind` picks one.

    policy = make_policy(scenario, field)   # field: the LbCS Controller of the scenario
    check_available("cbf", "f.yaml")         # ScenarioError with the pip command if not

Kinds: `lbcs` (the paper's law), `cbf` (CBF-QP safety filter), `orca` (RVO2), `apf`
(potential field); the baselines share `tracking.TrackingLaw`. `kinds.py` lists the kinds and
their parameters (pure data, used by validation); each kind's module is imported only here,
when a simulation is built, so a kind whose optional extra is missing fails only when chosen.
"""

from __future__ import annotations

import importlib
import importlib.util
from typing import TYPE_CHECKING

from ..errors import ScenarioError
from ..scenario.kinds import KINDS
from .base import Policy

if TYPE_CHECKING:
    from ..lbcs.field import Controller
    from ..scenario.spec import Scenario

__all__ = ["Policy", "check_available", "make_policy"]


def check_available(kind: str, source: str, load: bool = False) -> None:
    """Raise ScenarioError naming `controller.kind` (exit 2, one line with the pip command)
    when `kind` needs an optional extra that is not installed. Each module is looked up, not
    imported (qpsolvers takes 0.4 s to import), so a study checks its controllers before its
    workers start; with `load` (the policy about to be built) each is imported, so an
    installed module that cannot load says so in the same line."""
    spec = KINDS[kind]
    for module in spec.modules:
        try:
            if load:
                importlib.import_module(module)
            elif importlib.util.find_spec(module) is None:
                raise ImportError(module)
        except (ImportError, ValueError):  # missing, a parent package missing, or no spec
            raise ScenarioError(source, "controller.kind",
                                f"{kind} needs the optional extra [{spec.extra}] ({module} is "
                                f"not installed): pip install 'lbcs_mujoco[{spec.extra}]'"
                                ) from None


def make_policy(scenario: Scenario, field: Controller,
                rise_tolerance: float | None = None) -> Policy:
    """The scenario's `controller.kind` as a Policy, with its `controller.params`. `field` is
    the LbCS controller that the simulation evaluates for the boid law; the lbcs policy
    shares it, and judges its modes' L at `rise_tolerance` (monitor.rise_tolerance; None: the
    ideal run's)."""
    kind = scenario.controller.kind
    if kind in KINDS:
        check_available(kind, scenario.source, load=True)
    params = dict(scenario.controller.params)
    if kind == "lbcs":
        from .lbcs import LbcsPolicy

        return LbcsPolicy(field, scenario, rise_tolerance)
    if kind == "cbf":
        from .cbf import CbfPolicy

        return CbfPolicy(scenario, params)
    if kind == "orca":
        from .orca import OrcaPolicy

        return OrcaPolicy(scenario, params)
    if kind == "apf":
        from .apf import ApfPolicy

        return ApfPolicy(scenario, params)
    raise ValueError(f"unknown controller kind {kind!r}")
