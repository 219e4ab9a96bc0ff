"""The convergence study behind the default integration tolerances (docs/numerics.md).

    python benchmarks/convergence_study.py [--backends ode,mujoco] [--scenarios a,b]
        [--rtols 1e-4,1e-5,1e-6,1e-7,1e-9] [-o benchmarks/results/convergence.json]
    python benchmarks/convergence_study.py --table results/convergence_ode.json ...

Every bundled and challenge scenario (lbcs, its own seed) is run under dopri5 at each rtol
(atol = rtol / 100), and under rk4, on each backend. For each run: the outcome, every claim's
verdict, the final car positions, the accepted and rejected steps and the wall time. Against
the tightest rtol of the same scenario and backend: the largest final position difference
and whether the outcome and the claims agree. A default is sound when, at it, every
scenario's outcome and claims equal the tightest run's.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from common import machine

from lbcs_mujoco.pipeline import simulate
from lbcs_mujoco.report.outcomes import run_outcome
from lbcs_mujoco.report.summary import build_report
from lbcs_mujoco.resources import bundled_scenarios
from lbcs_mujoco.scenario.spec import load_scenario

HERE = Path(__file__).resolve().parent
HEAVY = {"large_swarm", "challenge/crowd_1000", "paper"}  # minutes per run on MuJoCo


def one_run(scenario, backend: str) -> dict:
    started = time.perf_counter()
    report = build_report(simulate(scenario, backend, with_reference=False))
    numerics = report["numerics"]
    return {"outcome": run_outcome(report),
            "claims": {claim["id"]: claim["held"] for claim in report["claims"]
                       if claim["id"] != "tracks_ideal"},
            "final": [[car["final_position_error"], car["time_to_target"]]
                      for car in report["cars"]],
            "accepted": numerics.get("accepted_steps"), "rejected": numerics.get("rejected_steps"),
            "max_boid_speed": numerics["max_boid_speed"], "L_rises": report["lyapunov"]["rises"],
            "wall_s": time.perf_counter() - started}


def table(paths: list[str]) -> str:
    """The docs' Markdown table from result files: per scenario and backend, each setting's
    largest final-position difference to the tightest run, and whether outcome and claims
    agree with it (yes / NO)."""
    lines, header = [], None
    for path in paths:
        data = json.loads(Path(path).read_text())
        keys = [f"dopri5 {rtol:g}" for rtol in data["rtols"]] + ["rk4"]
        if header is None:
            header = keys
            lines += ["| scenario | backend | outcome | " + " | ".join(
                f"{key.replace('dopri5 ', 'rtol ')}" for key in keys) + " |",
                "|---|---|---|" + "---|" * len(keys)]
        for entry in data["results"]:
            runs = entry["runs"]
            cells = [f"{runs[key]['final_error_difference']:.0e}"
                     + ("" if runs[key]["same_outcome_and_claims"] else " NO")
                     for key in header]
            lines.append(f"| {entry['scenario']} | {entry['backend']} | "
                         f"{runs[header[-2]]['outcome']} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--table", nargs="+", metavar="JSON",
                        help="print the Markdown table of these result files and exit")
    parser.add_argument("--backends", default="ode,mujoco")
    parser.add_argument("--scenarios", default="", help="names (default: every bundled one)")
    parser.add_argument("--rtols", default="1e-4,1e-5,1e-6,1e-7,1e-9")
    parser.add_argument("--skip-heavy-mujoco", action="store_true",
                        help="leave paper, large_swarm and crowd_1000 out on mujoco")
    parser.add_argument("-o", "--output", default=str(HERE / "results" / "convergence.json"))
    args = parser.parse_args()
    if args.table:
        print(table(args.table))
        return
    names = args.scenarios.split(",") if args.scenarios else sorted(bundled_scenarios())
    rtols = [float(text) for text in args.rtols.split(",")]
    tightest = min(rtols)
    results = []
    for backend in args.backends.split(","):
        for name in names:
            if backend == "mujoco" and args.skip_heavy_mujoco and name in HEAVY:
                continue
            base = load_scenario(bundled_scenarios()[name])
            runs = {f"dopri5 {rtol:g}": one_run(base.with_integration(
                method="dopri5", rtol=rtol, atol=rtol / 100), backend) for rtol in rtols}
            runs["rk4"] = one_run(base.with_integration(method="rk4"), backend)
            reference = runs[f"dopri5 {tightest:g}"]
            for run in runs.values():
                run["same_outcome_and_claims"] = (run["outcome"] == reference["outcome"]
                                                  and run["claims"] == reference["claims"])
                run["final_error_difference"] = max(
                    abs(a[0] - b[0]) for a, b in zip(run["final"], reference["final"],
                                                     strict=True))
            results.append({"scenario": name, "backend": backend, "runs": runs})
            print(name, backend, {key: (run["outcome"], run["same_outcome_and_claims"],
                                        f"{run['final_error_difference']:.2e}",
                                        f"{run['wall_s']:.1f}s") for key, run in runs.items()},
                  flush=True)
            Path(args.output).write_text(json.dumps({"machine": machine(), "rtols": rtols,
                                                     "results": results}, indent=1))


if __name__ == "__main__":
    main()
