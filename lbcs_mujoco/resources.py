"""Files that ship inside the package (the car MJCF, the bundled scenarios); where outputs go.

    car_xml_path()                  # .../models/car.xml
    bundled_scenarios()             # {"paper": Path, "challenge/head_on": Path, ...}
    resolve_scenario("paper")       # a file if there is one, else the bundled scenario "paper"
    default_output_root()           # renders/ under the current directory

The repository keeps `models/` and `scenarios/` top-level; pyproject.toml maps them into the
package as `lbcs_mujoco.models` and `lbcs_mujoco.scenarios`, and they are found here through
`importlib.resources`, never relative to the source tree or the working directory, so an
editable install and a wheel both work from any directory. A scenario's name is its path inside
the bundled folder without `.yaml` (`paper`, `challenge/head_on`).

A packaged file that cannot be found (a broken install) raises PackageDataError and a name
that is neither a file nor a bundled scenario raises ScenarioError: one line each, exit 2.
"""

from __future__ import annotations

import importlib.metadata
import importlib.resources
from pathlib import Path

from .errors import ScenarioError

MODELS_PACKAGE = "lbcs_mujoco.models"
SCENARIOS_PACKAGE = "lbcs_mujoco.scenarios"
DOCS_PACKAGE = "lbcs_mujoco.docs"
SUFFIX = ".yaml"


class PackageDataError(Exception):
    """A file that ships with lbcs_mujoco is not where the install put it (exit 2)."""


def package_version() -> str:
    """The installed version of lbcs_mujoco, from its package metadata."""
    try:
        return importlib.metadata.version("lbcs_mujoco")
    except importlib.metadata.PackageNotFoundError:
        raise PackageDataError("lbcs_mujoco: no package metadata (not installed: "
                                 "pip install the package)") from None


def package_folder(package: str) -> Path:
    """The folder of a data subpackage (`lbcs_mujoco.models`, `lbcs_mujoco.scenarios`)."""
    try:
        folder = importlib.resources.files(package)
    except ModuleNotFoundError:
        raise PackageDataError(f"{package}: not installed with lbcs_mujoco (reinstall the "
                                 "package: pip install lbcs_mujoco)") from None
    if not isinstance(folder, Path) or not folder.is_dir():
        raise PackageDataError(f"{package}: {folder} is not a folder on the file system "
                                 "(install lbcs_mujoco unzipped)")
    return folder


def docs_folder() -> Path:
    """The folder of the Markdown documentation that ships with lbcs_mujoco (docs/)."""
    return package_folder(DOCS_PACKAGE)


def car_xml_path() -> Path:
    """The one-car MJCF template, `models/car.xml`."""
    path = package_folder(MODELS_PACKAGE) / "car.xml"
    if not path.is_file():
        raise PackageDataError(f"{path}: the car model that ships with lbcs_mujoco is "
                                 "missing (reinstall the package)")
    return path


def scenario_files(folder: Path) -> dict[str, Path]:
    """Every `*.yaml` under `folder`, subfolders too, by name (`challenge/head_on`), sorted."""
    files = (path for path in folder.rglob(f"*{SUFFIX}") if path.is_file())
    named = {path.relative_to(folder).with_suffix("").as_posix(): path for path in files}
    return dict(sorted(named.items()))


def bundled_scenario_folder() -> Path:
    """The folder of the scenarios that ship with lbcs_mujoco."""
    return package_folder(SCENARIOS_PACKAGE)


def bundled_scenarios() -> dict[str, Path]:
    """The bundled scenarios by name; PackageDataError if none ships."""
    folder = bundled_scenario_folder()
    found = scenario_files(folder)
    if not found:
        raise PackageDataError(f"{folder}: no bundled scenarios (*{SUFFIX}) found "
                                 "(reinstall lbcs_mujoco)")
    return found


def resolve_scenario(name_or_path: str | Path) -> Path:
    """An existing file as given, else the bundled scenario of that name (`paper`,
    `challenge/head_on`, with or without `.yaml`); ScenarioError listing the names if neither.

    A path that exists but is no file (a folder) is returned as given, so the loader says why.
    """
    path = Path(name_or_path)
    if path.is_file():
        return path
    bundled = bundled_scenarios()
    name = str(name_or_path).removesuffix(SUFFIX)
    if name in bundled:
        return bundled[name]
    if path.exists():
        return path
    raise ScenarioError(str(name_or_path), "", "no such file, and no bundled scenario of that "
                        f"name (bundled: {', '.join(bundled)})")


def default_output_root() -> Path:
    """Where `run` writes without `--out`: `renders/` under the current working directory."""
    return Path.cwd() / "renders"
