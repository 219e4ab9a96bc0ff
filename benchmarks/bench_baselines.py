"""Whole-run wall time of the cbf and orca baselines against an lbcs run of the same scene, on
both backends.

    python benchmarks/bench_baselines.py [out.json] [--quick] [--kinds lbcs,cbf]
                                        # default results/baselines.json, every kind

Each scene (crossing, challenge/head_on, single_car, challenge/swarm_crossing, cut to the first
`duration` seconds) runs under lbcs, cbf and orca with `pipeline.simulate` on ode and on
mujoco (without the ode reference, which is a run of its own), interleaved: every repeat runs
every kind once, in turn (`--kinds` names a subset, lbcs always among them), so a change of
load hits all kinds alike. The kernels are compiled (or loaded from the cache) first, outside
the timing. A row reports the median wall time of
each kind over the repeats and the ratio of medians kind / lbcs. Target: cbf and orca at most
1.5x lbcs on every scene and backend. `--kinds` runs only the kinds it lists (lbcs always).
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

import yaml
from common import machine, write_results

from lbcs_mujoco.pipeline import simulate
from lbcs_mujoco.scenario.spec import Scenario, scenario_from_dict
from lbcs_mujoco.simulation import prepare_engine

HERE = Path(__file__).resolve().parent
SCENARIOS = HERE.parent / "scenarios"
SCENES = ("crossing", "challenge/head_on", "single_car", "challenge/swarm_crossing")
KINDS = ("lbcs", "cbf", "orca")
BACKENDS = ("ode", "mujoco")
TARGET = 1.5


def scene(name: str, kind: str, duration: float) -> Scenario:
    """The bundled scenario `name` under controller `kind`, cut to `duration` seconds."""
    raw = yaml.safe_load((SCENARIOS / f"{name}.yaml").read_text(encoding="utf-8"))
    raw["time"]["duration"] = duration
    raw["controller"] = {**raw.get("controller", {}), "kind": kind}
    return scenario_from_dict(raw, name)


def run_seconds(scenario: Scenario, backend: str) -> float:
    started = time.perf_counter()
    simulate(scenario, backend, with_reference=False)
    return time.perf_counter() - started


def scene_rows(name: str, backend: str, duration: float, repeats: int,
               kinds: tuple[str, ...] = KINDS) -> dict:
    """The interleaved runs of one scene on one backend: medians and ratios to lbcs."""
    scenarios = {kind: scene(name, kind, duration) for kind in kinds}
    for scenario in scenarios.values():
        prepare_engine(scenario)
        run_seconds(scenario, backend)  # warm: imports, the kind's kernels, caches
    samples: dict[str, list[float]] = {kind: [] for kind in kinds}
    for _ in range(repeats):
        for kind in kinds:
            samples[kind].append(run_seconds(scenarios[kind], backend))
    median = {kind: statistics.median(values) for kind, values in samples.items()}
    ratio = {kind: median[kind] / median["lbcs"] for kind in kinds if kind != "lbcs"}
    row = {"scene": name, "backend": backend, "duration_s": duration,
           "steps": scenarios["lbcs"].steps, "repeats": repeats, "median_s": median,
           "samples_s": samples, "ratio_to_lbcs": ratio, "target": TARGET,
           "met": all(value <= TARGET for value in ratio.values())}
    print(f"{name} [{backend}]: " + ", ".join(f"{kind} {value:.2f}x"
                                              for kind, value in ratio.items()),
          file=sys.stderr)
    return row


def run(quick: bool = False, kinds: tuple[str, ...] = KINDS) -> dict:
    duration, repeats = (10.0, 3) if quick else (20.0, 5)
    rows = [scene_rows(name, backend, duration, repeats, kinds)
            for backend in BACKENDS for name in SCENES]
    return {"machine": machine(), "quick": quick, "kinds": list(kinds), "rows": rows,
            "met": all(row["met"] for row in rows)}


def parse_kinds(text: str) -> tuple[str, ...]:
    """`--kinds`' comma-separated names, lbcs first (the ratios' denominator)."""
    named = [kind for kind in text.split(",") if kind]
    unknown = sorted(set(named) - set(KINDS))
    if unknown:
        sys.exit(f"--kinds: unknown {', '.join(unknown)} (expected some of "
                 f"{', '.join(KINDS)})")
    return ("lbcs", *(kind for kind in KINDS if kind in named and kind != "lbcs"))


if __name__ == "__main__":
    args = sys.argv[1:]
    kinds = KINDS
    if "--kinds" in args:
        at = args.index("--kinds")
        kinds = parse_kinds(args[at + 1] if at + 1 < len(args) else "")
        del args[at:at + 2]
    quick = "--quick" in args
    args = [a for a in args if a != "--quick"]
    out = Path(args[0] if args else HERE / "results" / "baselines.json")
    write_results(out, lambda: run(quick, kinds))
