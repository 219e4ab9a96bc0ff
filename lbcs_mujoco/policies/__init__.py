"""Controllers of the cars behind one interface (`base.Policy`); `controller.kind` picks one.

    policy = make_policy(scenario, field)   # field: the LbCS Controller of the scenario

`kinds.py` lists the kinds and their parameters (pure data, used by validation); each kind's
module is imported only here, when a simulation is built.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from .base import Policy

if TYPE_CHECKING:
    from ..controller import Controller
    from ..scenario import Scenario

__all__ = ["Policy", "make_policy"]


def make_policy(scenario: Scenario, field: Controller) -> Policy:
    """The scenario's `controller.kind` as a Policy. `field` is the LbCS controller that the
    simulation evaluates for the boid law; the lbcs policy shares it."""
    kind = scenario.controller.kind
    if kind == "lbcs":
        from .lbcs import LbcsPolicy

        return LbcsPolicy(field)
    raise ValueError(f"unknown controller kind {kind!r}")
