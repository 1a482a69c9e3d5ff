"""One benchmark episode: a task's env, its controller's rollout, and its row."""

from __future__ import annotations

import json
import time
import traceback
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import wl_envs
from baselines.bench.conditions import CONDITIONS, task_reference
from baselines.bench.controllers import action_mode as controller_action_mode
from baselines.bench.controllers import check_policy, resolve
from controllers.policy import rollout
from wl_envs.files import atomic_write
from wl_envs.scenarios import parse_scenario

KEY = ["scenario", "controller", "reference", "condition", "seed"]

RESET_NOISE = 0.02
"""The benchmark's ``reset_noise_scale``: every episode starts from a seeded perturbation of the
reference's initial state (`wl_envs.env.WheeledLeggedEnv`, Starting State): up to 2 cm of base
x, y, 0.02 rad of yaw and of every leg joint, 0.02 m/s of base velocity. A real robot never
starts exactly on its plan; the same seed gives every controller the same start."""


@dataclass(frozen=True)
class Task:
    """One cell of scenario x controller x reference x condition x seed.

    `controller` is the name shown in the tables; `target` what it resolves to (a built-in name
    or ``module:attr``, `baselines.bench.controllers`).
    """

    scenario: str
    controller: str
    reference: str
    condition: str
    seed: int
    target: str = ""

    @property
    def key(self) -> str:
        return f"{self.scenario}__{self.controller}__{self.reference}__{self.condition}__{self.seed}"

    def fields(self) -> dict:
        """The key's columns of the task's row, and what its controller resolves to."""
        return {k: getattr(self, k) for k in KEY} | {"target": self.target or self.controller}

    @property
    def env_seed(self) -> int:
        """From scenario, condition and seed only: every controller, on every reference quality,
        meets the same perturbation and the same initial state (paired differences)."""
        return zlib.crc32(f"{self.scenario}/{self.condition}/{self.seed}".encode())


def make_env(
    task: Task, reset_noise_scale: float = RESET_NOISE, action_mode: str | None = None, log_contact_forces: bool = True
):
    """The env of `task` and the condition's drawn parameters.

    `action_mode`: the env's (``"torque"`` or ``"pd"``); default: the one the task's controller
    acts in (`baselines.bench.controllers.action_mode`). `log_contact_forces`: record the wheels'
    contact forces every tick for the figures (`WheeledLeggedEnv`; no number of an episode's row
    reads them)."""
    import gymnasium as gym

    from wl_envs.robot.params import default_robot_params

    condition = CONDITIONS[task.condition]
    robot = default_robot_params()
    rng = np.random.default_rng(task.env_seed)
    kwargs: dict = {
        "log_contact_forces": log_contact_forces,
        "reset_noise_scale": reset_noise_scale,
        "reference": task_reference(task.scenario, task.reference, condition, robot),
        "action_mode": action_mode or controller_action_mode(task.target or task.controller),
    }
    scenario = parse_scenario(task.scenario)
    env, params = gym.make(wl_envs.env_id(task.scenario.partition(":")[0]), scenario=scenario, **kwargs), {}
    if condition.wrap is not None:
        env, params = condition.wrap(env, rng)
    return env, params


ACTUATION_COLUMNS = {
    "max_leg_speed": "max_leg_speed_rad_s",
    "max_wheel_speed": "max_wheel_speed_rad_s",
    "envelope_fraction": "envelope_fraction",
    "peak_joint_power_w": "peak_joint_power_w",
    "mean_power_w": "mean_power_w",
    "energy_j": "energy_j",
    "distance_m": "distance_m",
    "cost_of_transport": "cost_of_transport",
}
"""`wl_envs.metrics.ActuationMetrics` fields and their columns in an episode's row."""


def _actuation_columns(actuation) -> dict:
    if actuation is None:
        return dict.fromkeys(ACTUATION_COLUMNS.values(), float("nan"))
    return {col: _finite_or_nan(getattr(actuation, f)) for f, col in ACTUATION_COLUMNS.items()}


