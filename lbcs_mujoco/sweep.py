"""Monte-Carlo sweeps: one scenario, a grid of key-path edits, many seeds (issue 6).

    python -m lbcs_mujoco sweep scenarios/single_car.yaml --seeds 0:100 \\
        --vary cars[0].gains.delta=3,10 --backend ode --workers 2
    python -m lbcs_mujoco sweep ... --engine ray --ray-address ray://head:10001

Every run depends only on its fully specified raw scenario dict and its seed, never on the
engine or the worker count:

- `--vary KEY=V1,V2,...` edits a key path of the raw YAML dict (`cars[0].gains.delta`,
  `swarms[0].count`, `time.duration`); missing mappings on the way are created, so a key the
  file leaves at its default can be varied. The values are read as one YAML flow sequence
  (`start=[8,10,0],[9,10,0]` gives two lists). The sweep is the full grid times the seeds.
- Seed `s` regenerates every generated swarm `i` (count/center/spread/seed) with the seed
  `SeedSequence([s, i, own_seed]).generate_state(1)[0]`, and `--jitter R` moves each car's
  start x, y uniformly within a disk of radius R. If that start is invalid (a boid on a car,
  a car in a wall margin), the draw is repeated with `[s, i, own_seed, attempt]` (and the
  jitter stream's attempt), so every seed yields a valid start, deterministically.
- Every grid point and every (grid point, seed) scenario is validated before anything runs;
  bad key paths or values exit 2 with the same one-line message as `validate`.

Outputs in `--out DIR` (default `renders/<name>/sweep/`): `sweep.csv` (one row per run,
appended and fsynced as runs finish, sorted by grid point and seed when the sweep completes;
`wall_s` is the last column and the only one that depends on the machine), `sweep.json` (what
the sweep is, so a rerun can tell it is the same sweep), `summary.json` (per grid point: the
success rate and its 95 % Wilson interval, collision rate, quantiles of time to target and
min clearance) and PNG plots. Rerunning the same command resumes: rows already in the CSV
are kept and only missing runs run.
"""

from __future__ import annotations

import argparse
import copy
import csv
import hashlib
import io
import itertools
import json
import math
import os
import re
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from .errors import EXIT_BAD_INPUT, EXIT_FAILED, EXIT_OK, EXIT_SIGNAL, ScenarioError
from .outputs import OutputDir, OutputDirError, atomic_write_file, atomic_write_json
from .scenario import Scenario, parse_scenario, read_scenario_text, scenario_from_dict
from .signals import SignalFlag

REPO_ROOT = Path(__file__).resolve().parents[1]
CSV_NAME, SPEC_NAME, SUMMARY_NAME = "sweep.csv", "sweep.json", "summary.json"
HIST_NAME = "min_clearance_hist.png"
SPEC_VERSION = 1
MAX_REDRAWS = 50
JITTER_STREAM = 0x6A177E5  # separates the jitter RNG stream from the swarm seeds
WILSON_Z95 = 1.959963984540054
QUANTILES = (0.05, 0.5, 0.95)
CAR_FIELDS = ("reached", "time_to_target", "min_clearance_boids", "min_clearance_cars",
              "min_clearance_walls")


class SweepError(Exception):
    """Bad sweep options (not a scenario key): exit 2 with one line."""


# ---------------------------------------------------------------------------------------------
# Key paths


_TOKEN = re.compile(r"([A-Za-z_][A-Za-z0-9_]*)|\[(\d+)\]")


def parse_key_path(text: str) -> tuple[str | int, ...]:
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
            raise SweepError(f"--vary {text!r}: not a key path (like cars[0].gains.delta)")
        tokens.append(match.group(1) if match.group(1) is not None else int(match.group(2)))
        pos = match.end()
        expect_name = False
    if not tokens or expect_name:
        raise SweepError(f"--vary {text!r}: not a key path (like cars[0].gains.delta)")
    return tuple(tokens)


