"""What every study (sweep, compare, study robustness) does around its batch: the one skeleton
each study fills in with its plan, its row columns and its summary.

    add_batch_options(parser, "renders/<name>/sweep/", "a different sweep")  # shared flags
    return guarded(_cmd_sweep, args)                  # one-line errors with the exit codes
    check_options(args)                               # --workers, --ray-address, --engine
    out = prepare_out(args, default_dir, CSV_NAME, SPEC_NAME, plan.fingerprint)
    return run_command(args, run_sweep, plan, out, "sweep", format_summary)

    # inside run_sweep(plan, out, **batch_options):
    store = open_store(out, files, plan.fingerprint, header, key, spec, "a different sweep ...")
    tasks = with_keep(out, keep, plan.tasks, lambda task: (task["point"], task["seed"]))
    return run_study(run_task, tasks, store, label, finish, **batch_options)
    # finish(batch) writes the study's summary (with `timing(batch, ...)`) once all rows exist

Exit codes: 2 bad input (a scenario key, an output folder, a study option), 1 an engine broke
or the batch did not complete, 130/143 interrupted (rerunning resumes).
"""

from __future__ import annotations

import argparse
import importlib
import sys
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..errors import EXIT_BAD_INPUT, EXIT_FAILED, EXIT_OK, EXIT_SIGNAL, ScenarioError
from ..outputs import OutputDir, OutputDirError, atomic_write_json
from ..progress import add_progress_options, progress_choice
from ..report.numerics import add_convergence_option
from ..signals import SignalFlag, deadline_held
from .batch import Batch, run_batch
from .engines import EngineError, check_engine
from .errors import StudyError
from .index_page import INDEX_NAME
from .runs import DEFAULT_KEEP, KEEP_CHOICES, RUNS_FOLDER, keep_spec
from .store import RowStore, fingerprint, holds_other_study

# A stopped study has its rows on disk: past this many seconds after the signal it is ended
# (signals.SignalFlag end_within_s), its threads' stacks on stderr; a stop takes about a second.
STOP_WITHIN_S = 30.0
# what every study's end imports: its plots (matplotlib) and pages (Jinja2); and what its kept
# runs' folders are written with (runs.write_kept)
FINISH_MODULES = ("lbcs_mujoco.report.plots", "lbcs_mujoco.report.pages",
                  "lbcs_mujoco.record.monitor", "lbcs_mujoco.pipeline",
                  "lbcs_mujoco.report.failure_plot")


@dataclass(frozen=True)
class StudyFiles:
    """The two files a study keeps its runs in: the row store (CSV) and its spec (JSON)."""

    csv: str
    spec: str


def open_store(out: OutputDir, files: StudyFiles, study_fingerprint: str, header: list[str],
               key: Sequence[str], spec: dict[str, Any], different: str) -> RowStore:
    """The study's row store in `out`, loaded (a rerun resumes it), with the spec written
    beside it (its `fingerprint` and `columns` added) and the store and runs folder claimed.
    A folder that holds another study is a StudyError: `different`, then what to do."""
    if holds_other_study(out.path, files.csv, files.spec, study_fingerprint):
        raise StudyError(f"{out.path}: holds {different}; choose another --out, or pass "
                         "--force to start over")
    store = RowStore(out.path / files.csv, header, key)
    store.load()
    atomic_write_json(out.file(files.spec),
                      {"fingerprint": study_fingerprint, **spec, "columns": header})
    out.claim(files.csv, RUNS_FOLDER)
    return store


def with_keep(out: OutputDir, keep: str, tasks: Sequence[dict],
              name_parts: Callable[[dict], tuple]) -> list[dict]:
    """The tasks, each carrying where its run keeps its folder (`runs.keep_spec`)."""
    return [{**task, "keep": keep_spec(out, keep, *name_parts(task))} for task in tasks]


