"""What re-planning buys (`controllers.replanning`): the wheel-aware expert with and without it,
on pushes large enough to take it past its re-plan threshold (`ReplanConfig.threshold_m`), and the
wall time each re-plan takes (the simulation is paused meanwhile; see the module's docstring).

Pushes of 0.1 s at t = 1.0 s, along x (against the motion) and y, on TrotForward, PaceForward and
Drive, seed 0 (the push is the disturbance; the start is the benchmark's seeded one). Per episode:
success, fall, the mean tracking error against the env's (original) reference, the re-plans, their
IPOPT iterations and wall time, and the wall time of the reference's own TO (solved once per
policy, from the reference). Episodes are written one file each under ``--runs`` (atomically; a
rerun resumes), the summary to ``results/replanning.{md,json}``.

Usage: ``python benchmarks/replanning.py [--workers 2] [--runs runs/replanning] [--out results]``
"""

from __future__ import annotations

import argparse
import json
from functools import partial
from pathlib import Path

import numpy as np

import wl_envs
from baselines.executor import execute_all
from wl_envs.files import atomic_write

SCENARIOS = ("TrotForward", "PaceForward", "Drive")
PUSHES = ((-600.0, 0.0), (-400.0, 0.0), (0.0, 300.0), (0.0, 450.0))  # [N], for 0.1 s
SETTINGS = ("none", "replan")


def run_one(job: tuple, runs: str) -> dict:
    """One episode: (scenario, push, setting) -> its row (written under `runs`)."""
    import gymnasium as gym

    from controllers.expert import ExpertPolicy
    from controllers.mpc import MpcConfig
    from controllers.policy import rollout
    from controllers.replanning import ReplanConfig
    from wl_envs.wrappers import Push

    scenario, push, setting = job
    path = Path(runs) / f"{scenario}__{push[0]:+.0f}_{push[1]:+.0f}__{setting}.json"
    if path.exists():
        return json.loads(path.read_text())
    env = Push(gym.make(wl_envs.env_id(scenario)), start_s=1.0, duration_s=0.1, force=(push[0], push[1], 0.0))
    replan = ReplanConfig() if setting == "replan" else None
    policy = ExpertPolicy(env, mpc_config=MpcConfig(model="wheels"), replan_config=replan)
    _, _, info = rollout(env, policy, seed=0)
    errors = env.unwrapped.tracking_errors()
    extra = policy.info()
    row = {
        "scenario": scenario,
        "push_x_n": push[0],
        "push_y_n": push[1],
        "setting": setting,
        "success": bool(info.get("is_success", False)),
        "fell": bool(info.get("fell", False)),
        "tracking_error_m": float(errors.position_m),
        "max_error_m": float(errors.max_position_m),
        **{k: v for k, v in extra.items() if k.startswith("replan") or k == "reference_plan_s"},
        "replan_errors": policy.replanner.stats.errors if policy.replanner is not None else [],
    }
    env.close()
    atomic_write(path, json.dumps(row))
    return row


def summarize(rows: list[dict]) -> str:
    lines = [
        "# Re-planning: the wheel-aware expert with and without it, on pushes",
        "",
        "`benchmarks/replanning.py`: a 0.1 s push at t = 1.0 s, seed 0. Error: the mean base position "
        "error against the env's (original) reference [m]. Re-plans: how many, their IPOPT iterations and "
        "wall time (the simulation paused), and the wall time of the reference's own TO (once per policy; "
        "it includes IPOPT's setup the first time in a process).",
        "",
        "| scenario | push [N] | without: success / error | with: success / error | re-plans (failed) | "
        "iterations | re-plan wall [s] | reference TO [s] |",
        "|---|---|---|---|---|---|---|---|",
    ]
    key = {(r["scenario"], r["push_x_n"], r["push_y_n"], r["setting"]): r for r in rows}
    for scenario in SCENARIOS:
        for push in PUSHES:
            a, b = (key.get((scenario, *push, s)) for s in SETTINGS)
            if a is None or b is None:
                continue

            def outcome(r):
                return ("yes" if r["success"] else "FELL" if r["fell"] else "no") + f" / {r['tracking_error_m']:.3f}"

            def seconds(value, digits):
                return "—" if value is None or not np.isfinite(value) else f"{value:.{digits}f}"

            lines.append(
                f"| {scenario} | ({push[0]:+.0f}, {push[1]:+.0f}) | {outcome(a)} | {outcome(b)} | "
                f"{b.get('replans', 0)} ({b.get('replan_failures', 0)}) | {b.get('replan_iterations_max', 0)} | "
                f"{seconds(b.get('replan_wall_s_max'), 1)} | {seconds(b.get('reference_plan_s'), 0)} |"
            )
    return "\n".join(lines) + "\n"


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--workers", type=int, default=2, help="worker processes")
    ap.add_argument("--runs", default="runs/replanning", help="per-episode files (resumed)")
    ap.add_argument("--out", default="results", help="folder for replanning.{md,json}")
    args = ap.parse_args(argv)
    if args.workers < 1:
        ap.error("--workers must be >= 1")
    # one scenario's episodes in a row: a worker re-uses its IPOPT setup
    jobs = [(s, p, setting) for s in SCENARIOS for setting in SETTINGS for p in PUSHES]
    Path(args.runs).mkdir(parents=True, exist_ok=True)
    rows = execute_all(partial(run_one, runs=args.runs), jobs, workers=args.workers, desc="episodes")
    out = Path(args.out)
    md = summarize(rows)
    atomic_write(out / "replanning.md", md)
    rows = sorted(rows, key=lambda r: json.dumps(r, sort_keys=True))
    atomic_write(out / "replanning.json", json.dumps(rows, indent=1))
    print(md)


if __name__ == "__main__":
    main()
