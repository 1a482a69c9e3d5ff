"""One episode that shows what the friction estimate's floor (`WbcConfig.friction_min`) is for:
the benchmark's TrotForward ``hardware`` episode, seed 5 (true friction 0.52), tracked by the
wheel-aware expert with the floor at 0.3 and at 0.5. Plots, against time, the friction the
controllers use (margin x belief) and the base's distance to the goal (the success criterion's,
`wl_envs.env`) with the reference's, and writes ``results/friction_floor_trot.png`` (not under
``results/figures``, which `wl-bench --publish` replaces).

Usage: ``python benchmarks/friction_floor_episode.py [--out results]``
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from baselines.bench.episode import Task, make_env
from controllers.expert import ExpertPolicy
from controllers.mpc import MpcConfig
from controllers.wbc import WbcConfig

FLOORS = (0.3, 0.5)
SEED = 5  # of seeds 0-10, the one where the floor at 0.3 leaves the robot off its goal (seed 2 before
# the wheel-aware MPC's sparser model; `tests/controllers/test_friction_estimate.py` runs the same)


def run(floor: float) -> dict:
    """Per control step: time [s], the friction used, the base's and the reference's distance to
    the goal [m]."""
    task = Task("TrotForward", "expert_wheels", "to", "hardware", SEED)
    env, _ = make_env(task)
    policy = ExpertPolicy(env, mpc_config=MpcConfig(model="wheels"), wbc_config=WbcConfig(friction_min=floor))
    base = env.unwrapped
    obs, _ = env.reset(seed=task.env_seed)
    policy.reset()
    goal = np.asarray(base.reference.meta["goal_pos"])
    log, done, info = [], False, {}
    while not done:
        obs, _, terminated, truncated, info = env.step(policy.predict(obs)[0])
        done = terminated or truncated
        t = base.data.time
        ref = base.reference.base_pos[min(round(t / 0.02), len(base.reference.t) - 1)]
        dist = np.linalg.norm(base.data.qpos[:3] - goal)
        log.append((t, policy.friction_estimate.used, dist, np.linalg.norm(ref - goal)))
    env.close()
    return {"log": np.array(log), "success": bool(info.get("is_success")), "end_m": float(log[-1][2])}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="results", help="folder of the figure")
    args = ap.parse_args(argv)
    runs = {floor: run(floor) for floor in FLOORS}
    fig, (a, b) = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
    for floor, r in runs.items():
        t, used, dist, ref_dist = r["log"].T
        label = f"floor {floor}: {'reached the goal' if r['success'] else 'missed it'} ({r['end_m']:.2f} m off)"
        a.plot(t, used, label=label)
        b.plot(t, dist, label=f"floor {floor}")
    b.plot(t, ref_dist, "k--", lw=1, label="reference")
    b.axhline(0.2, color="0.5", lw=1, ls=":", label="success radius")
    b.set_yscale("log")
    a.set_ylabel("friction used")
    b.set_ylabel("distance to the goal [m]")
    b.set_xlabel("time [s]")
    a.legend(fontsize=8)
    b.legend(fontsize=8)
    mu = make_env(Task("TrotForward", "expert_wheels", "to", "hardware", SEED))[1]["friction"]["mu"]
    a.set_title(f"TrotForward, hardware, seed {SEED} (true friction {mu:.2f}), wheel-aware expert", fontsize=9)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(out / "friction_floor_trot.png", dpi=110)
    for floor, r in runs.items():
        used = r["log"][-1, 1]
        print(f"floor {floor}: success {r['success']}, {r['end_m']:.3f} m from the goal, friction used {used:.2f}")


if __name__ == "__main__":
    main()
