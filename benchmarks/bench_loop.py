"""The whole control loop against the physics floor (issue 11), numpy and compiled engines side
by side in one process.

    python benchmarks/bench_loop.py [out.json] [--quick] [--compiled]   # --compiled: no numpy rows

Per scenario (paper, crossing, large_swarm), engine and integration method (numpy dopri5,
compiled rk4, compiled dopri5: `ROWS`), medians over repeats, each repeat measuring in turn
along the same two runs (after a warm-up):
- `floor_s`: one control period of bare physics, `mj_step` x substeps from a copy of the
  simulation's MjData, at each state along the run (the physics floor);
- `mujoco_step_s`: one control step of `Simulation(.., "mujoco")` as `run` steps it (several
  periods per compiled call where the run allows it: `batched`), and `ratio_to_floor`;
- `per_period_step_s`: the same with every period its own calls (a second Simulation, the
  batch off, in the same alternation), and `per_period_ratio_to_floor`;
- `in_loop_mj_step_s`: the `mj_step` calls' own time inside the per-period control steps
  (timed by a wrapper: the cache misses the rest of the step causes are in it),
  `in_loop_step_s` those steps' time, and their ratio `ratio_to_own_mj_step`;
- `ode_step_s`: one control step of `Simulation(.., "ode")`;
- the real-time factors dt / step on both backends.
For the compiled engine, `breakdown_s` splits a per-period MuJoCo control step by part
(wrapped calls, their overhead included; `rest` is the Simulation's own Python; medians per
part). `targets` states the loop targets (issue 11's, kept by issue 18 under dopri5, the
default, and issue 28's) and
whether this run's compiled dopri5 rows met them. Ratios measured in
one run are what count on a shared machine; absolute figures are not.
"""

from __future__ import annotations

import copy
import json
import statistics
import sys
import time
from dataclasses import replace
from pathlib import Path

HERE = Path(__file__).resolve().parent
if str(HERE) not in sys.path:
    sys.path.insert(0, str(HERE))

from lbcs_mujoco.threads import limit_threads  # noqa: E402 - first: before numpy loads

limit_threads()
from common import machine  # noqa: E402

from lbcs_mujoco.physics._mujoco import mujoco  # noqa: E402
from lbcs_mujoco.scenario.spec import load_scenario  # noqa: E402
from lbcs_mujoco.simulation import Simulation  # noqa: E402

SCENARIOS = ("paper", "crossing", "large_swarm")
ROWS = (("numpy", "dopri5"), ("compiled", "rk4"), ("compiled", "dopri5"))  # engine, method
# Control steps per timed block and warm-up steps, per (engine, small or large swarm).
BLOCK = {("compiled", False): 300, ("compiled", True): 30, ("numpy", False): 60,
         ("numpy", True): 6}
WARMUP = {False: 100, True: 20}
REPEATS = 7
# Issue 11's loop targets: (scenario, field of its compiled row, "<=" or ">=", bound). The
# control step over "its own 5 mj_step calls" is read both ways: the calls' own time in the
# loop, and the bare-physics floor (stricter: the floor misses the loop's cache misses).
TARGETS = (("paper", "ratio_to_own_mj_step", "<=", 2.5), ("paper", "ratio_to_floor", "<=", 2.5),
           ("paper", "mujoco_realtime_factor", ">=", 60.0),
           ("paper", "ode_realtime_factor", ">=", 200.0),
           ("large_swarm", "mujoco_realtime_factor", ">=", 10.0),
           # issue 28's: the control step over its physics floor
           ("paper", "ratio_to_floor", "<=", 1.5), ("crossing", "ratio_to_floor", "<=", 1.5),
           ("large_swarm", "ratio_to_floor", "<=", 2.0))


def scenario_for(name: str, engine: str, method: str = "dopri5"):
    scenario = load_scenario(HERE.parent / "scenarios" / f"{name}.yaml")
    scenario = scenario.with_integration(method=method)
    return replace(scenario, controller=replace(scenario.controller, engine=engine))


