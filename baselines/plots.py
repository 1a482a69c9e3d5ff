"""Per-episode figures: desired vs measured base motion and the tracking error over time."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np


def plot_episode(env, path: str | Path, title: dict | None = None) -> Path:
    """Write a 1x3 figure for the episode just run in `env` (a `WheeledLeggedEnv`): base path in
    the plane, base height, and base position error over time, desired vs measured."""
    ref, log = env.reference, env.rollout_log()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig, axes = plt.subplots(1, 3, figsize=(14, 3.8), constrained_layout=True)
    ax = axes[0]
    ax.plot(ref.base_pos[:, 0], ref.base_pos[:, 1], "k--", label="reference")
    ax.plot(log.base_pos[:, 0], log.base_pos[:, 1], "tab:red", label="measured")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend()
    ax.set_title("base path")
    ax = axes[1]
    ax.plot(ref.t, ref.base_pos[:, 2], "k--", label="reference")
    ax.plot(log.t, log.base_pos[:, 2], "tab:red", label="measured")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("base z [m]")
    ax.set_title("base height")
    ax = axes[2]
    t = np.clip(log.t, 0, ref.duration)
    desired = np.stack([np.interp(t, ref.t, ref.base_pos[:, k]) for k in range(3)], axis=-1)
    ax.plot(log.t, 100 * np.linalg.norm(log.base_pos - desired, axis=1), "tab:red")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("base position error [cm]")
    ax.set_title("tracking error")
    if title:
        fig.suptitle(
            f"{title['scenario']} / {title['controller']} / {title['condition']} / seed {title['seed']}: "
            f"mean {100 * title['tracking_error_m']:.2f} cm" + (", FELL" if title.get("fell") else "")
        )
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path
