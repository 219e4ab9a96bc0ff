"""The Python entry point for a whole run, as `python -m lbcs_mujoco run` does it.

    report, arrays = lbcs_mujoco.run("scenarios/paper.yaml", backend="ode")
    report["passed"], report["cars"][0]["time_to_target"]
    arrays["cars"]            # (T, m, 5) x y theta v w at the record times

Nothing is written unless `out` is given; then the folder gets what `run` writes
(trajectory.npz, report.json, plots, and the MP4 with `video=True`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from .pipeline import RunOptions, simulate, write_outputs
from .record.trajectory import ARRAY_NAMES
from .report.summary import build_report
from .scenario.spec import Scenario, load_scenario


class RunOutput(NamedTuple):
    report: dict[str, Any]  # what report.json holds
    arrays: dict[str, np.ndarray]  # what trajectory.npz holds


def run(scenario: Scenario | str | Path, backend: str = "mujoco", *,
        out: str | Path | None = None, video: bool = False, plots: bool = True,
        force: bool = False) -> RunOutput:
    """Run `scenario` (a Scenario, a YAML path or a bundled scenario's name) to its end on
    `backend`; returns the report and the recorded arrays, and writes files only into `out`.
    Refused in a process that is still importing the caller's script (`_refuse_in_a_new_
    process`)."""
    _refuse_in_a_new_process()
    if not isinstance(scenario, Scenario):
        from .resources import resolve_scenario

        scenario = load_scenario(resolve_scenario(str(scenario)))
    folder = None
    if out is not None:
        from .outputs import OutputDir

        folder = OutputDir.prepare(Path(out), force=force)  # refused before the run, not after
    result = simulate(scenario, backend)
    if folder is None:
        report = build_report(result)
    else:
        options = RunOptions(backend=backend, video=video, plots=plots, progress=False)
        report = write_outputs(result, folder, options)
    tr = result.trajectory
    arrays = {name: getattr(tr, name) for name in ARRAY_NAMES}
    arrays.update(result.extra_arrays)
    return RunOutput(report=report, arrays=arrays)


def _refuse_in_a_new_process() -> None:
    """Raise RuntimeError while this process is a spawned one importing the caller's script
    (docs/python-and-rl.md, "Processes it starts"). The run's ode reference, the second half
    of its video and a study's workers start that way and import the script first; one
    without `if __name__ == "__main__":` would call run() again there, into the same `out`,
    whose `force` would clear the files the first run is writing. Refused at once, the new
    process ends and the run that started it goes on without it."""
    import multiprocessing

    # multiprocessing's own test before it starts a process from one still importing the
    # script (spawn._check_not_importing_main); without the attribute, nothing is refused
    if getattr(multiprocessing.current_process(), "_inheriting", False):
        raise RuntimeError('lbcs_mujoco.run() was called while a new process imported your '
                           'script: put the script\'s work under `if __name__ == "__main__":`')
