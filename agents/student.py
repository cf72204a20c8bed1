"""A history student distilled from a privileged teacher (issue 34; RMA's and DATT's recipe).

The teacher is a residual on the disturbance observer that reads the ``privileged``
observation (what the episode drew and the true state, :mod:`quad_env.envs.privileged`). The
student is the same residual reading only the ``base`` observation every contender gets,
through a GRU over its whole history (a control step at a time; 1 s is 50 steps), and is
distilled DAgger-style (:func:`distil`): each round flies the student (the teacher in the
first round) on training-stream episodes, labels every step with the teacher's action, and
regresses the student on all rounds' data.

Inference is numpy (:class:`StudentCompensator`, the GRU's equations as torch writes them,
tested against torch); torch only trains.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from baselines.compensator import observation_rows, resolve_action_scale
from baselines.dense import dense
from quad_env.envs.observation import OBS_BASE
from quad_env.envs.observer import DEFAULT_DOB_GAINS, DOBGains
from quad_env.envs.task import BASES, DEFAULT_ACTION_SCALE, ObserverBase, TrackingTask
from quad_env.episodes.seeds import training_seeds
from quad_env.io import atomic_write_json, atomic_write_npz, read_npz
from quad_env.jit import kernel
from quad_env.physics import ieee
from quad_env.runs.rollout import fly

FORMAT = "quadfibs-gru-student-2"
"""2: the weights in an ``.npz`` beside the JSON (1 held them in the JSON)."""
SHIPPED = Path(__file__).resolve().parent / "shipped" / "student" / "student.json"
"""The shipped student (``python -m experiments.study.student`` chose it)."""


def shipped_student(action_scale=None, path: str | Path = SHIPPED) -> StudentCompensator:
    """The shipped student; ``action_scale`` is unused (the evaluator checks its own)."""
    return StudentCompensator.load(path, name="student")


@kernel
def _gru_gates(gi_t, gh_t, h_t, out_t):
    """Torch's GRU update from the gate pre-activations ``(3H, n)``: ``out_t (H, n)``.

    r = σ(i_r + h_r), z = σ(i_z + h_z), n = tanh(i_n + r·h_n), h' = (1 − z)·n + z·h, with
    :mod:`quad_env.physics.ieee`'s exp and tanh (the same bits on every CPU).
    """
    size = h_t.shape[0]
    for j in range(size):
        for c in range(h_t.shape[1]):
            r = 1.0 / (1.0 + ieee.exp(-(gi_t[j, c] + gh_t[j, c])))
            z = 1.0 / (1.0 + ieee.exp(-(gi_t[size + j, c] + gh_t[size + j, c])))
            n = ieee.tanh(gi_t[2 * size + j, c] + r * gh_t[2 * size + j, c])
            out_t[j, c] = (1.0 - z) * n + z * h_t[j, c]


@dataclass(frozen=True)
class GRUWeights:
    """A one-layer GRU and a linear head, in torch's layout (gates r, z, n stacked).

    Attributes:
        w_ih: ``(3H, D)``; w_hh: ``(3H, H)``; b_ih, b_hh: ``(3H,)``.
        head_w: ``(4, H)``; head_b: ``(4,)``.
        mean, std: input standardisation ``(D,)``.
    """

    w_ih: np.ndarray
    w_hh: np.ndarray
    b_ih: np.ndarray
    b_hh: np.ndarray
    head_w: np.ndarray
    head_b: np.ndarray
    mean: np.ndarray
    std: np.ndarray

    @property
    def hidden(self) -> int:
        return self.w_hh.shape[1]

    def step(self, x: np.ndarray, h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One step: inputs ``(n, D)``, state ``(n, H)`` → (action ``(n, 4)``, new state).

        Compiled (:mod:`baselines.dense`'s kernel for the products, no BLAS).
        """
        x_t = np.ascontiguousarray(((x - self.mean) / self.std).T)
        h_t = np.ascontiguousarray(h.T)
        gi_t = np.empty((self.w_ih.shape[0], x_t.shape[1]))
        gh_t = np.empty_like(gi_t)
        dense(x_t, self.w_ih, self.b_ih, 0, gi_t)
        dense(h_t, self.w_hh, self.b_hh, 0, gh_t)
        new_t = np.empty_like(h_t)
        _gru_gates(gi_t, gh_t, h_t, new_t)
        out_t = np.empty((self.head_w.shape[0], x_t.shape[1]))
        dense(new_t, self.head_w, self.head_b, 0, out_t)
        return out_t.T, new_t.T

    def arrays(self) -> dict[str, np.ndarray]:
        """The weights by field name, as the weights file holds them."""
        return {k: getattr(self, k) for k in self.__dataclass_fields__}

    @classmethod
    def from_arrays(cls, data: dict[str, np.ndarray]) -> GRUWeights:
        return cls(**{k: np.ascontiguousarray(data[k], dtype=np.float64)
                      for k in cls.__dataclass_fields__})


