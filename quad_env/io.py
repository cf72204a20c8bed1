"""Atomic file writes and run provenance, shared by training and evaluation.

Every result, checkpoint and figure is written to a temporary file in the same folder and
moved into place with :func:`os.replace`, so an interrupted run never leaves a half file.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import math
import os
import platform
import shutil
import subprocess
import tempfile
import time
import zipfile
from collections.abc import Iterable, Iterator
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success it replaces ``path`` atomically."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        # mkstemp makes 0600 files; give results the usual permissions (0666 minus umask).
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp_path, 0o666 & ~umask)
        os.replace(tmp_path, target)
    finally:
        if tmp_path.exists():
            tmp_path.unlink()


RESULT_MARKER = ".quadfibs-results"
"""File inside every result set: a folder without it is never replaced."""


def check_writable_place(target: Path, start: Path) -> None:
    """Raise ``ValueError`` unless the nearest existing folder at or above ``start`` is writable.

    ``target`` is the ``--out`` the message names; ``start`` where writing begins.
    """
    parent = start
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir() or not os.access(parent, os.W_OK | os.X_OK):
        raise ValueError(f"--out {str(target)!r}: cannot write in {str(parent)!r}")
    # Permissions are not the whole story (root under /proc, a read-only mount): try it.
    try:
        os.rmdir(tempfile.mkdtemp(prefix=".quadfibs-probe.", dir=parent))
    except OSError as exc:
        raise ValueError(f"--out {str(target)!r}: cannot create a folder in {str(parent)!r} "
                         f"({exc.strerror or type(exc).__name__})") from None


def check_output_dir(path: str | Path) -> Path:
    """Fail early, before any work, unless ``path`` can receive a result set.

    Valid: a missing folder whose nearest existing parent is a writable folder, an empty
    folder, or a previous result set (it holds :data:`RESULT_MARKER`).

    Raises:
        ValueError: naming what is wrong with ``path``.
    """
    target = Path(path)
    if target.is_symlink():
        raise ValueError(f"--out {str(target)!r} is a symbolic link; give the folder itself")
    here = Path.cwd().resolve()
    if target.resolve() == here or target.resolve() in here.parents:
        raise ValueError(f"--out {str(target)!r} is the working folder or one above it; valid: "
                         "a folder of its own for the result set")
    if target.exists() and not target.is_dir():
        raise ValueError(f"--out {str(target)!r} is a file; valid: a folder (new, empty or a "
                         "previous result set)")
    if target.is_dir() and any(target.iterdir()) and not (target / RESULT_MARKER).exists():
        raise ValueError(f"--out {str(target)!r} is a non-empty folder that is not a quadfibs "
                         "result set; valid: a new or empty folder, or a previous result set")
    check_writable_place(target, target.parent)
    return target


@contextlib.contextmanager
def exclusive(path: str | Path, what: str = "a quadfibs run") -> Iterator[Path]:
    """Hold the one writer's lock of ``path`` meanwhile (a hidden ``.NAME.lock`` beside it).

    The lock file is removed on release.

    A second writer of the same ``path`` is refused at once, in one line naming the first
    one's process, instead of both writing and the later one silently replacing the other's
    result (POSIX ``flock``; released when the holder exits, however it exits).

    Raises:
        ValueError: while another process (or another open lock) holds it.
    """
    import fcntl

    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    lock = target.parent / f".{target.name}.lock"
    while True:
        f = open(lock, "a+")  # noqa: SIM115  (held open for the whole block)
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            f.seek(0)
            holder = f.read().strip() or "another process"
            f.close()
            raise ValueError(f"{str(target)!r} is being written by {what} ({holder}); wait "
                             "for it to finish or choose another folder") from None
        try:  # the holder before us may have removed the file we opened: lock the new one
            same = os.fstat(f.fileno()).st_ino == os.stat(lock).st_ino
        except FileNotFoundError:
            same = False
        if same:
            break
        f.close()
    try:
        f.seek(0)
        f.truncate()
        f.write(f"pid {os.getpid()}, since {time.strftime('%H:%M:%S')}\n")
        f.flush()
        yield target
    finally:
        lock.unlink(missing_ok=True)  # removed while held, so no stale file stays behind
        f.close()


@contextlib.contextmanager
def atomic_dir(path: str | Path) -> Iterator[Path]:
    """Yield an empty temporary folder beside ``path``; on success it replaces ``path`` whole.

    A reader only ever sees one complete result set: an interrupted run leaves the previous
    folder as it was (and no stale files of an older run beside the new ones). ``path`` is
    checked with :func:`check_output_dir` first, so a folder that is not a result set is
    never replaced.
    """
    target = check_output_dir(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".partial", dir=target.parent))
    try:
        yield tmp
        (tmp / RESULT_MARKER).write_text("written by quadfibs; replaced whole by the next run\n")
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o777 & ~umask)
        old = None
        try:
            # Checked again: the folder may have changed while the run worked.
            check_output_dir(target)
            if target.exists():
                old = target.parent / f".{target.name}.{os.getpid()}.old"
                os.replace(target, old)
            os.replace(tmp, target)
        except (OSError, ValueError) as exc:
            kept = target.parent / f"{target.name}.new-{os.getpid()}"
            os.replace(tmp, kept)
            if old is not None and not target.exists():
                os.replace(old, target)
            raise ValueError(f"could not put the result set in place at {str(target)!r} "
                             f"({exc}); it is kept at {str(kept)!r}") from None
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def atomic_write_text(path: str | Path, text: str) -> Path:
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(path)


def atomic_write_npz(path: str | Path, arrays: dict[str, np.ndarray]) -> Path:
    """Arrays as one uncompressed ``.npz`` (weights only: no object arrays, no pickle)."""
    buffer = io.BytesIO()
    for name, a in arrays.items():
        if np.asarray(a).dtype == object:
            raise ValueError(f"array {name!r} holds Python objects; weights files hold numbers")
    np.savez(buffer, **{k: np.asarray(v) for k, v in arrays.items()})
    return atomic_write_bytes(path, buffer.getvalue())


def read_npz(path: str | Path, names: Iterable[str]) -> dict[str, np.ndarray]:
    """The arrays ``names`` of a weights file :func:`atomic_write_npz` wrote, as float64.

    Loaded without pickle (``allow_pickle=False``): a file holding objects is refused.

    Raises:
        ValueError: for a missing or unreadable file, or one without every array of ``names``.
    """
    path, names = Path(path), list(names)
    try:
        with np.load(path, allow_pickle=False) as data:
            held = sorted(data.files)
            arrays = {n: np.ascontiguousarray(data[n], dtype=np.float64)
                      for n in names if n in held}
    except (OSError, EOFError, ValueError, zipfile.BadZipFile) as exc:
        # absent, truncated, pickled, or not an npz at all
        raise ValueError(f"{path}: not a readable weights file ({exc})") from exc
    missing = [n for n in names if n not in arrays]
    if missing:
        raise ValueError(f"{path}: weights file lacks {missing}; it holds {held}")
    return arrays


def strict_json(obj: Any) -> Any:
    """``obj`` with every non-finite float (NaN, ±inf) replaced by None, recursively."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: strict_json(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [strict_json(v) for v in obj]
    return obj


def atomic_write_json(path: str | Path, obj: Any) -> Path:
    """Strict JSON (RFC 8259): undefined numbers (NaN, inf) are written as ``null``."""
    return atomic_write_text(path, json.dumps(strict_json(obj), indent=2, allow_nan=False) + "\n")


def sha256(path: str | Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def package_versions() -> dict[str, str]:
    """Versions of the packages a result depends on."""
    out = {"python": platform.python_version()}
    for name in ("quadfibs", "numpy", "numba", "gymnasium", "stable-baselines3", "torch"):
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def git_commit() -> str | None:
    """The commit of the source tree this package runs from, if it is a git checkout."""
    try:
        here = Path(__file__).resolve().parent
        res = subprocess.run(["git", "rev-parse", "HEAD"], cwd=here, capture_output=True,
                             text=True, timeout=5, check=False)
        return res.stdout.strip() or None
    except (OSError, subprocess.SubprocessError):
        return None
