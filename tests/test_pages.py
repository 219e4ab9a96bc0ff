"""report.html and index.html: what each page holds, and what a person sees of it in headless
Chromium (tools/browser.py; skipped with a message where chromium is absent): the verdict
that names why a run failed, the failure figure on a failed run only, the time cursor at the
video's time after a seek, no horizontal overflow at 400 px or printed, every link resolves,
the compare's overlay of paths loads, the runs table sorts and filters; each check beside a
negative control that must fail it."""

from __future__ import annotations

import copy
import json
import shlex
import shutil
import sys
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import REPO, write_yaml

from lbcs_mujoco import cli
from lbcs_mujoco.outputs import OutputDir
from lbcs_mujoco.pipeline import RunOptions, run_scenario
from lbcs_mujoco.report.pages import render
from lbcs_mujoco.report.pages.run_page import RunPage, context
from lbcs_mujoco.scenario.spec import load_scenario

sys.path.insert(0, str(REPO / "tools"))
from browser import Browser, BrowserUnavailable


def short_raw(name: str = "short", duration: float = 6.0) -> dict:
    """single_car from 3 units before its target: passes in 6 simulated seconds on ode,
    misses its target (a timeout) in 2."""
    raw = yaml.safe_load((REPO / "scenarios" / "single_car.yaml").read_text(encoding="utf-8"))
    raw["name"] = name
    raw["time"]["duration"] = duration
    raw["cars"][0]["start"] = [25, 10, 0.0]
    raw["cars"][0]["gains"]["delta"] = [4, 2]
    return raw


class Elements(HTMLParser):
    """The page's ids, link targets, image and video sources."""

    def __init__(self, text: str) -> None:
        super().__init__()
        self.ids: set[str] = set()
        self.links: list[str] = []
        self.images: list[str] = []
        self.videos: list[str] = []
        self.feed(text)

    def handle_starttag(self, tag: str, attrs: list) -> None:
        found = dict(attrs)
        if "id" in found:
            self.ids.add(found["id"])
        if tag == "a" and "href" in found:
            self.links.append(found["href"])
        if tag == "img":
            self.images.append(found["src"])
        if tag == "video":
            self.videos.append(found["src"])


def page(folder: Path, name: str = "report.html") -> tuple[str, Elements]:
    text = (folder / name).read_text(encoding="utf-8")
    return text, Elements(text)


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> dict[str, Path]:
    """A passed run with a small video (where OpenGL renders) and a failed run, on ode."""
    from lbcs_mujoco.physics.gl import RenderUnavailable, check_rendering
    from lbcs_mujoco.report.video import VideoOptions

    root = tmp_path_factory.mktemp("runs")
    try:
        check_rendering(64, 48)
        video = True
    except RenderUnavailable:
        video = False
    folders = {}
    for label, duration in (("passed", 6.0), ("failed", 2.0)):
        path = write_yaml(root / f"{label}.yaml", short_raw(label, duration))
        out = OutputDir.prepare(root / label)
        options = RunOptions(backend="ode", video=video and label == "passed", progress=False,
                             video_options=VideoOptions(size=(64, 48), speed=6.0, fps=10,
                                                        progress=False))
        scenario = load_scenario(path)
        run_scenario(scenario, out, options,
                     page=RunPage.for_file(scenario, f"python -m lbcs_mujoco run {path}"))
        folders[label] = out.path
    return folders


def test_passed_run_page_has_every_claim_and_no_failure_section(runs):
    report = json.loads((runs["passed"] / "report.json").read_text(encoding="utf-8"))
    assert report["passed"] and report["outputs"]["html"] == "report.html"
    text, found = page(runs["passed"])
    assert "failure" not in found.ids and "PASSED" in text and "FAILED" not in text
    for claim in report["claims"]:
        assert f'data-claim="{claim["id"]}"' in text
    assert found.images == report["outputs"]["plots"]
    command = text.split('<pre id="command">', 1)[1].split("</pre>", 1)[0]
    assert command.startswith("python -m lbcs_mujoco run") and "passed.yaml" in command
    assert "One car drives 16 units" in text  # the scenario's description


