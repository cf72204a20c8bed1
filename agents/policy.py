"""A trained PPO residual in the compensation slot, loaded from a checkpoint.

Two checkpoint forms load here:

* **SB3 zips** (``rl_model_{steps}_steps.zip`` with ``rl_model_vecnormalize_{steps}_steps.pkl``
  beside it): stable-baselines3 *unpickles* parts of these files, which can run arbitrary
  code — load only checkpoints you made or trust.
* **Weights-only** (``policy.pt`` + ``policy.json``): the actor's tensors read with
  ``torch.load(weights_only=True)`` and a JSON config holding the observation normalisation,
  the network shape, the observation mode and the action scale. Nothing is unpickled; the
  shipped policy uses this form.

Both run the same deterministic forward pass: normalise and clip the observation with the
training statistics, the MLP, the mean action head, clip to [-1, 1]. The weights-only form
also holds the deterministic actors of A2C (the same as PPO's), SAC and TD3 (ReLU MLPs whose
head is squashed by tanh: ``output = "tanh"`` in the config), exported by :func:`save_weights`.

torch and SB3 are imported where a file is read or written, so that loading this module (and
the ``quadfibs`` CLI) stays light.
"""

from __future__ import annotations

import io
import json
import math
import pickle
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from agents.action_filter import filter_alpha, filter_step
from agents.checkpoints import vecnormalize_path
from baselines.compensator import check_obs
from baselines.dense import ACTIVATIONS, forward
from quad_env.control.simulator import Rates
from quad_env.envs.task import DEFAULT_ACTION_SCALE, OBSERVATION_MODES
from quad_env.io import atomic_write_bytes, atomic_write_text
from quad_env.physics import portable

WEIGHTS_FORMAT = "quadfibs-ppo-weights/1"


class CheckpointError(ValueError):
    """A checkpoint is missing, corrupted or does not fit the environment."""


REQUIRED_KEYS = ("obs_dim", "observation", "action_scale", "obs_mean", "obs_var", "clip_obs",
                 "epsilon", "layers")


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0] if text else ''}"



OUTPUTS = ("clip", "tanh")
"""What follows the last layer before the clip to [-1, 1]: nothing (PPO, A2C: a Gaussian's
mean) or tanh (SAC, TD3: a squashed actor)."""
EXPORTABLE = ("ppo", "a2c", "sac", "td3")
"""SB3 algorithms whose deterministic actor the weights-only form holds."""


def _activation(name: str) -> int:
    if name not in ACTIVATIONS:
        raise CheckpointError(f"unsupported activation {name!r}; valid: tanh, relu")
    return ACTIVATIONS[name]


