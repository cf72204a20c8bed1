"""The numba cache guard: a kernel never runs machine code compiled from older sources."""

from __future__ import annotations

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
