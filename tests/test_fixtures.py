"""Behaviour fixtures: the first 5 simulated seconds of two bundled scenarios on both backends
(tests/fixtures/make_fixtures.py). On the machine a fixture was made on (its stored fingerprint,
tests/fixtures/machine.py) every array must be bit-identical: a change that moves one float
fails. Elsewhere every array must lie within the backend's stated tolerance (docs/numerics.md,
"Across machines"). `test_on_another_machine` runs these checks again, with the compiled kernels'
whole-run check against the numpy reference (tests/test_engine.py), in a process that compiles
for a generic CPU with numpy's SIMD dispatch switched off, as another computer would."""

from __future__ import annotations

import os
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent / "fixtures"))
from machine import TOLERANCE, compare_arrays, decode, fingerprint
from make_fixtures import (
    BACKENDS,
    FINGERPRINT_KEY,
    HERE,
    SCENARIOS,
    fixture_arrays,
    fixture_scenario,
)
from perturb import frozen, law_changed

# Set in the emulated machine's process: its fingerprint differs, so the tolerance must be used.
EXPECT_TOLERANCE = "LBCS_FIXTURES_EXPECT_TOLERANCE"


def _stored(name: str, backend: str) -> tuple[dict[str, np.ndarray], dict]:
    with np.load(HERE / f"{name}_{backend}.npz") as data:
        arrays = {key: data[key] for key in data.files if key != FINGERPRINT_KEY}
        return arrays, decode(data[FINGERPRINT_KEY])


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("name", SCENARIOS)
def test_trajectory_matches_fixture(name: str, backend: str) -> None:
    stored, made_on = _stored(name, backend)
    got = fixture_arrays(fixture_scenario(name), backend)
    assert sorted(got) == sorted(stored)
    how = compare_arrays(got, stored, made_on, backend, label=f"{name} {backend}")
    if os.environ.get(EXPECT_TOLERANCE):
        assert how == "tolerance"


def test_fixtures_know_where_they_were_made() -> None:
    for name in SCENARIOS:
        for backend in BACKENDS:
            made_on = _stored(name, backend)[1]
            assert set(made_on) == set(fingerprint())
            assert made_on["numba_cpu"] and made_on["numpy_simd"]


def test_exact_check_can_fail() -> None:
    """Negative control of the exact comparison: a one-ulp change to the start of a car."""
    scenario = fixture_scenario("crossing")
    start = scenario.cars.start.copy()
    start[0, 0] = np.nextafter(start[0, 0], np.inf)
    moved = replace(scenario, cars=replace(scenario.cars, start=frozen(start)))
    got = fixture_arrays(moved, "ode")
    stored = _stored("crossing", "ode")[0]
    compare_arrays(stored, stored, fingerprint(), "ode")  # the same arrays pass exactly
    with pytest.raises(AssertionError):
        compare_arrays(got, stored, fingerprint(), "ode")
    assert compare_arrays(got, stored, None, "ode") == "tolerance"  # round-off is tolerated


@pytest.mark.parametrize(("backend", "relative"), [("ode", 1e-9), ("mujoco", 1e-2)])
def test_toleranced_check_can_fail(backend: str, relative: float) -> None:
    """Negative control of the toleranced comparison: one constant of the law changed by the
    smallest relative amount docs/numerics.md says the backend's tolerance still detects."""
    stored = _stored("crossing", backend)[0]
    got = fixture_arrays(law_changed(fixture_scenario("crossing"), relative), backend)
    with pytest.raises(AssertionError, match="tolerance"):
        compare_arrays(got, stored, None, backend)
    assert TOLERANCE[backend] > 0


def _emulated_environment(cache: Path) -> dict[str, str]:
    """This machine as another computer: numba compiles for a generic x86-64 CPU into its own
    cache, and numpy's dispatched SIMD levels (everything above its baseline) are switched off."""
    from numpy._core._multiarray_umath import __cpu_dispatch__

    return {**os.environ, "NUMBA_CPU_NAME": "generic", "NUMBA_CACHE_DIR": str(cache),
            "NPY_DISABLE_CPU_FEATURES": " ".join(__cpu_dispatch__), EXPECT_TOLERANCE: "1"}


@pytest.mark.slow  # a cold compile of every kernel for another CPU: minutes on 2 cores
@pytest.mark.skipif(bool(os.environ.get(EXPECT_TOLERANCE)), reason="already the other machine")
def test_on_another_machine(tmp_path: Path) -> None:
    env = _emulated_environment(tmp_path / "numba")
    probe = subprocess.run(
        [sys.executable, "-c", f"import sys; sys.path.insert(0, {str(HERE)!r}); "
         "import json, machine; print(json.dumps(machine.fingerprint()))"],
        env=env, capture_output=True, text=True, check=True)
    assert probe.stdout.strip() != "" and '"numba_cpu": "generic"' in probe.stdout
    here = Path(__file__).resolve()
    done = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-n", "0", "-p", "no:cacheprovider", str(here),
         str(here.parent / "test_engine.py"),
         "-k", "matches_fixture or (compiled_whole_runs and crossing)"],
        env=env, capture_output=True, text=True, cwd=here.parents[1])
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-2000:]
    assert "6 passed" in done.stdout
    assert any(tmp_path.joinpath("numba").rglob("*.nbi"))  # kernels compiled for "generic"
