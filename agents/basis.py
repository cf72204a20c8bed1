"""Learning the adaptive compensator's basis φ(x) by regression on logged disturbances.

The simulator knows the disturbance: over each control period of a training-family episode,
d = m Δv/Δt − ½ (F_k + F_k−1) + m g e_z on the *true* state (the force the nominal model
misses, as the observer defines it, :mod:`quad_env.envs.observer`). :func:`collect` logs it
beside the *measured* observation of the same step, flying the plain adaptive observer
(φ ≡ 1). :func:`train_basis` then learns φ the way Neural-Fly's meta-learning does, in the
form the filter uses it: over windows of one episode, the coefficients a* that fit the first
half best (ridge least squares, solved in closed form inside the graph) must predict the
second half — a basis is good when a few coefficients, fitted on the past, carry the
episode's condition (its wind, air, payload, coefficient errors) into the future. The
constant basis function is always kept, so the plain observer is the special case.

Torch is imported here only; the trained basis flies as numpy (:class:`baselines.adaptive.Basis`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from baselines.adaptive import FEATURES, AdaptiveCompensator, Basis, adaptive_observer
from baselines.dob import DEFAULT_DOB_GAINS, DOBGains
from quad_env.envs.observation import OBS_IMU, OBS_INDEX
from quad_env.envs.task import TrackingTask
from quad_env.physics.dynamics import S, rotation_matrix
from quad_env.runs.rollout import fly


@dataclass(frozen=True)
class Logged:
    """Logged episodes: the measured observation, the true disturbance, which samples count.

    Attributes:
        obs: ``(episodes, steps, 31)`` the ``imu`` observation, as the compensator reads it.
        labels: ``(episodes, steps, 3)`` the true disturbance force in action-scale units.
        valid: ``(episodes, steps)`` the vehicle was flying (episode not ended) and the
            sample has a predecessor.
    """

    obs: np.ndarray
    labels: np.ndarray
    valid: np.ndarray

    def columns(self, features) -> np.ndarray:
        """The entries ``features`` (names) of every sample ``(episodes, steps, k)``."""
        return self.obs[..., [OBS_INDEX[f] for f in features]]


def collect(scenario: str, seeds, batch: int = 256) -> Logged:
    """Fly the plain adaptive observer on the episodes of ``seeds`` and log them."""
    seeds = [int(s) for s in seeds]
    parts = []
    for start in range(0, len(seeds), batch):
        parts.append(_collect_batch(scenario, seeds[start:start + batch]))
    return Logged(*(np.concatenate([getattr(p, f) for p in parts])
                    for f in ("obs", "labels", "valid")))


def _collect_batch(scenario: str, seeds: list[int]) -> Logged:
    n = len(seeds)
    task = TrackingTask(n, scenario, "imu")
    comp = adaptive_observer(task.action_scale)
    m, g, dt = comp.model.mass, comp.model.gravity, task.dt
    steps = task.max_episode_steps
    feats = np.zeros((n, steps, OBS_IMU), dtype=np.float32)
    labels = np.zeros((n, steps, 3), dtype=np.float32)
    valid = np.zeros((n, steps), dtype=bool)
    prev: list[np.ndarray] = []

    def act(k, obs, alive):
        action = comp(obs)
        s = task.loop.state
        v = s[:, [S.DX, S.DY, S.DZ]].copy()
        rot = rotation_matrix(s[:, S.PHI], s[:, S.THETA], s[:, S.PSI])
        f = task.loop.u_applied[:, :1] * rot[:, :, 2]
        if prev:
            d = m * (v - prev[0]) / dt - 0.5 * (f + prev[1])
            d[:, 2] += m * g
            labels[:, k] = d / task.action_scale[:3]
            valid[:, k] = alive
        feats[:, k] = obs[:, :OBS_IMU]
        prev[:] = [v, f]
        return action

    fly(task, seeds, act)
    return Logged(feats, labels, valid)


def _windows(valid: np.ndarray, window: int) -> np.ndarray:
    """(episode, start) of every window of ``window`` valid samples, half a window apart."""
    out = []
    for e in range(valid.shape[0]):
        run = np.flatnonzero(valid[e])
        if run.size < window:
            continue
        for start in range(run[0], run[-1] - window + 2, window // 2):
            if valid[e, start:start + window].all():
                out.append((e, start))
    return np.array(out, dtype=np.int64).reshape(-1, 2)


def _fit(phi, y, ridge):
    """Ridge coefficients ``(B, h, 3)`` of ``y (B, W, 3)`` on ``phi (B, W, h)``."""
    import torch

    gram = phi.transpose(1, 2) @ phi + ridge * torch.eye(phi.shape[-1])
    return torch.linalg.solve(gram, phi.transpose(1, 2) @ y)


def split_error(basis: Basis, data: Logged, window: int = 64, ridge: float = 0.1) -> float:
    """Mean squared error of predicting each window's second half from a fit on its first.

    In action-scale units; the statistic :func:`train_basis` minimises, on any basis.
    """
    import torch

    idx = _windows(data.valid, window)
    if idx.size == 0:
        raise ValueError(f"no window of {window} valid samples in the data")
    rows = idx[:, :1]
    cols = idx[:, 1:] + np.arange(window)
    x = data.columns(basis.features)[rows, cols].astype(np.float64)
    phi = torch.as_tensor(basis.of_features(x))
    y = torch.as_tensor(data.labels[rows, cols].astype(np.float64))
    half = window // 2
    coef = _fit(phi[:, :half], y[:, :half], ridge)
    return float(((phi[:, half:] @ coef - y[:, half:]) ** 2).mean())


def train_basis(data: Logged, seed: int = 0, features=FEATURES, size: int = 4, hidden: int = 64,
                iterations: int = 1500, window: int = 64, batch: int = 256,
                ridge: float = 0.1, learning_rate: float = 1e-3, log=None) -> Basis:
    """Learn φ of ``features`` with ``size`` functions (the constant included) from ``data``.

    Adam on the split error of random batches of ``batch`` windows of ``window`` steps.
    ``seed`` fixes torch's initialisation and the batches.

    Raises:
        ValueError: for a size below 2, no usable window, or a loss that is not finite.
    """
    import torch

    if size < 2:
        raise ValueError(f"size = {size} is invalid; valid: >= 2 (the constant plus one)")
    t0 = time.perf_counter()
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    idx = _windows(data.valid, window)
    if idx.size == 0:
        raise ValueError(f"no window of {window} valid samples in the data")
    x = data.columns(features)
    flat = x[data.valid].astype(np.float64)
    mean, std = flat.mean(axis=0), flat.std(axis=0) + 1e-6
    feats = torch.as_tensor(((x - mean) / std).astype(np.float32))
    labels = torch.as_tensor(data.labels)
    width = len(features)
    net = torch.nn.Sequential(torch.nn.Linear(width, hidden), torch.nn.Tanh(),
                              torch.nn.Linear(hidden, hidden), torch.nn.Tanh(),
                              torch.nn.Linear(hidden, size - 1), torch.nn.Tanh())
    opt = torch.optim.Adam(net.parameters(), lr=learning_rate)
    half = window // 2
    steps = torch.arange(window)

    def basis_of(x):
        out = net(x)
        return torch.cat([out, torch.ones(out.shape[:-1] + (1,))], dim=-1)

    loss_value = float("nan")
    for it in range(iterations):
        pick = idx[rng.integers(0, len(idx), batch)]
        e = torch.as_tensor(pick[:, 0])[:, None]
        t = torch.as_tensor(pick[:, 1])[:, None] + steps
        phi = basis_of(feats[e, t]).double()
        y = labels[e, t].double()
        coef = _fit(phi[:, :half], y[:, :half], ridge)
        loss = ((phi[:, half:] @ coef - y[:, half:]) ** 2).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
        loss_value = float(loss.detach())
        if not np.isfinite(loss_value):
            raise ValueError(f"basis training diverged at iteration {it} (loss {loss_value})")
        if log is not None and (it + 1) % 500 == 0:
            log(f"seed {seed}: iteration {it + 1}/{iterations}, split error {loss_value:.5f}")
    with torch.no_grad():
        e = torch.as_tensor(idx[:, 0])[:, None]
        t = torch.as_tensor(idx[:, 1])[:, None] + steps
        phi = basis_of(feats[e, t]).double()
        prior = _fit(phi, labels[e, t].double(), ridge).mean(dim=0).numpy()
    layers = tuple((lin.weight.detach().double().numpy().T.copy(),
                    lin.bias.detach().double().numpy().copy())
                   for lin in net if isinstance(lin, torch.nn.Linear))
    meta = {"seed": seed, "size": size, "hidden": hidden, "iterations": iterations,
            "window": window, "batch": batch, "ridge": ridge, "learning_rate": learning_rate,
            "windows": int(len(idx)), "samples": int(data.valid.sum()),
            "final_split_error": loss_value, "wall_s": time.perf_counter() - t0}
    return Basis(features=tuple(features), mean=mean, std=std, layers=layers, prior=prior,
                 meta=meta)


SHIPPED = Path(__file__).resolve().parent / "shipped" / "basis" / "basis.json"
"""The shipped basis (``python -m experiments.study.basis`` chose it; its meta holds the
adaptation's shape rate and gains it was chosen with)."""


def shipped_basis(action_scale=None, path: str | Path = SHIPPED) -> AdaptiveCompensator:
    """The adaptive compensator with the shipped learned basis, as it was chosen."""
    basis = Basis.load(path)
    flight = basis.meta.get("flight", {})
    gains = DOBGains.from_dict(flight["gains"]) if flight.get("gains") else DEFAULT_DOB_GAINS
    return adaptive_observer(action_scale, basis=basis, gains=gains,
                             shape_rate=float(flight.get("shape_rate", 0.0)), name="basis")
