"""The Python entry point `lbcs_mujoco.run` (api.py): what it returns and writes, and its
refusal inside a process that is still importing the caller's script."""

from __future__ import annotations

import multiprocessing
from pathlib import Path

import pytest
from conftest import make_scenario

import lbcs_mujoco


def test_run_returns_the_report_and_the_arrays_and_writes_only_into_out(tmp_path: Path) -> None:
    scenario = make_scenario(time={"duration": 2.0, "dt": 0.01})
    report, arrays = lbcs_mujoco.run(scenario, backend="ode")
    assert report["backend"] == "ode" and arrays["cars"].shape[1] == 1
    out = tmp_path / "out"
    written = lbcs_mujoco.run(scenario, backend="ode", out=out, plots=False)
    assert (out / "report.json").is_file() and (out / "trajectory.npz").is_file()
    assert written.report["cars"] == report["cars"]


def test_run_is_refused_while_a_new_process_imports_the_script(tmp_path: Path,
                                                               monkeypatch) -> None:
    """A spawned process (the run's reference, its video's second half, a study's worker)
    imports the caller's script first; a script without the __main__ guard calls run() there
    again, and its `force` would clear the folder the first run is writing. That call is
    refused before it touches anything; the control: the same call outside that import
    runs and rewrites the folder."""
    scenario = make_scenario(time={"duration": 2.0, "dt": 0.01})
    out = tmp_path / "out"
    lbcs_mujoco.run(scenario, backend="ode", out=out, plots=False)
    before = {path.name: path.read_bytes() for path in out.iterdir()}
    monkeypatch.setattr(multiprocessing.current_process(), "_inheriting", True, raising=False)
    with pytest.raises(RuntimeError, match='if __name__ == "__main__"'):
        lbcs_mujoco.run(scenario, backend="ode", out=out, plots=False, force=True)
    assert {path.name: path.read_bytes() for path in out.iterdir()} == before
    monkeypatch.setattr(multiprocessing.current_process(), "_inheriting", False)
    (out / "report.json").write_text("{}", encoding="utf-8")
    lbcs_mujoco.run(scenario, backend="ode", out=out, plots=False, force=True)
    assert (out / "report.json").read_text(encoding="utf-8") != "{}"