def test_failed_run_page_shows_the_failure(runs):
    report = json.loads((runs["failed"] / "report.json").read_text(encoding="utf-8"))
    assert not report["passed"]
    text, found = page(runs["failed"])
    assert "failure" in found.ids
    failure = text.split('id="failure"', 1)[1].split("</section>", 1)[0]
    assert report["failures"][0] in failure  # e.g. "car A missed its target (error 2.6)"
    assert "PASSED" not in text and not found.videos


def test_fields_added_to_the_report_show_without_a_template_change(runs):
    """numerics, a failure kind per car and a field nobody knows yet all reach the page."""
    report = json.loads((runs["failed"] / "report.json").read_text(encoding="utf-8"))
    grown = copy.deepcopy(report)
    grown["numerics"] = {"max_local_error": 1.5e-9, "halvings": [0, 3]}
    grown["cars"][0]["failure_kind"] = "stalled_near_target"
    grown["claims"].append({"id": "new_claim", "statement": "a claim added later",
                            "held": None, "evidence": {"summary": "its evidence",
                                                       "margin": 0.25}})
    grown["brand_new_section"] = {"answer": 42}
    scenario = load_scenario(runs["failed"].parent / "failed.yaml")
    html = render("run.html", **context(grown, RunPage.for_file(scenario, "x"),
                                        runs["failed"]))
    for text in ("Numerics", "max_local_error", "1.5e-09", "stalled_near_target",
                 'data-claim="new_claim"', "its evidence", "margin", "brand_new_section",
                 "42"):
        assert text in html, text
    plain = render("run.html", **context(report, RunPage.for_file(scenario, "x"),
                                         runs["failed"]))
    assert "stalled_near_target" not in plain and "brand_new_section" not in plain


def test_no_html_writes_no_page(tmp_path):
    path = write_yaml(tmp_path / "s.yaml", short_raw(duration=1.0))
    code = cli.main(["run", str(path), "--backend", "ode", "--no-video", "--no-plots",
                     "--no-html", "--quiet", "--out", str(tmp_path / "o")])
    assert code == 1  # 1 s is too short to arrive
    assert not (tmp_path / "o" / "report.html").exists()
    assert json.loads((tmp_path / "o" / "report.json").read_text())["outputs"]["html"] is None


# ---------------------------------------------------------------------------------------------
# Studies


@pytest.fixture(scope="module")
def study(tmp_path_factory) -> dict[str, Path]:
    """compare on ode: a scenario that passes and one that times out, 2 seeds; once with
    the default (every run kept) and once with --keep-runs failed."""
    root = tmp_path_factory.mktemp("study")
    scenarios = [str(write_yaml(root / f"{name}.yaml", short_raw(name, duration)))
                 for name, duration in (("arrives", 6.0), ("late", 2.0))]
    base = ["compare", *scenarios, "--controllers", "lbcs", "--seeds", "0:2", "--backend",
            "ode", "--workers", "1", "--quiet"]
    assert cli.main([*base, "--out", str(root / "all")]) == 0
    assert cli.main([*base, "--keep-runs", "failed", "--out", str(root / "failed")]) == 0
    return {"all": root / "all", "failed": root / "failed"}


def _report_links(found: Elements) -> list[str]:
    return [href for href in found.links if href.startswith("runs/")]


def test_index_links_every_kept_run_and_each_link_resolves(study):
    text, found = page(study["all"], "index.html")
    kept = sorted(f"runs/{p.name}/report.html" for p in (study["all"] / "runs").iterdir())
    assert len(kept) == 4 and sorted(set(_report_links(found))) == kept
    for href in found.links:
        target = href.split("#")[0]
        assert (href.startswith("#") and href[1:] in found.ids) or \
            (study["all"] / target).is_file(), href
    for src in found.images:
        assert (study["all"] / src).is_file()
    assert "Wilson" in text and "late" in text
    assert "missed: slow" in text  # a timeout says why its car missed
    for name in ("time to target [s]", "min clearance [m]", "L rises [control steps]",
                 "path length [m]", "compute per step [us]"):
        assert name in text, name
    assert "paths_arrives.png" in found.images and "paths_late.png" in found.images
    for folder in (study["all"] / "runs").iterdir():  # each kept run links back
        _, run = page(folder)
        assert "../../index.html" in run.links


