"""The numba cache guard: a kernel never runs machine code compiled from older sources."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import pytest

from quad_env import jit


def _package(tmp_path):
    (tmp_path / "a.py").write_text("x = 1\n")
    (tmp_path / "b.py").write_text("y = 2\n")
    cache = tmp_path / "__pycache__"
    cache.mkdir()
    return cache


def _fill(cache):
    for name in ("a.kernel-10.py311.nbi", "a.kernel-10.py311.1.nbc", "b.cpython-311.pyc"):
        (cache / name).write_text("cached")


def test_cache_is_kept_while_the_sources_are_unchanged(tmp_path):
    cache = _package(tmp_path)
    assert jit.drop_stale_cache(tmp_path)  # no stamp yet: nothing can be trusted
    _fill(cache)
    assert not jit.drop_stale_cache(tmp_path)
    assert sorted(p.name for p in cache.iterdir()) == sorted(
        ["a.kernel-10.py311.nbi", "a.kernel-10.py311.1.nbc", "b.cpython-311.pyc", jit.STAMP])


def test_editing_any_source_drops_the_numba_files_only(tmp_path):
    cache = _package(tmp_path)
    jit.drop_stale_cache(tmp_path)
    _fill(cache)
    (tmp_path / "b.py").write_text("y = 3\n")  # an edit in another module than the kernel's
    assert jit.drop_stale_cache(tmp_path)
    assert sorted(p.name for p in cache.iterdir()) == ["b.cpython-311.pyc", jit.STAMP]
    assert (cache / jit.STAMP).read_text() == jit.sources_digest(tmp_path)


def test_the_digest_covers_names_and_contents(tmp_path):
    _package(tmp_path)
    before = jit.sources_digest(tmp_path)
    (tmp_path / "a.py").rename(tmp_path / "c.py")
    assert jit.sources_digest(tmp_path) != before


def _two_module_package(root, register: bool):
    """A package whose cached kernel (kern.g) inlines a row function of another module."""
    pkg = root / "pkgx"
    pkg.mkdir()
    (pkg / "__init__.py").write_text(textwrap.dedent(f"""
        from pathlib import Path
        from quad_env import jit
        if {register}:
            jit.stamp_package_caches(Path(__file__).parent)
    """))
    (pkg / "rows.py").write_text("from quad_env.jit import row\n\n\n@row\ndef f(x):\n"
                                 "    return x + 1.0\n")
    (pkg / "kern.py").write_text("from pkgx.rows import f\nfrom quad_env.jit import kernel\n\n\n"
                                 "@kernel\ndef g(x):\n    return f(x)\n")
    return pkg


def _g_of_one(root) -> float:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(root), *sys.path])}
    env.pop("NUMBA_CACHE_DIR", None)
    out = subprocess.run([sys.executable, "-c", "import pkgx.kern as k; print(k.g(1.0))"],
                         cwd=root, env=env, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    return float(out.stdout.split()[-1])


@pytest.mark.parametrize("register", [True, False])
def test_an_edit_in_another_module_recompiles_the_cached_kernel(tmp_path, register):
    """With the package stamp, editing the inlined row recompiles the kernel; without it, numba
    loads the stale machine code (the hazard the stamp exists for)."""
    pkg = _two_module_package(tmp_path, register)
    assert _g_of_one(tmp_path) == 2.0
    assert list((pkg / "__pycache__").glob("kern.g-*.nbi"))  # cached
    (pkg / "rows.py").write_text((pkg / "rows.py").read_text().replace("1.0", "2.0"))
    assert _g_of_one(tmp_path) == (3.0 if register else 2.0)


def test_quad_env_kernels_are_stamped_with_the_package_digest():
    from numba.core import caching

    from quad_env.simulator import _advance_serial

    locator = caching.FunctionCache(_advance_serial.py_func)._impl.locator
    assert type(locator).__name__.startswith("PackageStamped")
    assert locator.get_source_stamp()[1] == jit.sources_digest()
