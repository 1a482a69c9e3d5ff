"""Where do the leg joints pass their speed limit in closed loop, for how long, and why?

The benchmark's episodes (`wl-bench`'s tasks: the same env seed, start and reference) of the
expert and the WBC alone, `nominal`, on `to` and `relaxed` references, re-run with every 400 Hz
tick logged: per episode the largest leg speed, the time any leg joint spends above
``1.05 x`` its limit (`RobotParams.joint_velocity_limit`), the largest one-tick jump of a leg
speed, and for each excursion above the limit whether a wheel touched down (its contact force
rose from below 5 N to above 50 N) within 10 ms before it: an impact, not a motion the drives
make (above the no-load speed their envelope gives no torque along the motion).

Writes results/leg_speed_excursions.json. Usage:
``python benchmarks/leg_speed_excursions.py [--scenarios Stairs,Gap] [--seeds 10] [--out PATH]``
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

import wl_envs  # noqa: F401
from baselines.bench.controllers import resolve
from baselines.bench.episode import Task, make_env
from wl_envs.robot.indices import JOINT_NAMES, LEG_JOINT_SLOTS
from wl_envs.scenarios import SCENARIOS

TOUCHDOWN_WINDOW_S = 0.01
"""An excursion counts as following a touchdown when one began within this time before it [s]."""


def measure(task: Task) -> dict:
    """One episode of `task`, logged tick by tick (see the module docstring)."""
    env, _ = make_env(task)
    base = env.unwrapped
    policy = resolve(task.controller)(env)
    obs, _ = env.reset(seed=task.env_seed)
    policy.reset()
    limit = 1.05 * base.robot.joint_velocity_limit  # rad/s
    cols = base.index.qvel_joint[LEG_JOINT_SLOTS]
    speeds, normal = [], []
    for _ in range(base.max_episode_steps):
        action, _ = policy.predict(obs)
        obs, _, terminated, truncated, _ = env.step(action)
        speeds.append(np.abs(base.data.qvel[cols]))
        normal.append(np.linalg.norm(base.wheel_contact_forces(), axis=1))
        if terminated or truncated:
            break
    speeds, normal = np.array(speeds), np.array(normal)
    dt = base.control_dt
    # a touchdown: a wheel's contact force crosses from < 5 N to > 50 N within 3 ticks
    touchdown = np.zeros(len(normal), bool)
    for k in range(3, len(normal)):
        touchdown[k] = bool(((normal[k - 3] < 5.0) & (normal[k] > 50.0)).any())
    over = (speeds > limit).any(axis=1)
    starts = np.flatnonzero(over & ~np.r_[False, over[:-1]])
    window = round(TOUCHDOWN_WINDOW_S / dt)
    after_touchdown = [bool(touchdown[max(0, k - window) : k + 1].any()) for k in starts]
    durations = []
    for k in starts:
        end = k
        while end < len(over) and over[end]:
            end += 1
        durations.append((end - k) * dt)
    jump = np.abs(np.diff(speeds, axis=0)).max() if len(speeds) > 1 else 0.0
    worst = np.unravel_index(speeds.argmax(), speeds.shape)
    return {
        **task.fields(),
        "max_leg_speed_rad_s": float(speeds.max()),
        "max_at_s": float((worst[0] + 1) * dt),
        "max_joint": JOINT_NAMES[LEG_JOINT_SLOTS[worst[1]]],
        "time_over_1.05_limit_s": float(over.sum() * dt),
        "excursions": len(starts),
        "longest_excursion_s": float(max(durations, default=0.0)),
        "excursions_after_touchdown": int(sum(after_touchdown)),
        "max_one_tick_jump_rad_s": float(jump),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenarios", default="Stairs,Gap", help="comma list (default: %(default)s)")
    parser.add_argument("--seeds", type=int, default=10, help="seeds 0..N-1 (default: %(default)s)")
    out = Path(__file__).resolve().parents[1] / "results" / "leg_speed_excursions.json"
    parser.add_argument("--out", type=Path, default=out, help="the JSON written (default: %(default)s)")
    args = parser.parse_args()
    names = [s.strip() for s in args.scenarios.split(",")]
    unknown = [s for s in names if s not in SCENARIOS]
    if unknown:
        parser.error(f"unknown scenario(s) {unknown}; valid: {list(SCENARIOS)}")
    rows = []
    for name in names:
        for reference in ("to", "relaxed"):
            for controller in ("expert", "wbc_only"):
                for seed in range(args.seeds):
                    row = measure(Task(name, controller, reference, "nominal", seed))
                    rows.append(row)
                    print(json.dumps({k: round(v, 4) if isinstance(v, float) else v for k, v in row.items()}))
    args.out.write_text(json.dumps(rows, indent=1) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