def test_keep_runs_failed_keeps_only_the_failed_runs_and_links_them(study):
    rows = (study["failed"] / "compare.csv").read_text(encoding="utf-8").splitlines()[1:]
    failed = {f"runs/{r.split(',')[0]}_lbcs_seed{r.split(',')[2]}/report.html" for r in rows
              if r.split(",")[3] != "success"}
    assert len(failed) == 2 and len(rows) == 4
    _, found = page(study["failed"], "index.html")
    assert set(_report_links(found)) == failed
    for href in failed:
        assert (study["failed"] / href).is_file()


def test_a_kept_run_reruns_to_the_same_numbers(study, tmp_path):
    folder = study["all"] / "runs" / "late_lbcs_seed1"
    text = (folder / "report.html").read_text(encoding="utf-8")
    command = text.split('<pre id="command">', 1)[1].split("</pre>", 1)[0]
    argv = shlex.split(command.replace("&#39;", "'").replace("&#34;", '"'))
    assert argv[:3] == ["python", "-m", "lbcs_mujoco"]
    argv = argv[3:]
    argv[argv.index("--out") + 1] = str(tmp_path / "again")
    cli.main([*argv, "--quiet"])
    kept, again = np.load(folder / "trajectory.npz"), np.load(tmp_path / "again" /
                                                              "trajectory.npz")
    assert sorted(kept.files) == sorted(again.files)
    for key in kept.files:
        np.testing.assert_array_equal(kept[key], again[key], err_msg=key)


# ---------------------------------------------------------------------------------------------
# In the browser


@pytest.fixture(scope="module")
def browser():
    try:
        with Browser() as opened:
            yield opened
    except BrowserUnavailable as why:
        pytest.skip(f"no headless Chromium here: {why}")


def test_run_page_in_chromium(browser, runs):
    report = json.loads((runs["passed"] / "report.json").read_text(encoding="utf-8"))
    seen = browser.inspect(runs["passed"] / "report.html")
    assert seen.problems() == []
    assert seen.claims == [claim["id"] for claim in report["claims"]]
    assert len(seen.images) == len(report["outputs"]["plots"]) >= 4
    assert all(image["naturalWidth"] > 0 for image in seen.images)
    if report["outputs"]["video"]:
        assert len(seen.videos) == 1 and seen.videos[0]["duration"] > 0
    else:
        pytest.skip("no OpenGL here: the page was checked without its video")


def test_chromium_sees_a_deleted_video_and_plot(browser, runs, tmp_path):
    """Negative control: the same page with its video and a plot deleted fails the check."""
    broken = tmp_path / "broken"
    shutil.copytree(runs["passed"], broken)
    report = json.loads((broken / "report.json").read_text(encoding="utf-8"))
    (broken / report["outputs"]["plots"][0]).unlink()
    if report["outputs"]["video"]:
        (broken / report["outputs"]["video"]["file"]).unlink()
    problems = browser.inspect(broken / "report.html").problems()
    assert any(report["outputs"]["plots"][0] in p and "did not load" in p for p in problems)
    if report["outputs"]["video"]:
        assert any("does not play" in p for p in problems)
    failed = browser.inspect(runs["failed"] / "report.html")
    assert failed.problems() == [] and "FAILED" in failed.text
    assert "missed its target" in failed.text


def test_compare_index_in_chromium(browser, study, tmp_path):
    seen = browser.inspect(study["all"] / "index.html")
    assert seen.problems() == []
    reports = [link for link in seen.links if link["href"].startswith("runs/")]
    assert len({link["href"] for link in reports}) == 4
    assert len(seen.images) == 6  # paths, success and time-vs-clearance per scenario
    broken = tmp_path / "broken"
    shutil.copytree(study["all"], broken)
    (broken / "runs" / "late_lbcs_seed0" / "report.html").unlink()
    problems = browser.inspect(broken / "index.html").problems()
    assert problems and all("runs/late_lbcs_seed0/report.html" in p for p in problems)


