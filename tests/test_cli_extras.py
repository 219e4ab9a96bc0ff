"""Small command-line additions (issue 19): `docs` prints where the documentation is, `bench`
is listed only in a source checkout, `view --mapping` parses as run's, and the viewer's last
line gives the watched time and the achieved speed."""

from __future__ import annotations

import os

from conftest import REPO, run_cli

from lbcs_mujoco.viewer import watched_line


def test_docs_prints_the_folder_and_its_pages():
    result = run_cli("docs", timeout=120)
    assert result.returncode == 0, result.stderr
    first, *pages = result.stdout.strip().splitlines()
    assert first.startswith(f"{REPO / 'docs'}: the documentation of lbcs_mujoco")
    names = {line.split()[0] for line in pages}
    assert {"math.md", "model.md", "scenarios.md", "failures.md"} <= names
    assert (REPO / "docs" / "failures.md").is_file()


def test_bench_is_listed_in_a_source_checkout():
    """The wheel test (test_packaging, slow) checks the other side: hidden when installed."""
    assert "bench" in run_cli("--help", timeout=120).stdout


def test_view_takes_the_mappings_run_takes():
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    parsed = run_cli("view", "single_car", "--mapping", "ackermann", env=env, timeout=120)
    assert parsed.returncode == 2 and "no display" in parsed.stderr  # past the parser
    refused = run_cli("view", "single_car", "--mapping", "sideways", env=env, timeout=120)
    assert refused.returncode == 2 and "invalid choice: 'sideways'" in refused.stderr


def test_the_watched_line_gives_the_wall_time_and_the_achieved_speed():
    line = watched_line(21.0, 21.5, 1.0)
    assert line.startswith("watched 21.5 s for 21.00 simulated s: 0.98x achieved (asked 1x)")
    assert watched_line(10.0, 2.5, 4.0).split(": ")[1].startswith("4.00x achieved (asked 4x)")
    assert "nan" in watched_line(1.0, 0.0, 1.0)  # a window closed at once: no made-up speed
