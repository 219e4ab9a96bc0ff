"""Packaging (issue 15): a wheel works from any directory, bundled scenarios by name, progress
bars only on a terminal, one-line errors for what cannot be found."""

from __future__ import annotations

import fcntl
import importlib.metadata
import os
import pty
import shutil
import struct
import subprocess
import sys
import sysconfig
import termios
import tomllib
from pathlib import Path

import pytest
import yaml
from conftest import REPO, run_cli, write_yaml

from lbcs_mujoco.resources import resolve_scenario, scenario_files

BUNDLED = sorted(path.stem for path in (REPO / "scenarios").glob("*.yaml"))
PYPROJECT = tomllib.loads((REPO / "pyproject.toml").read_text(encoding="utf-8"))


def short_single_car() -> dict:
    """single_car from 3 units before its target: passes in 6 simulated seconds on both backends."""
    raw = yaml.safe_load((REPO / "scenarios" / "single_car.yaml").read_text(encoding="utf-8"))
    raw["name"] = "short"
    raw["time"]["duration"] = 6
    raw["cars"][0]["start"] = [25, 10, 0.0]
    raw["cars"][0]["gains"]["delta"] = [4, 2]
    return raw


def test_every_subpackage_ships():
    listed = set(PYPROJECT["tool"]["setuptools"]["packages"])
    on_disk = {".".join(init.parent.relative_to(REPO).parts)
               for init in (REPO / "lbcs_mujoco").rglob("__init__.py")
               if "__pycache__" not in init.parts}
    assert on_disk <= listed, f"add to [tool.setuptools] packages: {sorted(on_disk - listed)}"
    assert {"lbcs_mujoco.models", "lbcs_mujoco.scenarios"} <= listed


def test_scenario_names_include_subfolders(tmp_path: Path):
    (tmp_path / "challenge").mkdir()
    for name in ("b.yaml", "challenge/head_on.yaml", "notes.txt"):
        (tmp_path / name).write_text("{}", encoding="utf-8")
    assert scenario_files(tmp_path) == {"b": tmp_path / "b.yaml",
                                        "challenge/head_on": tmp_path / "challenge/head_on.yaml"}


def test_a_name_and_its_path_resolve_to_the_same_file(tmp_path: Path,
                                                      monkeypatch: pytest.MonkeyPatch):
    monkeypatch.chdir(REPO)
    by_path = resolve_scenario("scenarios/paper.yaml")
    assert by_path == Path("scenarios/paper.yaml")
    for name in ("paper", "paper.yaml"):
        assert resolve_scenario(name).resolve() == by_path.resolve()
    monkeypatch.chdir(tmp_path)  # from elsewhere the name still finds it; a file there wins
    assert resolve_scenario("paper").resolve() == (REPO / "scenarios" / "paper.yaml").resolve()
    (tmp_path / "paper.yaml").write_text("{}", encoding="utf-8")
    assert resolve_scenario("paper.yaml") == Path("paper.yaml")


@pytest.mark.parametrize("command", [["run", "no_such_scenario", "--no-video"],
                                     ["validate", "no_such_scenario"],
                                     ["model", "no_such_scenario", "-o", "x.xml"]])
def test_a_missing_bundled_name_is_one_line(tmp_path: Path, command: list[str]):
    result = run_cli(*command, cwd=tmp_path, timeout=120)
    assert result.returncode == 2, result.stdout + result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in result.stderr, result.stderr
    assert "no_such_scenario" in lines[0] and all(name in lines[0] for name in BUNDLED)
    assert list(tmp_path.iterdir()) == []


def test_list_and_version_from_another_directory(tmp_path: Path):
    listing = run_cli("list", cwd=tmp_path, timeout=120)
    assert listing.returncode == 0, listing.stderr
    assert all(f"{name}.yaml " in listing.stdout for name in BUNDLED), listing.stdout
    version = run_cli("--version", cwd=tmp_path, timeout=120)
    assert version.returncode == 0 and version.stdout.split() == [
        "lbcs_mujoco", importlib.metadata.version("lbcs_mujoco")]


