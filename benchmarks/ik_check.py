"""IK of every scenario's shipped reference: FK residual, and the joint and wheel speeds the
reference asks for (against the robot's limits). Prints and writes ``results/ik.json``.
Run: ``python benchmarks/ik_check.py``."""

from __future__ import annotations

import json
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import wl_envs
from planners.ik import solve_ik
from wl_envs.robot.indices import LEG_JOINT_SLOTS, WHEEL_JOINT_SLOTS


def main() -> dict:
    rows = {}
    for name in wl_envs.SCENARIOS:
        env = gym.make(f"wl_envs/{name}-v0").unwrapped
        start = time.perf_counter()
        joints = solve_ik(env.reference, env.robot, env.terrain)
        rows[name] = {
            "reference_source": env.reference.source,
            "max_residual_m": float(joints.residual.max()),
            "ik_time_s": time.perf_counter() - start,
            "max_leg_joint_speed_rad_s": float(np.abs(joints.dq[:, LEG_JOINT_SLOTS]).max()),
            "max_wheel_speed_rad_s": float(np.abs(joints.dq[:, WHEEL_JOINT_SLOTS]).max()),
            "leg_speed_limit_rad_s": env.robot.joint_velocity_limit,
            "wheel_speed_limit_rad_s": env.robot.wheel_velocity_limit,
        }
        print(name, {k: round(v, 4) if isinstance(v, float) else v for k, v in rows[name].items()})
    out = Path("results")
    out.mkdir(exist_ok=True)
    (out / "ik.json").write_text(json.dumps(rows, indent=2) + "\n")
    return rows


if __name__ == "__main__":
    main()
