"""What every study command (sweep, compare, study robustness) does around its batch.

    return guarded(_cmd_sweep, args)                  # one-line errors with the exit codes
    check_options(args)                               # --workers, --ray-address, --engine
    out = prepare_out(args, default_dir, CSV_NAME, SPEC_NAME, plan.fingerprint)
    with SignalFlag() as flag:
        outcome = run_x(plan, out, ..., progress=progress_choice(args), should_stop=flag.reason)
    if (status := unfinished(outcome, len(plan.tasks), "sweep")) is not None:
        return status

Exit codes: 2 bad input (a scenario key, an output folder, a study option), 1 an engine broke
or the batch did not complete, 130/143 interrupted (rerunning resumes).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ..errors import EXIT_BAD_INPUT, EXIT_FAILED, EXIT_SIGNAL, ScenarioError
from ..outputs import OutputDir, OutputDirError
from .engines import EngineError, check_engine
from .errors import StudyError
from .runs import DEFAULT_KEEP, KEEP_CHOICES
from .store import fingerprint, holds_other_study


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


def add_convergence_option(parser: argparse.ArgumentParser) -> None:
    """--convergence: every run once more with finer numerics (numerics.refined_scenario)."""
    parser.add_argument("--convergence", action="store_true",
                        help="run every case again with finer numerics (rtol/100, or dt/2 "
                        "under rk4; on mujoco also physics.timestep/2); the `converged` column "
                        "says whether its outcome and claims stayed")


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


def progress_choice(args: argparse.Namespace) -> bool | None:
    """--quiet: no bar; --progress: a bar even off a terminal; else only on a terminal."""
    return False if args.quiet else (True if args.progress else None)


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


def add_keep_option(parser: argparse.ArgumentParser) -> None:
    """`--keep-runs [failed|all|none]`: which runs keep their folder (runs.keep_run)."""
    parser.add_argument("--keep-runs", nargs="?", const="all", default=DEFAULT_KEEP,
                        choices=KEEP_CHOICES, metavar="WHICH",
                        help="which runs keep their folder under DIR/runs/ (trajectory, "
                        "report.json, report.html with its plots, scenario.yaml, failure.png "
                        "of a failed run; no video), each linked from DIR/index.html: all "
                        "(the default; also --keep-runs alone), failed, or none. Applies to "
                        "the runs that run now")