class PPOCompensator:
    """Deterministic SB3 actor (PPO; A2C, SAC, TD3 weights-only) as a Compensator.

    Build it with :meth:`load`. Attributes: ``observation`` (mode the policy was trained
    with), ``action_scale`` ``(4,)``, ``obs_dim`` (entries per call), ``history`` (calls the
    network sees at once: it stacks the last ``history`` observations, oldest first, zeros
    before an episode's first, as SB3's VecFrameStack does), ``config`` (the JSON config),
    ``action_filter_tau`` [s] (0: none). A policy with history or trained behind an action
    filter (:mod:`agents.action_filter`) keeps state per row between calls: call :meth:`reset`
    at the start of every batch of episodes.
    """

    name = "ppo"

    def __init__(self, layers: list[tuple[np.ndarray, np.ndarray]], config: dict[str, Any]):
        if not isinstance(config, dict):
            raise CheckpointError("policy config must be a JSON object")
        missing = [k for k in REQUIRED_KEYS if k not in config]
        if missing:
            raise CheckpointError(f"policy config lacks {missing}; needs {list(REQUIRED_KEYS)}")
        if not layers:
            raise CheckpointError("policy has no layers")
        self.layers = [(np.ascontiguousarray(w, dtype=np.float64),
                         np.ascontiguousarray(b, dtype=np.float64)) for w, b in layers]
        self.config = config
        self.input_dim = int(config["obs_dim"])
        self.history = config.get("history", 1)
        if not (isinstance(self.history, int) and self.history >= 1
                and self.input_dim % self.history == 0):
            raise CheckpointError(f"policy config: history {self.history!r} is invalid; valid: "
                                  f"an integer >= 1 dividing obs_dim ({self.input_dim})")
        self.obs_dim = self.input_dim // self.history
        self.observation = str(config["observation"])
        self.action_scale = np.asarray(config["action_scale"], dtype=np.float64)
        self._mean = np.asarray(config["obs_mean"], dtype=np.float64)
        self._std = np.sqrt(np.asarray(config["obs_var"], dtype=np.float64) + config["epsilon"])
        self._clip = float(config["clip_obs"])
        self._act = _activation(config.get("activation", "tanh"))
        self._output = config.get("output", "clip")
        if self._output not in OUTPUTS:
            raise CheckpointError(f"policy config: output {self._output!r}; valid: "
                                  f"{', '.join(OUTPUTS)}")
        self.name = str(config.get("algorithm", "ppo"))
        filt = config.get("action_filter", {"tau": 0.0, "alpha": 1.0})
        alpha = filt.get("alpha") if isinstance(filt, dict) else None
        if not (isinstance(alpha, int | float) and 0 < alpha <= 1):
            raise CheckpointError(f"policy config: action_filter {filt!r} is invalid; valid: "
                                  '{"tau": s >= 0, "alpha": (0, 1]}')
        self.action_filter_tau = float(filt.get("tau", 0.0))
        self.base, self.base_gains = _base_of(config.get("base"))
        self._alpha = float(alpha)
        self._filtered: np.ndarray | None = None
        self._stack: np.ndarray | None = None
        if self._mean.shape != (self.input_dim,) or self._std.shape != (self.input_dim,):
            raise CheckpointError("observation statistics do not match obs_dim in the config")
        if layers[0][0].shape[1] != self.input_dim or layers[-1][0].shape[0] != 4:
            raise CheckpointError(
                f"network shape {[w.shape for w, _ in layers]} does not map obs_dim "
                f"{self.input_dim} to 4 actions"
            )

    def reset(self) -> None:
        """Start new episodes: the action filter (if any) at rest, the history empty."""
        self._filtered = None
        self._stack = None

    def _stacked(self, arr: np.ndarray) -> np.ndarray:
        """``arr`` appended to each row's history: ``(n, history × obs_dim)``, oldest first."""
        if self.history == 1:
            return arr
        if self._stack is None:
            self._stack = np.zeros((arr.shape[0], self.input_dim))
        elif self._stack.shape[0] != arr.shape[0]:
            raise ValueError(
                f"policy with history {self.history} got {arr.shape[0]} observation row(s) "
                f"after {self._stack.shape[0]}; call reset() before a new batch"
            )
        d = self.obs_dim
        self._stack[:, :-d] = self._stack[:, d:].copy()
        self._stack[:, -d:] = arr
        return self._stack

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        arr, single = check_obs(obs, min_dim=1)
        if arr.shape[1] != self.obs_dim:
            raise CheckpointError(
                f"policy expects {self.obs_dim} observation entries (observation="
                f"{self.observation!r}); got {arr.shape[1]}"
            )
        h = np.clip((self._stacked(arr) - self._mean) / self._std, -self._clip, self._clip)
        out = forward(self.layers, self._act, h)
        if self._output == "tanh":  # SAC's and TD3's squashed actor (libm's tanh: portable)
            out = portable.tanh(out)
        action = np.clip(out, -1.0, 1.0)
        if self._alpha < 1.0:
            if self._filtered is None:
                self._filtered = np.zeros_like(action)
            elif self._filtered.shape != action.shape:
                raise ValueError(
                    f"policy with an action filter got {action.shape[0]} observation row(s) "
                    f"after {self._filtered.shape[0]}; call reset() before a new batch"
                )
            action = filter_step(self._filtered, action, self._alpha).copy()
        action = action.astype(np.float32)
        return action[0] if single else action

    @classmethod
    def load(cls, path: str | Path) -> PPOCompensator:
        """Load a checkpoint: weights-only ``.pt`` + ``.json``, a folder, or an SB3 ``.zip``.

        A folder must hold ``policy.pt``; an SB3 zip unpickles (trusted files only).

        Raises:
            CheckpointError: for a missing, corrupted or inconsistent checkpoint.
        """
        p = Path(path)
        if p.is_dir():
            p = p / "policy.pt"
        if not p.exists():
            raise CheckpointError(
                f"checkpoint {str(path)!r} not found (expected a policy .pt with its .json, "
                "a directory holding policy.pt, or an SB3 .zip)"
            )
        if p.suffix == ".zip":
            return cls._from_sb3_zip(p)
        if p.suffix == ".pt":
            return cls._from_weights(p)
        raise CheckpointError(f"checkpoint {str(p)!r}: unknown file type; valid: .pt, .zip")

    @classmethod
    def _from_weights(cls, p: Path) -> PPOCompensator:
        import torch

        cfg_path = p.with_suffix(".json")
        if not cfg_path.exists():
            raise CheckpointError(f"{str(cfg_path)!r} (the config of {p.name}) not found")
        with open(p, "rb") as f:
            magic = f.read(4)
        if magic != b"PK\x03\x04":  # torch.save writes a zip archive
            raise CheckpointError(
                f"{str(p)!r} is not a weights-only policy: not a torch file (torch.save "
                "writes a zip archive; the policy's .json lies beside it); it was not loaded"
            )
        try:
            config = json.loads(cfg_path.read_text())
            if config.get("format") != WEIGHTS_FORMAT:
                raise CheckpointError(
                    f"{cfg_path.name}: format {config.get('format')!r}, expected {WEIGHTS_FORMAT!r}"
                )
            try:
                state = torch.load(p, map_location="cpu", weights_only=True)
            except pickle.UnpicklingError:
                # torch's own message suggests weights_only=False: never, for a policy file.
                raise CheckpointError(
                    f"{str(p)!r} is not a weights-only policy (it holds objects other than "
                    "tensors, or is no torch file); it was not loaded"
                ) from None
            layers = [
                (state[f"{name}.weight"].double().numpy(), state[f"{name}.bias"].double().numpy())
                for name in config["layers"]
            ]
            return cls(layers, config)
        except CheckpointError:
            raise
        except Exception as exc:  # torch/json raise many types for a damaged file
            raise CheckpointError(
                f"checkpoint {str(p)!r} is corrupted or unreadable ({_first_line(exc)})"
            ) from None

    @classmethod
    def _from_sb3_zip(cls, p: Path) -> PPOCompensator:
        from stable_baselines3 import PPO
        from stable_baselines3.common.vec_env import VecNormalize

        stats = vecnormalize_path(p)
        algorithm = sb3_algorithm(p)
        if algorithm not in ("ppo", None):
            raise CheckpointError(
                f"{str(p)!r} is an SB3 {algorithm.upper()} model; this loader reads PPO "
                "checkpoints (SB3 .zip) and weights-only policies (.pt + .json)"
            )
        try:
            model = PPO.load(p, device="cpu")
        except Exception as exc:
            raise CheckpointError(
                f"checkpoint {str(p)!r} is corrupted or unreadable ({_first_line(exc)})"
            ) from None
        if not stats.exists():
            raise CheckpointError(
                f"{stats.name} (the observation statistics of {p.name}) not found beside it; "
                "without them the policy would see unnormalised observations"
            )
        norm = None
        if stats.exists():
            try:
                norm = VecNormalize.load(str(stats), _DummyVec(model))
            except Exception as exc:
                raise CheckpointError(
                    f"normalisation {str(stats)!r} unreadable ({_first_line(exc)})"
                ) from None
        meta = _read_run_meta(p.parent)
        history = meta.get("history", 1)
        observation = observation_mode(int(model.observation_space.shape[0]), meta, history,
                                       f"checkpoint {str(p)!r}")
        # A zip without a manifest was trained at the env's default scale (its one source).
        config = export_config(model, norm, observation=observation,
                               action_scale=meta.get("action_scale", DEFAULT_ACTION_SCALE),
                               action_filter_tau=meta.get("action_filter_tau", 0.0),
                               history=history, base=run_base(meta))
        return cls(policy_layers(model), config)