def run_raw(command: list[str | Path], cwd: Path, env: dict | None = None) -> tuple[int, str, str]:
    """(exit status, stdout, stderr) as written: text=True would turn each \\r into \\n."""
    result = subprocess.run(command, cwd=cwd, env=env, capture_output=True, timeout=600)
    return result.returncode, result.stdout.decode(), result.stderr.decode()


def run_on_a_terminal(args: list[str], cwd: Path) -> str:
    """Run the CLI with stderr on an 80-column pseudo-terminal (a new one has 0 columns, where
    tqdm draws nothing); what it wrote there, read while it runs."""
    leader, follower = pty.openpty()
    fcntl.ioctl(follower, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 80, 0, 0))
    proc = subprocess.Popen([sys.executable, "-m", "lbcs_mujoco", *args], cwd=cwd,
                            stdout=subprocess.DEVNULL, stderr=follower)
    os.close(follower)
    chunks = []
    try:
        while True:
            try:
                chunk = os.read(leader, 65536)
            except OSError:  # EIO: every writer has closed the terminal
                break
            if not chunk:
                break
            chunks.append(chunk)
        proc.wait(timeout=120)
    finally:
        proc.kill()
        os.close(leader)
    return b"".join(chunks).decode("utf-8", "replace")


def test_progress_bars_only_on_a_terminal(tmp_path: Path):
    scenario = write_yaml(tmp_path / "short.yaml", short_single_car())
    args = ["run", str(scenario), "--backend", "ode", "--no-video", "--no-plots", "--force"]
    cli = [sys.executable, "-m", "lbcs_mujoco", *args]
    status, stdout, stderr = run_raw([*cli, "--out", tmp_path / "piped"], tmp_path)
    assert status == 0, stdout + stderr
    assert "\r" not in stderr and "short [ode]" not in stderr, stderr
    assert f"scenario: {scenario}\n" in stdout
    status, _, stderr = run_raw([*cli, "--out", tmp_path / "forced", "--progress"], tmp_path)
    assert status == 0 and "\rshort [ode]" in stderr, stderr
    on_a_terminal = run_on_a_terminal([*args, "--out", str(tmp_path / "tty")], tmp_path)
    assert "short [ode]" in on_a_terminal, on_a_terminal
    quiet = run_on_a_terminal([*args, "--out", str(tmp_path / "quiet"), "--quiet"], tmp_path)
    assert "short [ode]" not in quiet, quiet


# ---------------------------------------------------------------------------------------------
# A regular (non-editable) install, used from a directory outside the repository


def build_wheel(tmp_path: Path) -> Path:
    """The wheel of a copy of the source tree (so no build files land in the checkout), with a
    nested scenario `probe/nested/short.yaml` added to check that subfolders ship."""
    source = tmp_path / "source"
    ignore = shutil.ignore_patterns("__pycache__", "*.egg-info")
    for name in ("lbcs_mujoco", "models", "scenarios", "docs"):
        shutil.copytree(REPO / name, source / name, ignore=ignore)
    for name in ("pyproject.toml", "README.md"):
        shutil.copy2(REPO / name, source / name)
    (source / "scenarios" / "probe" / "nested").mkdir(parents=True)
    write_yaml(source / "scenarios" / "probe" / "nested" / "short.yaml", short_single_car())
    dist = tmp_path / "dist"
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--quiet", "-w", str(dist),
                    str(source)], check=True, timeout=600, capture_output=True)
    (wheel,) = dist.glob("lbcs_mujoco-*.whl")
    return wheel


def fresh_venv(tmp_path: Path, wheel: Path) -> Path:
    """A new venv holding the wheel (no deps); the dependencies come from this test's venv
    through a .pth (its own .pth files, the editable install among them, are not read)."""
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True,
                   timeout=300)
    python = venv / "bin" / "python"
    site = subprocess.run([python, "-c", "import sysconfig; print(sysconfig.get_paths()"
                           "['purelib'])"], check=True, capture_output=True, text=True).stdout
    ours = {sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]}
    (Path(site.strip()) / "_test_dependencies.pth").write_text("\n".join(sorted(ours)) + "\n")
    subprocess.run([sys.executable, "-m", "pip", "--python", str(python), "install", "--no-deps",
                    "--no-index", "--quiet", str(wheel)], check=True, timeout=600,
                   capture_output=True)
    return python


