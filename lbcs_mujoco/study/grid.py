"""The grid of a study: key-path edits of a raw scenario dict, seeds, seeded swarms and jitter.

    varies = [parse_vary("cars[0].gains.delta=3,10")]
    for values, raw in grid_points(raw, varies, "f.yaml", "tiny"):   # the full product
        seeded, redraws = seeded_raw(raw, seed=4, jitter=0.5, source="f.yaml")  # seeding.py

- `--vary KEY=V1,V2,...` edits a key path of the raw YAML dict (`cars[0].gains.delta`,
  `swarms[0].count`, `time.duration`); missing mappings on the way are created, so a key the
  file leaves at its default can be varied. The values are read as one YAML flow sequence
  (`start=[8,10,0],[9,10,0]` gives two lists).
- Seeds and jitter are the scenario's (scenario/seeding.py): every run of a study under seed
  `s` meets the swarms and start `seeded_raw` draws for it.
- `parse_controllers("lbcs,cbf")` and `with_controller(raw, kind, mapping)`: the controller
  axis of compare and robustness (the kind's default parameters unless the file names it).
"""

from __future__ import annotations

import copy
import itertools
import json
import re
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import yaml

from ..errors import ScenarioError
from ..scenario.kinds import KINDS, VARIANTS
from .errors import StudyError

KeyPath = tuple[str | int, ...]

_TOKEN = re.compile(r"([A-Za-z_][A-Za-z0-9_]*)|\[(\d+)\]")


@dataclass(frozen=True)
class Vary:
    """One `--vary`: the key path as text and as tokens, and its values."""

    key: str
    tokens: KeyPath
    values: tuple[Any, ...]


# ---------------------------------------------------------------------------------------------
# Key paths and --vary


def parse_key_path(text: str) -> KeyPath:
    """`cars[0].gains.delta` -> ("cars", 0, "gains", "delta")."""
    tokens: list[str | int] = []
    pos = 0
    expect_name = True
    while pos < len(text):
        if not expect_name and text[pos] == ".":
            pos += 1
            expect_name = True
            continue
        match = _TOKEN.match(text, pos)
        if match is None or (expect_name and match.group(1) is None) or (
                not expect_name and match.group(2) is None):
            raise StudyError(f"--vary {text!r}: not a key path (like cars[0].gains.delta)")
        tokens.append(match.group(1) if match.group(1) is not None else int(match.group(2)))
        pos = match.end()
        expect_name = False
    if not tokens or expect_name:
        raise StudyError(f"--vary {text!r}: not a key path (like cars[0].gains.delta)")
    return tuple(tokens)


def format_key_path(tokens: Sequence[str | int]) -> str:
    """("cars", 0, "gains") -> `cars[0].gains` (the inverse of parse_key_path)."""
    text = ""
    for token in tokens:
        text += f"[{token}]" if isinstance(token, int) else (f".{token}" if text else token)
    return text


def set_key_path(raw: Any, tokens: Sequence[str | int], value: Any, source: str) -> None:
    """Set `raw[...]` at the key path, creating missing mappings (not list entries)."""
    node = raw
    for depth, token in enumerate(tokens):
        here = format_key_path(tokens[:depth + 1])
        last = depth == len(tokens) - 1
        if isinstance(token, int):
            if not isinstance(node, list):
                raise ScenarioError(source, format_key_path(tokens[:depth]) or "(top level)",
                                    f"expected a list to index with [{token}], got "
                                    f"{_kind(node)}")
            if token >= len(node):
                entries = f"{len(node)} entr{'y' if len(node) == 1 else 'ies'}"
                raise ScenarioError(source, here, f"no such index "
                                    f"({format_key_path(tokens[:depth])} has {entries})")
        else:
            if not isinstance(node, dict):
                raise ScenarioError(source, format_key_path(tokens[:depth]) or "(top level)",
                                    f"expected a mapping to hold {token!r}, got {_kind(node)}")
            if not last and token not in node:
                if isinstance(tokens[depth + 1], int):
                    raise ScenarioError(source, format_key_path(tokens[:depth + 2]),
                                        f"no such index (the file has no {here})")
                node[token] = {}
        if last:
            node[token] = copy.deepcopy(value)
        else:
            node = node[token]