def run_base(meta: dict) -> dict[str, Any] | None:
    """The base a run's manifest names, in :class:`~quad_env.envs.task.ObserverBase`'s form.

    From the config's ``base`` and ``base_gains`` fields; None without a base.
    """
    name = meta.get("base", "none")
    if name == "none":
        return None
    return {"name": name, "gains": meta.get("base_gains", {})}


def _base_of(spec) -> tuple[str | None, Any]:
    """``(base, DOBGains)`` of a policy config's ``base`` entry, or ``(None, None)``."""
    if spec is None:
        return None, None
    from quad_env.envs.task import ObserverBase

    try:
        base = ObserverBase.from_dict(spec)
    except (TypeError, ValueError) as exc:
        raise CheckpointError(f"policy config: base invalid ({exc})") from None
    return base.name, base.gains


def observation_mode(obs_dim: int, meta: dict, history: int, source: str) -> str:
    """The observation mode of a model taking ``obs_dim`` inputs: its manifest's, else inferred.

    Raises:
        CheckpointError: if no mode (times ``history`` stacked frames) gives ``obs_dim``, or the
            manifest's mode does not.
    """
    inferred = {v * history: k for k, v in OBSERVATION_MODES.items()}.get(obs_dim)
    observation = meta.get("observation", inferred)
    if (observation not in OBSERVATION_MODES
            or OBSERVATION_MODES[observation] * history != obs_dim):
        raise CheckpointError(
            f"{source} takes {obs_dim} observation entries, which fits no observation mode "
            f"({OBSERVATION_MODES}) with its history ({history}) or disagrees with its manifest"
        )
    return observation


