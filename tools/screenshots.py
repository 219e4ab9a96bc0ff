"""The pictures of docs/outputs.md: report.html of a MuJoCo run and index.html of a compare,
as headless Chromium shows them (tools/browser.py).

    python tools/screenshots.py [--out docs/images] [--keep DIR]

Runs, in a scratch folder (or --keep DIR): `single_car` on MuJoCo with a 640x360 video, and a
compare of lbcs and apf on the ideal backend over 2 seeds of `challenge/head_on` and of the
same scenario cut to 40 s (named `head_on_40s`, so that its runs time out and the page has
failures to show). Then it checks both pages (no blank page, no broken video, image or link)
and writes `report.png` and `index.png`. Needs OpenGL for the video and Debian's chromium and
chromedriver.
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


def make_pages(folder: Path) -> tuple[Path, Path]:
    """Run the two examples into `folder`; the paths of their pages."""
    run = folder / "single_car"
    code = cli.main(["run", "single_car", "--size", "640x360", "--out", str(run), "--quiet"])
    if code not in (0, 1):
        raise SystemExit(f"run single_car exited {code}")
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
    return run / "report.html", study / "index.html"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(REPO / "docs" / "images"))
    parser.add_argument("--keep", metavar="DIR", help="run into DIR and keep it")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as scratch:
        folder = Path(args.keep or scratch)
        report, index = make_pages(folder)
        out = Path(args.out)
        with Browser(width=1100, height=900) as browser:
            for page, name, height in ((report, "report.png", 1500),
                                       (index, "index.png", 1900)):
                problems = browser.inspect(page).problems()
                if problems:
                    raise SystemExit(f"{page}: " + "; ".join(problems))
                browser.screenshot(page, out / name, height=height)
                print(f"wrote {out / name}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
