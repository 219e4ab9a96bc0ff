"""Where a study's tasks run: a local process pool or a Ray cluster (task dict -> row dict).

    engine = make_engine("local", workers=2, ray_address=None, tasks=len(todo))
    for row in engine.run(run_task, todo, should_stop=flag.reason):  # in completion order
        store.append(row)

Both engines send the same task dicts to the same function (a module-level function, so
that it pickles by name), so a row depends only on its task, never on the engine or the
worker count. Workers run with one BLAS/OpenMP thread each (`WORKER_ENV`): parallelism comes
from the runs, and a reduction's order never depends on a thread count. At most a few tasks
per worker are in flight, so a stop (SIGINT/SIGTERM) cancels the rest at once; local workers
are terminated on a stop and exit by themselves when the study process dies (SIGKILL
included).
"""

from __future__ import annotations

import contextlib
import logging
import multiprocessing
import os
import signal
import threading
import time
from collections.abc import Callable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from ..shutdown import skip_final_collection
from ..threads import THREAD_VARIABLES, usable_cores
from .errors import StudyError

ENGINES = ("local", "ray")
WORKER_ENV = dict.fromkeys(THREAD_VARIABLES, "1")
RAY_MISSING = "the ray engine needs `pip install lbcs_mujoco[ray]`"
POLL_S = 0.2
END_WAIT_S = 5.0  # a stopped worker's time to die of SIGTERM before SIGKILL
StopCheck = Callable[[], str | None]
TaskFunction = Callable[[dict], dict]


class EngineError(RuntimeError):
    """The engine itself broke (a worker process died, the cluster went away): exit 1."""


def check_engine(engine: str) -> None:
    """Refuse an engine that cannot run here before anything is written (exit 2)."""
    if engine not in ENGINES:
        raise StudyError(f"--engine {engine!r}: expected one of {', '.join(ENGINES)}")
    if engine == "ray":
        _import_ray()


def make_engine(engine: str, workers: int | None = None, ray_address: str | None = None,
                tasks: int | None = None) -> LocalEngine | RayEngine:
    """The engine named `engine`: Ray at `ray_address`, or a pool of `workers` processes
    (default: every core this process may run on), never more than `tasks`."""
    check_engine(engine)
    if engine == "ray":
        return RayEngine(address=ray_address, workers=workers)
    count = workers or usable_cores()
    return LocalEngine(workers=max(1, min(count, tasks or count)))


def _import_ray() -> Any:
    try:
        import ray
    except ImportError:
        raise StudyError(RAY_MISSING) from None
    return ray


# ---------------------------------------------------------------------------------------------
# Local: a process pool of spawned workers


