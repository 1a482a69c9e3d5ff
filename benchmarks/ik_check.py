"""IK of every shipped reference (each scenario's, in every set of `REFERENCE_VARIANTS`: the
nominal TO, the half-mass TO, the relaxed TO): FK residual, and the joint and wheel speeds the
reference asks for (against the robot's limits), on its 50 Hz grid and on the TO's 0.01 s grid
(the fine-grid check the reference was planned with, `meta["feasibility"]`, which re-solves no
TO: it reads the plan's own report). Prints and writes ``results/ik.json``, keyed by scenario
for the nominal set and ``<set>/<scenario>`` for the others.
Run: ``python benchmarks/ik_check.py``."""

from __future__ import annotations

import json
import time
from pathlib import Path

import gymnasium as gym

import wl_envs
from planners.ik import JOINT_CLASSES, joint_speeds, solve_ik
from wl_envs.reference import REFERENCE_VARIANTS, cached_reference_path, load_reference_variant


def main() -> dict:
    rows = {}
    for variant in REFERENCE_VARIANTS:
        for name in wl_envs.SCENARIOS:
            if not cached_reference_path(name, variant).exists():
                continue
            key = name if variant == "nominal" else f"{variant}/{name}"
            rows[key] = _check(name, variant)
            print(key, {k: round(v, 4) if isinstance(v, float) else v for k, v in rows[key].items()})
    out = Path("results")
    out.mkdir(exist_ok=True)
    (out / "ik.json").write_text(json.dumps(rows, indent=2) + "\n")
    return rows


def _check(name: str, variant: str) -> dict:
    """The IK of scenario `name`'s reference in set `variant`, on the scenario's robot and terrain."""
    env = gym.make(f"wl_envs/{name}-v0").unwrapped
    reference = load_reference_variant(name, env.robot, variant)
    start = time.perf_counter()
    joints = solve_ik(reference, env.robot, env.terrain)
    elapsed = time.perf_counter() - start
    speeds = joint_speeds(joints, env.robot)
    fine = reference.meta.get("feasibility", {}).get("dt_0.01", {})
    return {
        "reference_source": reference.source,
        "max_residual_m": float(joints.residual.max()),
        "ik_time_s": elapsed,
        "max_leg_joint_speed_rad_s": speeds["leg"],
        "max_wheel_speed_rad_s": speeds["wheel"],
        "max_joint_speed_by_class_rad_s": {k: speeds[k] for k in JOINT_CLASSES},
        "max_leg_angle_rate_rad_s": speeds["leg_angle_rate"],
        "leg_speed_limit_rad_s": env.robot.joint_velocity_limit,
        "wheel_speed_limit_rad_s": env.robot.wheel_velocity_limit,
        "within_limits": speeds["leg_over"] == 0.0 and speeds["wheel_over"] == 0.0,
        "fine_grid_over_limit_rad_s": {k: fine[k] for k in ("leg_joint_speed", "wheel_spin") if k in fine},
    }


if __name__ == "__main__":
    main()
