"""A training run's folder: checkpoints (SB3 zip + VecNormalize statistics), its manifest."""

from __future__ import annotations

import io
import json
import re
import time
from pathlib import Path

from agents.config import TrainConfig
from quad_env.envs.task import DEFAULT_ACTION_SCALE  # the training env's scale
from quad_env.io import (
    atomic_path,
    atomic_write_json,
    check_writable_place,
    git_commit,
    package_versions,
    sha256,
)
from quad_env.physics.params import DEFAULT_PARAMS, describe

SELECTED = "selected_policy.pt"
"""The checkpoint chosen on validation seeds, exported weights-only (what gets shipped)."""

_CKPT = re.compile(r"^(?P<prefix>.+)_(?P<steps>\d+)_steps\.zip$")


def vecnormalize_path(zip_path: Path) -> Path:
    """``prefix_vecnormalize_{steps}_steps.pkl`` beside ``prefix_{steps}_steps.zip``."""
    stem = zip_path.stem
    if stem.endswith("_steps"):
        prefix, steps, _ = stem.rsplit("_", 2)
        return zip_path.with_name(f"{prefix}_vecnormalize_{steps}_steps.pkl")
    return zip_path.with_name(f"{stem}_vecnormalize.pkl")


def list_checkpoints(folder: str | Path) -> list[tuple[int, Path]]:
    """``(steps, path)`` of every complete SB3 checkpoint in ``folder``, in step order.

    A zip without its VecNormalize statistics beside it is incomplete and skipped.
    """
    out = []
    for p in Path(folder).glob("*_steps.zip"):
        m = _CKPT.match(p.name)
        if m and "_vecnormalize" not in m["prefix"] and vecnormalize_path(p).exists():
            out.append((int(m["steps"]), p))
    return sorted(out)


def save_checkpoint(model, norm, out: Path, cfg: TrainConfig, steps: int) -> Path:
    """``{prefix}_{steps}_steps.zip`` + its VecNormalize stats, atomically; updates the manifest."""
    zip_path = out / f"{cfg.prefix}_{steps}_steps.zip"
    pkl_path = vecnormalize_path(zip_path)
    buf = io.BytesIO()
    model.save(buf)
    # Statistics first, the zip last: a zip only ever exists with its statistics beside it.
    with atomic_path(pkl_path) as tmp:
        norm.save(str(tmp))
    with atomic_path(zip_path) as tmp:
        tmp.write_bytes(buf.getvalue())
    write_manifest(out, cfg)
    return zip_path


def write_manifest(out: Path, cfg: TrainConfig, extra: dict | None = None) -> None:
    """``manifest.json``: config, seed, versions, commit and the sha256 of every file."""
    files = {
        p.name: sha256(p)
        for p in sorted(out.iterdir())
        if p.is_file() and p.suffix in (".zip", ".pkl", ".pt", ".json")
        and p.name != "manifest.json"
    }
    manifest = {
        "config": {**cfg.to_dict(), "action_scale": list(DEFAULT_ACTION_SCALE)},
        "nominal_params": describe(DEFAULT_PARAMS),
        "seed": cfg.seed,
        "versions": package_versions(),
        "commit": git_commit(),
        "written": time.strftime("%Y-%m-%dT%H:%M:%S"),
        "files": files,
    }
    previous = out / "manifest.json"
    if extra is None and previous.exists():
        # Later saves of a resumed run keep what it was resumed with, and where.
        old = json.loads(previous.read_text())
        extra = {k: old[k] for k in ("resume_overrides", "resumed_at_steps") if old.get(k)}
    if extra:
        manifest.update(extra)
    atomic_write_json(out / "manifest.json", manifest)


def previous_resumes(out: Path) -> list[int]:
    """The steps at which the run in ``out`` was resumed before (its manifest), oldest first."""
    try:
        return [int(s) for s in json.loads((out / "manifest.json").read_text())
                .get("resumed_at_steps", [])]
    except (OSError, ValueError, TypeError):
        return []


def check_run_dir(out: str | Path) -> Path:
    """Fail before any work unless ``out`` can hold a training run (a folder, writable)."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {str(out)!r} is a file; valid: a folder for the run")
    check_writable_place(out, out)  # the run folder itself, or where it will be made
    return out