def sb3_algorithm(zip_path: Path) -> str | None:
    """The SB3 algorithm (``"ppo"``, ``"sac"``, …) a model zip was saved by.

    Read from the zip's ``data`` JSON without unpickling anything; None if it does not say.
    """
    try:
        with zipfile.ZipFile(zip_path) as z:
            data = json.loads(z.read("data"))
        module = str(data["policy_class"]["__module__"])
    except (OSError, KeyError, TypeError, ValueError, zipfile.BadZipFile):
        return None
    parts = module.split(".")
    if parts[0] == "sb3_contrib":
        return "recurrentppo" if "recurrent" in module else parts[1]
    if parts[0] != "stable_baselines3" or len(parts) < 3:
        return None
    if parts[1] == "common":  # PPO and A2C share the actor-critic policy: PPO clips
        return "ppo" if "clip_range" in data else "a2c"
    return parts[1]


def _read_run_meta(folder: Path) -> dict:
    manifest = folder / "manifest.json"
    if manifest.exists():
        try:
            return json.loads(manifest.read_text()).get("config", {})
        except (OSError, ValueError):
            return {}
    return {}


class _DummyVec:
    """The minimum VecNormalize.load needs: the spaces and a size."""

    def __init__(self, model) -> None:
        self.observation_space = model.observation_space
        self.action_space = model.action_space
        self.num_envs = 1
        self.render_mode = None


def policy_layers(model) -> list[tuple[np.ndarray, np.ndarray]]:
    """The deterministic actor's (weight, bias) pairs (PPO, A2C, SAC, TD3), input to output."""
    return [(w.detach().double().numpy(), b.detach().double().numpy())
            for w, b in _torch_layers(model)]


def _algorithm(model) -> str:
    # A subclass exports as the SB3 algorithm it extends (agents.train.BatchedPPO is PPO).
    names = [c.__name__.lower() for c in type(model).__mro__]
    name = next((n for n in names if n in EXPORTABLE), names[0])
    if name not in EXPORTABLE:
        raise CheckpointError(f"cannot export a {type(model).__name__} policy weights-only; "
                              f"valid: {', '.join(a.upper() for a in EXPORTABLE)}")
    return name


def _actor(model) -> tuple[list, str, str]:
    """The deterministic actor's Linear modules, its hidden activation and its output."""
    import torch

    algorithm = _algorithm(model)
    if algorithm in ("ppo", "a2c"):
        hidden = list(model.policy.mlp_extractor.policy_net)
        head, output = [model.policy.action_net], "clip"
    elif algorithm == "sac":
        if model.policy.actor.use_sde:
            raise CheckpointError("cannot export a SAC actor with gSDE weights-only")
        hidden = list(model.policy.actor.latent_pi)
        head, output = [model.policy.actor.mu], "tanh"
    else:  # td3: mu = Linear, act, …, Linear, Tanh
        hidden, head, output = list(model.policy.actor.mu)[:-1], [], "tanh"
    linear = [m for m in hidden if isinstance(m, torch.nn.Linear)] + head
    acts = {type(m).__name__.lower() for m in hidden if not isinstance(m, torch.nn.Linear)}
    if len(acts) > 1 or not acts <= set(ACTIVATIONS):
        raise CheckpointError(f"cannot export an actor with activations {sorted(acts)}; valid: "
                              f"one of {', '.join(ACTIVATIONS)}")
    return linear, (acts.pop() if acts else "tanh"), output


