"""How the compiled core is built: one numba decorator per role, so every part compiles alike.

* :data:`kernel` — a compiled function called from Python (a batch loop or a helper).
* :data:`row` — a piece of a kernel's inner loop (the plant's block stages, RK4, the IBS, the
  mixer, the reference, the wind), inlined into its callers at numba-IR level. Left as calls,
  every compiled call increfs and decrefs each array argument with an atomic instruction
  (≈ 70 per physics step in the row-by-row kernel this replaced), and on two threads sharing
  one batch array those contend for one cache line; inlined, numba prunes most of them. An
  inlined call *inside* a loop that should vectorise still brings its argument refcounts into
  the loop body, so the plant's stages each own their loop over the lanes
  (:func:`quad_env.dynamics.derivative_block`). Inlining changes no arithmetic: results are
  bit-identical. A row function called from Python (tests, helpers) compiles on its own.
* :func:`serial_and_parallel` — one batch loop built twice, on one core and on all.

All roles use numpy's error model (division by zero gives inf/NaN, caught by the kernels'
finiteness checks, instead of raising inside a compiled loop) and numba's on-disk cache.

numba keys a cached function to its own file only: after an edit of a row function in one
module, a kernel in another module would load its cached machine code with the old row
inlined. :func:`drop_stale_cache` (run on import) empties this package's numba cache when any
of its sources changed since the cache was written.
"""

from __future__ import annotations

import hashlib
import os
import types
from pathlib import Path

import numba as nb

PACKAGE = Path(__file__).resolve().parent
STAMP = "numba-sources.sha256"
"""File in the package's ``__pycache__`` holding the digest of the sources the cache is for."""


def sources_digest(package: Path = PACKAGE) -> str:
    """SHA-256 of the package's Python sources (names and contents)."""
    h = hashlib.sha256()
    for path in sorted(package.glob("*.py")):
        h.update(path.name.encode())
        h.update(path.read_bytes())
    return h.hexdigest()


def drop_stale_cache(package: Path = PACKAGE) -> bool:
    """Delete the package's numba cache files if its sources changed; True if it did.

    Only the default cache location (the package's ``__pycache__``) is managed; with
    ``NUMBA_CACHE_DIR`` set, clear that directory after editing the core. An unwritable cache
    is left alone (numba then compiles as usual).
    """
    cache = package / "__pycache__"
    digest = sources_digest(package)
    stamp = cache / STAMP
    try:
        if stamp.read_text() == digest:
            return False
    except OSError:
        pass
    try:
        for path in [*cache.glob("*.nbi"), *cache.glob("*.nbc")]:
            path.unlink(missing_ok=True)
        cache.mkdir(exist_ok=True)
        tmp = cache / f"{STAMP}.{os.getpid()}"
        tmp.write_text(digest)
        os.replace(tmp, stamp)
    except OSError:
        return False
    return True


if not os.environ.get("NUMBA_CACHE_DIR"):
    drop_stale_cache()

kernel = nb.njit(cache=True, error_model="numpy")
"""Decorator: a compiled function called from Python."""

row = nb.njit(cache=True, error_model="numpy", inline="always")
"""Decorator: a per-vehicle function inlined into the kernels that call it."""


def serial_and_parallel(fn):
    """Compile one batch loop twice: on one core and across all cores (``prange``).

    The parallel build gets its own function name: numba's on-disk cache is keyed by the
    function's name and line, so two builds of one function would share (and swap) entries.
    """
    clone = types.FunctionType(fn.__code__, fn.__globals__, fn.__name__ + "_parallel",
                               fn.__defaults__, fn.__closure__)
    clone.__qualname__ = fn.__qualname__ + "_parallel"
    return (nb.njit(cache=True, error_model="numpy")(fn),
            nb.njit(cache=True, error_model="numpy", parallel=True)(clone))
