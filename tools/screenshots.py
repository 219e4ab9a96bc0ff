"""The pictures of docs/outputs.md: report.html and index.html as headless Chromium shows them
(tools/browser.py), at 1280 x 800 (what is above the fold) and 400 px wide.

    python tools/screenshots.py [--out docs/images] [--keep DIR]

Runs, in a scratch folder (or --keep DIR), on the ideal backend: `crossing` with a 640x360
video (it passes, with two of its claims broken), `challenge/dense_swarm` (it fails: a car
misses its target) and a compare of lbcs and apf over 2 seeds of `challenge/head_on` and of
the same scenario cut to 40 s (named `head_on_40s`, so that its runs time out and the page
has failures to show). Then it checks every page (no blank page, no broken video, image or
link, nothing wider than the window) and writes:

- `report-failed.png`: the failed run's page above the fold (the verdict, the failure figure);
- `report-video.png`: crossing's video and plots over time, the video at 6 s (its cursor);
- `index.png`: the compare's page above the fold (summary, paths, success);
- `report-400.png`, `index-400.png`: the failed run's page and the compare's at 400 px.

Needs OpenGL for the video and Debian's chromium and chromedriver.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import yaml

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
sys.path.insert(0, str(HERE))

from browser import Browser  # noqa: E402

from lbcs_mujoco import cli  # noqa: E402


def make_pages(folder: Path) -> dict[str, Path]:
    """Run the examples into `folder`; the paths of their pages."""
    pages = {}
    for name, scenario, extra in (("crossing", "crossing", ["--size", "640x360"]),
                                  ("dense_swarm", "challenge/dense_swarm", ["--no-video"])):
        out = folder / name
        code = cli.main(["run", scenario, "--backend", "ode", *extra, "--out", str(out),
                         "--quiet"])
        if code not in (0, 1):
            raise SystemExit(f"run {scenario} exited {code}")
        pages[name] = out / "report.html"
    raw = yaml.safe_load((REPO / "scenarios" / "challenge" / "head_on.yaml").read_text(
        encoding="utf-8"))
    raw["name"] = "head_on_40s"
    raw["description"] = "challenge/head_on cut to 40 s: too short for the cars to arrive."
    raw["time"]["duration"] = 40
    short = folder / "head_on_40s.yaml"
    short.write_text(yaml.safe_dump(raw, sort_keys=False), encoding="utf-8")
    study = folder / "compare"
    code = cli.main(["compare", "challenge/head_on", str(short), "--controllers", "lbcs,apf",
                     "--seeds", "0:2", "--backend", "ode", "--out", str(study), "--quiet"])
    if code != 0:
        raise SystemExit(f"compare exited {code}")
    pages["index"] = study / "index.html"
    return pages


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(REPO / "docs" / "images"))
    parser.add_argument("--keep", metavar="DIR", help="run into DIR and keep it")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as scratch:
        folder = Path(args.keep or scratch)
        pages = make_pages(folder)
        out = Path(args.out)
        with Browser(width=1280, height=800) as browser:
            for page in pages.values():
                for width in (1280, 400):
                    problems = browser.inspect(page, width=width).problems()
                    if problems:
                        raise SystemExit(f"{page} at {width} px: " + "; ".join(problems))
            shots = (("report-failed.png", pages["dense_swarm"], {"height": 800}),
                     ("report-video.png", pages["crossing"],
                      {"height": 900, "anchor": "explore", "seek_s": 6.0}),
                     ("index.png", pages["index"], {"height": 800}),
                     ("report-400.png", pages["dense_swarm"], {"height": 1400, "width": 400}),
                     ("index-400.png", pages["index"], {"height": 1400, "width": 400}))
            for name, page, options in shots:
                browser.screenshot(page, out / name, **options)
                print(f"wrote {out / name}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
