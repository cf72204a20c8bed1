"""Helpers for tests of interrupted writes: a write that stops half-way, a check for leftovers."""

from __future__ import annotations

import pathlib


def no_temp_files(folder: pathlib.Path) -> None:
    left = [p for p in folder.rglob("*") if p.name.endswith(".tmp")]
    assert not left, left


def write_half_then_fail(monkeypatch, exc: BaseException, name_prefix: str) -> list:
    """Make Path.write_text write half its text to matching temp files, then raise ``exc``."""
    real = pathlib.Path.write_text
    hits = []

    def partial(self, data, *args, **kwargs):
        if self.name.startswith(name_prefix):
            hits.append(self)
            real(self, data[: len(data) // 2], *args, **kwargs)
            raise exc
        return real(self, data, *args, **kwargs)

    monkeypatch.setattr(pathlib.Path, "write_text", partial)
    return hits
