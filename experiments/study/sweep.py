"""``quadfibs sweep``: training runs of seeds × variants, one Ray task each.

This is the runner; scoring the finished runs is :mod:`experiments.study.sweep_scores`. Each
trial is an ordinary training run folder (``OUT/VARIANT/seed-S``: checkpoints, manifest,
``eval.csv``, ``selected_policy.pt``), made by :func:`agents.train.train` inside a Ray worker
with torch and numba on one thread. Re-running a sweep skips finished trials and resumes
interrupted ones from their last checkpoint; a failing trial is reported and does not stop the
others. ``ray.init()`` starts a local cluster by default; ``address`` joins an existing one.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import secrets
import socket
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from agents.checkpoints import SELECTED, list_checkpoints
from agents.config import TrainConfig
from experiments.progress import progress_display
from quad_env.io import atomic_write_json
from quad_env.jit import sources_digest

VARIANTS: dict[str, dict[str, Any]] = {
    "full": {"observation": "full"},
    "errors": {"observation": "errors"},
    "full-smooth": {"observation": "full", "action_rate_weight": 10.0},
    "air-ext": {"scenario": "train-air", "observation": "extended", "action_rate_weight": 10.0},
    "air-ext-stack4": {"scenario": "train-air", "observation": "extended", "history": 4,
                       "action_rate_weight": 10.0},
    "air-dob": {"scenario": "train-air", "observation": "base", "base": "dob",
                "action_rate_weight": 10.0},
    "air-teacher": {"scenario": "train-air", "observation": "privileged", "base": "dob",
                    "action_rate_weight": 10.0},
    "air-teacher-imu": {"scenario": "train-air", "observation": "privileged",
                        "base": "dob-imu", "action_rate_weight": 10.0},
    "air-asym-imu": {"scenario": "train-air", "observation": "privileged", "base": "dob-imu",
                     "asymmetric_critic": True, "action_rate_weight": 10.0},
    "air-dob-imu": {"scenario": "train-air", "observation": "base", "base": "dob-imu",
                    "asymmetric_critic": False, "action_rate_weight": 10.0},
}
"""Named training variants: overrides of the base config (``errors``: the fuzzy's 8 inputs;
``full-smooth``: the full observation with an action-rate penalty w_Δ = 10, the do-no-harm
variant; ``air-ext``: trained in moving air (``train-air``) on the disturbance observer's
inputs (the extended observation) with that penalty, memoryless; ``air-ext-stack4``: the same
with the last four observations, from which a disturbance can be estimated; ``air-dob``: a
residual on the disturbance observer, which runs inside the env, seeing its estimate and
action (observation ``base``), issue 33; ``air-teacher``: the same residual reading also what
the episode drew and the true state (observation ``privileged``), the teacher of issue 34;
``air-teacher-imu``: that teacher on the observer's filter on the accelerometer, ``dob-imu``,
the best hand-designed contender; ``air-asym-imu``: a residual on ``dob-imu`` whose critic
reads the privileged observation and whose actor reads the ``base`` observation, an
asymmetric actor-critic, deployable as trained; ``air-dob-imu``: its ablation, the same
residual with a critic that reads the ``base`` observation too)."""


@dataclass(frozen=True)
class Trial:
    variant: str
    seed: int
    config: TrainConfig
    folder: Path

    @property
    def name(self) -> str:
        return f"{self.variant}/seed-{self.seed}"


@dataclass(frozen=True)
class SweepConfig:
    """A sweep: the base training config, the seeds and the variants."""
    base: TrainConfig = field(default_factory=TrainConfig)
    """Training config every trial starts from."""
    seeds: tuple[int, ...] = (0, 1, 2, 3, 4)
    """Training seeds (the unit of replication)."""
    variants: tuple[str, ...] = tuple(VARIANTS)
    """Names from :data:`VARIANTS`."""
    out: Path = Path("runs/sweep")
    """Sweep folder: one run folder per trial below it, and ``sweep.json``."""
    address: str | None = None
    """Ray cluster to join; None starts a local one."""
    workers: int | None = None
    """Trials at once on a local cluster (default: the machine's cores)."""
    def __post_init__(self) -> None:
        unknown = [v for v in self.variants if v not in VARIANTS]
        if unknown or not self.variants:
            raise ValueError(f"unknown sweep variant(s) {unknown}; valid: {', '.join(VARIANTS)}")
        if not self.seeds or len(set(self.seeds)) != len(self.seeds) or min(self.seeds) < 0:
            raise ValueError(f"sweep seeds {self.seeds!r} are invalid; valid: distinct >= 0")
        if self.workers is not None and self.workers < 1:
            raise ValueError(f"workers = {self.workers!r} is invalid; valid: >= 1")
        # Workers on a cluster start in another directory: a relative folder would land
        # elsewhere on every node. The driver's absolute path is what they all must see.
        object.__setattr__(self, "out", Path(self.out).expanduser().resolve())

    def trials(self) -> list[Trial]:
        out = []
        for variant in self.variants:
            for seed in self.seeds:
                cfg = dataclasses.replace(self.base, seed=seed, torch_threads=1, progress=False,
                                          **VARIANTS[variant])
                out.append(Trial(variant, seed, cfg, Path(self.out) / variant / f"seed-{seed}"))
        return out


def status(trial: Trial) -> str:
    """``done`` (its budget trained and a selected policy exported), ``partial`` or ``new``."""
    ckpts = list_checkpoints(trial.folder) if trial.folder.is_dir() else []
    if not ckpts:
        return "new"
    if ckpts[-1][0] >= trial.config.total_timesteps and (trial.folder / SELECTED).exists():
        return "done"
    return "partial"


TOKEN = ".sweep-node-check.json"
"""File the driver writes in the sweep folder: a random token and the digest of the code it
runs. A worker that cannot read it, or runs other code, refuses its trial with one line."""


def code_digest() -> str:
    """SHA-256 of the QuadFIBS sources this process runs (all four packages)."""
    root = Path(__file__).resolve().parents[2]
    packages = ("quad_env", "baselines", "agents", "experiments")
    return hashlib.sha256(" ".join(sources_digest(root / p) for p in packages).encode()
                          ).hexdigest()


def write_node_check(out: Path) -> dict[str, str]:
    """The driver's token and code digest, written to ``out`` for the workers to check."""
    check = {"token": secrets.token_hex(16), "digest": code_digest(),
             "driver": socket.gethostname()}
    atomic_write_json(Path(out) / TOKEN, check)
    return check


def node_mismatch(out: Path, expected: dict[str, str]) -> str | None:
    """None if this node sees the driver's sweep folder and runs its code, else why not."""
    host = socket.gethostname()
    try:
        seen = json.loads((Path(out) / TOKEN).read_text())
    except (OSError, ValueError):
        seen = None
    if not seen or seen.get("token") != expected["token"]:
        return (f"node {host} does not see the driver's sweep folder {out} "
                f"(written on {expected['driver']}): a cluster needs one shared filesystem, "
                "mounted at the same absolute path on every node")
    if code_digest() != expected["digest"]:
        return (f"node {host} runs other QuadFIBS code than the driver (source digest "
                f"{code_digest()[:12]} against {expected['digest'][:12]}): install the same "
                "checkout on every node")
    return None


def _run_trial(trial: Trial, check: dict[str, str] | None = None) -> dict[str, Any]:
    """One trial in a worker: train (or resume) and report; never raises."""
    if check is not None:
        problem = node_mismatch(trial.folder.parents[1], check)
        if problem:
            return {"trial": trial.name, "status": "failed", "seconds": 0.0, "error": problem}
    os.environ.setdefault("NUMBA_NUM_THREADS", "1")
    from agents.train import train  # lazy: torch and SB3 in the worker only

    t0 = time.perf_counter()
    try:
        ckpts = list_checkpoints(trial.folder) if trial.folder.is_dir() else []
        resume = status(trial) == "partial"
        train(trial.config, trial.folder, resume=resume)
        res = {"trial": trial.name, "status": "done", "resumed": resume,
               "seconds": time.perf_counter() - t0, "node": _node()}
        if resume:
            res["resumed_from_steps"] = int(ckpts[-1][0])
        return res
    except Exception as exc:  # one failing trial must not stop the others
        return {"trial": trial.name, "status": "failed", "seconds": time.perf_counter() - t0,
                "error": f"{type(exc).__name__}: {exc}",
                "traceback": traceback.format_exc(limit=5)}


def _node() -> str:
    """The Ray node this task runs on (its host name outside Ray)."""
    try:
        import ray  # lazy: the CLI starts without Ray

        return f"{socket.gethostname()}/{ray.get_runtime_context().get_node_id()[:8]}"
    except Exception:  # not inside a Ray task
        return socket.gethostname()


def ray_init_kwargs(cfg: SweepConfig) -> dict[str, Any]:
    """What :func:`sweep` passes to ``ray.init`` when Ray is not initialised yet.

    A Ray already initialised by the caller (with these arguments, say, to run several sweeps
    on one local cluster) is used as it is, and left running.
    """
    kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False,
                              "runtime_env": {"env_vars": {"NUMBA_NUM_THREADS": "1",
                                                           "OMP_NUM_THREADS": "1"}}}
    if cfg.address:
        kwargs["address"] = cfg.address
    else:
        kwargs["num_cpus"] = cfg.workers or os_cpus()
    return kwargs


