"""Figures of a planned trajectory: the phase diagram per leg (thesis Fig. 2.2 / 3.1), the base
motion, the wheel heights and the contact forces."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from wl_envs.robot.params import LEGS
from wl_envs.trajectory import Trajectory


def plot_trajectory(trajectory: Trajectory, path: str | Path) -> Path:
    """Write a 2x2 figure (phases, base, wheel heights, normal forces) to `path` (PNG)."""
    t = trajectory.t
    fig, axes = plt.subplots(2, 2, figsize=(12, 7), constrained_layout=True)
    ax = axes[0, 0]
    for i in range(len(LEGS)):
        contact = trajectory.contact[:, i]
        edges = np.flatnonzero(np.diff(np.r_[0, contact.astype(int), 0]))
        for a, b in zip(edges[::2], edges[1::2], strict=True):
            ax.broken_barh([(t[a], t[min(b, len(t) - 1)] - t[a])], (len(LEGS) - 1 - i - 0.4, 0.8), color="tab:blue")
    ax.set_yticks(range(len(LEGS)), list(reversed(LEGS)))
    ax.set_xlim(0, trajectory.duration)
    ax.set_title("contact phases (blue: rolling, blank: swing)")
    ax.set_xlabel("t [s]")

    ax = axes[0, 1]
    for k, name in enumerate("xyz"):
        ax.plot(t, trajectory.base_pos[:, k], label=f"base {name} [m]")
    for k, name in enumerate(("roll", "pitch", "yaw")):
        ax.plot(t, trajectory.base_euler[:, k], "--", label=f"{name} [rad]")
    ax.legend(fontsize=8, ncol=2)
    ax.set_title("base position and orientation")
    ax.set_xlabel("t [s]")

    ax = axes[1, 0]
    for i, leg in enumerate(LEGS):
        ax.plot(t, trajectory.wheel_pos[:, i, 2], label=leg)
    ax.legend(fontsize=8)
    ax.set_title("wheel contact-point height [m]")
    ax.set_xlabel("t [s]")

    ax = axes[1, 1]
    for i, leg in enumerate(LEGS):
        ax.plot(t, trajectory.wheel_force[:, i, 2], label=f"{leg} z")
        ax.plot(t, trajectory.wheel_force[:, i, 0], ":", label=f"{leg} x")
    ax.legend(fontsize=8, ncol=2)
    ax.set_title("contact forces [N]")
    ax.set_xlabel("t [s]")
    fig.suptitle(f"{trajectory.meta['scenario']} ({trajectory.source})")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path