def run_study(run_task: Callable[[dict], dict], tasks: list[dict], store: RowStore,
              label: str, finish: Callable[[Batch], dict], engine: str = "local",
              workers: int | None = None, ray_address: str | None = None,
              progress: bool | None = None,
              should_stop: Callable[[], str | None] | None = None) -> Batch:
    """Run the tasks whose rows `store` lacks (`batch.run_batch`); once every row exists,
    `finish(batch)` writes the study's outputs and its summary becomes `batch.summary`.
    Once the kernels are prepared and the runs start, a thread imports what `finish` and
    the kept runs' folders draw and write with (FINISH_MODULES: matplotlib and Jinja2, 2-3 s
    here) in this otherwise idle process; it has ended before the first folder is written
    and before `finish` starts. The main thread meanwhile imports nothing but the standard
    library's process machinery, and the rows it receives hold only strings and bytes, so
    no package is imported by two threads at once."""
    loader = threading.Thread(target=_import_quietly, args=(FINISH_MODULES,),
                              name="study-finish-imports", daemon=True)

    def imported() -> None:
        if loader.ident is not None:
            loader.join()

    try:
        batch = run_batch(run_task, tasks, store, label=label, engine=engine, workers=workers,
                          ray_address=ray_address, progress=progress, should_stop=should_stop,
                          on_start=loader.start, before_kept=imported)
    finally:
        imported()
    if batch.complete:  # a signal after the last row changes nothing: no deadline here
        with deadline_held():
            batch.summary = finish(batch)
    return batch


def _import_quietly(modules: Sequence[str]) -> None:
    """Import `modules`; a failure is left for the import where it is used to report."""
    for name in modules:
        try:
            importlib.import_module(name)
        except Exception:  # `finish` imports it again and reports
            continue


def run_command(args: argparse.Namespace, run: Callable[..., Batch], plan: Any,
                out: OutputDir, what: str, console: Callable[[dict], str]) -> int:
    """A study command's batch under the signal flag (a stop resumes; a stop still running
    STOP_WITHIN_S later is ended, outside the outputs of a batch whose rows are all in), with
    the engine options of `args`, then `finish_command`."""
    with SignalFlag(end_within_s=STOP_WITHIN_S) as flag:
        batch = run(plan, out, engine=args.engine, workers=args.workers,
                    ray_address=args.ray_address, progress=progress_choice(args),
                    should_stop=flag.reason, keep=args.keep_runs)
    return finish_command(args, batch, len(plan.tasks), what, out, console)


def timing(batch: Any, engine: str, workers: int | None, **extra: Any) -> dict[str, Any]:
    """A summary's `timing`: the engine, the runs run now and kept, the batch's wall time."""
    return {"engine": engine, "workers": workers, "ran": batch.ran, "kept": batch.kept,
            "wall_s": batch.wall_s, **extra}


def finish_command(args: argparse.Namespace, batch: Any, total: int, what: str,
                   out: OutputDir, console: Callable[[dict], str]) -> int:
    """A study command's end: the exit status of an unfinished batch, else the console summary
    (unless --quiet), the loud line of unconverged runs, and where the outputs and page are."""
    if (status := unfinished(batch, total, what)) is not None:
        return status
    summary = batch.summary or {}
    if not args.quiet:
        print(console(summary))
    warn_unconverged(summary)
    print(f"outputs: {out.path}")
    print(f"page: {out.path / INDEX_NAME}")
    return EXIT_OK