def test_sweep_keeps_its_failed_runs_and_robustness_none_with_keep_runs_none(tmp_path):
    path = write_yaml(tmp_path / "late.yaml", short_raw("late", 2.0))
    sweep = tmp_path / "sweep"
    assert cli.main(["sweep", str(path), "--seeds", "0:2", "--backend", "ode", "--workers",
                     "1", "--quiet", "--out", str(sweep)]) == 0
    _, found = page(sweep, "index.html")
    kept = ["runs/point0_seed0/report.html", "runs/point0_seed1/report.html"]
    assert sorted(set(_report_links(found))) == kept  # both time out: both kept
    assert all((sweep / href).is_file() for href in kept)
    study = tmp_path / "robust"
    assert cli.main(["study", "robustness", str(path), "--seeds", "0:1", "--backend", "ode",
                     "--faults", "actuation_delay=0,0.3", "--workers", "1", "--quiet",
                     "--keep-runs", "none", "--out", str(study)]) == 0
    text, found = page(study, "index.html")
    assert not (study / "runs").exists() and _report_links(found) == []
    assert "not kept" in text and "robustness_actuation_delay.png" in found.images


# ---------------------------------------------------------------------------------------------
# Why a run failed, on the page


def _verdict(text: str) -> str:
    return text.split('id="verdict"', 1)[1].split("</div>", 1)[0]


def test_the_verdict_names_the_failure_kind_with_its_numbers(runs):
    report = json.loads((runs["failed"] / "report.json").read_text(encoding="utf-8"))
    car = report["cars"][0]
    assert car["failure_kind"] == "slow"
    verdict = _verdict(page(runs["failed"])[0])
    rate = f"{car['failure_detail']['approach_rate']:.3g} m/s"
    assert "car A: slow: still approaching at" in verdict and rate in verdict
    assert f"~{car['failure_detail']['estimated_more_s']:.0f} s more" in verdict
    # Negative control: the passed run's verdict names no failure kind.
    assert "slow" not in _verdict(page(runs["passed"])[0])


def test_broken_claims_are_named_in_the_banner_with_their_figures(runs):
    report = json.loads((runs["passed"] / "report.json").read_text(encoding="utf-8"))
    scenario = load_scenario(runs["passed"].parent / "passed.yaml")
    broken = copy.deepcopy(report)
    claim = next(c for c in broken["claims"] if c["id"] == "bound_ii")
    claim["held"] = False
    claim["evidence"].update(max_steer_ratio=[1.2345], violated_fraction=[0.0517])
    html = render("run.html", **context(broken, RunPage.for_file(scenario, "x"), runs["passed"]))
    verdict = _verdict(html)
    assert "PASSED" in verdict and "bound_ii: 1.23 phi_max, beyond it 5.2 % of the time" in verdict
    assert 'href="#claim-bound_ii"' in verdict and 'id="claim-bound_ii"' in html
    # Negative control: with every claim held the banner names none.
    assert all(c["held"] is not False for c in report["claims"])
    assert "broken-claim" not in _verdict(page(runs["passed"])[0])


def test_the_failure_figure_is_on_a_failed_run_only(runs):
    failed = json.loads((runs["failed"] / "report.json").read_text(encoding="utf-8"))
    passed = json.loads((runs["passed"] / "report.json").read_text(encoding="utf-8"))
    assert "failure.png" in failed["outputs"]["plots"]
    assert (runs["failed"] / "failure.png").is_file()
    assert "failure.png" not in passed["outputs"]["plots"]
    assert not (runs["passed"] / "failure.png").exists()
    assert "failure-figure" in page(runs["failed"])[1].ids
    assert "failure-figure" not in page(runs["passed"])[1].ids