def timed_steps(sim: Simulation, steps: int) -> float:
    """Seconds per control step over `steps` steps."""
    started = time.perf_counter()
    sim.step(n=steps)
    return (time.perf_counter() - started) / steps


def floor_time(sim: Simulation, periods: int) -> float:
    """Seconds per control period of mj_step x substeps alone: along `periods` steps of the
    simulation (untimed), each state copied and stepped again bare (timed)."""
    physics = sim._physics
    scratch, total = copy.copy(physics.data), 0.0
    for _ in range(periods):
        sim.step()
        mujoco.mj_copyData(scratch, physics.model, physics.data)
        started = time.perf_counter()
        for _ in range(physics.substeps):
            mujoco.mj_step(physics.model, scratch)
        total += time.perf_counter() - started
    return total / periods


class _Timers:
    """Wraps callables so that each accumulates its wall time (`seconds[label]`)."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}
        self._undo: list = []

    def wrap(self, owner: object, attribute: str, label: str) -> None:
        inner = getattr(owner, attribute)
        clock, seconds = time.perf_counter, self.seconds
        seconds.setdefault(label, 0.0)

        def timed(*args, **kwargs):
            started = clock()
            try:
                return inner(*args, **kwargs)
            finally:
                seconds[label] += clock() - started

        setattr(owner, attribute, timed)
        self._undo.append((owner, attribute, inner))

    def restore(self) -> None:
        for owner, attribute, inner in reversed(self._undo):
            setattr(owner, attribute, inner)
        self._undo.clear()


def wrap_physics_steps(timers: _Timers, physics: object) -> None:
    """Time the physics steps as "mj_step": the calls from Python, and the compiled call that
    makes a period's steps (with its contact scan and the readout after them: a few us) where
    the run takes it."""
    timers.wrap(mujoco, "mj_step", "mj_step")
    if getattr(physics, "_period", None) is not None:
        timers.wrap(physics._period, "run", "mj_step")


def in_loop_mj_step(sim: Simulation, steps: int) -> tuple[float, float]:
    """(seconds per control step, of which mj_step's own) with mj_step wrapped."""
    timers = _Timers()
    wrap_physics_steps(timers, sim._physics)
    try:
        step = timed_steps(sim, steps)
    finally:
        timers.restore()
    return step, timers.seconds["mj_step"] / steps


def breakdown(sim: Simulation, steps: int) -> dict[str, float]:
    """Seconds per control step of each part of a compiled MuJoCo step over `steps` steps
    (wrapped calls)."""
    physics, timers = sim._physics, _Timers()
    wrap_physics_steps(timers, physics)
    timers.wrap(physics.boid_stepper, "step", "boid_rk4")
    timers.wrap(sim.policy, "act", "evaluation")
    timers.wrap(physics.actuation, "apply", "actuation")
    timers.wrap(physics.contacts, "update", "contacts")
    if physics._compiled_readout is not None:
        timers.wrap(physics._compiled_readout, "read", "readout")
    timers.wrap(physics, "_write_boids", "mocap_write")
    timers.wrap(sim.monitor, "observe" if sim._monitor_observes else "update", "monitor")
    timers.wrap(sim, "_record", "recording")
    try:
        total = timed_steps(sim, steps)
    finally:
        timers.restore()
    parts = {label: seconds / steps for label, seconds in timers.seconds.items()}
    parts["rest"] = total - sum(parts.values())
    parts["total"] = total
    return parts


def measure(name: str, engine: str, quick: bool, method: str = "dopri5") -> dict:
    scenario = scenario_for(name, engine, method)
    large = scenario.boids.count > 100
    block, warmup = BLOCK[(engine, large)], WARMUP[large]
    repeats = 2 if quick else REPEATS
    if quick:
        block, warmup = max(2, block // 4), max(2, warmup // 4)
    mujoco_sim, ode_sim = Simulation(scenario, "mujoco"), Simulation(scenario, "ode")
    # The per-period path (no batch of periods in one call) beside the default, in the same
    # alternation: the parts of a step can only be timed there.
    per_period_sim = Simulation(scenario, "mujoco")
    batched = getattr(mujoco_sim, "_batch", None) is not None
    per_period_sim._batch, per_period_sim._batch_possible = None, False
    for sim in (mujoco_sim, per_period_sim, ode_sim):
        sim.step(n=warmup)
    samples: dict[str, list[float]] = {"floor_s": [], "mujoco_step_s": [],
                                       "per_period_step_s": [], "in_loop_step_s": [],
                                       "in_loop_mj_step_s": [], "ode_step_s": []}
    for _ in range(repeats):
        samples["floor_s"].append(floor_time(mujoco_sim, block))
        samples["mujoco_step_s"].append(timed_steps(mujoco_sim, block))
        samples["per_period_step_s"].append(timed_steps(per_period_sim, block))
        step, own = in_loop_mj_step(per_period_sim, block)
        samples["in_loop_step_s"].append(step)
        samples["in_loop_mj_step_s"].append(own)
        samples["ode_step_s"].append(timed_steps(ode_sim, block))
    row = {"scenario": name, "engine": mujoco_sim.engine, "method": method,
           "boids": scenario.boids.count,
           "cars": scenario.cars.count, "dt": scenario.dt,
           "substeps": mujoco_sim._physics.substeps, "steps_per_block": block,
           "repeats": repeats, "batched": batched}
    row.update({key: statistics.median(values) for key, values in samples.items()})
    row["ratio_to_floor"] = row["mujoco_step_s"] / row["floor_s"]
    row["per_period_ratio_to_floor"] = row["per_period_step_s"] / row["floor_s"]
    row["ratio_to_own_mj_step"] = row["in_loop_step_s"] / row["in_loop_mj_step_s"]
    row["mujoco_realtime_factor"] = scenario.dt / row["mujoco_step_s"]
    row["floor_realtime_factor"] = scenario.dt / row["floor_s"]
    row["ode_realtime_factor"] = scenario.dt / row["ode_step_s"]
    if engine == "compiled":
        parts = [breakdown(per_period_sim, block) for _ in range(repeats)]
        row["breakdown_s"] = {key: statistics.median(p[key] for p in parts) for key in parts[0]}
    print(f"{name:12s} {engine:8s} {method:6s} floor {row['floor_s'] * 1e6:8.1f} us  mujoco "
          f"{row['mujoco_step_s'] * 1e6:9.1f} us (x{row['ratio_to_floor']:.2f} floor, "
          f"x{row['per_period_ratio_to_floor']:.2f} per period, "
          f"x{row['ratio_to_own_mj_step']:.2f} own mj_step, RTF "
          f"{row['mujoco_realtime_factor']:.1f})  ode {row['ode_step_s'] * 1e6:9.1f} us "
          f"(RTF {row['ode_realtime_factor']:.0f})", file=sys.stderr)
    return row


def targets(rows: list[dict]) -> list[dict]:
    """The loop targets against this run's compiled dopri5 rows."""
    compiled = {row["scenario"]: row for row in rows
                if row["engine"] == "compiled" and row["method"] == "dopri5"}
    checks = []
    for name, field, sense, bound in TARGETS:
        value = compiled[name][field] if name in compiled else None
        met = None if value is None else (value <= bound if sense == "<=" else value >= bound)
        checks.append({"scenario": name, "field": field, "target": f"{sense} {bound:g}",
                       "value": value, "met": met})
    return checks


def run(quick: bool = False, compiled_only: bool = False) -> dict:
    rows = [measure(name, engine, quick, method) for name in SCENARIOS
            for engine, method in ROWS if engine == "compiled" or not compiled_only]
    return {"rows": rows, "targets": targets(rows), "quick": quick}


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if a not in ("--quick", "--compiled")]
    out = Path(args[0] if args else HERE / "results" / "loop.json")
    out.parent.mkdir(parents=True, exist_ok=True)
    loop = run("--quick" in sys.argv, "--compiled" in sys.argv)
    out.write_text(json.dumps({"machine": machine(), "loop": loop}, indent=2) + "\n")
