"""How far round-off moves the behaviour fixtures, and how far a real change of the law moves
them: the two figures between which the fixtures' cross-machine tolerance sits
(tests/fixtures/machine.py, docs/numerics.md "Across machines").

    python benchmarks/fixture_tolerance.py      # writes benchmarks/results/fixture_tolerance.json

For each fixture (paper and crossing, ode and mujoco, the first 5 s):
- `roundoff`: `--nudges` runs whose start has every car and boid coordinate moved by one ulp in
  a random direction (a stand-in for the round-off another CPU injects), each compared with the
  unmoved run: the largest scaled difference over every array and run;
- `stored`: the same figure between this machine's run and the stored fixture;
- `law`: the run with one constant of the law (car 0's damping delta_1) changed by a relative
  1e-12 up to 1e-2, against the unmoved run.
The scaled difference of an array is max |a - b| / max(1, max |b|).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from common import write_results

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "tests" / "fixtures"))
from machine import fingerprint, scaled_difference  # noqa: E402
from make_fixtures import BACKENDS, SCENARIOS, fixture_arrays, fixture_scenario  # noqa: E402
from perturb import law_changed, nudged  # noqa: E402

LAW_CHANGES = (1e-12, 1e-9, 1e-6, 1e-3, 1e-2)


def largest(a: dict, b: dict) -> float:
    return max(scaled_difference(a[key], b[key]) for key in b if key != "t")


def study(nudges: int) -> dict:
    rows = []
    for name in SCENARIOS:
        for backend in BACKENDS:
            scenario = fixture_scenario(name)
            base = fixture_arrays(scenario, backend)
            with np.load(HERE.parent / "tests" / "fixtures" / f"{name}_{backend}.npz") as stored:
                stored_gap = largest(base, {k: stored[k] for k in base})
            rng = np.random.default_rng(0)
            roundoff = max(largest(fixture_arrays(nudged(scenario, rng), backend), base)
                           for _ in range(nudges))
            law = {f"{r:g}": largest(fixture_arrays(law_changed(scenario, r), backend), base)
                   for r in LAW_CHANGES}
            rows.append({"scenario": name, "backend": backend, "roundoff": roundoff,
                         "stored": stored_gap, "law": law})
            print(rows[-1], flush=True)
    return {"fingerprint": fingerprint(), "nudges": nudges, "fixtures": rows}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--nudges", type=int, default=4)
    parser.add_argument("--out", type=Path, default=HERE / "results" / "fixture_tolerance.json")
    args = parser.parse_args()
    write_results(args.out, lambda: study(args.nudges))


if __name__ == "__main__":
    main()