def test_the_cars_table_shows_labels_with_units_not_key_names(runs):
    text = page(runs["failed"])[0]
    table = text.split('id="cars-table"', 1)[1].split("</table>", 1)[0]
    assert "time to target [s]" in table and "min clearance to boids [m]" in table
    assert "<th>time_to_target</th>" not in table and "still approaching at" in table


def test_the_page_embeds_its_plots_over_time_small(runs):
    text = page(runs["passed"])[0]
    data = json.loads(text.split('<script type="application/json" id="series-data">', 1)[1]
                      .split("</script>", 1)[0])
    assert [panel["id"] for panel in data["panels"]] == ["L", "dLdt", "clearance", "speed",
                                                         "steering"]
    report = json.loads((runs["passed"] / "report.json").read_text(encoding="utf-8"))
    video = report["outputs"]["video"]
    assert data["video_speed"] == (video["speed"] if video else None)
    assert len(data["t"]) <= 1500 and all(len(s["y"]) == len(data["t"])
                                          for panel in data["panels"] for s in panel["series"])


# ---------------------------------------------------------------------------------------------
# What a person sees: the cursor, every width, the links, the overlay, the runs table


def _cursor_at(found: dict, seconds: float) -> bool:
    """Every time cursor at the video's simulated time (one video frame of slack)."""
    speed = found["video_speed"]
    return bool(found["cursors"]) and all(
        abs(t - found["current_time"] * speed) <= speed / 10 + 1e-3 for t in found["cursors"]) \
        and abs(found["current_time"] - seconds) < 0.06


def test_the_time_cursor_is_at_the_videos_time_after_a_seek(browser, runs, tmp_path):
    report = json.loads((runs["passed"] / "report.json").read_text(encoding="utf-8"))
    if not report["outputs"]["video"]:
        pytest.skip("no OpenGL here: no video to seek")
    for seconds in (0.5, 0.9):
        found = browser.seek(runs["passed"] / "report.html", seconds)
        assert len(found["cursors"]) == 5 and _cursor_at(found, seconds), found
    # Negative control: a page whose script does not listen to its video keeps its cursor.
    deaf = tmp_path / "deaf"
    shutil.copytree(runs["passed"], deaf)
    text = (deaf / "report.html").read_text(encoding="utf-8")
    (deaf / "report.html").write_text(text.replace('video[data-role=run-video]',
                                                   'video[data-role=none]'), encoding="utf-8")
    assert not _cursor_at(browser.seek(deaf / "report.html", 0.5), 0.5)


def _widen(page_path: Path) -> None:
    """Negative control: a wide table outside any scrolling box."""
    text = page_path.read_text(encoding="utf-8")
    wide = "<table><tr>" + "".join(f"<td>column_{i}_with_a_long_name</td>"
                                   for i in range(12)) + "</tr></table>"
    page_path.write_text(text.replace("<main>", "<main>" + wide, 1), encoding="utf-8")


def test_no_page_runs_off_the_side_at_400_px_or_printed(browser, runs, study, tmp_path):
    pages = [runs["passed"] / "report.html", runs["failed"] / "report.html",
             study["all"] / "index.html", study["all"] / "runs" / "late_lbcs_seed0" /
             "report.html"]
    for path in pages:
        for width in (400, 1280):
            seen = browser.inspect(path, width=width)
            assert seen.width == width and seen.overflow <= 0, (path, width, seen.overflow)
            assert seen.problems() == [], (path, width)
        printed = browser.inspect(path, width=794, media="print")  # A4 at 96 dpi
        assert printed.overflow <= 0, (path, "print")
    assert browser.print_pdf(pages[1])[:5] == b"%PDF-"
    for path in (runs["failed"] / "report.html", study["all"] / "index.html"):
        wide = tmp_path / path.parent.name / path.name
        shutil.copytree(path.parent, wide.parent)
        _widen(wide)
        seen = browser.inspect(wide, width=400)
        assert seen.overflow > 0 and any("wider than" in p for p in seen.problems())


