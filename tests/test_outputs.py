"""Safe outputs and determinism (issue 7, items 4 and 5), and the soak as a slow test (item 6).

Safe outputs: `--out` into a folder of files the tool did not write is refused unless
`--force`; the tool never deletes or rewrites a file it did not create; a scenario `name`
cannot steer output outside `--out`. Determinism: two processes running the same scenario
write bit-identical arrays and identical reports except `timing`.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import BASE, REPO, run_cli, write_yaml

from lbcs_mujoco.outputs import MANIFEST_NAME, OutputDir, OutputDirError

SHORT = {**BASE, "time": {"duration": 1, "dt": 0.01}}


def run_ode_cli(scenario: Path, out: Path, *extra: str) -> subprocess.CompletedProcess:
    return run_cli("run", str(scenario), "--backend", "ode", "--no-video", "--no-plots",
                   "--quiet", "--out", str(out), *extra, timeout=300)


def snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file()}


# ---------------------------------------------------------------------------------------------
# Safe outputs


def test_foreign_files_refuse_the_folder_unless_force(tmp_path: Path):
    scenario = write_yaml(tmp_path / "short.yaml", SHORT)
    out = tmp_path / "out"
    out.mkdir()
    notes = out / "notes.txt"
    notes.write_text("mine, not the tool's\n", encoding="utf-8")
    (out / "data").mkdir()
    (out / "data" / "keep.csv").write_text("1,2\n", encoding="utf-8")
    before = snapshot(out)

    refused = run_ode_cli(scenario, out)
    assert refused.returncode == 2
    lines = refused.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in refused.stderr
    assert "notes.txt" in lines[0] and "--force" in lines[0]
    assert snapshot(out) == before  # nothing written, nothing touched

    forced = run_ode_cli(scenario, out, "--force")
    assert forced.returncode in (0, 1), forced.stderr
    assert (out / "report.json").exists() and (out / "trajectory.npz").exists()
    after = snapshot(out)
    for name, content in before.items():
        assert after[name] == content  # the foreign files are still there, byte for byte
    assert "notes.txt" not in json.loads((out / MANIFEST_NAME).read_text(encoding="utf-8"))


def test_a_second_run_into_the_tools_own_folder_is_allowed(tmp_path: Path):
    scenario = write_yaml(tmp_path / "short.yaml", SHORT)
    out = tmp_path / "out"
    first = run_ode_cli(scenario, out)
    assert first.returncode in (0, 1), first.stderr
    names = {p.name for p in out.iterdir()}
    assert {"report.json", "trajectory.npz", MANIFEST_NAME} <= names
    second = run_ode_cli(scenario, out)
    assert second.returncode == first.returncode, second.stderr
    assert {p.name for p in out.iterdir()} == names


def test_a_rerun_without_plots_leaves_no_png_of_the_earlier_run(tmp_path: Path):
    """A run owns its folder (issue 19): what the earlier run wrote goes, a user's file stays."""
    scenario = write_yaml(tmp_path / "short.yaml", SHORT)
    out = tmp_path / "out"
    with_plots = run_cli("run", str(scenario), "--backend", "ode", "--no-video", "--quiet",
                         "--out", str(out), timeout=300)
    assert with_plots.returncode in (0, 1), with_plots.stderr
    assert sorted(p.name for p in out.glob("*.png"))  # the control: the plots were written
    (out / "notes.txt").write_text("mine", encoding="utf-8")
    again = run_ode_cli(scenario, out, "--force")
    assert again.returncode in (0, 1), again.stderr
    assert list(out.glob("*.png")) == []
    assert OutputDir(out).written() == {"report.json", "trajectory.npz", "report.html"}
    assert (out / "notes.txt").read_text(encoding="utf-8") == "mine"


