"""A study's rows on disk: a CSV appended and fsynced row by row, resumable, keyed by identity.

    store = RowStore(folder / "sweep.csv", header, key=(("point", int), ("seed", int)))
    store.load()                 # the complete rows already there (a torn last line dropped)
    store.open()
    store.append(row)            # flushed and fsynced: a kill loses at most the row in flight
    store.finish()               # every row, sorted by key, written atomically

A row's identity is its key columns, parsed with their types (so the sweep's seeds sort as
numbers); the store knows nothing else about a study. `fingerprint(spec)` names what a study
is (scenario text, options, columns) so that a rerun tells the same study from another one
written into the same folder (`holds_other_study`).
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import os
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from ..outputs import atomic_write_file
from .errors import StudyError

KeyColumns = Sequence[tuple[str, Callable[[str], Any]]]


def fingerprint(spec: Mapping[str, Any]) -> str:
    """sha256 of the spec as sorted JSON: equal exactly when the specs are."""
    return hashlib.sha256(json.dumps(spec, sort_keys=True).encode("utf-8")).hexdigest()


def holds_other_study(folder: Path, csv_name: str, spec_name: str, fingerprint: str) -> bool:
    """True when `folder` holds rows (`csv_name`) of a study whose `spec_name` JSON has
    another fingerprint, or none that can be read (rows that do not belong)."""
    if not (folder / csv_name).exists():
        return False
    try:
        spec = json.loads((folder / spec_name).read_text(encoding="utf-8"))
        return spec.get("fingerprint") != fingerprint
    except (OSError, ValueError, AttributeError):
        return True


class RowStore:
    """One CSV of rows with a fixed header; `rows` maps each row's key to its cells."""

    def __init__(self, path: Path, header: Sequence[str], key: KeyColumns) -> None:
        self.path = path
        self.header = list(header)
        self.key = tuple(key)
        self.rows: dict[tuple, dict[str, str]] = {}
        self._handle: Any = None
        self._writer: Any = None

    def key_of(self, row: Mapping[str, Any]) -> tuple:
        """The identity of a row (or of a task holding the same key entries)."""
        return tuple(parse(str(row[name])) for name, parse in self.key)

    def load(self) -> None:
        """Keep the complete rows already on disk (a torn last line is dropped)."""
        if not self.path.exists():
            return
        text = self.path.read_text(encoding="utf-8")
        if text and not text.endswith("\n"):
            text = text[:text.rfind("\n") + 1]
        reader = csv.reader(io.StringIO(text))
        header = next(reader, None)
        if header is None:
            return
        if header != self.header:
            raise StudyError(f"{self.path}: its columns differ from this study's; choose "
                             "another --out or pass --force to start over")
        for cells in reader:
            if len(cells) != len(header):
                continue
            row = dict(zip(header, cells, strict=True))
            try:
                key = self.key_of(row)
            except ValueError:
                continue
            self.rows[key] = row

    def open(self) -> None:
        """Rewrite what was kept (atomically, sorted), then append from there."""
        self._write_all()
        self._handle = open(self.path, "a", encoding="utf-8", newline="")  # noqa: SIM115
        self._writer = csv.writer(self._handle, lineterminator="\n")

    def append(self, row: Mapping[str, str]) -> None:
        """Add one row (missing cells are empty) and make it durable before returning."""
        key = self.key_of(row)
        self.rows[key] = {name: row.get(name, "") for name in self.header}
        self._writer.writerow([self.rows[key][name] for name in self.header])
        self._handle.flush()
        os.fsync(self._handle.fileno())

    def close(self) -> None:
        """Close the append handle (the file stays in completion order until `finish`)."""
        if self._handle is not None:
            self._handle.close()
            self._handle = None

    def finish(self) -> None:
        """The final CSV: sorted by key, written atomically."""
        self.close()
        self._write_all()

    def _write_all(self) -> None:
        buffer = io.StringIO()
        writer = csv.writer(buffer, lineterminator="\n")
        writer.writerow(self.header)
        for key in sorted(self.rows):
            writer.writerow([self.rows[key].get(name, "") for name in self.header])

        def write(tmp: Path) -> None:
            with open(tmp, "w", encoding="utf-8", newline="") as handle:
                handle.write(buffer.getvalue())
                handle.flush()
                os.fsync(handle.fileno())

        atomic_write_file(self.path, write)
