"""The robust preset's frontier from a compare study's kept runs: per scene (and controller,
where the study ran several), success, the claims kept (theorem2 per mode, bound i, bound ii
with its largest ratio, collision-free), the median time to target and the smallest
clearance (docs/variants.md's tables); after `compare --convergence`, how many runs kept
outcome and claims with finer numerics.

    python benchmarks/robust_frontier.py renders/robust_clip_ode [out.json] [--markdown]
        # default out: results/robust_frontier.json

Reads DIR/compare.csv (one row per run) and each run's DIR/runs/<scene>_<controller>_seed<N>/
report.json (compare keeps every run's folder by default).
"""

from __future__ import annotations

import csv
import json
import statistics
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
CLAIMS = ("theorem2", "bound_i", "bound_ii", "collision_free")


def frontier(study: Path) -> dict:
    rows = list(csv.DictReader((study / "compare.csv").open()))
    several = len({row["controller"] for row in rows}) > 1
    scenes: dict[str, dict] = {}
    for row in rows:
        name = f"{row['scenario']}_{row['controller']}_seed{row['seed']}"
        report = json.loads((study / "runs" / name / "report.json").read_text())
        claims = {c["id"]: c for c in report["claims"]}
        key = f"{row['scenario']} / {row['controller']}" if several else row["scenario"]
        scene = scenes.setdefault(key, {"runs": 0, "success": 0, "outcomes": [],
                                                     "times": [], "clearances": [],
                                                     "steer_ratio": [], "wall_s": [],
                                                     "converged": 0, "refined": 0,
                                                     **{c: 0 for c in CLAIMS}})
        scene["runs"] += 1
        scene["success"] += row["outcome"] == "success"
        scene["outcomes"].append(row["outcome"])
        if row["time_to_target"]:
            scene["times"].append(float(row["time_to_target"]))
        scene["clearances"].append(float(row["min_clearance"]))
        scene["wall_s"].append(float(row["wall_s"]))
        if row.get("converged"):  # the study ran with --convergence
            scene["refined"] += 1
            scene["converged"] += row["converged"] == "true"
        for claim in CLAIMS:
            scene[claim] += bool(claims[claim]["held"])
        scene["steer_ratio"].append(max(claims["bound_ii"]["evidence"]["max_steer_ratio"]))
    for scene in scenes.values():
        scene["median_time_s"] = statistics.median(scene["times"]) if scene["times"] else None
        scene["min_clearance"] = min(scene["clearances"])
        scene["max_steer_ratio"] = max(scene["steer_ratio"])
    return {"study": str(study), "scenes": scenes}


def markdown(result: dict) -> str:
    lines = ["| scenario | success | time to target s (median) | min clearance | theorem2 "
             "(per mode) | bound i | bound ii (max phi ratio) | collision-free |",
             "|---|---|---|---|---|---|---|---|"]
    for name, s in result["scenes"].items():
        n = s["runs"]
        others = sorted({o for o in s["outcomes"] if o != "success"})
        success = f"{s['success']} of {n}" + (f" ({', '.join(others)})" if others else "")
        time = f"{s['median_time_s']:.1f}" if s["median_time_s"] is not None else "-"
        lines.append(f"| {name} | {success} | {time} | {s['min_clearance']:.3f} | "
                     f"{s['theorem2']} of {n} | {s['bound_i']} of {n} | {s['bound_ii']} of {n} "
                     f"({s['max_steer_ratio']:.2f}) | {s['collision_free']} of {n} |")
    return "\n".join(lines)


def main() -> None:
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    result = frontier(Path(args[0]))
    out = Path(args[1]) if len(args) > 1 else HERE / "results" / "robust_frontier.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2) + "\n")
    if "--markdown" in sys.argv:
        print(markdown(result))


if __name__ == "__main__":
    main()
