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

numba stamps a cached function with its own source file only: after an edit of a row
function in one module, a kernel in another module would load its cached machine code with the
old row inlined. :func:`stamp_package_caches` (run on import) adds the digest of all of this
package's sources to the stamp of every cached function defined in it, wherever numba keeps
the cache (in the tree, ``NUMBA_CACHE_DIR`` or the per-user directory); an entry written from
other sources — by an older checkout, or by a process still running older code — is then
recompiled instead of loaded. It uses numba's cache-locator classes (not public API); should a
numba release drop them, :func:`drop_stale_cache` empties the in-tree cache on a source change
instead.
"""

from __future__ import annotations

import hashlib
import os
import types
import warnings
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


def _stamped(base: type, package: Path, digest: str) -> type:
    """A numba cache locator like ``base`` for functions of ``package``, its stamp + digest."""

    class PackageStamped(base):
        @classmethod
        def from_function(cls, py_func, py_file):
            if Path(py_file).resolve().parent != package:
                return None
            return super().from_function(py_func, py_file)

        def get_source_stamp(self):
            return (super().get_source_stamp(), digest)

    PackageStamped.__name__ = PackageStamped.__qualname__ = f"PackageStamped{base.__name__}"
    return PackageStamped


def stamp_package_caches(package: Path = PACKAGE) -> bool:
    """Key every cached numba function of ``package`` to the digest of all its sources.

    Returns False (and changes nothing) if this numba has no cache-locator classes to extend.
    """
    try:
        from numba.core import caching

        impl = caching.CacheImpl
        bases = (caching.UserProvidedCacheLocator, caching.InTreeCacheLocator,
                 caching.UserWideCacheLocator)
        locators = list(impl._locator_classes)
    except AttributeError:
        return False
    package = package.resolve()
    ours = [_stamped(base, package, sources_digest(package)) for base in bases]
    impl._locator_classes = ours + locators
    return True


def drop_stale_cache(package: Path = PACKAGE) -> bool:
    """Delete the package's numba cache files if its sources changed; True if it did.

    The fallback of :func:`stamp_package_caches`: it manages only the in-tree cache (the
    package's ``__pycache__``), not ``NUMBA_CACHE_DIR`` or the per-user cache directory.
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


if not stamp_package_caches():
    drop_stale_cache()

if nb.config.USING_SVML:
    # With Intel's SVML numba vectorises the plant's trigonometry loop with SVML's sin/cos
    # (≤ 4 ulp, not glibc's): lanes in the vector body and in the scalar tail of a block would
    # round differently, and a vehicle's run would depend on its batch.
    warnings.warn("numba is using Intel SVML: QuadFIBS's batch = loop bit-for-bit guarantee "
                  "needs NUMBA_DISABLE_INTEL_SVML=1 in the environment", stacklevel=2)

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
