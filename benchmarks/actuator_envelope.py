"""Does the drives' torque–speed envelope alone break today's motions, and what does each
hardware-like condition do? WBC-only (`baselines.wbc_only`), one episode from ``reset(seed=0)``:

1. every scenario: nominal (the env's drives on their DC-motor envelope, the default) and
   ``ideal_actuators=True`` (constant caps), so that the envelope is the only difference;
2. TrotForward and Drive: the full `hardware` composition for generator seeds 0..N-1 (on the
   DC envelope and on ideal actuators), and each of its drawn conditions alone.

Writes results/actuator_envelope.json. Usage: python benchmarks/actuator_envelope.py [--seeds N] [--out PATH]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import gymnasium as gym
import numpy as np

import wl_envs  # noqa: F401
from baselines.wbc_only import WbcOnlyPolicy
from wl_envs.robot.indices import LEG_JOINT_SLOTS
from wl_envs.scenarios import SCENARIOS
from wl_envs.wrappers import (
    Actuator,
    Friction,
    Latency,
    ModelMismatch,
    StateEstimate,
    condition_params,
    hardware,
    with_sim_terrain,
)

HARDWARE_SCENARIOS = ("TrotForward", "Drive")


def measure(env) -> dict:
    """One WBC-only episode: the metric, whether it fell, the largest leg joint speed."""
    policy = WbcOnlyPolicy(env)
    base = env.unwrapped
    obs, info = env.reset(seed=0)
    policy.reset()
    steps, done, top = 0, False, 0.0
    while not done and steps < base.max_episode_steps:
        action, _ = policy.predict(obs)
        obs, _, terminated, truncated, info = env.step(action)
        top = max(top, float(np.abs(base.data.qvel[base.index.qvel_joint[LEG_JOINT_SLOTS]]).max()))
        steps += 1
        done = terminated or truncated
    errors = base.tracking_errors()
    out = {
        "position_m": errors.position_m,
        "max_position_m": errors.max_position_m,
        "coverage": errors.coverage,
        "fell": bool(info["fell"]),
        "diverged": bool(info["diverged"]),
        "steps": steps,
        "max_leg_speed_rad_s": top,
    }
    out["saturated_fraction"] = info["envelope_saturated_total"] / (16 * steps)  # the env's envelope
    return out


def alone(name: str, scenario: str, full: gym.Env) -> gym.Env:
    """The env with only the condition `name` of the composed env `full`, at its drawn values."""
    env = gym.make(f"wl_envs/{scenario}-v0")
    p = condition_params(full)
    if name == "terrain":
        return with_sim_terrain(env, full.unwrapped.sim_terrain)
    if name == "friction":
        return Friction(env, p["friction"]["mu"])
    if name == "model":
        m = p["model"]
        return ModelMismatch(env, m["payload_kg"], m["payload_com_B"], list(m["link_mass_scale"].values()))
    if name == "actuator":
        a = p["actuator"]
        return Actuator(env, a["lag_s"], a["delay_s"], a["strength"])
    if name == "state_estimate":
        return StateEstimate(env, seed=p["state_estimate"]["seed"])
    return Latency(env, p["latency"]["delay_s"])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=5, help="generator seeds of the hardware composition")
    out = Path(__file__).resolve().parents[1] / "results" / "actuator_envelope.json"
    parser.add_argument("--out", type=Path, default=out, help="the JSON written (default: %(default)s)")
    args = parser.parse_args()
    rows = []

    def record(row):
        rows.append(row)
        print(json.dumps({k: (round(v, 4) if isinstance(v, float) else v) for k, v in row.items() if k != "params"}))

    for name in SCENARIOS:
        record({"scenario": name, "condition": "envelope_dc", **measure(gym.make(f"wl_envs/{name}-v0"))})
        env = gym.make(f"wl_envs/{name}-v0", ideal_actuators=True)
        record({"scenario": name, "condition": "envelope_none", **measure(env)})
    for name in HARDWARE_SCENARIOS:
        for seed in range(args.seeds):
            for ideal in (True, False):
                full = hardware(gym.make(f"wl_envs/{name}-v0", ideal_actuators=ideal), np.random.default_rng(seed))
                row = {"scenario": name, "condition": f"hardware_{'none' if ideal else 'dc'}", "rng_seed": seed}
                record({**row, **measure(full), "params": condition_params(full)})
            for part in ("terrain", "friction", "model", "actuator", "state_estimate", "latency"):
                env = alone(part, name, full)  # the DC-envelope composition's draws, one at a time
                record({"scenario": name, "condition": f"only_{part}", "rng_seed": seed, **measure(env)})
    args.out.write_text(json.dumps(rows, indent=1) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
