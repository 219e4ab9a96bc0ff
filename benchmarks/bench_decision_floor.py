"""How much of a baseline's whole-run time is its own decision: the run against the same run
with the decision free.

    python benchmarks/bench_decision_floor.py [out.json] [--kind orca] [--repeats 11]
                                                  # default results/decision_floor.json

For each scene of bench_baselines (cut to its first 20 s, on ode) the kind's run is recorded
once, sigma by sigma; then, interleaved, `repeats` times each: the lbcs run, the kind's run,
and the kind's run with its recorded sigma handed back in order (no decision, the same
trajectory bit for bit: checked). A row reports the medians' ratios to lbcs (and the fastest
runs', less moved by the load of a shared machine): `kind` (what bench_baselines measures) and
`replay`, the floor no cheaper decision can go below along that
trajectory (the stepping, the monitor, the recorder; the held-sigma path every baseline
shares). kind - replay is what the decision costs, in lbcs runs.
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

import numpy as np
from bench_baselines import SCENES, scene
from common import machine, write_results

from lbcs_mujoco.policies import make_policy
from lbcs_mujoco.scenario.spec import Scenario
from lbcs_mujoco.simulation import Simulation, prepare_engine

HERE = Path(__file__).resolve().parent
DURATION = 20.0


class Taped:
    """A policy's decisions recorded, or (replaying) handed back in order."""

    def __init__(self, policy, tape: list | None = None) -> None:
        self.policy, self.replaying = policy, tape is not None
        self.tape, self.at = (tape if tape is not None else []), 0

    def act(self, t: float, car_state: np.ndarray, boid_pos: np.ndarray) -> np.ndarray:
        if self.replaying:
            self.at += 1
            return self.tape[self.at - 1]
        sigma = np.array(self.policy.act(t, car_state, boid_pos))
        self.tape.append(sigma)
        return sigma

    def __getattr__(self, name: str):
        return getattr(self.policy, name)


def timed_run(scenario: Scenario, policy=None) -> tuple[float, np.ndarray]:
    sim = Simulation(scenario, "ode", policy=policy)
    started = time.perf_counter()
    while not sim.done:
        sim.step(n=500)
    elapsed = time.perf_counter() - started
    return elapsed, sim.result(compute_reference=False).trajectory.cars


def scene_row(name: str, kind: str, repeats: int) -> dict:
    lbcs, other = scene(name, "lbcs", DURATION), scene(name, kind, DURATION)
    for scenario in (lbcs, other):
        prepare_engine(scenario)
        timed_run(scenario)  # warm
    recording = Taped(make_policy(other, None))
    _, cars = timed_run(other, recording)

    def replay() -> Taped:
        return Taped(make_policy(other, None), recording.tape)

    _, replayed = timed_run(other, replay())
    samples: dict[str, list[float]] = {"lbcs": [], kind: [], "replay": []}
    for _ in range(repeats):
        samples["lbcs"].append(timed_run(lbcs)[0])
        samples[kind].append(timed_run(other)[0])
        samples["replay"].append(timed_run(other, replay())[0])
    median = {key: statistics.median(values) for key, values in samples.items()}
    ratio = {key: median[key] / median["lbcs"] for key in (kind, "replay")}
    least = {key: min(samples[key]) / min(samples["lbcs"]) for key in (kind, "replay")}
    print(f"{name} [ode]: {kind} {ratio[kind]:.2f}x, replayed {ratio['replay']:.2f}x "
          f"(fastest runs: {least[kind]:.2f}x, {least['replay']:.2f}x)", file=sys.stderr)
    return {"scene": name, "backend": "ode", "kind": kind, "duration_s": DURATION,
            "repeats": repeats, "same_trajectory": bool(np.array_equal(cars, replayed)),
            "median_s": median, "samples_s": samples, "ratio_to_lbcs": ratio,
            "fastest_ratio_to_lbcs": least,
            "decision_in_lbcs_runs": ratio[kind] - ratio["replay"]}


def option(args: list[str], name: str, default: str) -> str:
    if name in args:
        at = args.index(name)
        value = args[at + 1]
        del args[at:at + 2]
        return value
    return default


if __name__ == "__main__":
    args = sys.argv[1:]
    kind = option(args, "--kind", "orca")
    repeats = int(option(args, "--repeats", "11"))
    out = Path(args[0] if args else HERE / "results" / "decision_floor.json")
    write_results(out, lambda: {"machine": machine(), "kind": kind,
                                "rows": [scene_row(name, kind, repeats) for name in SCENES]})