@pytest.mark.slow
def test_a_wheel_works_from_any_directory(tmp_path: Path):
    wheel = build_wheel(tmp_path)
    python = fresh_venv(tmp_path, wheel)
    venv = python.parents[1]
    work = tmp_path / "work"
    work.mkdir()
    assert REPO.resolve() not in work.resolve().parents
    env = {key: value for key, value in os.environ.items() if key != "PYTHONPATH"}

    def cli(*args: str) -> tuple[int, str, str]:
        return run_raw([python, "-m", "lbcs_mujoco", *args], work, env)

    where = subprocess.run(
        [python, "-c", "import importlib.resources as r, lbcs_mujoco; print(lbcs_mujoco.__file__);"
         " print(r.files('lbcs_mujoco.scenarios')); print(r.files('lbcs_mujoco.models'))"],
        cwd=work, env=env, capture_output=True, text=True, check=True).stdout.split()
    assert all(Path(path).is_relative_to(venv) for path in where), where
    package = Path(where[0]).parent

    def ok(*args: str) -> str:
        status, stdout, stderr = cli(*args)
        assert status == 0, (args, stdout, stderr)
        assert "\r" not in stderr, (args, stderr)  # a pipe: no progress bars
        return stdout

    assert ok("--version").split() == ["lbcs_mujoco", PYPROJECT["project"]["version"]]
    listing = ok("list")
    assert str(package / "scenarios") in listing
    assert all(f"{name}.yaml " in listing for name in BUNDLED) and "probe/nested/short" in listing
    assert f"{package / 'scenarios' / 'paper.yaml'}: ok" in ok("validate", "paper")
    write_yaml(work / "short.yaml", short_single_car())
    assert ok("validate", "short.yaml").startswith("short.yaml: ok")

    run = ok("run", "single_car", "--backend", "ode", "--no-video")
    assert f"scenario: {package / 'scenarios' / 'single_car.yaml'}\n" in run
    assert (work / "renders" / "single_car" / "report.json").is_file()
    assert (work / "renders" / "single_car" / "topview.png").is_file()
    assert "scenario: short.yaml\n" in ok("run", "short.yaml", "--no-video")  # MuJoCo
    assert (work / "renders" / "short" / "report.json").is_file()
    nested = ok("run", "probe/nested/short", "--backend", "ode", "--no-video", "--no-plots",
                "--out", "nested")
    assert f"scenario: {package / 'scenarios' / 'probe' / 'nested' / 'short.yaml'}" in nested
    docs = ok("docs")  # the docs ship in the wheel, and the installed copy says where
    assert docs.startswith(f"{package / 'docs'}: ") and "math.md" in docs
    assert (package / "docs" / "math.md").is_file()
    assert "bench" not in ok("--help")  # no benchmark scripts in a wheel: hidden
    status, _, stderr = cli("bench")
    assert status == 2 and "source checkout" in stderr
    ok("model", "single_car", "-o", "x.xml")
    assert "<mujoco" in (work / "x.xml").read_text(encoding="utf-8")

    # A broken install: one line, exit 2, never a traceback.
    (package / "models" / "car.xml").unlink()
    shutil.rmtree(package / "scenarios")
    for args, missing in ((("model", "short.yaml", "-o", "y.xml"), "car.xml"),
                          (("list",), "lbcs_mujoco.scenarios")):
        status, stdout, stderr = cli(*args)
        assert status == 2, (args, stdout, stderr)
        lines = stderr.strip().splitlines()
        assert len(lines) == 1 and missing in lines[0] and "Traceback" not in stderr, lines


def test_every_page_template_and_script_ships():
    """The wheel holds every file the pages read (templates, style, the pages' scripts)."""
    from fnmatch import fnmatch

    patterns = PYPROJECT["tool"]["setuptools"]["package-data"]["lbcs_mujoco.report.pages"]
    folder = REPO / "lbcs_mujoco" / "report" / "pages"
    shipped = [path.relative_to(folder).as_posix() for path in (folder / "templates").iterdir()]
    assert {"templates/explore.js", "templates/table.js", "templates/run.html"} <= set(shipped)
    assert all(any(fnmatch(name, p) for p in patterns) for name in shipped), shipped
    # Negative control: a file of another kind there would not ship.
    assert not any(fnmatch("templates/notes.txt", p) for p in patterns)
