"""Safe output files: atomic writes and an output folder the tool owns (docs/outputs.md).

    out = OutputDir.prepare("renders/paper", force=False)   # refuses a folder of foreign files
    atomic_write_json(out.path / "report.json", report)

Every file is written under a temporary name in the same folder and renamed into place, so a
killed process never leaves a truncated file under a final name. A folder is ours when it is
new, empty, or holds only names the tool writes (`MANIFEST_NAME` lists what it wrote there);
anything else is refused unless `force`. The tool never deletes a file it did not write.

A run owns its folder: before writing, it removes what an earlier run wrote there
(`start_over`, every name the manifest lists), so a rerun with fewer outputs (`--no-plots`)
leaves none of the earlier run's files beside its report. `earlier_source` says which
scenario file the earlier run came from, so the command line can refuse to replace the outputs
of another file that has the same `name:` (exit 2 unless `--overwrite`).
"""

from __future__ import annotations

import io
import json
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

MANIFEST_NAME = ".lbcs_mujoco_outputs.json"


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


_FILE_MODE = 0o666 & ~_umask()  # what open() would give; mkstemp alone gives 0600


class OutputDirError(RuntimeError):
    """The output folder cannot be used: it holds files this tool did not write (refused
    without --force), it is a file, or it cannot be made."""


def _atomic_write_bytes(path: Path, data: bytes) -> None:
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
        os.chmod(tmp, _FILE_MODE)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def atomic_write_json(path: str | Path, payload: Any) -> None:
    text = json.dumps(payload, indent=2, allow_nan=False) + "\n"
    _atomic_write_bytes(Path(path), text.encode("utf-8"))


def atomic_write_npz(path: str | Path, arrays: dict[str, np.ndarray]) -> None:
    """`arrays` as one .npz at `path`, stored without compression: the recorded floats
    compress by 13-20 % only, at 70-300 ms a run folder against 2-9 ms stored."""
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    _atomic_write_bytes(Path(path), buffer.getvalue())


def atomic_write_file(path: str | Path, writer: Any, suffix: str = "") -> None:
    """Call `writer(tmp_path)` to write a file (video, PNG), then rename it into `path`."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=suffix or path.suffix,
                               dir=path.parent)
    os.close(fd)
    try:
        writer(Path(tmp))
        os.chmod(tmp, _FILE_MODE)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


class OutputDir:
    """A folder the tool may write into; records the names it wrote in a manifest."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._manifest = path / MANIFEST_NAME

    @classmethod
    def prepare(cls, path: str | Path, force: bool = False) -> OutputDir:
        path = Path(path)
        if path.exists() and not path.is_dir():
            raise OutputDirError(f"{path}: exists and is not a folder")
        out = cls(path)
        if path.is_dir() and not force:
            ours = out.written()
            foreign = sorted(p.name for p in path.iterdir()
                             if p.name != MANIFEST_NAME and p.name not in ours
                             and not (p.name.startswith(".") and p.name.endswith(".tmp")))
            if foreign:
                shown = ", ".join(foreign[:3]) + (", ..." if len(foreign) > 3 else "")
                raise OutputDirError(f"{path}: holds files this tool did not write ({shown});"
                                     " choose another --out or pass --force")
        try:
            path.mkdir(parents=True, exist_ok=True)
        except OSError as err:  # a missing or read-only parent, a full disk
            raise OutputDirError(f"{path}: cannot make the folder: "
                                 f"{err.strerror or type(err).__name__}") from None
        return out

    def start_over(self) -> None:
        """Remove every file an earlier run wrote here (the manifest's names) and empty the
        manifest; files this tool did not write stay."""
        for name in sorted(self.written()):
            if Path(name).name == name and name != MANIFEST_NAME:  # never outside the folder
                (self.path / name).unlink(missing_ok=True)
        atomic_write_json(self._manifest, [])

    def earlier_source(self) -> str | None:
        """The scenario file of the run whose report.json is here (None: no report)."""
        if "report.json" not in self.written():
            return None
        try:
            report = json.loads((self.path / "report.json").read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return None
        return report.get("source") if isinstance(report, dict) else None

    def written(self) -> set[str]:
        try:
            return set(json.loads(self._manifest.read_text(encoding="utf-8")))
        except (FileNotFoundError, ValueError, TypeError):
            return set()

    def claim(self, *names: str) -> None:
        """Note in the manifest that the tool writes these names (before writing them)."""
        atomic_write_json(self._manifest, sorted(self.written() | set(names)))

    def file(self, name: str) -> Path:
        self.claim(name)
        return self.path / name
