"""The README's Python example runs as printed (issue 10)."""

from __future__ import annotations

import os
import re

from conftest import REPO


def _python_block(heading: str) -> str:
    text = (REPO / "README.md").read_text(encoding="utf-8")
    section = text.split(f"## {heading}\n", 1)[1].split("\n## ", 1)[0]
    blocks = re.findall(r"```python\n(.*?)```", section, flags=re.S)
    assert blocks, f"no python block under '## {heading}'"
    return blocks[0]


def test_readme_python_api_example_runs(capsys):
    code = _python_block("Python API")
    assert len(code.strip().splitlines()) <= 12
    cwd = os.getcwd()
    os.chdir(REPO)  # the example's paths are relative to the repository root
    try:
        exec(compile(code, "README.md", "exec"), {})
    finally:
        os.chdir(cwd)
    printed = capsys.readouterr().out.splitlines()
    assert printed[-1].startswith("True ")  # single_car passes on ode