def sweep(cfg: SweepConfig, console=None) -> list[dict[str, Any]]:
    """Run every unfinished trial of ``cfg`` on Ray; returns one result per trial."""
    import ray  # lazy: the CLI starts without Ray


    trials = cfg.trials()
    results: dict[str, dict[str, Any]] = {}
    todo = []
    for t in trials:
        if status(t) == "done":
            results[t.name] = {"trial": t.name, "status": "skipped (finished)", "seconds": 0.0}
        else:
            todo.append(t)
    Path(cfg.out).mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    if todo:
        started = not ray.is_initialized()
        if started:
            ray.init(**ray_init_kwargs(cfg))
        remote = ray.remote(num_cpus=1, max_retries=0)(_run_trial)
        check = write_node_check(cfg.out)
        pending = {remote.remote(t, check): t for t in todo}
        try:
            with progress_display(console) as progress:
                bar = progress.add_task(f"sweep: {len(todo)} trial(s) to run", total=len(todo))
                while pending:
                    # A timeout brings the main thread back to Python every second, so that
                    # Ctrl-C (and a simulated one) is seen while trials run for hours.
                    ready, _ = ray.wait(list(pending), num_returns=1, timeout=1.0)
                    for ref in ready:
                        trial = pending.pop(ref)
                        try:
                            res = ray.get(ref)
                        except ray.exceptions.TaskCancelledError:
                            # Cancelled under us: Ray itself answers some Ctrl-C this way.
                            pending[ref] = trial
                            raise KeyboardInterrupt from None
                        except ray.exceptions.RayError as exc:  # a worker or a node lost
                            res = {"trial": trial.name, "status": "failed", "seconds": 0.0,
                                   "error": f"{type(exc).__name__}: "
                                            f"{str(exc).strip().splitlines()[0][:300]}"}
                        results[res["trial"]] = res
                        progress.advance(bar)
                        if console is not None:
                            resumed = (f", resumed at {res['resumed_from_steps']:,} steps"
                                       if "resumed_from_steps" in res else "")
                            console.print(f"{res['trial']}: {res['status']} "
                                          f"({res['seconds'] / 60:.1f} min{resumed})"
                                          + (f" — {res['error']}" if "error" in res else ""))
        except KeyboardInterrupt:
            _interrupt(pending, results, console)
            _write_manifest(cfg, trials, results, time.perf_counter() - t0)
            raise
        finally:
            if started:
                ray.shutdown()
    return _write_manifest(cfg, trials, results, time.perf_counter() - t0)


