"""`--help`, `list` and `validate` start without what only other commands use (docs/
performance.md, "The command line"): no scipy.stats, scipy.spatial (the run's monitor),
matplotlib (plots), jinja2 (the pages) and no numba at all (so nothing is compiled or loaded
from its cache).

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

HEAVY = ("scipy.stats", "scipy.spatial", "matplotlib", "jinja2", "numba")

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
    """The negative control: scipy.stats, the monitor, the plots, the pages and the compiled
    kernels each bring one of them in, and the probe reports all five."""
    first = ("import scipy.stats\n"
             "import lbcs_mujoco.record.monitor\n"
             "import lbcs_mujoco.report.plots, lbcs_mujoco.report.pages\n"
             "import lbcs_mujoco.kernels.engine")
    assert heavy_modules_after(["list"], first) == sorted(HEAVY)


# argv[1]: Python that sets the process up; an exit handler registered before it runs last
# and prints how many objects the final collection will skip
EXIT_PROBE = r"""
import atexit, gc, sys
atexit.register(lambda: print("frozen", gc.get_freeze_count(), flush=True))
exec(sys.argv[1])
"""


@pytest.mark.parametrize("setup", [
    "from lbcs_mujoco.__main__ import entry\nsys.argv = ['lbcs-mujoco', 'list']\nentry()",
    "import os\nfrom lbcs_mujoco.study.engines import _worker_init\n_worker_init(os.getppid())",
], ids=["command-line", "study-worker"])
def test_the_command_line_and_the_workers_skip_the_final_collection(setup: str) -> None:
    """shutdown.py: at exit every object is frozen, so the interpreter's last collection
    visits none; the negative control, a plain import of the package, freezes nothing."""
    def frozen(code: str) -> int:
        done = subprocess.run([sys.executable, "-c", EXIT_PROBE, code], cwd=REPO,
                              capture_output=True, text=True, check=True)
        return int(done.stdout.split("frozen")[-1])

    assert frozen(setup) > 10_000
    assert frozen("import lbcs_mujoco.cli") == 0