def parse_vary(text: str) -> Vary:
    """`KEY=V1,V2,...` -> the key path and its values (read with yaml.safe_load)."""
    key, sep, values_text = text.partition("=")
    key = key.strip()
    if not sep or not key:
        raise StudyError(f"--vary {text!r}: expected KEY=V1,V2,...")
    tokens = parse_key_path(key)
    try:
        values = yaml.safe_load(f"[{values_text}]")
    except (yaml.YAMLError, ValueError, TypeError, AttributeError, OverflowError, IndexError,
            KeyError, RecursionError) as err:  # PyYAML raises these for impossible scalars
        first = (str(err).strip().splitlines() or [type(err).__name__])[0][:200]
        raise StudyError(f"--vary {text!r}: values are not YAML ({first})") from None
    if not isinstance(values, list) or not values or values_text.strip() == "":
        raise StudyError(f"--vary {text!r}: no values after '='")
    shown = [value_text(v) for v in values]
    for i, item in enumerate(shown):
        if shown.index(item) != i:
            raise StudyError(f"--vary {text!r}: value {item} listed twice")
    return Vary(format_key_path(tokens), tokens, tuple(values))


def value_text(value: Any) -> str:
    """How a varied value appears in a CSV and a summary (stable, one line)."""
    if isinstance(value, str):
        return value
    return json.dumps(value, separators=(", ", ": "), default=str)  # a date, say, as text


def grid_points(raw: dict, varies: Sequence[Vary], source: str,
                name: str) -> Iterator[tuple[dict[str, str], dict]]:
    """The full product of `varies` over `raw`, point by point: {key: value text} and the
    edited copy (named `name` where the file has no name), for the caller to validate."""
    keys = [v.key for v in varies]
    for i, key in enumerate(keys):
        if keys.index(key) != i:
            raise StudyError(f"--vary {key}: given twice")
    for combo in itertools.product(*[v.values for v in varies]):
        edited = copy.deepcopy(raw)
        for vary, value in zip(varies, combo, strict=True):
            set_key_path(edited, vary.tokens, value, source)
        edited.setdefault("name", name)
        yield {v.key: value_text(x) for v, x in zip(varies, combo, strict=True)}, edited


def parse_seeds(text: str) -> range:
    """`A:B` (half-open) or a single seed `N`."""
    start_text, sep, stop_text = text.partition(":")
    try:
        start = int(start_text)
        stop = int(stop_text) if sep else start + 1
    except ValueError:
        raise StudyError(f"--seeds {text!r}: expected A:B, e.g. 0:100") from None
    if start < 0 or stop <= start:
        raise StudyError(f"--seeds {text!r}: need 0 <= A < B")
    return range(start, stop)


def _kind(value: Any) -> str:
    if value is None:
        return "nothing (null)"
    if isinstance(value, list):
        return f"a list of {len(value)}"
    if isinstance(value, dict):
        return "a mapping"
    return f"{type(value).__name__} {value!r}"[:60]


def parse_controllers(text: str) -> list[str]:
    """`lbcs,cbf,orca,apf,lbcs-robust` -> the kinds and named variants (a kind with one of
    its presets, kinds.VARIANTS), each known and listed once."""
    kinds = [part.strip() for part in text.split(",") if part.strip()]
    if not kinds:
        raise StudyError(f"--controllers {text!r}: expected kinds such as lbcs,cbf,orca,apf")
    known = (*KINDS, *VARIANTS)
    for i, kind in enumerate(kinds):
        if kind not in known:
            raise StudyError(f"--controllers: unknown kind {kind!r} (expected one of "
                             f"{', '.join(known)})")
        if kinds.index(kind) != i:
            raise StudyError(f"--controllers: {kind} listed twice")
    return kinds


def with_controller(raw: dict, kind: str, mapping: str | None = None) -> dict:
    """A copy of the raw scenario driven by `kind`: its parameters are kept when the file
    names that kind, else the kind's defaults; a variant (`lbcs-robust`) is its kind with
    `params: {preset: ...}` alone; `mapping` replaces the file's."""
    edited = copy.deepcopy(raw)
    section = dict(edited.get("controller") or {})
    if kind in VARIANTS:
        kind, preset = VARIANTS[kind]
        section["params"] = {"preset": preset}
    elif section.get("kind", "lbcs") != kind:
        section.pop("params", None)
    section["kind"] = kind
    edited["controller"] = section
    if mapping:
        edited["mapping"] = mapping
    return edited
