"""Throughput of the simulation and the env, against raw MuJoCo and Gymnasium's Ant-v5.

Prints one table and writes it to ``results/throughput.{json,md}``:

- raw ``mj_step`` rate of the Drive scene (the robot standing on constant holding torques);
- env steps/s in ``torque`` mode (400 Hz, one physics step per env step) and the raw loop at the
  same control rate (``ctrl[:] = u; mj_step``), hence the env's overhead;
- env steps/s in ``pd`` mode (50 Hz, 8 physics steps per env step), its raw loop, the overhead;
- Ant-v5 (random actions) as the familiar yardstick.

Both loops of a pair run the same actions from the same state, in alternating rounds (the overhead
is the median of the per-round ratios); both restart from the env's initial state at the end of
each episode (2.4 s), so both simulate the same motions.
Run: ``python benchmarks/throughput.py [--seconds 3] [--out results]``.
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import gymnasium as gym
import mujoco
import numpy as np

import wl_envs


def _rate(fn, seconds: float) -> float:
    """Calls of `fn` per second, measured over about `seconds` (after a short warm-up)."""
    for _ in range(50):
        fn()
    n, start = 0, time.perf_counter()
    while True:
        for _ in range(100):
            fn()
        n += 100
        elapsed = time.perf_counter() - start
        if elapsed >= seconds:
            return n / elapsed


def _interleaved(fn_a, fn_b, seconds: float, rounds: int = 7) -> tuple[float, float, float]:
    """Rates of two loops measured in alternating rounds (this machine's speed drifts by tens of
    percent within seconds); returns (median rate a, median rate b, median of the per-round b/a)."""
    a, b = [], []
    for _ in range(rounds):
        a.append(_rate(fn_a, seconds / rounds))
        b.append(_rate(fn_b, seconds / rounds))
    ratios = [y / x for x, y in zip(a, b, strict=True)]
    return float(np.median(a)), float(np.median(b)), float(np.median(ratios))


def _holding_action(env: wl_envs.WheeledLeggedEnv) -> np.ndarray:
    """Torques (as actions in [-1, 1]) that hold the standing robot, read off the PD drives."""
    pd = wl_envs.WheeledLeggedEnv(env.scenario, action_mode="pd")
    pd.reset(seed=0)
    for _ in range(100):
        pd.step(np.zeros(16))
    tau = pd.data.actuator_force[pd.index.actuator]
    return np.clip(tau / env._ctrl_scale, -1, 1)


def _env_pair(mode: str, seconds: float) -> tuple[float, float, float]:
    """(env steps/s, raw control-loop steps/s, median raw/env ratio) for one action mode."""
    env = gym.make("wl_envs/Drive-v0", action_mode=mode)
    base = env.unwrapped
    action = np.zeros(16) if mode == "pd" else _holding_action(base)
    env.reset(seed=0)

    def env_step():
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()

    m, d = base.model, mujoco.MjData(base.model)
    base.reset(seed=0)
    qpos0, qvel0, act0 = base.data.qpos.copy(), base.data.qvel.copy(), base.data.act.copy()
    ctrl = base._ctrl_offset + base._ctrl_scale * action
    actuators, nstep, episode = base.index.actuator, base.frame_skip, base.max_episode_steps
    count = [0]

    def raw_step():
        if count[0] % episode == 0:  # the same episodes as the env: restart from its initial state
            mujoco.mj_resetData(m, d)
            d.qpos[:], d.qvel[:], d.act[:] = qpos0, qvel0, act0
            mujoco.mj_forward(m, d)
        count[0] += 1
        d.ctrl[actuators] = ctrl
        mujoco.mj_step(m, d, nstep=nstep)

    env_rate, raw_rate, ratio = _interleaved(env_step, raw_step, 2 * seconds)
    env.close()
    return env_rate, raw_rate, ratio


def _ant(seconds: float) -> float:
    env = gym.make("Ant-v5")
    env.reset(seed=0)
    env.action_space.seed(0)
    actions = [env.action_space.sample() for _ in range(1000)]
    k = [0]

    def step():
        _, _, terminated, truncated, _ = env.step(actions[k[0] % 1000])
        k[0] += 1
        if terminated or truncated:
            env.reset()

    rate = _rate(step, seconds)
    env.close()
    return rate


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=3.0, help="measuring time per figure [s] (default 3)")
    parser.add_argument("--out", type=Path, default=Path("results"), help="output folder (default results/)")
    args = parser.parse_args(argv)

    env = wl_envs.WheeledLeggedEnv("Drive", action_mode="torque")
    m, d = env.model, mujoco.MjData(env.model)
    env.reset(seed=0)
    d.qpos[:] = env.data.qpos
    d.ctrl[env.index.actuator] = env._ctrl_scale * _holding_action(env)
    raw_mj_step = _rate(lambda: mujoco.mj_step(m, d), args.seconds)

    torque_env, torque_raw, torque_ratio = _env_pair("torque", args.seconds)
    pd_env, pd_raw, pd_ratio = _env_pair("pd", args.seconds)
    ant = _ant(args.seconds)
    results = {
        "raw_mj_step_per_s": raw_mj_step,
        "torque_env_steps_per_s": torque_env,
        "torque_raw_loop_steps_per_s": torque_raw,
        "torque_env_overhead": torque_ratio - 1,
        "pd_env_steps_per_s": pd_env,
        "pd_raw_loop_steps_per_s": pd_raw,
        "pd_env_overhead": pd_ratio - 1,
        "ant_v5_steps_per_s": ant,
        "pd_env_over_ant": pd_env / ant,
        "mujoco": mujoco.__version__,
        "gymnasium": gym.__version__,
        "cpu": platform.processor() or platform.machine(),
        "date": time.strftime("%Y-%m-%d"),
    }
    rows = [
        ("raw mj_step (Drive scene, 2.5 ms)", f"{raw_mj_step:,.0f}", ""),
        (
            "torque env, 400 Hz (1 physics step)",
            f"{torque_env:,.0f}",
            f"overhead {100 * results['torque_env_overhead']:.0f}% over raw loop {torque_raw:,.0f}/s (target <= 25%)",
        ),
        (
            "pd env, 50 Hz (8 physics steps)",
            f"{pd_env:,.0f}",
            f"overhead {100 * results['pd_env_overhead']:.0f}% over raw loop {pd_raw:,.0f}/s (target <= 25%)",
        ),
        (
            "Gymnasium Ant-v5 (random actions)",
            f"{ant:,.0f}",
            f"pd env / Ant-v5 = {results['pd_env_over_ant']:.2f} (target >= 1)",
        ),
    ]
    table = "| what | steps/s | note |\n|---|---|---|\n" + "\n".join(f"| {a} | {b} | {c} |" for a, b, c in rows)
    print(table)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "throughput.json").write_text(json.dumps(results, indent=2) + "\n")
    (args.out / "throughput.md").write_text(f"# Throughput ({results['date']}, {results['cpu']})\n\n{table}\n")
    return results


if __name__ == "__main__":
    main()