def test_another_file_with_the_same_name_is_refused_unless_overwrite(tmp_path: Path):
    first, second = tmp_path / "a", tmp_path / "b"
    first.mkdir()
    second.mkdir()
    one = write_yaml(first / "same.yaml", SHORT)
    other = write_yaml(second / "same.yaml", SHORT)  # the same `name: base`
    out = tmp_path / "out"
    assert run_ode_cli(one, out).returncode in (0, 1)
    assert run_ode_cli(one, out).returncode in (0, 1)  # control: the same file reruns
    refused = run_ode_cli(other, out)
    assert refused.returncode == 2
    assert refused.stderr.count("\n") == 1 and str(one) in refused.stderr
    assert "--overwrite" in refused.stderr
    assert json.loads((out / "report.json").read_text())["source"] == str(one)
    assert run_ode_cli(other, out, "--overwrite").returncode in (0, 1)
    assert json.loads((out / "report.json").read_text())["source"] == str(other)


def test_empty_existing_folder_is_fine_and_a_file_as_out_is_refused(tmp_path: Path):
    scenario = write_yaml(tmp_path / "short.yaml", SHORT)
    empty = tmp_path / "empty"
    empty.mkdir()
    assert run_ode_cli(scenario, empty).returncode in (0, 1)
    a_file = tmp_path / "file.txt"
    a_file.write_text("x", encoding="utf-8")
    result = run_ode_cli(scenario, a_file)
    assert result.returncode == 2 and "not a folder" in result.stderr
    assert a_file.read_text(encoding="utf-8") == "x"


def test_a_folder_that_cannot_be_made_is_one_line_exit_2(tmp_path: Path):
    """--out under a file (no folder can be made there): run and compare each say so in one
    line with exit status 2, no traceback; under a folder the same path is made (the
    control)."""
    scenario = write_yaml(tmp_path / "short.yaml", SHORT)
    blocker = tmp_path / "blocker"
    blocker.write_text("x", encoding="utf-8")
    for command in (["run", str(scenario), "--backend", "ode", "--no-video"],
                    ["compare", str(scenario), "--controllers", "lbcs", "--seeds", "0:1",
                     "--backend", "ode"]):
        result = run_cli(*command, "--out", str(blocker / "out"), cwd=tmp_path)
        assert result.returncode == 2, result.stderr
        assert result.stderr.strip().splitlines() == [
            f"error: {blocker / 'out'}: cannot make the folder: Not a directory"]
    made = run_ode_cli(scenario, tmp_path / "parent" / "out")
    assert made.returncode in (0, 1) and (tmp_path / "parent" / "out" / "report.json").is_file()


def test_output_dir_never_deletes_what_it_did_not_write(tmp_path: Path):
    out_path = tmp_path / "out"
    out_path.mkdir()
    (out_path / "foreign.bin").write_bytes(b"\x00\x01")
    with pytest.raises(OutputDirError):
        OutputDir.prepare(out_path)
    out = OutputDir.prepare(out_path, force=True)
    out.file("report.json").write_text("{}", encoding="utf-8")
    assert out.written() == {"report.json"}
    assert (out_path / "foreign.bin").read_bytes() == b"\x00\x01"
    # A corrupt manifest claims nothing (the folder then looks foreign, never the reverse).
    (out_path / MANIFEST_NAME).write_text("{not json", encoding="utf-8")
    assert OutputDir(out_path).written() == set()


@pytest.mark.parametrize("name", ["../../etc", "..", "a/b", "/tmp/x", "名前", "bee🐝", "a\\b",
                                  ".hidden", "x" * 65])
def test_a_scenario_name_cannot_steer_outputs(tmp_path: Path, name: str):
    work = tmp_path / "work"
    work.mkdir()
    scenario = work / "evil.yaml"
    scenario.write_text(yaml.safe_dump({**SHORT, "name": name}, allow_unicode=True),
                        encoding="utf-8")
    before = {p for p in tmp_path.rglob("*")}
    default_out = (REPO / "renders" / name).resolve()
    existed = default_out.exists()
    # Without --out the default is renders/<name>/: refused before anything is made.
    for extra in ([], ["--out", str(work / "out")])[0 if name == "../../etc" else 1:]:
        result = run_cli("run", str(scenario), "--backend", "ode", "--no-video", "--quiet",
                         *extra, timeout=120)
        assert result.returncode == 2, (name, result.stdout, result.stderr)
        line = result.stderr.strip().splitlines()
        assert len(line) == 1 and ": name: " in line[0] and "Traceback" not in result.stderr
    assert {p for p in tmp_path.rglob("*")} == before
    assert default_out.exists() == existed