def _finite_or_nan(x) -> float:
    x = float(x)
    return x if np.isfinite(x) else float("nan")


def run_episode(
    task: Task,
    figure_dir: Path | None = None,
    video_dir: Path | None = None,
    reset_noise_scale: float = RESET_NOISE,
) -> dict:
    """Run `task` and return its row (the shared metric, `wl_envs.metrics.tracking_errors`). The
    wheels' contact forces are logged only for a figure (logging them every tick cost 4-6 % of
    the closed loop's wall time, session 27; the row is the same to the bit either way)."""
    env, params = make_env(task, reset_noise_scale, log_contact_forces=figure_dir is not None)
    t0 = time.perf_counter()
    policy = resolve(task.target or task.controller)(env)
    check_policy(policy, task.target or task.controller)
    setup_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    steps, _, info = rollout(env, policy, seed=task.env_seed)
    wall = time.perf_counter() - t0
    base = env.unwrapped
    errors = base.tracking_errors()
    actuation = base.actuation_metrics() if steps > 0 else None
    sim_time = steps * base.control_dt
    extra = policy.info() if callable(getattr(policy, "info", None)) else {}
    row = {
        **task.fields(),
        "status": "ok",
        "error": "",
        "tracking_error_m": errors.position_m,
        "orientation_error_rad": errors.orientation_rad,
        "wheel_error_m": errors.wheel_m,
        "max_error_m": errors.max_position_m,
        "coverage": errors.coverage,
        "success": bool(info.get("is_success", False)),
        "fell": bool(info.get("fell", False)),
        "diverged": bool(info.get("diverged", False)),
        "steps": steps,
        "sim_time_s": sim_time,
        "wall_s": wall,
        "realtime_factor": sim_time / wall if wall > 0 else float("nan"),
        "setup_s": setup_s,
        **_actuation_columns(actuation),
        "reference_source": base.reference.source,
        "reference_mass_kg": float(base.reference.meta["mass"]),
        "reset_noise_scale": reset_noise_scale,
        "condition_params": json.dumps(params, sort_keys=True, default=float),
        "mpc_solve_ms_median": float("nan"),
        "mpc_solve_ms_p99": float("nan"),
        **{k: (_finite_or_nan(v) if isinstance(v, float) else v) for k, v in extra.items()},
    }
    if figure_dir is not None:
        from baselines.plots import plot_episode

        title = (
            f"{task.scenario} / {task.controller} / {task.reference} / {task.condition} / seed {task.seed}: "
            f"mean base error {100 * errors.position_m:.2f} cm" + (", FELL" if row["fell"] else "")
        )
        name = f"{task.controller}_{task.reference}_{task.condition}.png"
        plot_episode(base, figure_dir / task.scenario / name, title)
    if video_dir is not None:
        from baselines.plots import render_video

        render_video(base, video_dir / f"{task.scenario}_{task.controller}_{task.reference}_{task.condition}.gif")
    env.close()
    return row


def run_task(task: Task, out: str, figures: bool, videos: bool, reset_noise_scale: float = RESET_NOISE) -> dict:
    """Run one task and write its row to ``out/episodes/<key>.json``; never raises."""
    out_dir = Path(out)
    want_figure = figures and task.seed == 0
    want_video = (
        videos
        and task.seed == 0
        and task.controller == "expert"
        and task.reference == "to"
        and task.condition in ("nominal", "hardware")
    )
    try:
        row = run_episode(
            task,
            out_dir / "figures" if want_figure else None,
            out_dir / "videos" if want_video else None,
            reset_noise_scale,
        )
    except Exception as e:  # recorded, the run goes on
        row = {
            **task.fields(),
            "status": "failed",
            "error": f"{type(e).__name__}: {e} | {traceback.format_exc(limit=3).splitlines()[-3:]}",
        }
    atomic_write(out_dir / "episodes" / f"{task.key}.json", json.dumps(row, default=float) + "\n")
    return row
