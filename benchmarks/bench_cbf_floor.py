"""What a cbf run on ode costs beyond its policy: the run against the same run with its
recorded sigma replayed (the held-sigma physics and the simulation's work, no QP) and against
an lbcs run of the scene.

    python benchmarks/bench_cbf_floor.py [out.json] [--quick]   # default results/cbf_floor.json

Each scene of bench_baselines (cut to `duration` seconds) runs once under cbf with its sigma
recorded; then `Simulation` runs of lbcs, cbf and the replay (a policy that hands back the
recorded sigma, so the trajectory is cbf's bit for bit) alternate, `repeats` of each, timed
around the stepping alone. A row gives the medians per control period, cbf / lbcs and replay /
lbcs (the floor the policy cannot go below), the same ratios of the fastest runs (the least
disturbed on a shared machine), the policy's own `act` per call inside the run,
and the dopri5 steps (accepted, rejected) of lbcs and of cbf.
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

import numpy as np
from bench_baselines import SCENES, scene
from common import machine, write_results

from lbcs_mujoco.policies.base import Policy
from lbcs_mujoco.scenario.spec import Scenario
from lbcs_mujoco.simulation import Simulation, prepare_engine

HERE = Path(__file__).resolve().parent


class Replay(Policy):
    """Hands back recorded sigmas, one per `act`, in order."""

    kind = "cbf"

    def __init__(self, sigmas: list[np.ndarray]) -> None:
        self.sigmas, self.calls = sigmas, 0

    def reset(self) -> None:
        self.calls = 0

    def act(self, t: float, car_state: np.ndarray, boid_pos: np.ndarray) -> np.ndarray:
        sigma = self.sigmas[self.calls]
        self.calls += 1
        return sigma


def recorded_sigmas(scenario: Scenario) -> list[np.ndarray]:
    """Every sigma of the scenario's cbf run on ode, in order."""
    sim = Simulation(scenario, "ode")
    act, sigmas = sim.policy.act, []

    def recording(t: float, car_state: np.ndarray, boid_pos: np.ndarray) -> np.ndarray:
        sigmas.append(act(t, car_state, boid_pos).copy())
        return sigmas[-1]

    sim.policy.act = recording
    sim.reset()
    while not sim.done:
        sim.step(n=500)
    return sigmas


def timed(sim: Simulation) -> float:
    sim.reset()
    started = time.perf_counter()
    while not sim.done:
        sim.step(n=500)
    return time.perf_counter() - started


def scene_row(name: str, duration: float, repeats: int) -> dict:
    lbcs, cbf = scene(name, "lbcs", duration), scene(name, "cbf", duration)
    prepare_engine(lbcs)
    prepare_engine(cbf)
    sims = {"lbcs": Simulation(lbcs, "ode"), "cbf": Simulation(cbf, "ode"),
            "replay": Simulation(cbf, "ode", policy=Replay(recorded_sigmas(cbf)))}
    samples: dict[str, list[float]] = {kind: [] for kind in sims}
    for sim in sims.values():
        timed(sim)  # warm
    for _ in range(repeats):
        for kind, sim in sims.items():
            samples[kind].append(timed(sim))
    assert np.array_equal(sims["replay"].car_state, sims["cbf"].car_state)  # the same run
    per_period = {kind: 1e6 * statistics.median(values) / cbf.steps
                  for kind, values in samples.items()}
    best = {kind: min(values) for kind, values in samples.items()}  # the least disturbed
    clock = sims["cbf"].policy.clock
    steps = {kind: {key: sims[kind].result(compute_reference=False).integration[key]
                    for key in ("accepted_steps", "rejected_steps")} for kind in ("lbcs", "cbf")}
    row = {"scene": name, "duration_s": duration, "repeats": repeats,
           "median_us_per_period": per_period, "samples_s": samples,
           "cbf_over_lbcs": per_period["cbf"] / per_period["lbcs"],
           "replay_over_lbcs": per_period["replay"] / per_period["lbcs"],
           "best_cbf_over_lbcs": best["cbf"] / best["lbcs"],
           "best_replay_over_lbcs": best["replay"] / best["lbcs"],
           "cbf_act_us_per_call": 1e6 * clock.wall_s / clock.calls, "dopri5_steps": steps}
    print(f"{name}: cbf {row['cbf_over_lbcs']:.2f}x, replay {row['replay_over_lbcs']:.2f}x lbcs "
          f"(best runs {row['best_cbf_over_lbcs']:.2f}x, {row['best_replay_over_lbcs']:.2f}x), "
          f"act {row['cbf_act_us_per_call']:.1f} us", file=sys.stderr)
    return row


def run(quick: bool = False) -> dict:
    duration, repeats = (10.0, 3) if quick else (20.0, 7)
    return {"machine": machine(), "quick": quick,
            "rows": [scene_row(name, duration, repeats) for name in SCENES]}


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if a != "--quick"]
    out = Path(args[0] if args else HERE / "results" / "cbf_floor.json")
    write_results(out, lambda: run("--quick" in sys.argv))
