"""`--help`, `list` and `validate` start without what only other commands use (docs/
performance.md, "The command line"): no scipy.stats (a study's intervals), matplotlib (plots),
jinja2 (the pages) and no numba at all (so nothing is compiled or loaded from its cache).

Each command runs in a fresh interpreter that then prints which of those modules it holds;
the negative control runs the same probe after importing what a study, a run's plots, its
page and a compiled run import, and must find every one of them.
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from conftest import REPO

HEAVY = ("scipy.stats", "matplotlib", "jinja2", "numba")

# argv[1]: the CLI's arguments (JSON); argv[2]: Python run first (the negative control)
PROBE = rf"""
import json, sys
exec(sys.argv[2])
from lbcs_mujoco.cli import main
try:
    main(json.loads(sys.argv[1]))
except SystemExit:  # --help exits from argparse
    pass
print(json.dumps(sorted(name for name in sys.modules if name in {HEAVY!r})))
"""


def heavy_modules_after(cli_args: list[str], first: str = "") -> list[str]:
    done = subprocess.run([sys.executable, "-c", PROBE, json.dumps(cli_args), first],
                          cwd=REPO, capture_output=True,
                          text=True, check=True)
    return json.loads(done.stdout.splitlines()[-1])


@pytest.mark.parametrize("cli_args", [["--help"], ["list"],
                                      ["validate", str(REPO / "scenarios" / "paper.yaml")]],
                         ids=["help", "list", "validate"])
def test_the_quick_commands_import_none_of_the_heavy_modules(cli_args: list[str]) -> None:
    assert heavy_modules_after(cli_args) == []


def test_the_probe_sees_the_heavy_modules_a_study_and_a_run_import() -> None:
    """The negative control: the study summary's intervals, the plots, the pages and the
    compiled kernels each bring one of them in, and the probe reports all four."""
    first = ("from lbcs_mujoco.study.stats import wilson_interval; wilson_interval(3, 10)\n"
             "import lbcs_mujoco.report.plots, lbcs_mujoco.report.pages\n"
             "import lbcs_mujoco.kernels.engine")
    assert heavy_modules_after(["list"], first) == sorted(HEAVY)
