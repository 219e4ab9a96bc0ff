"""The package's layout as docs/layout.md draws it: every module is named there, every import
between rooms points down a floor, no room imports another's private names, the top level
stays small, and both backends' physics implement the one interface `Simulation` drives."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest
from conftest import REPO

PACKAGE = REPO / "lbcs_mujoco"
LAYOUT = REPO / "docs" / "layout.md"
MAX_TOP_LEVEL = 12  # modules at the top of lbcs_mujoco/ besides __init__ and __main__


def floors() -> dict[str, int]:
    """Room -> floor, read from docs/layout.md's "floor N  room room/ ..." lines."""
    found: dict[str, int] = {}
    for match in re.finditer(r"^\s+floor\s+(\d+)\s+(.+)$", LAYOUT.read_text(), re.M):
        level = int(match.group(1))
        for token in match.group(2).split("  "):
            name = token.strip().split(" ")[0].rstrip("/")
            if re.fullmatch(r"[a-z_]+", name):
                found[name] = level
    return found


def modules() -> list[Path]:
    return sorted(p for p in PACKAGE.rglob("*.py") if "__pycache__" not in p.parts)


def module_name(path: Path) -> tuple[str, bool]:
    parts = list(path.relative_to(PACKAGE).with_suffix("").parts)
    is_package = parts[-1] == "__init__"
    return ".".join(parts[:-1] if is_package else parts), is_package


def room(module: str) -> str:
    return module.split(".")[0]


def imports(path: Path) -> list[tuple[str, tuple[str, ...], int]]:
    """(imported module inside the package, names, line) of every import in `path`."""
    module, is_package = module_name(path)
    found = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if not isinstance(node, ast.ImportFrom):
            continue
        if node.level == 0:
            if not (node.module or "").startswith("lbcs_mujoco."):
                continue
            target = node.module.removeprefix("lbcs_mujoco.")
        else:
            base = module.split(".") if module else []
            if not is_package:
                base = base[:-1]
            base = base[:len(base) - (node.level - 1)]
            target = ".".join(base + ([node.module] if node.module else []))
        names = tuple(alias.name for alias in node.names)
        if not node.module:  # `from . import x`: x is a module
            found.extend((f"{target}.{name}".strip("."), (), node.lineno) for name in names)
        else:
            found.append((target, names, node.lineno))
    return found


def violations(edges: list[tuple[str, str, tuple[str, ...], int]],
               levels: dict[str, int]) -> list[str]:
    """What breaks the layout among (importer, imported, names, line) edges."""
    broken = []
    for importer, imported, names, line in edges:
        a, b = room(importer), room(imported)
        if a == b or not b:
            continue
        if a not in levels or b not in levels:
            broken.append(f"{importer}:{line}: room {a if a not in levels else b} has no floor")
        elif levels[b] >= levels[a]:
            broken.append(f"{importer}:{line} imports {imported}: floor {levels[a]} -> "
                          f"{levels[b]} runs up or sideways")
        broken.extend(f"{importer}:{line} imports {imported}.{name}, a private name"
                      for name in names if name.startswith("_") and name != "__version__")
    return broken


def package_edges() -> list[tuple[str, str, tuple[str, ...], int]]:
    return [(module_name(path)[0], target, names, line)
            for path in modules() for target, names, line in imports(path)]


def test_every_module_is_named_in_the_layout_page() -> None:
    text = LAYOUT.read_text()
    missing = [str(path.relative_to(PACKAGE)) for path in modules()
               if f"`{path.relative_to(PACKAGE).as_posix()}`" not in text]
    assert not missing, f"docs/layout.md does not name: {', '.join(missing)}"


def test_imports_point_down_and_stay_public() -> None:
    assert violations(package_edges(), floors()) == []


def test_the_layout_check_can_fail() -> None:
    """Negative controls: an import up a floor, a private name across rooms, a room with no
    floor, and a module the page does not name."""
    levels = floors()
    assert violations([("scenario.spec", "report.plots", ("x",), 1)], levels)
    assert violations([("report.plots", "physics.scene", ("_PALETTE",), 1)], levels)
    assert violations([("attic.box", "errors", ("ScenarioError",), 1)], levels)
    assert violations([("report.plots", "physics.scene", ("SWARM_PALETTE",), 1)], levels) == []
    assert "`kernels/evaluation.py`" in LAYOUT.read_text()
    assert "`kernels/attic.py`" not in LAYOUT.read_text()


def test_the_top_level_stays_small() -> None:
    top = [p.name for p in PACKAGE.glob("*.py") if p.name not in ("__init__.py", "__main__.py")]
    assert len(top) <= MAX_TOP_LEVEL, sorted(top)
    rooms = {room(module_name(p)[0]) for p in modules()} - {""}
    assert rooms <= set(floors()), rooms - set(floors())


@pytest.mark.parametrize("backend", ["ode", "mujoco"])
def test_both_physics_implement_the_interface(backend: str) -> None:
    from lbcs_mujoco import Simulation, load_scenario
    from lbcs_mujoco.physics.base import Physics

    sim = Simulation(load_scenario(REPO / "scenarios" / "single_car.yaml"), backend)
    assert isinstance(sim._physics, Physics)
    assert sim._physics.backend == backend
    assert (sim.collisions is None) == (backend == "ode")


def test_the_interface_check_can_fail() -> None:
    """Negative control: an object without the interface's methods is not a Physics."""
    from lbcs_mujoco.physics.base import Physics

    class Half:
        backend = "ode"

        def reset(self):
            return None

    assert not isinstance(Half(), Physics)
