"""Run every benchmark in one process and write one JSON (issue 5).

    python benchmarks/run_all.py [out.json] [--quick]
    python -m lbcs_mujoco bench [-o out.json] [--quick]

Sections: `controller` (bench_controller.py: the numpy controller), `kernels`
(bench_kernels.py: numpy against compiled evaluations and steps, the JIT), `loop`
(bench_loop.py: the control loop against the physics floor, numpy and compiled), `physics`
(bench_physics.py) and `render` (render_bench.py, when rendering is available). Medians over
repeats, all measured in this run, side by side, so ratios are meaningful on a shared machine;
absolute figures are not.
"""

from __future__ import annotations

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
if str(HERE) not in sys.path:
    sys.path.insert(0, str(HERE))

from lbcs_mujoco.threads import limit_threads  # noqa: E402 - first: before numpy loads

limit_threads()
import bench_controller  # noqa: E402
import bench_kernels  # noqa: E402
import bench_loop  # noqa: E402
import bench_physics  # noqa: E402
from common import machine, write_results  # noqa: E402


def run_all(out: Path, quick: bool = False) -> dict:
    return write_results(out, lambda: _sections(quick))


def _sections(quick: bool) -> dict:
    results: dict = {"machine": machine(), "quick": quick}
    results["controller"] = bench_controller.run(quick)
    results["kernels"] = bench_kernels.run(quick)
    results["loop"] = bench_loop.run(quick)
    results["physics"] = bench_physics.run(quick)
    try:
        import render_bench

        results["render"] = render_bench.run(quick)
    except Exception as err:  # rendering is optional on a machine without GL
        results["render"] = {"skipped": f"{type(err).__name__}: {err}"}
    return results


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if a != "--quick"]
    run_all(Path(args[0] if args else HERE / "results" / "bench.json"), "--quick" in sys.argv)
