"""lbcs_mujoco's internal import graph has no cycle (issue 10: the sweep's import circle).

Every `from .x import y`, `from . import x`, `from lbcs_mujoco.x import y` and
`import lbcs_mujoco.x` in every module under lbcs_mujoco/ counts, at module level, inside a
function or under `if TYPE_CHECKING:` alike: a circle that only a lazy import hides is still
a circle. A package's `__init__` is not an implicit dependency of its submodules.
"""

from __future__ import annotations

import ast
import json
import os
import subprocess
import sys
from pathlib import Path

from conftest import REPO

from lbcs_mujoco.threads import THREAD_VARIABLES, limit_threads

PACKAGE = "lbcs_mujoco"
Graph = dict[str, set[str]]


def module_names(root: Path, package: str) -> dict[str, Path]:
    """Every module of the package under `root`: dotted name -> file."""
    names = {}
    for path in sorted((root / package).rglob("*.py")):
        parts = list(path.relative_to(root).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        names[".".join(parts)] = path
    return names


def import_graph(root: Path, package: str) -> Graph:
    """module -> the package's modules it imports (anywhere in the file)."""
    modules = module_names(root, package)
    graph: Graph = {name: set() for name in modules}
    for name, path in modules.items():
        is_package = path.name == "__init__.py"
        here = name.split(".") if is_package else name.split(".")[:-1]
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = here[:len(here) - node.level + 1]
                    stem = ".".join(base + ([node.module] if node.module else []))
                else:
                    stem = node.module or ""
                # `from a import b` imports the module a.b where there is one, else a
                targets = [f"{stem}.{alias.name}" if f"{stem}.{alias.name}" in modules
                           else stem for alias in node.names]
            for target in targets:
                while target and target not in modules:  # `import a.b.c` of a name in a.b
                    target = target.rpartition(".")[0]
                if target and target != name:
                    graph[name].add(target)
    return graph


def find_cycle(graph: Graph) -> list[str] | None:
    """One cycle as [a, b, ..., a], or None: an iterative depth-first search."""
    state: dict[str, int] = {}  # 1 on the current path, 2 finished
    for start in sorted(graph):
        if start in state:
            continue
        path = [start]
        stack = [iter(sorted(graph[start]))]
        state[start] = 1
        while stack:
            nxt = next(stack[-1], None)
            if nxt is None:
                state[path.pop()] = 2
                stack.pop()
            elif state.get(nxt) == 1:
                return [*path[path.index(nxt):], nxt]
            elif nxt not in state:
                state[nxt] = 1
                path.append(nxt)
                stack.append(iter(sorted(graph.get(nxt, ()))))
    return None


def test_lbcs_mujoco_has_no_import_cycle() -> None:
    graph = import_graph(REPO, PACKAGE)
    # the graph is really built: the CLI reaches the sweep study, the study its parts
    assert "lbcs_mujoco.study.sweep" in graph["lbcs_mujoco.cli"]
    assert {"lbcs_mujoco.study.grid", "lbcs_mujoco.study.store"} <= graph[
        "lbcs_mujoco.study.sweep"]
    # a function-level import counts: the run of a study imports the pipeline lazily
    assert "lbcs_mujoco.pipeline" in graph["lbcs_mujoco.study.runs"]
    cycle = find_cycle(graph)
    assert cycle is None, "import cycle: " + " -> ".join(cycle or [])


def test_find_cycle_finds_a_hand_made_cycle() -> None:
    graph = {"a": {"b"}, "b": {"c", "d"}, "c": {"a"}, "d": set(), "e": {"a"}}
    assert find_cycle(graph) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": set(), "d": {"b"}}) is None


def test_import_graph_sees_a_cycle_through_a_lazy_import(tmp_path: Path) -> None:
    """The negative control end to end: files whose circle closes inside a function."""
    pkg = tmp_path / "pkg"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "sub" / "__init__.py").write_text("")
    (pkg / "top.py").write_text("from .sub.low import helper\n")
    (pkg / "sub" / "low.py").write_text("def helper():\n    from .. import top\n")
    (pkg / "sub" / "other.py").write_text("import pkg.sub.low\nfrom . import low\n")
    graph = import_graph(tmp_path, "pkg")
    assert graph["pkg.sub.low"] == {"pkg.top"}
    assert graph["pkg.sub.other"] == {"pkg.sub.low"}
    assert find_cycle(graph) == ["pkg.sub.low", "pkg.top", "pkg.sub.low"]


# Importing the package changes nothing in its host process (issue 19): no variable set, and
# the public names still resolve. Run in a fresh interpreter so nothing was imported before.
_ENVIRON_PROBE = """
import json, os, sys
before = dict(os.environ)
import {statement}
after = dict(os.environ)
print(json.dumps({{k: [before.get(k), after.get(k)] for k in set(before) | set(after)
                  if before.get(k) != after.get(k)}}))
"""


def _environ_changes(statement: str, environ: dict[str, str]) -> dict:
    out = subprocess.run([sys.executable, "-c", _ENVIRON_PROBE.format(statement=statement)],
                         env=environ, capture_output=True, text=True, check=True, cwd=REPO)
    return json.loads(out.stdout.strip().splitlines()[-1])


def _clean_environ() -> dict[str, str]:
    drop = (*THREAD_VARIABLES, "MUJOCO_GL", "PYOPENGL_PLATFORM")
    return {k: v for k, v in os.environ.items() if k not in drop}


def test_import_lbcs_mujoco_leaves_os_environ_unchanged() -> None:
    assert _environ_changes("lbcs_mujoco; lbcs_mujoco.Simulation; lbcs_mujoco.run",
                            _clean_environ()) == {}


def test_environ_probe_sees_a_change() -> None:
    """Negative control: the package's mujoco import does choose MUJOCO_GL (it must, before
    mujoco loads), and the command line's entry limits the threads; the probe sees both."""
    changes = _environ_changes("lbcs_mujoco.physics._mujoco", _clean_environ())
    assert "MUJOCO_GL" in changes  # (mujoco then sets PYOPENGL_PLATFORM itself)
    assert changes["MUJOCO_GL"][0] is None
    environ = _clean_environ()
    limit_threads(environ)
    assert {environ[v] for v in THREAD_VARIABLES} == {"1"}


def test_cli_entry_limits_threads_and_keeps_a_users_value() -> None:
    code = ("import os, sys; sys.argv = ['lbcs-mujoco', '--version']\n"
            "from lbcs_mujoco.__main__ import entry\nentry()\n"
            "print(os.environ['OMP_NUM_THREADS'], os.environ['MKL_NUM_THREADS'])")
    environ = {**_clean_environ(), "MKL_NUM_THREADS": "3"}
    out = subprocess.run([sys.executable, "-c", code], env=environ, capture_output=True,
                         text=True, check=True, cwd=REPO).stdout
    assert out.strip().splitlines()[-1] == "1 3"
