"""The controller kinds a scenario may name (`controller.kind`) and their parameters.

    KINDS["lbcs"].params      # {} : LbCS takes its gains from the cars and swarms
    check_params("cbf", {...}) # validated in scenario.py, so a bad key exits 2 naming its path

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


@dataclass(frozen=True)
class Kind:
    name: str
    doc: str
    params: dict[str, Param] = field(default_factory=dict)
    extra: str | None = None  # the pip extra it needs, e.g. "baselines"
    modules: tuple[str, ...] = ()  # the importable modules that extra provides


KINDS: dict[str, Kind] = {
    "lbcs": Kind("lbcs", "the Lyapunov-based control scheme of the paper (sigma from L)"),
}

ENGINES = ("numpy",)  # issue 11 adds "compiled"
