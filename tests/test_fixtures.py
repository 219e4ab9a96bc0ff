"""Behaviour fixtures (issue 10): the first 5 simulated seconds of two bundled scenarios on both
backends, saved from main before the Simulation refactor (tests/fixtures/make_fixtures.py).
Every array must be bit-identical: a refactor that changes one float fails here."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from lbcs_mujoco.pipeline import run_backend

sys.path.insert(0, str(Path(__file__).resolve().parent / "fixtures"))
from make_fixtures import BACKENDS, HERE, SCENARIOS, fixture_scenario


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("name", SCENARIOS)
def test_trajectory_bit_identical_to_fixture(name: str, backend: str) -> None:
    expected = np.load(HERE / f"{name}_{backend}.npz")
    result = run_backend(fixture_scenario(name), backend)
    tr = result.trajectory
    got = {"t": tr.t, "cars": tr.cars, "boids": tr.boids, "L": tr.L, "dLdt": tr.dLdt,
           "sigma": tr.sigma, "steer": tr.steer}
    if backend == "mujoco":
        got["qpos"] = result.extra_arrays["qpos"]
    assert sorted(got) == sorted(expected.files)
    for key, value in got.items():
        np.testing.assert_array_equal(value, expected[key], err_msg=f"{name} {backend} {key}")


def test_fixture_check_can_fail() -> None:
    """Negative control: a one-ulp change to the start of a car is seen."""
    from dataclasses import replace

    scenario = fixture_scenario("crossing")
    start = scenario.cars.start.copy()
    start[0, 0] = np.nextafter(start[0, 0], np.inf)
    start.setflags(write=False)
    moved = replace(scenario, cars=replace(scenario.cars, start=start))
    tr = run_backend(replace(moved, duration=0.5), "ode").trajectory
    expected = np.load(HERE / "crossing_ode.npz")
    assert not np.array_equal(tr.cars, expected["cars"][: len(tr.t)])
