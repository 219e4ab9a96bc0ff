"""No file under lbcs_mujoco/ or docs/ (nor the README) names a file that does not exist in the
project (issue 20): a docstring or a page cites what a reader has, not a note they never see.

A name is a token ending in a source or document suffix (.md .py .yaml .xml .toml .json .html
.css .png .txt) in the text of a page, or in the comments and strings of a Python file (its
code's `options.html` is an attribute, not a name). It exists when it is a path of the project
relative to the citing file's folder, the repository root or a folder paths are commonly
given from (lbcs_mujoco/, benchmarks/, scenarios/), or, for a bare file name, when some file
of the project has that name or the tool writes it into an output folder (OUTPUT_NAMES: made
by a run, not shipped). Not names: tokens with placeholders (`<name>.mp4`, `DIR/index.html`,
`scenarios/*.yaml`) and paths into renders/ other than its committed stills (a run's output).
"""

from __future__ import annotations

import io
import re
import tokenize
from pathlib import Path

from conftest import REPO

SUFFIXES = ("md", "py", "yaml", "xml", "toml", "json", "html", "css", "png", "txt")
NAME = re.compile(r"(?<![\w./<>*{}$-])([\w./-]*\w\.(?:" + "|".join(SUFFIXES) + r"))(?![\w*<>{}/-])")
ROOTS = ("", "lbcs_mujoco", "benchmarks", "scenarios")
SKIP_DIRS = {".git", ".venv", "__pycache__", ".numba_cache", ".pytest_cache", ".ruff_cache",
             ".hypothesis", "lbcs_mujoco.egg-info"}
# Files a run or a study writes into its output folder, and the placeholders commands use.
OUTPUT_NAMES = {
    "report.json", "report.html", "index.html", "scenario.yaml", "summary.json", "summary.md",
    "sweep.json", "compare.json", "robustness.json", "topview.png", "lyapunov.png",
    "bounds.png", "clearance.png", "tracking.png", "failure.png", "success.png",
    "min_clearance_hist.png",
    ".lbcs_mujoco_outputs.json", "bench.json", "OUT.json", "scene.xml", "crossing.xml",
    "paper.xml", "f.yaml",
}


def project_files() -> set[str]:
    """Every file of the project, as paths relative to the repository root (renders/ only as
    far as it is committed: its README and stills)."""
    found = set()
    for path in REPO.rglob("*"):
        parts = path.relative_to(REPO).parts
        if any(part in SKIP_DIRS for part in parts) or not path.is_file():
            continue
        if parts[0] == "renders" and len(parts) > 1 and parts[1] not in ("README.md", "stills"):
            continue
        found.add("/".join(parts))
    return found


def missing_names(text: str, folder: str, files: set[str]) -> list[str]:
    """The names in `text` (of a file in `folder`, relative to the root) that exist nowhere."""
    basenames = {name.rsplit("/", 1)[-1] for name in files}
    missing = []
    for name in NAME.findall(text):
        path = name.removeprefix(".../")
        first = path.split("/", 1)[0]
        if "/" in path and (first.isupper() or (first == "renders" and not
                                                 path.startswith("renders/stills/"))):
            continue  # a placeholder folder (DIR/, OUT/) or a run's output
        candidates = {_normal(f"{root}/{path}") for root in (folder, *ROOTS)}
        if candidates & files:
            continue
        if "/" not in path and (path in basenames or path in OUTPUT_NAMES):
            continue
        missing.append(name)
    return missing


def prose(path: Path) -> str:
    """What a reader reads of a file: a Python file's comments and strings, any other whole."""
    text = path.read_text(encoding="utf-8")
    if path.suffix != ".py":
        return text
    tokens = tokenize.generate_tokens(io.StringIO(text).readline)
    return "\n".join(token.string for token in tokens
                     if token.type in (tokenize.COMMENT, tokenize.STRING))


def _normal(path: str) -> str:
    parts: list[str] = []
    for part in path.split("/"):
        if part == "..":
            parts = parts[:-1]
        elif part not in ("", "."):
            parts.append(part)
    return "/".join(parts)


def test_no_file_names_a_file_that_does_not_exist():
    files = project_files()
    cited = sorted(name for name in files if name.startswith(("lbcs_mujoco/", "docs/"))
                   and name.rsplit(".", 1)[-1] in ("py", "md", "html", "css", "yaml"))
    cited.append("README.md")
    assert len(cited) > 50
    problems = []
    for name in cited:
        text = prose(REPO / name)
        folder = name.rsplit("/", 1)[0] if "/" in name else ""
        problems += [f"{name}: {missing}" for missing in missing_names(text, folder, files)]
    assert problems == [], "\n".join(problems)


def test_a_design_note_or_a_missing_page_is_caught():
    """Negative control: names of files the project does not have are reported."""
    files = project_files()
    text = ('Implements `design/lbcs-math.md` term by term (architecture.md, "Run outputs"); '
            "see [the car](model.md) and [gone](images/gone.png); plots.py writes it.")
    assert missing_names(text, "docs", files) == ["design/lbcs-math.md", "architecture.md",
                                                  "images/gone.png"]
    assert missing_names("docs/math.md, scenarios/paper.yaml, ../README.md, DIR/x.md, "
                         "renders/paper/report.html, renders/stills/gone.png", "docs", files) \
        == ["renders/stills/gone.png"]
    code = REPO / "lbcs_mujoco" / "pipeline.py"
    assert "options.html" in code.read_text(encoding="utf-8")
    assert "options.html" not in prose(code)  # code, not prose