class StudentCompensator:
    """The distilled student in the slot: a residual on the observer, from measurements only.

    Reads the ``base`` observation (39) and flies as a residual on its teacher's base
    (``base``: ``"dob"`` or ``"dob-imu"``, quad_env.envs.task.BASES; the evaluator runs that
    observer in the task and adds this action to it). Keeps one GRU state per row: call
    :meth:`reset` at the start of every batch.
    """

    observation = "base"

    def __init__(self, weights: GRUWeights, base_gains: DOBGains = DEFAULT_DOB_GAINS,
                 meta: dict | None = None, name: str = "student",
                 action_scale=DEFAULT_ACTION_SCALE, base: str = "dob") -> None:
        if base not in BASES:
            raise ValueError(f"student base {base!r} is unknown; valid: {', '.join(BASES)}")
        self.base = base
        if weights.mean.shape != (OBS_BASE,) or weights.head_w.shape[0] != 4:
            raise ValueError(f"student weights read {weights.mean.shape} inputs and give "
                             f"{weights.head_w.shape[0]} actions; valid: ({OBS_BASE},) and 4")
        self.weights, self.base_gains, self.meta, self.name = weights, base_gains, meta or {}, \
            name
        self.action_scale = resolve_action_scale(action_scale)
        """The slot scale it was trained at (the evaluator checks it against the env's)."""
        self._h: np.ndarray | None = None

    def reset(self) -> None:
        self._h = None

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        arr, single = observation_rows(obs, OBS_BASE, "StudentCompensator", self.observation)
        if not np.all(np.isfinite(arr)):
            raise ValueError("observations contain NaN or infinite values")
        if self._h is None:
            self._h = np.zeros((arr.shape[0], self.weights.hidden))
        elif self._h.shape[0] != arr.shape[0]:
            raise ValueError(f"StudentCompensator got {arr.shape[0]} observation row(s) after "
                             f"{self._h.shape[0]}; call reset() before a new batch")
        out, self._h = self.weights.step(arr, self._h)
        action = np.clip(out, -1.0, 1.0).astype(np.float32)
        return action[0] if single else action

    def save(self, path: str | Path) -> Path:
        """Write ``path`` (JSON: format, base, gains, meta) and its weights beside it (``.npz``).

        The weights file is written first, so a config only ever exists with its weights.
        """
        path = Path(path)
        atomic_write_npz(path.with_suffix(".npz"), self.weights.arrays())
        data = {"format": FORMAT, "weights": path.with_suffix(".npz").name,
                "base": ObserverBase(self.base, self.base_gains).to_dict(),
                "action_scale": self.action_scale.tolist(), "meta": self.meta}
        return atomic_write_json(path, data)

    @classmethod
    def load(cls, path: str | Path, name: str = "student") -> StudentCompensator:
        """Read a student :meth:`save` wrote; its weights without pickle.

        Raises:
            ValueError: for a file of another format, or weights that are missing or malformed.
        """
        path = Path(path)
        data = json.loads(path.read_text())
        if data.get("format") != FORMAT:
            raise ValueError(f"{path}: format {data.get('format')!r}; valid: {FORMAT!r}")
        arrays = read_npz(path.parent / data["weights"], GRUWeights.__dataclass_fields__)
        base = ObserverBase.from_dict(data["base"])
        return cls(GRUWeights.from_arrays(arrays), base.gains, data.get("meta", {}), name,
                   data.get("action_scale", DEFAULT_ACTION_SCALE), base.name)


@dataclass(frozen=True)
class Rounds:
    """Distillation data: ``obs (N, T, 39)`` float32, teacher ``actions (N, T, 4)``, ``valid``."""

    obs: np.ndarray
    actions: np.ndarray
    valid: np.ndarray


def fly_round(teacher, student: StudentCompensator | None, scenario: str, seeds,
              teacher_flies: bool) -> tuple[Rounds, dict[str, float]]:
    """One DAgger round: fly ``seeds`` with the teacher or the student, label with the teacher.

    ``teacher`` is any compensator reading the ``privileged`` observation, a residual on a
    base (its ``base``, ``"dob"`` or ``"dob-imu"``); the student flies on the same one.
    Returns the round's data and its mean |student − teacher| action gap.
    """
    n = len(seeds)
    task = TrackingTask(n, scenario, "privileged", base=teacher.base,
                        base_gains=getattr(teacher, "base_gains", None) or DEFAULT_DOB_GAINS)
    steps = task.max_episode_steps
    obs_log = np.zeros((n, steps, OBS_BASE), dtype=np.float32)
    act_log = np.zeros((n, steps, 4), dtype=np.float32)
    valid = np.zeros((n, steps), dtype=bool)
    for c in (teacher, student):
        if c is not None:
            c.reset()
    gap = []

    def act(k, obs, alive):
        a_t = teacher(obs)
        obs_log[:, k] = obs[:, :OBS_BASE]
        act_log[:, k] = a_t
        valid[:, k] = alive
        if student is None:
            return a_t
        a_s = student(obs[:, :OBS_BASE])
        gap.append(float(np.abs(a_s - a_t)[alive].mean()) if alive.any() else 0.0)
        return a_t if teacher_flies else a_s

    alive = fly(task, seeds, act)
    return Rounds(obs_log, act_log, valid), {"action_gap": float(np.mean(gap)) if gap else
                                             float("nan"),
                                             "success": float(alive.mean())}


