"""Behaviour cloning: an MLP from the env's observation to the controller's action, fit to the
steps of a Minari dataset (`baselines.data`), and the policy that runs it.

The network standardizes the observation (the training set's mean and standard deviation, kept in
the network), passes it through `hidden` ELU layers and squashes the output with tanh into the
action space's [-1, 1]. The loss is the mean squared action error; the episodes, not the steps,
are split into training and validation sets, so the validation loss measures states of episodes
the network never saw.
"""

from __future__ import annotations

import copy
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from wl_envs.errors import ConfigError


class BCNet(torch.nn.Module):
    """obs (60,) -> action (16,) in [-1, 1]."""

    def __init__(self, obs_dim: int, act_dim: int, hidden=(256, 256), obs_mean=None, obs_std=None):
        super().__init__()
        layers, width = [], obs_dim
        for h in hidden:
            layers += [torch.nn.Linear(width, h), torch.nn.ELU()]
            width = h
        layers.append(torch.nn.Linear(width, act_dim))
        self.mlp = torch.nn.Sequential(*layers)
        self.hidden = tuple(hidden)
        mean = torch.zeros(obs_dim) if obs_mean is None else torch.as_tensor(obs_mean, dtype=torch.float32)
        std = torch.ones(obs_dim) if obs_std is None else torch.as_tensor(obs_std, dtype=torch.float32)
        self.register_buffer("obs_mean", mean)
        self.register_buffer("obs_std", std)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return torch.tanh(self.mlp((obs - self.obs_mean) / self.obs_std))


@dataclass
class TrainResult:
    """A fit: the network with the lowest validation loss, and the losses per epoch."""

    net: BCNet
    train_loss: list[float] = field(default_factory=list)
    val_loss: list[float] = field(default_factory=list)
    initial_val_loss: float = float("nan")
    wall_s: float = 0.0
    samples: int = 0


def episodes_of(dataset) -> list[tuple[np.ndarray, np.ndarray]]:
    """(observations (T, 60), labels (T, 16)) per episode of a Minari dataset: the demonstrator's
    own action (``infos["expert_action"]``, which differs from the applied ``actions`` when the
    recording added exploration noise; `baselines.data.record`) with the observation it answered."""
    out = []
    for ep in dataset.iterate_episodes():
        labels = ep.infos.get("expert_action") if isinstance(ep.infos, dict) else None
        out.append((ep.observations[:-1], ep.actions if labels is None else np.asarray(labels)[1:]))
    return out


def fit(
    episodes: list[tuple[np.ndarray, np.ndarray]],
    hidden=(256, 256),
    epochs: int = 40,
    lr: float = 1e-3,
    batch_size: int = 256,
    val_fraction: float = 0.2,
    seed: int = 0,
    init: BCNet | None = None,
    progress=None,
) -> TrainResult:
    """Fit a `BCNet` to (observation, action) episodes.

    Args:
        episodes: per episode, observations (T, obs) and the actions answering them (T, act).
        hidden: widths of the hidden layers.
        epochs, lr, batch_size: Adam over shuffled minibatches.
        val_fraction: the share of episodes held out (at least one when there are two or more).
        seed: the split's, the initialization's and the shuffling's.
        init: a network to continue from (DAgger's rounds, a resumed training); its
            normalization is kept.
        progress: called with (epoch, train loss, val loss) after each epoch.

    Returns the network of the epoch with the lowest validation loss (the last one without a
    validation set).
    """
    if not episodes:
        raise ConfigError("no episodes to fit")
    rng = np.random.default_rng(seed)
    torch.manual_seed(seed)
    order = rng.permutation(len(episodes))
    n_val = max(1, round(val_fraction * len(episodes))) if len(episodes) > 1 and val_fraction > 0 else 0
    val_idx, train_idx = order[:n_val], order[n_val:]

    def stack(idx) -> tuple:
        if len(idx) == 0:
            return None, None
        return tuple(
            torch.as_tensor(np.concatenate([episodes[i][k] for i in idx]), dtype=torch.float32) for k in (0, 1)
        )

    x, y = stack(train_idx)
    xv, yv = stack(val_idx)
    if init is None:
        std = x.std(dim=0)
        net = BCNet(x.shape[1], y.shape[1], hidden, x.mean(dim=0), torch.where(std > 1e-6, std, torch.ones_like(std)))
    else:
        net = copy.deepcopy(init)
    opt = torch.optim.Adam(net.parameters(), lr=lr)

    def val_loss() -> float:
        if xv is None:
            return float("nan")
        with torch.no_grad():
            return float(torch.mean((net(xv) - yv) ** 2))

    result = TrainResult(net, initial_val_loss=val_loss(), samples=len(x))
    best, best_state, t0 = float("inf"), None, time.perf_counter()
    for epoch in range(epochs):
        perm = torch.randperm(len(x))
        total = 0.0
        for start in range(0, len(x), batch_size):
            idx = perm[start : start + batch_size]
            loss = torch.mean((net(x[idx]) - y[idx]) ** 2)
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += float(loss.detach()) * len(idx)
        result.train_loss.append(total / len(x))
        result.val_loss.append(val_loss())
        score = result.val_loss[-1] if xv is not None else -epoch
        if score < best:
            best, best_state = score, copy.deepcopy(net.state_dict())
        if progress is not None:
            progress(epoch + 1, result.train_loss[-1], result.val_loss[-1])
    net.load_state_dict(best_state)
    result.wall_s = time.perf_counter() - t0
    return result