def guarded(body: Callable[[argparse.Namespace], int], args: argparse.Namespace) -> int:
    """`body(args)`, with bad input as one line and exit 2, a broken engine as exit 1."""
    try:
        return body(args)
    except (ScenarioError, OutputDirError, StudyError) as err:
        print(f"error: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except EngineError as err:
        print(f"error: {err}", file=sys.stderr)
        return EXIT_FAILED


def check_options(args: argparse.Namespace) -> None:
    """The engine options every study takes; raises StudyError (or EngineError for an engine
    that cannot start, e.g. Ray not installed) before anything is written."""
    if args.workers is not None and args.workers < 1:
        raise StudyError(f"--workers {args.workers}: must be >= 1")
    if args.ray_address and args.engine != "ray":
        raise StudyError("--ray-address needs --engine ray")
    check_engine(args.engine)


def prepare_out(args: argparse.Namespace, default_dir: Path, csv_name: str, spec_name: str,
                fingerprint: str, claim_parent: bool = True) -> OutputDir:
    """The study's folder (`--out`, else `default_dir`). With --force, rows of another study
    there are discarded (only files this tool wrote); with `claim_parent`, a default folder
    inside renders/<name>/ is claimed there, so that `run` still owns that parent."""
    out_dir = Path(args.out) if args.out else default_dir
    out = OutputDir.prepare(out_dir, force=args.force)
    if args.force and holds_other_study(out.path, csv_name, spec_name, fingerprint):
        for name in (csv_name, spec_name):
            if name in out.written():
                (out.path / name).unlink(missing_ok=True)
    if claim_parent and not args.out:
        OutputDir(out_dir.parent).claim(out_dir.name)
    return out


def with_convergence(plan: Any, on: bool) -> Any:
    """Mark every task of `plan` for the convergence check; its fingerprint changes with it
    (a study with and one without it are different studies)."""
    if on:
        for task in plan.tasks:
            task["convergence"] = True
        plan.fingerprint = fingerprint({"study": plan.fingerprint, "convergence": True})
    return plan


def warn_unconverged(summary: Any) -> None:
    """One loud line on stderr when some runs' verdicts moved under --convergence."""
    moved = _sum_key(summary, "not_converged")
    if moved:
        print(f"NOT CONVERGED: {moved} run(s) changed outcome or claims with finer numerics "
              "(the `converged` column): their verdicts are artefacts of the integration",
              file=sys.stderr)


def _sum_key(value: Any, key: str) -> int:
    if isinstance(value, dict):
        return int(value.get(key) or 0) + sum(_sum_key(v, key) for k, v in value.items()
                                              if k != key)
    if isinstance(value, list):
        return sum(_sum_key(item, key) for item in value)
    return 0


def unfinished(outcome: Any, total: int, what: str) -> int | None:
    """The exit status of a batch that did not finish (interrupted or incomplete), with its
    one line; None when every run has its row."""
    if outcome.signal_name:
        print(f"interrupted ({outcome.signal_name}) after {outcome.kept + outcome.ran} of "
              f"{total} runs; rerun the same command to resume", file=sys.stderr)
        return EXIT_SIGNAL.get(outcome.signal_name, EXIT_FAILED)
    if not outcome.complete:
        print(f"error: the {what} did not complete; rerun the same command to resume",
              file=sys.stderr)
        return EXIT_FAILED
    return None


def add_seeds_option(parser: argparse.ArgumentParser, default: str, per: str = "") -> None:
    """--seeds A:B, the seeds of every case (`per`, e.g. " per level"), `default` if absent;
    read by grid.parse_seeds."""
    parser.add_argument("--seeds", default=default, metavar="A:B",
                        help=f"seeds A..B-1{per} (default {default}); each seed regenerates "
                        "every generated swarm")


def add_batch_options(parser: argparse.ArgumentParser, default_out: str, other: str) -> None:
    """The options every study takes after its own: the engine (--engine, --workers,
    --ray-address), the folder (--out, default `default_out`; --keep-runs; --force over
    `other`, e.g. "a different sweep"), the console (--quiet or --progress) and
    --convergence (every run again with finer numerics, numerics.refined_scenario)."""
    parser.add_argument("--engine", choices=("local", "ray"), default="local",
                        help="local process pool (default) or Ray")
    parser.add_argument("--workers", type=int, metavar="N",
                        help="parallel runs (default: every core this process may use; "
                        "with a local Ray, its CPUs)")
    parser.add_argument("--ray-address", metavar="ADDR",
                        help="Ray cluster address (default $RAY_ADDRESS, else a local Ray)")
    parser.add_argument("--out", metavar="DIR", help=f"output folder (default {default_out})")
    parser.add_argument("--keep-runs", nargs="?", const="all", default=DEFAULT_KEEP,
                        choices=KEEP_CHOICES, metavar="WHICH",
                        help="which runs keep their folder under DIR/runs/ (trajectory, "
                        "report.json, report.html with its plots, scenario.yaml, failure.png "
                        "of a failed run; no video), each linked from DIR/index.html: all "
                        "(the default; also --keep-runs alone), failed, or none. Applies to "
                        "the runs that run now")
    parser.add_argument("--force", action="store_true",
                        help="write into --out even if it holds files this tool did not "
                        f"write, or {other} (whose rows are then discarded); the same study "
                        "always resumes")
    add_progress_options(parser, "no progress bar or summary table")
    add_convergence_option(parser, " for every case; the `converged` column says whether "
                           "its outcome and claims stayed")