# ---------------------------------------------------------------------------------------------
# Determinism


def _compare_runs(scenario: Path, tmp_path: Path, backend: str) -> None:
    outs = []
    for k in range(2):
        out = tmp_path / f"{backend}{k}"
        result = run_cli("run", str(scenario), "--backend", backend, "--no-video", "--no-plots",
                         "--quiet", "--out", str(out), timeout=300)
        assert result.returncode in (0, 1), result.stderr
        outs.append(out)
    with np.load(outs[0] / "trajectory.npz") as a, np.load(outs[1] / "trajectory.npz") as b:
        assert sorted(a.files) == sorted(b.files)
        for key in a.files:
            x, y = a[key], b[key]
            assert x.dtype == y.dtype and x.shape == y.shape, key
            assert x.tobytes() == y.tobytes(), f"{backend}: {key} differs between processes"
    reports = [json.loads((out / "report.json").read_text(encoding="utf-8")) for out in outs]
    for report in reports:
        report.pop("timing")
    assert reports[0] == reports[1]


def test_two_processes_write_identical_ode_runs(tmp_path: Path):
    scenario = write_yaml(tmp_path / "det.yaml", {**BASE, "time": {"duration": 2, "dt": 0.01}})
    _compare_runs(scenario, tmp_path, "ode")


def test_two_processes_write_identical_mujoco_runs(tmp_path: Path):
    scenario = write_yaml(tmp_path / "det.yaml", {**BASE, "time": {"duration": 2, "dt": 0.01}})
    _compare_runs(scenario, tmp_path, "mujoco")


SWARM_DIGEST = """
import hashlib, sys
from lbcs_mujoco.scenario.spec import load_scenario
s = load_scenario(sys.argv[1])
print(hashlib.sha256(s.boids.start.tobytes()).hexdigest(), s.boids.count)
"""


def test_generated_swarms_depend_only_on_the_seed_across_processes(tmp_path: Path):
    """Key order in the file and the process (hash seed) do not change a generated swarm."""
    forward = write_yaml(tmp_path / "forward.yaml", BASE)
    swarm = dict(reversed(list(BASE["swarms"][0].items())))
    backward_raw = dict(reversed(list({**BASE, "swarms": [swarm]}.items())))
    backward = tmp_path / "backward.yaml"
    backward.write_text(yaml.safe_dump(backward_raw, sort_keys=False), encoding="utf-8")
    assert backward.read_text().index("seed") < backward.read_text().index("radius")
    digests = set()
    for path, hash_seed in ((forward, "1"), (backward, "2"), (forward, "3")):
        result = subprocess.run([sys.executable, "-c", SWARM_DIGEST, str(path)], cwd=REPO,
                                capture_output=True, text=True, timeout=120,
                                env={**os.environ, "PYTHONHASHSEED": hash_seed})
        assert result.returncode == 0, result.stderr
        digests.add(result.stdout.strip())
    assert len(digests) == 1
    other_seed = write_yaml(tmp_path / "seed2.yaml",
                            {**BASE, "swarms": [{**BASE["swarms"][0], "seed": 2}]})
    result = subprocess.run([sys.executable, "-c", SWARM_DIGEST, str(other_seed)], cwd=REPO,
                            capture_output=True, text=True, timeout=120)
    assert result.stdout.strip() not in digests  # negative control: the seed does matter


# ---------------------------------------------------------------------------------------------
# Soak (slow): memory flat and per-step cost constant over a long run


@pytest.mark.slow
def test_soak_memory_and_step_cost_stay_flat(tmp_path: Path):
    out = tmp_path / "soak.json"
    result = subprocess.run([sys.executable, str(REPO / "benchmarks" / "soak.py"), str(out),
                             "--factor", "1.5"], cwd=REPO, capture_output=True, text=True,
                            timeout=3600)
    assert result.returncode == 0, result.stderr
    soak = json.loads(out.read_text(encoding="utf-8"))
    assert soak["steps_done"] == soak["steps"]
    assert soak["peak_rss_growth_10_to_100_mb"] < 50, soak["rss"]
    assert soak["last_over_first"] < 2, (soak["per_step_ms_first"], soak["per_step_ms_last"])
