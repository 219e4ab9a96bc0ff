"""The MuJoCo run's ode reference in its own process (pipeline.simulate): when that process
dies (a script without a main guard, which the spawned process re-runs and fails in), the run
computes its reference here and still reports how closely it tracked; an interrupt while
waiting for it (the negative control) computes nothing more."""

from __future__ import annotations

from concurrent.futures import Future
from concurrent.futures.process import BrokenProcessPool

import pytest
from conftest import make_scenario

from lbcs_mujoco import pipeline


def failing(error: BaseException):
    """A `_start_reference` whose future ends in `error`, as a dead or interrupted one."""

    def start(scenario) -> Future:
        future: Future = Future()
        future.set_exception(error)
        return future

    return start


@pytest.fixture(scope="module")
def scenario():
    return make_scenario(time={"duration": 2, "dt": 0.01})


def test_a_dead_reference_process_is_run_here_instead(scenario, monkeypatch) -> None:
    monkeypatch.setattr(pipeline, "_start_reference", failing(BrokenProcessPool("died")))
    result = pipeline.simulate(scenario, "mujoco")
    assert "ode_cars" in result.extra_arrays
    assert result.physics["tracking"]["max_position_error"] >= 0


def test_an_interrupt_while_waiting_computes_no_reference(scenario, monkeypatch) -> None:
    monkeypatch.setattr(pipeline, "_start_reference", failing(KeyboardInterrupt()))
    result = pipeline.simulate(scenario, "mujoco")
    assert "ode_cars" not in result.extra_arrays