def format_key_path(tokens: Sequence[str | int]) -> str:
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


def parse_vary(text: str) -> tuple[str, tuple[str | int, ...], list[Any]]:
    """`KEY=V1,V2,...` -> (key text, key tokens, values read with yaml.safe_load)."""
    key, sep, values_text = text.partition("=")
    key = key.strip()
    if not sep or not key:
        raise SweepError(f"--vary {text!r}: expected KEY=V1,V2,...")
    tokens = parse_key_path(key)
    try:
        values = yaml.safe_load(f"[{values_text}]")
    except (yaml.YAMLError, ValueError, TypeError, AttributeError, OverflowError, IndexError,
            KeyError, RecursionError) as err:  # PyYAML raises these for impossible scalars
        first = (str(err).strip().splitlines() or [type(err).__name__])[0][:200]
        raise SweepError(f"--vary {text!r}: values are not YAML ({first})") from None
    if not isinstance(values, list) or not values or values_text.strip() == "":
        raise SweepError(f"--vary {text!r}: no values after '='")
    shown = [value_text(v) for v in values]
    for i, item in enumerate(shown):
        if shown.index(item) != i:
            raise SweepError(f"--vary {text!r}: value {item} listed twice")
    return format_key_path(tokens), tokens, values


def value_text(value: Any) -> str:
    """How a varied value appears in the CSV and the summary (stable, one line)."""
    if isinstance(value, str):
        return value
    return json.dumps(value, separators=(", ", ": "), default=str)  # a date, say, as text


def parse_seeds(text: str) -> range:
    """`A:B` (half-open) or a single seed `N`."""
    start_text, sep, stop_text = text.partition(":")
    try:
        start = int(start_text)
        stop = int(stop_text) if sep else start + 1
    except ValueError:
        raise SweepError(f"--seeds {text!r}: expected A:B, e.g. 0:100") from None
    if start < 0 or stop <= start:
        raise SweepError(f"--seeds {text!r}: need 0 <= A < B")
    return range(start, stop)


# ---------------------------------------------------------------------------------------------
# Seeding


def swarm_seed(seed: int, index: int, own_seed: int, attempt: int = 0) -> int:
    words = [seed, index, own_seed] + ([attempt] if attempt else [])
    return int(np.random.SeedSequence(words).generate_state(1)[0])


def apply_seed(raw: dict, seed: int, jitter: float = 0.0, attempt: int = 0) -> dict:
    """A copy of `raw` with every generated swarm reseeded and car starts jittered."""
    raw = copy.deepcopy(raw)
    for index, swarm in enumerate(raw.get("swarms") or []):
        if isinstance(swarm, dict) and "positions" not in swarm and isinstance(
                swarm.get("seed"), int) and not isinstance(swarm.get("seed"), bool):
            swarm["seed"] = swarm_seed(seed, index, swarm["seed"], attempt)
    if jitter > 0:
        rng = np.random.default_rng(np.random.SeedSequence([seed, JITTER_STREAM, attempt]))
        for car in raw.get("cars") or []:
            radius = jitter * math.sqrt(rng.random())
            angle = 2 * math.pi * rng.random()
            start = car["start"]
            car["start"] = [float(start[0]) + radius * math.cos(angle),
                            float(start[1]) + radius * math.sin(angle), *start[2:]]
    return raw


# ---------------------------------------------------------------------------------------------
# The plan: grid points x seeds, every scenario validated up front


@dataclass(frozen=True)
class Vary:
    key: str
    tokens: tuple[str | int, ...]
    values: tuple[Any, ...]


