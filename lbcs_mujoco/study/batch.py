"""A study's runs: the tasks a row store lacks, run through an engine into the store.

    store.load()
    batch = run_batch(run_task, tasks, store, engine="local", workers=2, label="sweep tiny")
    if batch.complete: ...        # every task has its row; the CSV is final (sorted)

Tasks are dicts holding the store's key entries (e.g. point and seed) and whatever the task
function needs; rows already in the store are kept, so rerunning resumes. A stop (the
`should_stop` reason, e.g. SIGTERM) ends the batch after the rows in hand are saved. Where
this process has a core to spare (fewer local workers than cores) it writes the kept runs'
folders (runs.KEPT_KEY), each while the workers run the next tasks and before its row joins
the store; otherwise each worker writes the folders of its own runs (`folder_writer`).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

from ..progress import progress_bar
from ..scenario.spec import ScenarioError, scenario_from_dict
from ..threads import usable_cores
from .engines import LocalEngine, RayEngine, TaskFunction, make_engine
from .errors import StudyError
from .runs import KEPT_KEY, write_kept
from .store import RowStore


@dataclass
class Batch:
    """What a batch did: complete (every task has its row), rows run now and kept; a study
    sets `summary` once every run has its row."""

    complete: bool
    ran: int
    kept: int
    wall_s: float
    signal_name: str | None = None
    summary: dict | None = None


def run_batch(function: TaskFunction, tasks: list[dict], store: RowStore, *, label: str,
              engine: str = "local", workers: int | None = None,
              ray_address: str | None = None, progress: bool | None = None,
              should_stop: Callable[[], str | None] | None = None,
              on_start: Callable[[], None] | None = None,
              before_kept: Callable[[], None] | None = None) -> Batch:
    """Run `function` on every task whose key `store` (loaded) lacks, appending each row as
    it comes (after writing the folder of its run to keep); when every task has its row,
    `store.finish()` writes the final CSV. `progress`: progress.progress_enabled's rule
    (None: a bar only on a terminal). `on_start()` is called once the kernels are prepared,
    just before the first run starts (not at all when no task is left to run);
    `before_kept()` before each kept folder is written."""
    wanted = {store.key_of(task) for task in tasks}
    kept = len(wanted & set(store.rows))
    todo = [task for task in tasks if store.key_of(task) not in store.rows]
    store.open()
    start = time.perf_counter()
    ran = 0
    stopped: str | None = None
    try:
        with progress_bar(len(tasks), label, enabled=progress, unit="run", every=1,
                          initial=kept) as advance:
            if todo:
                runner = make_engine(engine, workers=workers, ray_address=ray_address,
                                     tasks=len(todo))
                writer = folder_writer(runner)
                todo = [{**task, "keep": {**task["keep"], "writer": writer}}
                        if task.get("keep") else task for task in todo]
                _prepare_kernels(todo, runner)
                if on_start is not None:
                    on_start()
                for row in runner.run(function, todo, should_stop=should_stop):
                    to_keep = row.pop(KEPT_KEY, None)
                    if to_keep is not None:
                        if before_kept is not None:
                            before_kept()
                        _write_kept(to_keep)
                    store.append(row)
                    ran += 1
                    advance(kept + ran)
                stopped = should_stop() if should_stop else None
    finally:
        store.close()
    wall = time.perf_counter() - start
    complete = wanted <= set(store.rows)  # a signal after the last row changes nothing
    if complete:
        store.finish()
    return Batch(complete=complete, ran=ran, kept=kept, wall_s=wall,
                 signal_name=None if complete else stopped)


def folder_writer(runner: LocalEngine | RayEngine) -> str:
    """Who writes a kept run's folder (runs.py): "study", this process, when it has a core of
    its own beside the local workers, so that the folders cost the runs nothing; else
    "worker", the worker that ran it (one process writing for many workers would hold them
    up; a Ray worker writes on its node)."""
    if isinstance(runner, LocalEngine) and runner.workers < usable_cores():
        return "study"
    return "worker"


def _write_kept(kept: bytes) -> None:
    """A kept run's folder (runs.write_kept); a folder that cannot be written stops the
    study (exit 2), its row not yet stored, so that a rerun runs it again."""
    try:
        write_kept(kept)
    except OSError as err:
        raise StudyError(f"cannot write a kept run's folder: {err}") from None


def _prepare_kernels(tasks: list[dict], runner: LocalEngine | RayEngine) -> None:
    """Before two or more local workers start: compile here once the kernels that the tasks'
    scenarios (`raw`) call under the compiled engine (kernels.kernel_groups), so the workers
    load them from the cache instead of each compiling the same code at the same time on a
    cold cache. A single worker compiles them once by itself (loading them here as well cost
    1-2 s); Ray workers may be elsewhere."""
    if not isinstance(runner, LocalEngine) or runner.workers < 2:
        return
    groups: dict[str, None] = {}
    seen: set[str] = set()
    for task in tasks:
        raw = task.get("raw")
        # the groups follow the controller, mapping and integration: one scenario of each
        key = repr([raw.get(name) for name in ("controller", "mapping", "integration")]) \
            if isinstance(raw, dict) else None
        if key is None or key in seen:
            continue
        try:
            scenario = scenario_from_dict(raw, task.get("source", "task"))
        except ScenarioError:
            continue  # its run records the error
        seen.add(key)
        if scenario.controller.engine == "compiled":
            from ..kernels import kernel_groups

            groups.update(dict.fromkeys(kernel_groups(scenario)))
    if groups:
        from ..kernels import compile_kernels

        compile_kernels(*groups)
