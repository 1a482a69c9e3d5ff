"""One episode that shows what the slip detector's load gate (`WbcConfig.slip_min_load_n`,
`controllers.contact_force`) is for: the benchmark's TrotForward ``hardware`` episode, seed 5
(true friction 0.52), tracked by the wheel-aware expert with the gate (40 N) and without it (the
contact schedule alone). Plots against time:

1. each wheel's load: MuJoCo's normal contact force and the observer's estimate, with the
   threshold, for the wheel the schedule-only detector took for slipping first;
2. the largest windowed slip speed over the wheels the schedule has down, and over those the gate
   counts, with the slip threshold and each run's detected slips;
3. the friction the controllers use (margin x belief), both runs;
4. the base's distance to the goal, both runs, and the reference's.

Writes ``results/slip_gate_trot.png`` (not under ``results/figures``, which `wl-bench --publish`
replaces). The same episode is `tests/controllers/test_friction_estimate.py`'s bouncing trot.

Usage: ``python benchmarks/slip_gate_episode.py [--out results]``
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from baselines.bench.episode import Task, make_env
from controllers.contact_force import ContactForceObserver
from controllers.expert import ExpertPolicy
from controllers.mpc import MpcConfig
from controllers.wbc import WbcConfig
from wl_envs.robot.params import LEGS

SEED = 5
GATES = {"load gate (40 N)": 40.0, "schedule alone": 0.0}


def run(gate: float) -> dict:
    """Per control step: time [s], MuJoCo's normal forces and the observer's loads [N] (4 each),
    the schedule's contact, the slip speeds over the window [m/s] (NaN where not measured), the
    gate's mask, the friction used, and the base's and the reference's distance to the goal [m]."""
    task = Task("TrotForward", "expert_wheels", "to", "hardware", SEED)
    env, _ = make_env(task)
    config = WbcConfig(slip_min_load_n=gate)
    policy = ExpertPolicy(env, mpc_config=MpcConfig(model="wheels"), wbc_config=config)
    base, est = env.unwrapped, policy.friction_estimate
    v_joint = policy.wbc.v_joint
    legs = [v_joint[4 * i : 4 * i + 4] for i in range(len(LEGS))]
    # without the gate, the same observer watches (it changes nothing there)
    observer = policy.contact_force or ContactForceObserver(policy.robot.model, base.control_dt, v_joint, legs)
    obs, _ = env.reset(seed=task.env_seed)
    policy.reset()
    observer.reset()
    goal = np.asarray(base.reference.meta["goal_pos"])
    rows, done, info, commanded = [], False, {}, np.zeros(16)
    while not done:
        action, _ = policy.predict(obs)
        state = policy.wbc.last_state
        _, qpos, qvel = base.decode_observation(obs)
        idx = base.index
        q = policy.robot.q_from_mujoco(qpos, idx.qpos_joint, idx.qpos_root)
        if policy.contact_force is None:
            v = policy.robot.v_from_mujoco(qpos, qvel, idx.qvel_joint, idx.qpos_root, idx.qvel_root)
            observer.update(q, v, commanded, state.contact_J, state.normal)
        commanded = policy.last_output.tau
        true_load = np.sum(base.wheel_contact_forces() * state.normal, axis=1)
        speeds = est.slip_speeds(q, state.contact_J, state.normal)
        counted = est._loaded > est.window if est._loaded is not None else np.isfinite(speeds)
        t = base.data.time
        ref = base.reference.base_pos[min(np.searchsorted(base.reference.t, t), len(base.reference.t) - 1)]
        rows.append(
            (t, *true_load, *observer.loads, *state.contact, *speeds, *counted, est.used,
             np.linalg.norm(base.data.qpos[:3] - goal), np.linalg.norm(ref - goal))
        )  # fmt: skip
        obs, _, terminated, truncated, info = env.step(action)
        done = terminated or truncated
    env.close()
    a = np.array(rows, dtype=float)
    n = len(LEGS)
    cols = np.cumsum([0, 1, n, n, n, n, n, 1, 1, 1])
    names = ["t", "true", "load", "contact", "speed", "counted", "used", "dist", "ref"]
    out = {k: a[:, cols[i] : cols[i + 1]].squeeze() for i, k in enumerate(names)}
    out["contact"], out["counted"] = out["contact"] > 0.5, out["counted"] > 0.5
    out["success"], out["slips"] = bool(info.get("is_success")), est.slips
    return out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="results", help="folder of the figure")
    args = ap.parse_args(argv)
    runs = {label: run(gate) for label, gate in GATES.items()}
    gated, plain = runs["load gate (40 N)"], runs["schedule alone"]
    # the wheel the schedule-only detector took for slipping first
    over = np.nan_to_num(plain["speed"], nan=0.0) > 0.4
    firsts = [int(np.argmax(o)) if o.any() else len(o) for o in over.T]
    wheel = int(np.argmin(firsts))
    first = min(firsts[wheel], len(plain["t"]) - 1)
    fig, ax = plt.subplots(4, 1, figsize=(8, 9), sharex=True)
    t = gated["t"]
    ax[0].plot(t, gated["true"][:, wheel], color="k", lw=0.8, label="MuJoCo normal force")
    ax[0].plot(t, gated["load"][:, wheel], color="C0", label="observer's load")
    ax[0].axhline(40.0, color="C3", ls="--", lw=0.8, label="gate 40 N")
    ax[0].fill_between(t, 0, 1, where=gated["contact"][:, wheel], transform=ax[0].get_xaxis_transform(),
                       color="0.9", label="schedule: down")  # fmt: skip
    ax[0].set_ylabel(f"{LEGS[wheel]} wheel load [N]")
    ax[0].set_ylim(-100, 700)
    ax[0].legend(fontsize=7, ncol=4, loc="upper right")
    for label, r, c in (("schedule alone", plain, "C1"), ("load gate", gated, "C0")):
        speed = r["speed"] if label == "schedule alone" else np.where(r["counted"], r["speed"], np.nan)
        with np.errstate(all="ignore"):
            ax[1].plot(r["t"], np.nanmax(np.nan_to_num(speed, nan=-1.0), axis=1).clip(0), color=c, label=label)
    ax[1].axhline(0.4, color="C3", ls="--", lw=0.8, label="slip threshold")
    ax[1].set_ylabel("slip speed [m/s]\n(largest counted)")
    ax[1].legend(fontsize=7, loc="upper right")
    for label, r, c in (("schedule alone", plain, "C1"), ("load gate", gated, "C0")):
        ax[2].plot(r["t"], r["used"], color=c, label=f"{label}: {r['slips']} slip{'' if r['slips'] == 1 else 's'}")
        ax[3].plot(r["t"], r["dist"], color=c, label=f"{label}: {'at' if r['success'] else 'off'} the goal")
    ax[3].plot(t, gated["ref"], color="k", ls=":", label="reference")
    ax[3].axhline(0.2, color="C3", ls="--", lw=0.8, label="success radius")
    ax[2].set_ylabel("friction used")
    ax[3].set_ylabel("distance to goal [m]")
    ax[3].set_xlabel("time [s]")
    for a in ax[2:]:
        a.legend(fontsize=7, loc="upper right")
    fig.suptitle(
        f"TrotForward, hardware, seed {SEED} (true friction 0.52), wheel-aware expert: the slip detector "
        f"with and without its load gate\n(first speed over the threshold by the schedule alone: "
        f"{LEGS[wheel]} at {plain['t'][first]:.2f} s)",
        fontsize=9,
    )
    fig.tight_layout()
    path = Path(args.out) / "slip_gate_trot.png"
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    print(path, {k: (r["slips"], r["success"]) for k, r in runs.items()})


if __name__ == "__main__":
    main()