def save(net: BCNet, path, meta: dict | None = None) -> Path:
    """The network's weights, normalization, layer widths and `meta` in one torch file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    dims = (net.mlp[0].in_features, net.mlp[-1].out_features)
    torch.save({"state_dict": net.state_dict(), "hidden": net.hidden, "dims": dims, "meta": meta or {}}, tmp)
    tmp.replace(path)
    return path


def load(path) -> tuple[BCNet, dict]:
    """(network, meta) of a `save`d checkpoint."""
    try:
        ckpt = torch.load(Path(path), map_location="cpu", weights_only=True)
    except (OSError, RuntimeError) as e:
        raise ConfigError(f"cannot read a BC checkpoint from {str(path)!r}: {e}") from None
    net = BCNet(*ckpt["dims"], hidden=ckpt["hidden"])
    net.load_state_dict(ckpt["state_dict"])
    net.eval()
    return net, ckpt["meta"]


class BCPolicy:
    """A fitted `BCNet` behind the benchmark's controller contract:
    ``predict(obs, state, episode_start, deterministic) -> (action, state)``, ``reset()``."""

    def __init__(self, env, net: BCNet, action_mode: str | None = None):
        """`action_mode`: the env action mode the network was trained in; checked when given."""
        mode = getattr(env.unwrapped, "action_mode", None)
        if action_mode is not None and mode != action_mode:
            raise ConfigError(f"this network acts in the {action_mode!r} action mode; the env is in {mode!r}")
        space = env.action_space
        if net.mlp[-1].out_features != space.shape[0] or net.mlp[0].in_features != env.observation_space.shape[0]:
            raise ConfigError(
                f"the network maps {net.mlp[0].in_features} -> {net.mlp[-1].out_features}; the env has observations "
                f"{env.observation_space.shape} and actions {space.shape}"
            )
        self.env, self.net = env, net.eval()

    def reset(self) -> None:
        """Stateless: nothing to reset."""

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        obs = np.asarray(observation, np.float32)
        if not np.isfinite(obs).all():
            raise ValueError("BCPolicy got a non-finite observation")
        with torch.no_grad():
            action = self.net(torch.as_tensor(obs)).numpy()
        return action.astype(np.float32), state

    def info(self) -> dict:
        return {}


CHECKPOINTS = Path(__file__).resolve().parent / "checkpoints"
"""Shipped networks, ``<kind>/<scenario>.pt`` (kind ``bc`` or ``dagger``), written by
``benchmarks/imitation_training.py --ship``."""


def shipped_scenarios(kind: str) -> list[str]:
    """The scenarios a shipped `kind` checkpoint covers."""
    return sorted(p.stem for p in (CHECKPOINTS / kind).glob("*.pt"))


def shipped_policy(env, kind: str) -> BCPolicy:
    """The shipped `kind` network of the env's scenario behind the controller contract (the
    benchmark's ``bc`` and ``dagger`` controllers); the env must be in its ``pd`` action mode."""
    from wl_envs.errors import UnknownNameError

    name = env.unwrapped.scenario.name
    if name not in shipped_scenarios(kind):
        raise UnknownNameError(f"{kind} checkpoint scenario", name, shipped_scenarios(kind))
    net, meta = load(CHECKPOINTS / kind / f"{name}.pt")
    return BCPolicy(env, net, action_mode=meta.get("action_mode", "pd"))