def _train(model, head, data: Rounds, mean, std, epochs: int, rng, chunk: int = 150,
           batch: int = 32, lr: float = 3e-3, opt=None):
    """Epochs of truncated BPTT over every episode of ``data`` (MSE on valid steps)."""
    import torch

    params = list(model.parameters()) + list(head.parameters())
    opt = opt or torch.optim.Adam(params, lr=lr)
    x_all = torch.as_tensor(((data.obs - mean) / std).astype(np.float32))
    y_all = torch.as_tensor(data.actions)
    m_all = torch.as_tensor(data.valid.astype(np.float32))
    n, steps = data.valid.shape
    last = 0.0
    for _ in range(epochs):
        order = rng.permutation(n)
        total, count = 0.0, 0.0
        for start in range(0, n, batch):
            idx = torch.as_tensor(order[start:start + batch])
            x, y, m = x_all[idx], y_all[idx], m_all[idx]
            h = torch.zeros(1, len(idx), model.hidden_size)
            for t0 in range(0, steps, chunk):
                mm = m[:, t0:t0 + chunk]
                if float(mm.sum()) == 0.0:
                    break
                out, h = model(x[:, t0:t0 + chunk], h)
                pred = head(out)
                loss = (((pred - y[:, t0:t0 + chunk]) ** 2).sum(-1) * mm).sum() / mm.sum()
                opt.zero_grad()
                loss.backward()
                torch.nn.utils.clip_grad_norm_(params, 1.0)
                opt.step()
                h = h.detach()
                total += float(loss.detach()) * float(mm.sum())
                count += float(mm.sum())
        last = total / max(count, 1.0)
    return opt, last


def distil(teacher, scenario: str = "train-air", seed: int = 0, rounds: int = 4,
           episodes: int = 128, epochs: int = 3, hidden: int = 64, log=None) -> StudentCompensator:
    """Distil a GRU student from ``teacher`` in ``rounds`` DAgger rounds.

    Round 0 flies the teacher; later rounds fly the student. Each round draws ``episodes``
    fresh training-stream episodes (seeds of run ``seed``), adds them to the data and trains
    ``epochs`` epochs on all of it. The student's meta records the budget and every round's
    action gap and training loss.

    Raises:
        ValueError: if ``teacher`` is not a residual on one of the task's bases.
    """
    import torch

    if getattr(teacher, "base", None) not in BASES:
        raise ValueError(f"the teacher must be a residual on one of {BASES} (its base "
                         f"{getattr(teacher, 'base', None)!r})")
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    t0 = time.perf_counter()
    model = torch.nn.GRU(OBS_BASE, hidden, batch_first=True)
    head = torch.nn.Linear(hidden, 4)
    with torch.no_grad():
        head.weight.zero_()
        head.bias.zero_()
    parts: list[Rounds] = []
    student, opt, mean, std = None, None, None, None
    history = []
    pool = training_seeds(seed, 1)[0] + 100_000
    for r in range(rounds):
        seeds = range(pool + r * episodes, pool + (r + 1) * episodes)
        data, stats = fly_round(teacher, student, scenario, seeds, teacher_flies=r == 0)
        parts.append(data)
        every = Rounds(*(np.concatenate([getattr(p, f) for p in parts])
                         for f in ("obs", "actions", "valid")))
        if mean is None:
            flat = every.obs[every.valid].astype(np.float64)
            mean, std = flat.mean(axis=0), flat.std(axis=0) + 1e-6
        opt, loss = _train(model, head, every, mean, std, epochs, rng, opt=opt)
        student = StudentCompensator(_weights(model, head, mean, std), getattr(
            teacher, "base_gains", None) or DEFAULT_DOB_GAINS, base=teacher.base)
        history.append({"round": r, "flown_by": "teacher" if r == 0 else "student",
                        "action_gap": stats["action_gap"], "success": stats["success"],
                        "train_loss": loss, "samples": int(every.valid.sum())})
        if log is not None:
            log(f"seed {seed} round {r}: loss {loss:.5f}, gap {stats['action_gap']:.4f}, "
                f"success {100 * stats['success']:.1f} %")
    student.meta = {"seed": seed, "rounds": rounds, "episodes_per_round": episodes,
                    "epochs": epochs, "hidden": hidden, "scenario": scenario,
                    "history": history, "wall_s": time.perf_counter() - t0}
    return student


def _weights(model, head, mean, std) -> GRUWeights:
    g = {k: v.detach().double().numpy().copy() for k, v in model.state_dict().items()}
    return GRUWeights(w_ih=g["weight_ih_l0"], w_hh=g["weight_hh_l0"], b_ih=g["bias_ih_l0"],
                      b_hh=g["bias_hh_l0"], head_w=head.weight.detach().double().numpy().copy(),
                      head_b=head.bias.detach().double().numpy().copy(), mean=mean, std=std)
