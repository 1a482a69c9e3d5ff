"""DAgger (Ross et al. 2011): the learner drives, the expert labels the states the learner visits.

Each round runs episodes in which the executed action is the expert's with probability `beta`
and the learner's otherwise (per step), while the expert -- fed every observation in order, so its
MPC and estimates follow the episode as if it drove -- labels each one with its own action. The
labelled steps join the aggregate dataset and the learner is refit on all of it, continuing from
its weights.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import torch

from baselines.bench.controllers import resolve
from baselines.bench.episode import RESET_NOISE, Task, make_env
from baselines.imitation.bc import BCNet, fit


@dataclass
class Round:
    """One DAgger round's measurements."""

    beta: float
    episodes: int
    steps: int
    learner_steps: int
    fell: int
    distance_m: list[float] = field(default_factory=list)
    val_loss: float = float("nan")
    wall_s: float = 0.0


def labelled_episode(task: Task, net: BCNet, beta: float, rng: np.random.Generator, expert: str = "expert_pd",
                     reset_noise_scale: float = RESET_NOISE) -> tuple[np.ndarray, np.ndarray, dict]:  # fmt: skip
    """One episode driven by the mix; returns (observations, the expert's labels, stats)."""
    env, _ = make_env(task, reset_noise_scale)
    teacher = resolve(expert)(env)
    obs, info = env.reset(seed=task.env_seed)
    teacher.reset()
    x0 = float(env.unwrapped.data.qpos[0])
    observations, labels, learner_steps, done = [], [], 0, False
    while not done:
        label = np.clip(np.asarray(teacher.predict(obs, deterministic=True)[0], np.float32), -1.0, 1.0)
        observations.append(np.asarray(obs, np.float32))
        labels.append(label)
        if rng.random() < beta:
            action = label
        else:
            with torch.no_grad():
                action = net(torch.as_tensor(observations[-1])).numpy()
            learner_steps += 1
        obs, _, terminated, truncated, info = env.step(action)
        done = terminated or truncated
    stats = {"fell": bool(info.get("fell", False)), "distance_m": float(env.unwrapped.data.qpos[0]) - x0,
             "learner_steps": learner_steps}  # fmt: skip
    env.close()
    return np.stack(observations), np.stack(labels), stats


def dagger(
    episodes: list[tuple[np.ndarray, np.ndarray]],
    net: BCNet,
    tasks: list[Task],
    betas=(0.5, 0.0),
    epochs: int = 20,
    seed: int = 0,
    progress=None,
    expert: str = "expert_pd",
    **fit_kwargs,
) -> tuple[BCNet, list[Round], list[tuple[np.ndarray, np.ndarray]]]:
    """Rounds of DAgger from a fitted `net` and its training `episodes`.

    Args:
        episodes: the aggregate dataset so far, (observations, labels) per episode.
        net: the learner (e.g. behaviour cloning on `episodes`).
        tasks: the benchmark tasks each round runs (their seeds give the initial states).
        betas: the expert's share of the executed actions, per round.
        epochs: refit epochs per round.
        expert: the labeller, a built-in controller of the benchmark: ``expert_pd`` (the expert's
            answers as pd actions, `baselines.imitation.teacher`) for a learner in the pd mode,
            ``expert`` for one in the torque mode. The tasks' envs are built in the mode of
            their controller (`baselines.bench.controllers.action_mode`).

    Returns (the final learner, each round's `Round`, the aggregate dataset).
    """
    rng = np.random.default_rng(seed)
    rounds = []
    for beta in betas:
        t0 = time.perf_counter()
        new, stats = [], []
        for task in tasks:
            obs, labels, st = labelled_episode(task, net, beta, rng, expert)
            new.append((obs, labels))
            stats.append(st)
        episodes = episodes + new
        result = fit(episodes, epochs=epochs, seed=seed, init=net, **fit_kwargs)
        net = result.net
        steps = sum(len(o) for o, _ in new)
        learner = sum(s["learner_steps"] for s in stats)
        fell = sum(s["fell"] for s in stats)
        distances = [s["distance_m"] for s in stats]
        rounds.append(
            Round(beta, len(new), steps, learner, fell, distances, min(result.val_loss), time.perf_counter() - t0)
        )
        if progress is not None:
            progress(rounds[-1])
    return net, rounds, episodes