@dataclass
class Plan:
    source: str
    name: str
    backend: str
    varies: list[Vary]
    seeds: range
    jitter: float
    points: list[dict[str, str]]  # per grid point: key -> value text
    car_names: list[str]
    tasks: list[dict] = field(default_factory=list)
    redraws: int = 0
    fingerprint: str = ""

    @property
    def header(self) -> list[str]:
        cars = [f"{name}.{item}" for name in self.car_names for item in CAR_FIELDS]
        return (["point", "seed", *[v.key for v in self.varies], "passed", "complete", *cars,
                 "min_clearance", "collisions", "max_dLdt", "tracking_error", "failure",
                 "wall_s"])


def build_plan(path: str | Path, seeds: range, varies: list[Vary], backend: str,
               jitter: float = 0.0) -> Plan:
    """Load the YAML, apply every grid point's edits and every seed; validate everything."""
    path = Path(path)
    source = str(path)
    text = read_scenario_text(path)
    base = parse_scenario(text, source, default_name=path.stem)  # the file itself is valid
    raw = yaml.safe_load(text)
    keys = [v.key for v in varies]
    for i, key in enumerate(keys):
        if keys.index(key) != i:
            raise SweepError(f"--vary {key}: given twice")
    points: list[dict[str, str]] = []
    point_raws: list[dict] = []
    car_names: list[str] = []
    for combo in itertools.product(*[v.values for v in varies]):
        edited = copy.deepcopy(raw)
        for vary, value in zip(varies, combo, strict=True):
            set_key_path(edited, vary.tokens, value, source)
        if "name" not in edited:
            edited["name"] = base.name  # keep the file-stem name the sweep is known by
        scenario = scenario_from_dict(edited, source, base.name)
        for name in scenario.cars.names:
            if name not in car_names:
                car_names.append(name)
        points.append({v.key: value_text(value) for v, value in zip(varies, combo, strict=True)})
        point_raws.append(edited)
    plan = Plan(source=source, name=base.name, backend=backend, varies=varies, seeds=seeds,
                jitter=jitter, points=points, car_names=car_names)
    for point, edited in enumerate(point_raws):
        for seed in seeds:
            seeded, attempt = _valid_seeded(edited, seed, jitter, source)
            plan.redraws += attempt
            plan.tasks.append({"raw": seeded, "source": source, "backend": backend,
                               "point": point, "seed": seed, "values": points[point],
                               "car_names": car_names})
    plan.fingerprint = _fingerprint(text, plan)
    return plan


def _valid_seeded(raw: dict, seed: int, jitter: float, source: str) -> tuple[dict, int]:
    last: ScenarioError | None = None
    for attempt in range(MAX_REDRAWS):
        seeded = apply_seed(raw, seed, jitter, attempt)
        try:
            scenario_from_dict(seeded, source, raw.get("name", "scenario"))
        except ScenarioError as err:
            last = err
            continue
        return seeded, attempt
    assert last is not None
    raise ScenarioError(source, last.key_path, f"seed {seed}: no valid start in {MAX_REDRAWS} "
                        f"draws; last: {last.message}")


def _fingerprint(text: str, plan: Plan) -> str:
    spec = {"scenario_sha256": hashlib.sha256(text.encode("utf-8")).hexdigest(),
            "backend": plan.backend, "jitter": plan.jitter,
            "vary": [[v.key, [value_text(x) for x in v.values]] for v in plan.varies],
            "header": plan.header, "version": SPEC_VERSION}
    return hashlib.sha256(json.dumps(spec, sort_keys=True).encode("utf-8")).hexdigest()


# ---------------------------------------------------------------------------------------------
# One run (executed in a worker process, local or Ray)