def _worker_init(parent_pid: int) -> None:
    """In each worker: leave Ctrl-C to the parent, exit when the parent is gone, and exit
    without the final collection (shutdown.py)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    skip_final_collection()

    def watch() -> None:
        while True:
            time.sleep(0.5)
            if os.getppid() != parent_pid:
                os._exit(1)

    threading.Thread(target=watch, name="parent-watch", daemon=True).start()


@contextlib.contextmanager
def _worker_environment() -> Iterator[None]:
    """Spawned workers copy os.environ when they start: one BLAS thread each."""
    saved = {key: os.environ.get(key) for key in WORKER_ENV}
    os.environ.update(WORKER_ENV)
    try:
        yield
    finally:
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value


class LocalEngine:
    """`concurrent.futures.ProcessPoolExecutor` with the "spawn" context (safe with MuJoCo:
    no forked interpreter state, the same on Linux and macOS)."""

    def __init__(self, workers: int) -> None:
        self.workers = workers

    def run(self, function: TaskFunction, tasks: list[dict],
            should_stop: StopCheck | None = None) -> Iterator[dict]:
        """`function(task)` for every task in the pool; rows as they complete, until
        `should_stop()` names a reason (then the workers are terminated)."""
        context = multiprocessing.get_context("spawn")
        stopped = False
        with _worker_environment():
            pool = ProcessPoolExecutor(max_workers=self.workers, mp_context=context,
                                       initializer=_worker_init, initargs=(os.getpid(),))
            try:
                queue = iter(tasks)
                pending: set[Future] = set()
                window = 2 * self.workers

                def refill() -> None:
                    while len(pending) < window and (task := next(queue, None)) is not None:
                        pending.add(pool.submit(function, task))

                refill()
                while pending:
                    done, pending = wait(pending, timeout=POLL_S, return_when=FIRST_COMPLETED)
                    for future in done:
                        try:
                            yield future.result()
                        except BrokenProcessPool as err:
                            raise EngineError(f"a worker process died ({err}); rerun "
                                              "the same command to resume") from None
                    if should_stop is not None and should_stop():
                        stopped = True
                        return
                    refill()
            except GeneratorExit:
                stopped = True
                raise
            finally:
                if stopped:
                    _end_workers(list((getattr(pool, "_processes", None) or {}).values()))
                # no wait: after a complete run the workers exit (0.1-0.2 s each) while the
                # study writes its outputs; the pool's own thread joins them, and the
                # interpreter joins that thread when it exits
                pool.shutdown(wait=False, cancel_futures=True)


def _end_workers(processes: list[multiprocessing.process.BaseProcess]) -> None:
    """Terminate the workers of a stopped study and wait until they are gone, killing any
    that outlives SIGTERM by END_WAIT_S: the pool's thread then finds every worker dead and
    ends, so the study's exit never waits on a worker."""
    for process in processes:
        process.terminate()
    deadline = time.monotonic() + END_WAIT_S
    for process in processes:
        process.join(timeout=max(0.0, deadline - time.monotonic()))
        if process.is_alive():
            process.kill()
            process.join()


# ---------------------------------------------------------------------------------------------
# Ray: the same tasks as Ray remote functions


class RayEngine:
    """`ray.init(address=...)` from `address` or $RAY_ADDRESS, else a local Ray with `workers`
    CPUs (all when None). A Ray that is already initialized (a test, a notebook) is used as is.
    Cluster nodes need lbcs_mujoco installed, at the same version as the driver."""

    def __init__(self, address: str | None = None, workers: int | None = None) -> None:
        self.address = address
        self.workers = workers

    def run(self, function: TaskFunction, tasks: list[dict],
            should_stop: StopCheck | None = None) -> Iterator[dict]:
        """`function(task)` for every task as a Ray task; rows as they complete, until
        `should_stop()` names a reason (then the tasks in flight are cancelled)."""
        ray = _import_ray()
        started = False
        if not ray.is_initialized():
            address = self.address or os.environ.get("RAY_ADDRESS") or None
            options: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False,
                                       "logging_level": logging.WARNING,
                                       "runtime_env": {"env_vars": dict(WORKER_ENV)}}
            try:
                if address:
                    ray.init(address=address, **options)
                else:
                    ray.init(num_cpus=self.workers, **options)
            except Exception as err:  # ConnectionError, RuntimeError, ValueError from Ray
                raise EngineError(f"cannot start or reach Ray ({address or 'local'}): "
                                  f"{str(err).splitlines()[0] if str(err) else err!r}") from None
            started = True
        remote = ray.remote(num_cpus=1, max_retries=2)(function)
        pending: list[Any] = []
        try:
            cpus = int(ray.cluster_resources().get("CPU", 1)) or 1
            window = max(4, 2 * cpus)
            queue = iter(tasks)

            def refill() -> None:
                while len(pending) < window and (task := next(queue, None)) is not None:
                    pending.append(remote.remote(task))

            refill()
            while pending:
                done, rest = ray.wait(pending, num_returns=1, timeout=POLL_S)
                pending[:] = rest
                for ref in done:
                    try:
                        row = ray.get(ref)
                    except Exception as err:  # RayError: a worker or node died
                        raise EngineError(f"a Ray task failed ({type(err).__name__}); rerun "
                                          "the same command to resume") from None
                    yield row
                if should_stop is not None and should_stop():
                    return
                refill()
        finally:
            for ref in pending:
                with contextlib.suppress(Exception):
                    ray.cancel(ref, force=True)
            if started:
                ray.shutdown()
