"""Per-episode figures (after thesis Fig. 3.4-3.6, 3.10, 3.11) and offscreen-rendered videos."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from wl_envs.robot.params import LEGS

_COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:red")


def plot_episode(env, path: str | Path, title: str = "") -> Path:
    """A 3x3 figure of the episode just run in `env` (a `WheeledLeggedEnv` with
    ``log_contact_forces=True`` for the force panels): base x, y, z and roll, pitch, yaw, desired
    (dashed) vs measured (solid); normal contact force per wheel, front and hind; wheel
    contact-point height per wheel."""
    ref, log = env.reference, env.rollout_log()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig, axes = plt.subplots(3, 3, figsize=(15, 9), constrained_layout=True)
    for j, label in enumerate(("x", "y", "z")):
        ax = axes[0, j]
        ax.plot(ref.t, ref.base_pos[:, j], "k--", label="desired")
        ax.plot(log.t, log.base_pos[:, j], "tab:red", label="measured")
        ax.set_ylabel(f"base {label} [m]")
    axes[0, 0].legend()
    unwrapped = np.unwrap(log.base_euler, axis=0)
    ref_euler = np.unwrap(ref.base_euler, axis=0)
    for j, label in enumerate(("roll", "pitch", "yaw")):
        ax = axes[1, j]
        ax.plot(ref.t, np.degrees(ref_euler[:, j]), "k--")
        ax.plot(log.t, np.degrees(unwrapped[:, j]), "tab:red")
        ax.set_ylabel(f"base {label} [deg]")
    for j, legs in enumerate(((0, 1), (2, 3))):
        ax = axes[2, j]
        for i in legs:
            ax.plot(ref.t, ref.wheel_force[:, i, 2], "--", color=_COLORS[i])
            ax.plot(log.t, log.wheel_force[:, i, 2], color=_COLORS[i], lw=0.8, label=LEGS[i])
        ax.set_ylabel("normal force [N]")
        ax.set_title("front wheels" if j == 0 else "hind wheels")
        ax.legend()
    ax = axes[2, 2]
    points = log.wheel_contact_points(env.terrain, env.robot.wheel_radius)
    for i in range(4):
        ax.plot(ref.t, ref.wheel_pos[:, i, 2], "--", color=_COLORS[i])
        ax.plot(log.t, points[:, i, 2], color=_COLORS[i], lw=0.8, label=LEGS[i])
    ax.set_ylabel("wheel contact-point z [m]")
    ax.legend()
    for ax in axes.flat:
        ax.set_xlabel("t [s]")
        ax.set_xlim(0, max(ref.duration, log.t[-1]))
        ax.grid(alpha=0.3)
    fig.suptitle(title + "   (dashed: reference, solid: measured)")
    fig.savefig(path, dpi=70)
    plt.close(fig)
    return path


def render_video(env, path: str | Path, fps: int = 20, width: int = 320, height: int = 240) -> Path | None:
    """Replay the episode just run in `env` offscreen from its logged states and write an animated
    GIF at `fps`; None when no OpenGL backend is available (set ``MUJOCO_GL=egl`` headless)."""
    import imageio.v2 as imageio
    import mujoco

    model = env.model
    qpos = env._log_qpos[: env._log_len]
    try:
        renderer = mujoco.Renderer(model, height=height, width=width)
    except Exception:  # no GL context on this machine
        return None
    data = mujoco.MjData(model)
    every = max(1, round(1.0 / (fps * env.control_dt)))
    frames = []
    camera = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, "track")
    for k in range(0, len(qpos), every):
        data.qpos[:] = qpos[k]
        mujoco.mj_forward(model, data)
        renderer.update_scene(data, camera=camera if camera >= 0 else -1)
        frames.append(renderer.render().copy())
    renderer.close()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    imageio.mimsave(path, frames, duration=1.0 / fps, loop=0)
    return path