def run_task(task: dict) -> dict:
    """Run one (grid point, seed) and return its CSV row as a dict of strings."""
    from .pipeline import run_backend
    from .report import build_report

    row: dict[str, str] = {"point": str(task["point"]), "seed": str(task["seed"]),
                           **task["values"]}
    start = time.perf_counter()
    try:
        scenario: Scenario = scenario_from_dict(task["raw"], task["source"],
                                                task["raw"].get("name", "scenario"))
        report = build_report(run_backend(scenario, task["backend"], progress=False))
    except Exception as err:  # a run that crashed is a failed run, reported in its row
        row.update({"passed": "false", "complete": "false",
                    "failure": f"error: {type(err).__name__}: {err}".splitlines()[0],
                    "wall_s": _fmt(time.perf_counter() - start)})
        return row
    row["passed"] = _fmt(report["passed"])
    row["complete"] = _fmt(report["complete"])
    clearances = []
    for car in report["cars"]:
        for item in CAR_FIELDS:
            row[f"{car['name']}.{item}"] = _fmt(car[item])
        clearances += [car[k] for k in CAR_FIELDS[2:] if car[k] is not None]
    row["min_clearance"] = _fmt(min(clearances) if clearances else None)
    collisions = report["collisions"]
    row["collisions"] = _fmt(None if collisions is None else len(collisions))
    row["max_dLdt"] = _fmt(report["lyapunov"]["max_dLdt"])
    row["tracking_error"] = _fmt((report["tracking"] or {}).get("max_position_error"))
    row["failure"] = report["failures"][0] if report["failures"] else ""
    row["wall_s"] = _fmt(report["timing"]["wall_s"])
    return row