def test_every_link_resolves_and_a_run_page_links_back_to_its_index(browser, study, tmp_path):
    run = study["all"] / "runs" / "late_lbcs_seed0" / "report.html"
    seen = browser.inspect(run)
    assert seen.problems() == []
    assert any(link["href"] == "../../index.html" for link in seen.links)
    assert "failure-figure" in seen.ids  # a kept failed run has its failure figure
    # Negative control: the run's folder without its study around it.
    alone = tmp_path / "a" / "b" / "late_lbcs_seed0"
    shutil.copytree(run.parent, alone)
    assert "link ../../index.html leads nowhere" in browser.inspect(alone /
                                                                   "report.html").problems()


def test_the_compare_overlay_of_paths_loads(browser, study, tmp_path):
    seen = browser.inspect(study["all"] / "index.html")
    overlay = [image for image in seen.images if "/paths_" in image["src"]]
    assert len(overlay) == 2 and all(image["naturalWidth"] > 0 for image in overlay)
    broken = tmp_path / "broken"
    shutil.copytree(study["all"], broken)
    (broken / "paths_late.png").unlink()
    problems = browser.inspect(broken / "index.html").problems()
    assert problems == [f"image {(broken / 'paths_late.png').as_uri()} did not load",
                        "link paths_late.png leads nowhere"]


_SORT_AND_FILTER = """
const table = document.getElementById('runs-table');
const column = Array.from(table.tHead.rows[0].cells).findIndex(c => c.textContent === 'seed');
const seeds = () => Array.from(table.tBodies[0].rows).filter(r => !r.hidden)
  .map(r => r.cells[column].textContent);
const found = {before: seeds()};
table.tHead.rows[0].cells[column].click();
found.ascending = seeds();
table.tHead.rows[0].cells[column].click();
found.descending = seeds();
const box = document.getElementById('runs-filter');
box.value = arguments[0];
box.dispatchEvent(new Event('input'));
found.filtered = Array.from(table.tBodies[0].rows).filter(r => !r.hidden)
  .map(r => r.cells[0].textContent);
return found;
"""


def test_the_runs_table_sorts_and_filters(browser, study):
    found = browser.evaluate(study["all"] / "index.html", _SORT_AND_FILTER, "late")
    assert found["before"] == ["0", "1", "0", "1"]
    assert found["ascending"] == ["0", "0", "1", "1"]
    assert found["descending"] == ["1", "1", "0", "0"]
    assert found["filtered"] == ["late", "late"]
    # Negative control: a word no run holds leaves no row.
    assert browser.evaluate(study["all"] / "index.html", _SORT_AND_FILTER,
                            "no-such-run")["filtered"] == []


_HOVER_AND_ZOOM = """
const svg = document.querySelector('#panel-L svg');
const box = svg.getBoundingClientRect();
const at = (fraction, type, target) => (target || svg).dispatchEvent(new MouseEvent(type, {
  bubbles: true, clientX: box.left + fraction * box.width, clientY: box.top + box.height / 2}));
const ticks = () => Array.from(svg.querySelectorAll('text')).map(t => t.textContent)
  .filter(t => /^[0-9.]+$/.test(t)).map(Number);
const found = {before: ticks()};
at(0.5, 'mousemove');
found.readout = document.querySelector('#panel-L .readout').textContent;
at(0.3, 'mousedown'); at(arguments[0], 'mousemove'); at(arguments[0], 'mouseup', window);
found.zoomed = ticks();
svg.dispatchEvent(new MouseEvent('dblclick', {bubbles: true}));
found.reset = ticks();
return found;
"""


def test_hovering_reads_values_and_dragging_zooms(browser, runs):
    found = browser.evaluate(runs["passed"] / "report.html", _HOVER_AND_ZOOM, 0.6)
    assert found["readout"].startswith("t = ") and "L " in found["readout"], found
    before, zoomed = found["before"], found["zoomed"]
    assert max(zoomed) - min(zoomed) < max(before) - min(before), found  # a narrower span
    assert found["reset"] == before
    # Negative control: a press and release on one spot (a click) zooms nothing.
    clicked = browser.evaluate(runs["passed"] / "report.html", _HOVER_AND_ZOOM, 0.3)
    assert clicked["zoomed"] == clicked["before"]