def actor_inputs(model) -> int | None:
    """Observation entries the actor reads, if only a prefix of the training observation.

    An asymmetric actor-critic's (:mod:`agents.asymmetric`); None for every other policy.
    """
    return getattr(getattr(model, "policy", None), "actor_inputs", None)


def _torch_layers(model):
    layers = [(m.weight, m.bias) for m in _actor(model)[0]]
    inputs = actor_inputs(model)
    if inputs is not None:  # the columns of the zeroed entries never act
        layers[0] = (layers[0][0][:, :inputs], layers[0][1])
    return layers


def export_config(model, norm, observation: str, action_scale, action_filter_tau: float = 0.0,
                  control_dt: float | None = None, history: int = 1,
                  base: dict[str, Any] | None = None) -> dict[str, Any]:
    """JSON-able config of ``model`` (+ VecNormalize ``norm``) for the weights-only form.

    ``action_filter_tau`` [s]: the filter the policy was trained behind, at control period
    ``control_dt`` [s] (default: the env's). ``history``: observations stacked at the input.
    ``base``: ``{"name": "dob", "gains": {...}}`` if the policy is a residual on a base.
    """
    obs_dim = int(model.observation_space.shape[0])
    if control_dt is None:
        control_dt = Rates().control_dt
    if norm is not None and norm.norm_obs:
        mean, var = norm.obs_rms.mean, norm.obs_rms.var
        clip, eps = norm.clip_obs, norm.epsilon
    else:
        mean, var, clip, eps = np.zeros(obs_dim), np.ones(obs_dim) - 1e-8, math.inf, 1e-8
    inputs = actor_inputs(model)
    if inputs is not None:
        # An asymmetric actor-critic's actor: it reads the prefix mode of that many entries.
        if history != 1:
            raise CheckpointError("an asymmetric actor-critic exports with history 1 only")
        modes = [m for m, size in OBSERVATION_MODES.items() if size == inputs]
        if not modes:
            raise CheckpointError(f"the actor reads {inputs} entries: no observation mode")
        obs_dim, observation, mean, var = inputs, modes[0], mean[:inputs], var[:inputs]
    linear, act, output = _actor(model)
    n_hidden = len(linear) - 1
    return {
        "format": WEIGHTS_FORMAT,
        "obs_dim": obs_dim,
        "history": int(history),
        "observation": observation,
        "action_scale": [float(v) for v in action_scale],
        "action_filter": {"tau": float(action_filter_tau),
                          "alpha": filter_alpha(action_filter_tau, control_dt)},
        "obs_mean": [float(v) for v in mean],
        "obs_var": [float(v) for v in var],
        "clip_obs": float(clip) if math.isfinite(clip) else 1e30,
        "epsilon": float(eps),
        "activation": act,
        "output": output,
        "algorithm": _algorithm(model),
        "layers": [f"hidden{i}" for i in range(n_hidden)] + ["action"],
        **({"base": base} if base is not None else {}),
    }


def save_weights(model, norm, path: str | Path, observation: str, action_scale,
                 extra: dict | None = None, action_filter_tau: float = 0.0, history: int = 1,
                 base: dict[str, Any] | None = None) -> tuple[Path, Path]:
    """Write ``path`` (.pt tensors) and its ``.json`` config atomically; returns both paths."""
    import torch


    p = Path(path).with_suffix(".pt")
    config = export_config(model, norm, observation, action_scale, action_filter_tau,
                           history=history, base=base)
    if extra:
        config["meta"] = extra
    state = {}
    for name, (w, b) in zip(config["layers"], _torch_layers(model), strict=True):
        state[f"{name}.weight"] = w.detach().cpu().clone()
        state[f"{name}.bias"] = b.detach().cpu().clone()
    buf = io.BytesIO()
    torch.save(state, buf)
    atomic_write_bytes(p, buf.getvalue())
    atomic_write_text(p.with_suffix(".json"), json.dumps(config, indent=2))
    return p, p.with_suffix(".json")