def _fmt(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ""
    return str(value)


# ---------------------------------------------------------------------------------------------
# The CSV: append + fsync per row, resume, final sorted rewrite


class RowLog:
    """`sweep.csv`, written row by row; each row is flushed and fsynced as it arrives."""

    def __init__(self, path: Path, header: list[str]) -> None:
        self.path = path
        self.header = header
        self.rows: dict[tuple[int, int], dict[str, str]] = {}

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
            raise SweepError(f"{self.path}: written by a different sweep (its columns differ); "
                             "choose another --out or pass --force to start over")
        for cells in reader:
            if len(cells) != len(header):
                continue
            row = dict(zip(header, cells, strict=True))
            try:
                key = (int(row["point"]), int(row["seed"]))
            except ValueError:
                continue
            self.rows[key] = row

    def open(self) -> None:
        """Rewrite what was kept (atomically), then append from there."""
        self._write_all(sorted(self.rows))
        self._handle = open(self.path, "a", encoding="utf-8", newline="")  # noqa: SIM115
        self._writer = csv.writer(self._handle, lineterminator="\n")

    def append(self, row: dict[str, str]) -> None:
        key = (int(row["point"]), int(row["seed"]))
        self.rows[key] = {name: row.get(name, "") for name in self.header}
        self._writer.writerow([self.rows[key][name] for name in self.header])
        self._handle.flush()
        os.fsync(self._handle.fileno())

    def close(self) -> None:
        handle = getattr(self, "_handle", None)
        if handle is not None:
            handle.close()
            self._handle = None

    def finish(self) -> None:
        """The final CSV: sorted by (grid point, seed), written atomically."""
        self.close()
        self._write_all(sorted(self.rows))

    def _write_all(self, keys: list[tuple[int, int]]) -> None:
        buffer = io.StringIO()
        writer = csv.writer(buffer, lineterminator="\n")
        writer.writerow(self.header)
        for key in keys:
            writer.writerow([self.rows[key].get(name, "") for name in self.header])

        def write(tmp: Path) -> None:
            with open(tmp, "w", encoding="utf-8", newline="") as handle:
                handle.write(buffer.getvalue())
                handle.flush()
                os.fsync(handle.fileno())

        atomic_write_file(self.path, write)


# ---------------------------------------------------------------------------------------------
# Statistics


def wilson_interval(successes: int, n: int, z: float = WILSON_Z95) -> tuple[float, float] | None:
    """Wilson score interval for a binomial proportion; None when n == 0."""
    if n == 0:
        return None
    p = successes / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z / denom * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    # clamp so that the interval always holds p (exactly 0 / 1 at k = 0 / n, not 1e-17 off)
    low = 0.0 if successes == 0 else min(p, max(0.0, centre - half))
    high = 1.0 if successes == n else max(p, min(1.0, centre + half))
    return low, high


def _floats(rows: list[dict[str, str]], column: str) -> list[float]:
    return [float(row[column]) for row in rows if row.get(column, "") != ""]


def _quantiles(values: list[float]) -> dict[str, float] | None:
    if not values:
        return None
    return {f"q{q:g}": float(np.quantile(values, q)) for q in QUANTILES}


def _rate_block(rows: list[dict[str, str]]) -> dict[str, Any]:
    n = len(rows)
    passed = sum(row["passed"] == "true" for row in rows)
    interval = wilson_interval(passed, n)
    counts = [int(row["collisions"]) for row in rows if row.get("collisions", "") != ""]
    return {"runs": n, "passed": passed, "success_rate": passed / n if n else None,
            "wilson_95": list(interval) if interval else None,
            "collision_rate": (sum(c > 0 for c in counts) / len(counts)) if counts else None}


def summarize(plan: Plan, rows: dict[tuple[int, int], dict[str, str]]) -> dict[str, Any]:
    """Per grid point: success rate, Wilson 95 % interval, collision rate and quantiles."""
    points = []
    for point, values in enumerate(plan.points):
        mine = [rows[(point, seed)] for seed in plan.seeds if (point, seed) in rows]
        block = {"point": point, "values": values, **_rate_block(mine)}
        block["failed_runs"] = block["runs"] - block["passed"]
        failures: dict[str, int] = {}
        for row in mine:
            if row["failure"]:
                kind = re.sub(r"(?<![A-Za-z_])[-+]?\d[\d.e+-]*", "#", row["failure"])
                failures[kind] = failures.get(kind, 0) + 1
        block["failures"] = dict(sorted(failures.items(), key=lambda kv: -kv[1]))
        block["time_to_target"] = {name: _quantiles(_floats(mine, f"{name}.time_to_target"))
                                   for name in plan.car_names}
        block["min_clearance"] = _quantiles(_floats(mine, "min_clearance"))
        block["max_dLdt"] = _quantiles(_floats(mine, "max_dLdt"))
        block["tracking_error"] = _quantiles(_floats(mine, "tracking_error"))
        points.append(block)
    everything = [rows[(p, s)] for p in range(len(plan.points)) for s in plan.seeds
                  if (p, s) in rows]
    return {
        "scenario": plan.name, "source": plan.source, "backend": plan.backend,
        "seeds": f"{plan.seeds.start}:{plan.seeds.stop}", "jitter": plan.jitter,
        "vary": {v.key: [value_text(x) for x in v.values] for v in plan.varies},
        "runs": len(everything), "planned_runs": len(plan.tasks),
        "complete": len(everything) == len(plan.tasks), "start_redraws": plan.redraws,
        "overall": _rate_block(everything), "quantiles": list(QUANTILES), "points": points,
    }


# ---------------------------------------------------------------------------------------------
# Plots


def plot_files(plan: Plan) -> list[str]:
    return [f"success_{_slug(v.key)}.png" for v in plan.varies] or ["success.png"]


def write_plots(plan: Plan, rows: dict[tuple[int, int], dict[str, str]], out: OutputDir) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    selected = [rows[(p, s)] for p in range(len(plan.points)) for s in plan.seeds
                if (p, s) in rows]
    varies = plan.varies or [Vary("all runs", (), ("all",))]
    for vary, name in zip(varies, plot_files(plan), strict=True):
        labels = [value_text(x) for x in vary.values]
        rates, lows, highs = [], [], []
        for label in labels:
            group = [r for r in selected if r.get(vary.key, "all") == label]
            block = _rate_block(group)
            rate = block["success_rate"] if block["success_rate"] is not None else math.nan
            low, high = block["wilson_95"] or (math.nan, math.nan)
            rates.append(rate)
            lows.append(max(0.0, rate - low))
            highs.append(max(0.0, high - rate))
        numeric = all(isinstance(x, (int, float)) and not isinstance(x, bool)
                      for x in vary.values)
        xs = [float(x) for x in vary.values] if numeric else list(range(len(labels)))
        fig, ax = plt.subplots(figsize=(6, 4), dpi=100)
        ax.errorbar(xs, rates, yerr=[lows, highs], fmt="o-", capsize=4)
        if not numeric:
            ax.set_xticks(xs, labels)
        ax.set_ylim(-0.05, 1.05)
        ax.set_xlabel(vary.key)
        ax.set_ylabel("success rate (95 % Wilson interval)")
        ax.set_title(f"{plan.name} [{plan.backend}], {len(plan.seeds)} seeds per point")
        ax.grid(alpha=0.3)
        fig.tight_layout()
        atomic_write_file(out.file(name), lambda tmp, fig=fig: fig.savefig(tmp, format="png"))
        plt.close(fig)
    fig, ax = plt.subplots(figsize=(6, 4), dpi=100)
    values = _floats(selected, "min_clearance")
    if values:
        ax.hist(values, bins=min(30, max(5, len(values) // 3)))
    ax.axvline(0.0, color="red", lw=1)
    ax.set_xlabel("min clearance over the run (protective disks)")
    ax.set_ylabel("runs")
    ax.set_title(f"{plan.name} [{plan.backend}], {len(values)} runs")
    fig.tight_layout()
    atomic_write_file(out.file(HIST_NAME), lambda tmp: fig.savefig(tmp, format="png"))
    plt.close(fig)


def _slug(key: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", key.replace("[", "_").replace("]", "")).strip("_")


# ---------------------------------------------------------------------------------------------
# Running a plan


@dataclass
class SweepOutcome:
    complete: bool
    ran: int
    kept: int
    wall_s: float
    signal_name: str | None = None
    summary: dict | None = None


def run_sweep(plan: Plan, out: OutputDir, engine: str = "local", workers: int | None = None,
              ray_address: str | None = None, progress: bool = True,
              should_stop: Callable[[], str | None] | None = None) -> SweepOutcome:
    """Run the missing runs of `plan` into `out`; writes CSV rows, then summary and plots."""
    from .sweep_engines import make_engine

    log = RowLog(out.path / CSV_NAME, plan.header)
    if _spec_differs(out, plan):
        raise SweepError(f"{out.path}: holds a different sweep (scenario, backend, --vary or "
                         "--jitter changed); choose another --out, or pass --force to start over")
    log.load()
    wanted = {(t["point"], t["seed"]) for t in plan.tasks}
    kept = len(wanted & set(log.rows))
    todo = [t for t in plan.tasks if (t["point"], t["seed"]) not in log.rows]
    atomic_write_json(out.file(SPEC_NAME), {
        "fingerprint": plan.fingerprint, "scenario": plan.name, "source": plan.source,
        "backend": plan.backend, "jitter": plan.jitter,
        "vary": {v.key: [value_text(x) for x in v.values] for v in plan.varies},
        "seeds": f"{plan.seeds.start}:{plan.seeds.stop}", "columns": plan.header})
    out.claim(CSV_NAME)
    log.open()
    bar = _progress(len(plan.tasks), kept, plan, enabled=progress)
    start = time.perf_counter()
    ran = 0
    stopped: str | None = None
    try:
        if todo:
            runner = make_engine(engine, workers=workers, ray_address=ray_address,
                                 tasks=len(todo))
            for row in runner.run(todo, should_stop=should_stop):
                log.append(row)
                ran += 1
                bar.update(1)
            stopped = should_stop() if should_stop else None
    finally:
        bar.close()
        log.close()
    wall = time.perf_counter() - start
    complete = wanted <= set(log.rows)  # a signal after the last row changes nothing
    outcome = SweepOutcome(complete=complete, ran=ran, kept=kept, wall_s=wall,
                           signal_name=None if complete else stopped)
    if complete:
        log.finish()
        summary = summarize(plan, log.rows)
        summary["timing"] = {"engine": engine, "workers": workers, "ran": ran, "kept": kept,
                             "wall_s": wall, "runs_per_s": ran / wall if ran and wall else None}
        atomic_write_json(out.file(SUMMARY_NAME), summary)
        write_plots(plan, log.rows, out)
        outcome.summary = summary
    return outcome


def _spec_differs(out: OutputDir, plan: Plan) -> bool:
    """True when `out` holds the CSV of a sweep other than `plan` (rows that do not belong)."""
    if not (out.path / CSV_NAME).exists():
        return False
    try:
        spec = json.loads((out.path / SPEC_NAME).read_text(encoding="utf-8"))
        return spec.get("fingerprint") != plan.fingerprint
    except (OSError, ValueError, AttributeError):
        return True


def _progress(total: int, initial: int, plan: Plan, enabled: bool) -> Any:
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, desc=f"sweep {plan.name} [{plan.backend}]",
                unit="run", file=sys.stderr, disable=not enabled, dynamic_ncols=True,
                smoothing=0.1)


# ---------------------------------------------------------------------------------------------
# Command line


def cmd_sweep(args: argparse.Namespace) -> int:
    try:
        return _cmd_sweep(args)
    except (ScenarioError, OutputDirError, SweepError) as err:
        print(f"error: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except RuntimeError as err:
        from .sweep_engines import EngineError

        if not isinstance(err, EngineError):
            raise
        print(f"error: {err}", file=sys.stderr)
        return EXIT_FAILED


def _cmd_sweep(args: argparse.Namespace) -> int:
    seeds = parse_seeds(args.seeds)
    varies = [Vary(key, tokens, tuple(values))
              for key, tokens, values in (parse_vary(text) for text in args.vary)]
    if args.jitter < 0 or not math.isfinite(args.jitter):
        raise SweepError(f"--jitter {args.jitter:g}: must be a finite radius >= 0")
    if args.workers is not None and args.workers < 1:
        raise SweepError(f"--workers {args.workers}: must be >= 1")
    if args.ray_address and args.engine != "ray":
        raise SweepError("--ray-address needs --engine ray")
    from .sweep_engines import check_engine

    check_engine(args.engine)  # e.g. ray not installed: exit 2 before anything is written
    plan = build_plan(args.scenario, seeds, varies, args.backend, args.jitter)
    out_dir = Path(args.out) if args.out else REPO_ROOT / "renders" / plan.name / "sweep"
    out = OutputDir.prepare(out_dir, force=args.force)
    if args.force and _spec_differs(out, plan):
        for name in (CSV_NAME, SPEC_NAME):  # start over: only files this tool wrote
            if name in out.written():
                (out.path / name).unlink(missing_ok=True)
    if not args.out:
        OutputDir(out_dir.parent).claim(out_dir.name)  # so `run` still owns renders/<name>/
    with SignalFlag() as flag:
        outcome = run_sweep(plan, out, engine=args.engine, workers=args.workers,
                            ray_address=args.ray_address, progress=not args.quiet,
                            should_stop=flag.reason)
    if outcome.signal_name:
        print(f"interrupted ({outcome.signal_name}) after {outcome.kept + outcome.ran} of "
              f"{len(plan.tasks)} runs; rerun the same command to resume", file=sys.stderr)
        return EXIT_SIGNAL.get(outcome.signal_name, EXIT_FAILED)
    if not outcome.complete:
        print("error: the sweep did not complete; rerun the same command to resume",
              file=sys.stderr)
        return EXIT_FAILED
    summary = outcome.summary or {}
    if not args.quiet:
        print(format_summary(summary))
    print(f"outputs: {out.path}")
    return EXIT_OK


def format_summary(summary: dict) -> str:
    lines = [f"{summary['scenario']} [{summary['backend']}]: {summary['runs']} runs "
             f"(seeds {summary['seeds']}), {summary['timing']['ran']} run now"]
    for block in summary["points"]:
        values = ", ".join(f"{k}={v}" for k, v in block["values"].items()) or "all"
        interval = block["wilson_95"]
        shown = (f"[{interval[0]:.3f}, {interval[1]:.3f}]" if interval else "-")
        rate = block["success_rate"]
        collision = block["collision_rate"]
        lines.append(f"  {values}: success {rate:.3f} {shown} of {block['runs']}"
                     + ("" if collision is None else f", collisions {collision:.3f}"))
    rps = summary["timing"]["runs_per_s"]
    if rps:
        lines.append(f"{rps:.2f} runs/s ({summary['timing']['engine']})")
    return "\n".join(lines)


def add_sweep_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Register `sweep` on the CLI's sub-command parsers (handler: cmd_sweep)."""
    sweep = subparsers.add_parser(
        "sweep", help="Monte-Carlo sweep: a grid of --vary edits times many seeds",
        description="Run SCENARIO for every seed and every combination of --vary values, in "
        "parallel; writes DIR/sweep.csv (a row per run), DIR/summary.json (success rate with "
        "95 % Wilson interval, collision rate, quantiles per grid point) and plots. Rerunning "
        "the same command resumes. Exit 0 completed (whatever the runs found), 2 bad input, "
        "130/143 interrupted.")
    sweep.add_argument("scenario", help="scenario YAML file")
    sweep.add_argument("--seeds", default="0:10", metavar="A:B",
                       help="seeds A..B-1 (default 0:10); each seed regenerates every "
                       "generated swarm")
    sweep.add_argument("--vary", action="append", default=[], metavar="KEY=V1,V2,...",
                       help="a key path into the scenario and its values, e.g. "
                       "cars[0].gains.delta=10,25,50 (repeatable; the sweep is the full grid)")
    sweep.add_argument("--jitter", type=float, default=0.0, metavar="R",
                       help="move each car's start x, y uniformly within radius R per seed")
    sweep.add_argument("--backend", choices=("mujoco", "ode"), default="mujoco",
                       help="physics (mujoco, default) or the ideal ODE reference (ode)")
    sweep.add_argument("--engine", choices=("local", "ray"), default="local",
                       help="local process pool (default) or Ray")
    sweep.add_argument("--workers", type=int, metavar="N",
                       help="parallel runs (default: all cores; with a local Ray, its CPUs)")
    sweep.add_argument("--ray-address", metavar="ADDR",
                       help="Ray cluster address (default $RAY_ADDRESS, else a local Ray)")
    sweep.add_argument("--out", metavar="DIR", help="output folder (default "
                       "renders/<name>/sweep/)")
    sweep.add_argument("--force", action="store_true",
                       help="write into --out even if it holds files this tool did not write, "
                       "or a different sweep (whose rows are then discarded); the same sweep "
                       "always resumes")
    sweep.add_argument("--quiet", action="store_true", help="no progress bar or summary table")
    sweep.set_defaults(handler=cmd_sweep)
    return sweep


def main(argv: Sequence[str] | None = None) -> int:
    """`python -m lbcs_mujoco.sweep ...` (the same as `python -m lbcs_mujoco sweep ...`)."""
    parser = argparse.ArgumentParser(prog="python -m lbcs_mujoco")
    add_sweep_parser(parser.add_subparsers(title="commands", metavar="COMMAND"))
    args = parser.parse_args(["sweep", *(sys.argv[1:] if argv is None else argv)])
    return args.handler(args)


def _kind(value: Any) -> str:
    if value is None:
        return "nothing (null)"
    if isinstance(value, list):
        return f"a list of {len(value)}"
    if isinstance(value, dict):
        return "a mapping"
    return f"{type(value).__name__} {value!r}"[:60]


if __name__ == "__main__":
    sys.exit(main())
