"""What a run's page weighs and how fast headless Chromium opens it (docs/outputs.md, "The
pages"): the targets are under 2 MB without the video and under 1 s to open, for a 500 s run.

    .venv/bin/python benchmarks/bench_pages.py benchmarks/results/pages.json [--size 640x360]

Runs `paper` (500 s, a sample every 0.1 s) on
the ideal backend with its video, then weighs report.html and every image it shows (the
video apart), and opens the page `--repeats` times in headless Chromium (tools/browser.py),
recording the navigation's loadEventEnd (the page parsed, its script run, its images
decoded). Needs OpenGL for the video and Debian's chromium; the times depend on the machine
and its load (one 2-core machine shared with other work): quote them with that.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "tools"))

from browser import Browser  # noqa: E402

from benchmarks.common import write_results  # noqa: E402
from lbcs_mujoco import cli  # noqa: E402


def run(size: str, repeats: int) -> dict:
    with tempfile.TemporaryDirectory() as scratch:
        out = Path(scratch) / "paper"
        code = cli.main(["run", "paper", "--backend", "ode", "--size", size, "--out", str(out),
                         "--quiet"])
        html = out / "report.html"
        images = sorted(out.glob("*.png"))
        video = sorted(out.glob("*.mp4"))
        with Browser(width=1280, height=800) as browser:
            seen = [browser.inspect(html) for _ in range(repeats)]
        loads = [s.load_ms for s in seen]
        return {
            "scenario": "paper", "backend": "ode", "exit": code, "size": size,
            "html_bytes": html.stat().st_size,
            "image_bytes": sum(p.stat().st_size for p in images),
            "page_bytes_without_video": html.stat().st_size
            + sum(p.stat().st_size for p in images),
            "video_bytes": sum(p.stat().st_size for p in video),
            "images": [p.name for p in images],
            "load_ms": loads, "load_ms_median": statistics.median(loads),
            "problems": seen[-1].problems(),
            "note": "one 2-core machine shared with other work",
        }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path)
    parser.add_argument("--size", default="640x360")
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    results = write_results(args.out, lambda: run(args.size, args.repeats))
    print({k: v for k, v in results.items() if k != "images"})


if __name__ == "__main__":
    main()