INTERRUPT_GRACE = 120.0
"""Seconds the driver waits, after Ctrl-C, for running trials to write their checkpoint."""


def _interrupt(pending: dict, results: dict[str, dict[str, Any]], console=None) -> None:
    """Ctrl-C on the driver: every running trial checkpoints at its current step, then stops.

    ``ray.cancel`` raises KeyboardInterrupt inside each task, which :func:`agents.train.train`
    answers with a checkpoint; a rerun of the same command resumes every trial from there.
    """
    import ray  # lazy: the CLI starts without Ray

    refs = list(pending)
    for ref in refs:
        ray.cancel(ref)
    ray.wait(refs, num_returns=len(refs), timeout=INTERRUPT_GRACE)
    for t in pending.values():
        ckpts = list_checkpoints(t.folder) if t.folder.is_dir() else []
        steps = int(ckpts[-1][0]) if ckpts else 0
        results[t.name] = {"trial": t.name, "status": "interrupted", "seconds": 0.0,
                           "checkpoint_steps": steps}
        if console is not None:
            console.print(f"{t.name}: interrupted, checkpoint at {steps:,} steps")
    if console is not None:
        console.print("interrupted: rerun the same command to resume every trial")


def _write_manifest(cfg: SweepConfig, trials: list[Trial], results: dict[str, dict[str, Any]],
                    seconds: float) -> list[dict[str, Any]]:
    """``sweep.json``: the config and one result per trial (``not run`` if it never started)."""
    ordered = [results.get(t.name, {"trial": t.name, "status": "not run", "seconds": 0.0})
               for t in trials]
    atomic_write_json(Path(cfg.out) / "sweep.json", {
        "base": cfg.base.to_dict(), "seeds": list(cfg.seeds), "variants": list(cfg.variants),
        "variant_overrides": {v: VARIANTS[v] for v in cfg.variants},
        "wall_seconds": seconds,
        "trials": [{**r, "folder": str(t.folder)} for r, t in zip(ordered, trials, strict=True)],
    })
    return ordered


def os_cpus() -> int:

    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
