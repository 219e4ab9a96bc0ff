"""Every code block of the README and docs/ that is meant to run runs as printed (issues 10
and 20).

A block fenced as `python` or `bash` is meant to run: each is run here, from a scratch folder
that links the repository's `scenarios/` (the blocks' paths are relative to the repository
root; their outputs land in the scratch folder), with `.venv/bin/python` standing for this
interpreter. A block fenced as `shell` is shown, not run (a study of many minutes, an install,
a cluster, a window); `yaml` and `text` blocks are not code. The one `bash` block not run here
is the README's first, the set-up itself: `.ci/run` does exactly that (a venv, the install,
pytest) on every submission.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import REPO

PAGES = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]
FENCE = re.compile(r"^```(\w*)\n(.*?)^```", flags=re.S | re.M)
RUNNABLE = ("python", "bash")
SETUP = 'python3 -m venv .venv && .venv/bin/pip install -e ".[test]"'


def blocks(path: Path) -> list[tuple[str, str, int]]:
    """(language, code, line) of every fenced block of a Markdown file."""
    text = path.read_text(encoding="utf-8")
    return [(m.group(1), m.group(2), text.count("\n", 0, m.start()) + 1)
            for m in FENCE.finditer(text)]


def runnable() -> list:
    found = []
    for path in PAGES:
        for language, code, line in blocks(path):
            if language in RUNNABLE and SETUP not in code:
                found.append(pytest.param(language, code, id=f"{path.name}:{line}"))
    return found


def run_block(language: str, code: str, folder: Path) -> str:
    """Run one block in `folder` (which links scenarios/); its stdout. Raises on failure."""
    link = folder / "scenarios"
    if not link.exists():
        link.symlink_to(REPO / "scenarios")
    env = {**os.environ, "MPLBACKEND": "Agg"}
    if language == "python":
        command = [sys.executable, "-c", code]
    else:
        script = code.replace(".venv/bin/python", sys.executable)
        command = ["bash", "-euo", "pipefail", "-c", script]
    done = subprocess.run(command, cwd=folder, capture_output=True, text=True, timeout=600,
                          env=env)
    if done.returncode != 0:
        raise AssertionError(f"exit {done.returncode}\n{done.stdout[-2000:]}\n"
                             f"{done.stderr[-2000:]}")
    return done.stdout


def test_every_page_has_its_blocks_classified():
    """Each fence names its language, and the README's set-up block is where it was."""
    for path in PAGES:
        for language, _, line in blocks(path):
            assert language in (*RUNNABLE, "shell", "yaml", "text"), f"{path.name}:{line}"
    first = blocks(REPO / "README.md")[0]
    assert first[0] == "bash" and first[2] == 5 and SETUP in first[1]


@pytest.mark.parametrize(("language", "code"), runnable())
def test_block_runs(language: str, code: str, tmp_path: Path):
    printed = run_block(language, code, tmp_path)
    if "report[\"passed\"]" in code:
        assert printed.splitlines()[-1].startswith("True ")  # single_car passes on ode


def test_a_failing_block_fails(tmp_path: Path):
    """Negative control: a block that exits non-zero, or raises, is reported."""
    with pytest.raises(AssertionError, match="exit 2"):
        run_block("bash", ".venv/bin/python -m lbcs_mujoco run no_such_scenario", tmp_path)
    with pytest.raises(AssertionError, match="ZeroDivisionError"):
        run_block("python", "1 / 0", tmp_path)
