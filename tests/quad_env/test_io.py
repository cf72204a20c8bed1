"""quad_env.io: atomic writes leave the old file or the new one, never half of either."""

from __future__ import annotations

import json

import pytest

from quad_env import io as qio
from tests.writes import no_temp_files as _no_temp_files
from tests.writes import write_half_then_fail as _write_half_then_fail


@pytest.mark.parametrize("old", [None, "old content\n"], ids=["new-file", "existing-file"])
def test_interrupted_text_write_leaves_no_half_file(tmp_path, monkeypatch, old):
    target = tmp_path / "sub" / "result.json"
    if old is not None:
        target.parent.mkdir()
        target.write_text(old)
    hits = _write_half_then_fail(monkeypatch, OSError("disk full"), ".result.json.")
    with pytest.raises(OSError, match="disk full"):
        qio.atomic_write_json(target, {"values": list(range(100))})
    assert hits, "the temp-file write was not intercepted"
    if old is None:
        assert not target.exists()
    else:
        assert target.read_text() == old
    _no_temp_files(tmp_path)


def test_failing_serialisation_leaves_the_old_file(tmp_path, monkeypatch):
    target = tmp_path / "summary.json"
    qio.atomic_write_json(target, {"a": 1})

    def boom(*args, **kwargs):
        raise TypeError("not serialisable")

    monkeypatch.setattr(qio.json, "dumps", boom)
    with pytest.raises(TypeError):
        qio.atomic_write_json(target, {"a": 2})
    assert json.loads(target.read_text()) == {"a": 1}
    _no_temp_files(tmp_path)


def test_exception_inside_atomic_path_keeps_the_old_file(tmp_path):
    target = tmp_path / "fig.png"
    target.write_bytes(b"old")
    with pytest.raises(KeyboardInterrupt):
        with qio.atomic_path(target) as tmp:
            assert tmp.parent == target.parent and tmp != target
            tmp.write_bytes(b"half a PNG")
            raise KeyboardInterrupt
    assert target.read_bytes() == b"old"
    _no_temp_files(tmp_path)
    with qio.atomic_path(target) as tmp:
        tmp.write_bytes(b"new")
    assert target.read_bytes() == b"new"
    _no_temp_files(tmp_path)


def test_weights_files_round_trip_bit_for_bit_and_refuse_what_is_not_weights(tmp_path):
    import pickle

    import numpy as np

    from quad_env.io import atomic_write_npz, read_npz

    w = {"a": np.random.default_rng(0).standard_normal((3, 4)), "b": np.arange(3.0)}
    path = atomic_write_npz(tmp_path / "w.npz", w)
    back = read_npz(path, ["a", "b"])
    assert all(np.array_equal(back[k], w[k]) and back[k].dtype == np.float64 for k in w)
    with pytest.raises(ValueError, match=r"lacks \['c'\]; it holds \['a', 'b'\]"):
        read_npz(path, ["a", "c"])
    with pytest.raises(ValueError, match="holds Python objects"):
        atomic_write_npz(tmp_path / "o.npz", {"x": np.array([{"k": 1}], dtype=object)})
    (tmp_path / "p.npz").write_bytes(pickle.dumps({"a": 1}))
    (tmp_path / "t.npz").write_bytes(path.read_bytes()[:40])
    for bad in ("p.npz", "t.npz", "missing.npz"):
        with pytest.raises(ValueError, match="not a readable weights file"):
            read_npz(tmp_path / bad, ["a"])


def test_one_writer_at_a_time_and_no_lock_file_left(tmp_path):
    from quad_env.io import exclusive

    out = tmp_path / "res"
    with exclusive(out, "a test"):
        assert (tmp_path / ".res.lock").read_text().startswith("pid ")
        with pytest.raises(ValueError, match=r"'.*res' is being written by a test \(pid \d+"):
            with exclusive(out, "a test"):
                pass
    assert list(tmp_path.iterdir()) == []
    with exclusive(out):  # free again
        pass
