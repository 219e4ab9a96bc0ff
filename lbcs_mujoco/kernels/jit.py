"""Where numba caches the compiled kernels, and the one line a first (compiling) run prints.

    from .jit import JIT, cache_location        # before any @njit in this package
    ensure_compiled([(dispatcher, signature), ...])

numba caches next to the source (`kernels/__pycache__`) when that directory is writable: an
editable install, or a regular one into a user-owned environment. When it is not (a system
or read-only install), the kernels cache into the user cache dir instead,
`$XDG_CACHE_HOME/lbcs_mujoco/numba` (default `~/.cache/lbcs_mujoco/numba`). A
`NUMBA_CACHE_DIR` the user set always wins. Inside that place the kernels go into a folder
named after a digest of every kernel source file, the constants they bake in from outside
kernels/ (`BAKED_IN`) and numba's version (`kernel_digest`):
numba checks only the timestamp of a function's own file, so a kernel that inlines code
from a changed file would otherwise load its stale machine code; with the digest any
change of any kernel file compiles afresh (an older folder can be deleted). The choice is
made for this package's functions only: numba's own setting is restored once they are
decorated, so other numba code in the process is unaffected.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import sys
import tempfile
import time
from collections.abc import Iterator, Mapping
from pathlib import Path

# fastmath off (results comparable to numpy's, bit-identical across processes);
# error_model="numpy": a division by zero gives inf/nan instead of raising, which also lets
# LLVM vectorise the pair loops; nogil so a caller may run controllers in threads.
JIT = {"cache": True, "error_model": "numpy", "fastmath": False, "nogil": True}
# Internal helpers are not cached themselves: each entry point's cache holds the code it links.
HELPER = {**JIT, "cache": False}
# The steppers' helpers are inlined in numba's IR instead: numba optimises and generates the
# machine code of a library again in each library that calls it, so every level of calls
# between a stepper and the evaluation adds a full pass over the evaluation's code.
INLINE = {**HELPER, "inline": "always"}

COMPILE_NOTICE = "compiling the LbCS kernels (first run, cached afterwards)..."


def _writable_dir(path: Path) -> bool:
    """Whether `path` exists or can be made, and a file can be created in it."""
    try:
        path.mkdir(parents=True, exist_ok=True)
        tempfile.TemporaryFile(dir=path).close()
    except OSError:
        return False
    return True


def user_cache_dir(environ: Mapping[str, str]) -> Path:
    """`$XDG_CACHE_HOME/lbcs_mujoco/numba`, `~/.cache/lbcs_mujoco/numba` without it."""
    home = environ.get("HOME") or os.path.expanduser("~")
    base = environ.get("XDG_CACHE_HOME") or os.path.join(home, ".cache")
    return Path(base) / "lbcs_mujoco" / "numba"


def choose_cache_dir(package_dir: Path, environ: Mapping[str, str]) -> str | None:
    """The NUMBA_CACHE_DIR to use for the kernels, or None for numba's in-tree cache
    (`package_dir/__pycache__`). The user's NUMBA_CACHE_DIR is kept as it is."""
    if environ.get("NUMBA_CACHE_DIR"):
        return environ["NUMBA_CACHE_DIR"]
    if _writable_dir(package_dir / "__pycache__"):
        return None
    return str(user_cache_dir(environ))


# Files outside kernels/ whose constants and functions the compiled code bakes in (the RK4 and
# Dormand-Prince tableaux, dopri5's step-size rule), relative to the package: a change there
# must compile afresh too.
BAKED_IN = ("integration/dopri5.py", "integration/runge_kutta.py")


def kernel_digest(package_dir: Path) -> str:
    """12 hex digits of sha256 over numba's version, every `*.py` of `package_dir` and the
    `BAKED_IN` files beside it (names and contents, in name order; a missing one is skipped)."""
    import numba

    digest = hashlib.sha256(numba.__version__.encode())
    baked = [package_dir.parent / name for name in BAKED_IN]
    for path in sorted(package_dir.glob("*.py")) + [p for p in baked if p.exists()]:
        digest.update(path.name.encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()[:12]


@contextlib.contextmanager
def cache_location(package_dir: Path) -> Iterator[None]:
    """Decorate the kernels inside this block: numba picks each function's cache directory
    when it is decorated (numba.core.config.CACHE_DIR), and the setting is restored after.
    The directory is `choose_cache_dir`'s (or the package's __pycache__) / lbcs_kernels-
    <kernel_digest>."""
    from numba.core import config

    base = choose_cache_dir(package_dir, os.environ) or str(package_dir / "__pycache__")
    saved = config.CACHE_DIR
    config.CACHE_DIR = str(Path(base) / f"lbcs_kernels-{kernel_digest(package_dir)}")
    try:
        yield
    finally:
        config.CACHE_DIR = saved


def in_cache(dispatcher, signature: tuple) -> bool:
    """Whether numba's cache index for this function exists (a stale one is still a miss
    when compiled; the notice then comes after the fact)."""
    cache = getattr(dispatcher, "_cache", None)
    index = getattr(getattr(cache, "_cache_file", None), "_index_path", None)
    return index is not None and os.path.exists(index)


def ensure_compiled(entries: list[tuple[object, tuple]], helper=None) -> float | None:
    """Compile (or load from the cache) each (dispatcher, signature) in order, each then barred
    from compiling again: a call with other argument types is a TypeError, never a silent
    recompile, and a later entry calling an earlier one uses its code (by safe conversion).
    When anything has to be compiled, one line on stderr says so with the time it took; a
    cached run prints nothing. `helper` (background.CompileHelper), when its entries are not
    cached, compiles them in another process meanwhile; they are loaded here after the
    others. Returns the compile time in seconds, or None when everything came from the
    cache."""
    started = time.perf_counter()
    announced = not all(in_cache(d, s) for d, s in entries)
    if announced:
        print(COMPILE_NOTICE, end="", file=sys.stderr, flush=True)
    aside = announced and helper is not None and not all(in_cache(d, s)
                                                          for d, s in helper.entries)
    deferred = helper.entries if aside and helper.start() else []
    try:
        for dispatcher, signature in [entry for entry in entries if entry not in deferred]:
            dispatcher.compile(signature)
            dispatcher.disable_compile()  # later entries calling it reuse this specialization
        if deferred:
            helper.wait()  # what it did not compile is compiled here, in order
        for dispatcher, signature in deferred:
            dispatcher.compile(signature)
            dispatcher.disable_compile()
    except BaseException:
        if helper is not None:
            helper.stop()
        if announced:
            print(" failed", file=sys.stderr, flush=True)
        raise
    compiled = any(sum(d.stats.cache_misses.values()) for d, _ in entries)
    elapsed = time.perf_counter() - started
    if announced or compiled:
        print(("" if announced else COMPILE_NOTICE) + f" {elapsed:.1f} s", file=sys.stderr,
              flush=True)
    return elapsed if compiled else None
