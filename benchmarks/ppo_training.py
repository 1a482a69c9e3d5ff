"""PPO (`baselines.rl.ppo`) trained on the env's own reward, per scenario and seed, on a budget
that fits this 2-core machine; its learning curves and the checkpoints the ``ppo`` controller ships.

Each (scenario, seed) run trains `--steps` environment steps (50 Hz, ``pd`` mode) with `--envs`
envs in this process, into ``--runs/<scenario>/seed<k>/`` (a run with a ``model.zip`` is done and
skipped, so a rerun resumes). Then:

- ``results/ppo_training.json``: per run the budget (steps, wall time, steps/s), the final mean
  return (last 10 % of episodes) and the deterministic policy's return on the benchmark's start
  (seed 0);
- ``results/learning/ppo_learning_curves.png``: mean episode return over seeds against
  environment steps, with a 95 % bootstrap interval over seeds (rliable's practice: the interval
  is over independent training runs, not over episodes of one run);
- ``--ship``: the seed with the best final return of each scenario copied to
  ``baselines/rl/checkpoints/<scenario>/`` (model and observation normalization), the
  checkpoint the benchmark's ``ppo`` controller loads.

Usage: ``python benchmarks/ppo_training.py [--scenarios Drive,TrotForward] [--seeds 3]
[--steps 300000] [--envs 4] [--runs runs/ppo] [--out results] [--ship]``
"""

from __future__ import annotations

import argparse
import json
import shutil
import time
from pathlib import Path

import numpy as np
import pandas as pd

from wl_envs.files import atomic_write

POSITION_SCALE = 0.5
"""The reward's position scale PPO trains with [m]. With the env's default, 0.1 m, the tracking
term is flat once the robot is 0.2 m behind (0.2 s into Drive when standing still), and 300,000
steps of PPO learned to stand (mean return 89-96 over the last episodes; standing still: 87) --
measured on Drive, seeds 0 and 1. The policy is scored by the benchmark's metric either way."""

CHECKPOINTS = Path(__file__).resolve().parents[1] / "baselines" / "rl" / "checkpoints"
GRID = 60  # points of the learning curves


def episodes(run: Path) -> pd.DataFrame:
    """The Monitor episodes of a run in the order they ended, with the cumulative env steps."""
    frames = [pd.read_csv(f, skiprows=1) for f in sorted((run / "monitor").glob("*.monitor.csv"))]
    df = pd.concat(frames).sort_values("t").reset_index(drop=True)
    df["steps"] = df["l"].cumsum()
    return df


def curve(df: pd.DataFrame, grid: np.ndarray, window: int = 20) -> np.ndarray:
    """Mean return of the last `window` episodes ended by each of `grid`'s step counts."""
    smooth = df["r"].rolling(window, min_periods=1).mean().to_numpy()
    idx = np.searchsorted(df["steps"].to_numpy(), grid, side="right") - 1
    return np.where(idx >= 0, smooth[np.clip(idx, 0, None)], np.nan)


def evaluate(scenario: str, run: Path) -> dict:
    """The deterministic policy on the benchmark's seed-0 nominal start: return, success, error."""
    from baselines.bench.episode import Task, make_env
    from baselines.rl.ppo import PpoPolicy

    task = Task(scenario, "ppo", "to", "nominal", 0)
    env, _ = make_env(task, action_mode="pd")
    policy = PpoPolicy(env, run / "model.zip")
    obs, _ = env.reset(seed=task.env_seed)
    total, done = 0.0, False
    while not done:
        obs, r, terminated, truncated, info = env.step(policy.predict(obs)[0])
        total, done = total + r, terminated or truncated
    errors = env.unwrapped.tracking_errors()
    env.close()
    return {"return": total, "success": bool(info["is_success"]), "fell": bool(info["fell"]),
            "tracking_error_m": errors.position_m}  # fmt: skip


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--scenarios", default="Drive,TrotForward", help="comma-separated registered scenarios")
    ap.add_argument("--seeds", type=int, default=3, help="training seeds per scenario (0..n-1)")
    ap.add_argument("--steps", type=int, default=300_000, help="environment steps per run")
    ap.add_argument("--envs", type=int, default=4, help="envs per run (in this process)")
    ap.add_argument("--position-scale", type=float, default=POSITION_SCALE,
                    help="the reward's tracking_position_scale [m] (the env's default: 0.1)")  # fmt: skip
    ap.add_argument("--runs", default="runs/ppo", help="run folders (resumed)")
    ap.add_argument("--out", default="results", help="where ppo_training.json and the figure go")
    ap.add_argument("--ship", action="store_true", help="copy each scenario's best seed to baselines/rl/checkpoints")
    args = ap.parse_args(argv)

    from baselines.rl.ppo import train

    scenarios = [s for s in args.scenarios.split(",") if s]
    runs, rows = Path(args.runs), []
    for scenario in scenarios:
        for seed in range(args.seeds):
            run = runs / scenario / f"seed{seed}"
            meta_path = run / "run.json"
            if not (run / "model.zip").exists() or not meta_path.exists():
                print(f"training PPO on {scenario}, seed {seed}: {args.steps:,} steps", flush=True)
                t0 = time.perf_counter()
                out = train(scenario, args.steps, seed, n_envs=args.envs, out=run, subprocess=False, progress=True,
                            env_kwargs={"tracking_position_scale": args.position_scale},
                            n_steps=1024, batch_size=256)  # fmt: skip
                meta = {"scenario": scenario, "seed": seed, "steps": args.steps, "envs": args.envs,
                        "tracking_position_scale": args.position_scale,
                        "train_wall_s": out["wall_s"], "steps_per_s": out["steps_per_s"],
                        "total_wall_s": time.perf_counter() - t0}  # fmt: skip
                atomic_write(meta_path, json.dumps(meta, indent=1) + "\n")
            meta = json.loads(meta_path.read_text())
            df = episodes(run)
            tail = df["r"].iloc[-max(1, len(df) // 10) :]
            rows.append(meta | {"episodes": len(df), "final_return": float(tail.mean()),
                                "eval": evaluate(scenario, run)})  # fmt: skip
            print(f"  {scenario} seed {seed}: final return {rows[-1]['final_return']:.1f}, eval {rows[-1]['eval']}")

    out = Path(args.out)
    atomic_write(out / "ppo_training.json", json.dumps({"runs": rows}, indent=1, default=float) + "\n")
    # not under figures/, which wl-bench --publish replaces
    plot(scenarios, rows, runs, out / "learning" / "ppo_learning_curves.png", args.position_scale)
    if args.ship:
        for scenario in scenarios:
            best = max((r for r in rows if r["scenario"] == scenario), key=lambda r: r["final_return"])
            dest = CHECKPOINTS / scenario
            dest.mkdir(parents=True, exist_ok=True)
            src = runs / scenario / f"seed{best['seed']}"
            for name in ("model.zip", "vecnormalize.pkl", "run.json"):
                shutil.copyfile(src / name, dest / name)
            print(f"shipped {scenario} seed {best['seed']} to {dest}")
    return 0


def plot(scenarios, rows, runs: Path, path: Path, position_scale: float) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from scipy.stats import bootstrap

    fig, axes = plt.subplots(1, len(scenarios), figsize=(5 * len(scenarios), 3.6), squeeze=False)
    for ax, scenario in zip(axes[0], scenarios, strict=True):
        seeds = [r for r in rows if r["scenario"] == scenario]
        grid = np.linspace(0, min(r["steps"] for r in seeds), GRID)[1:]
        curves = np.array([curve(episodes(runs / scenario / f"seed{r['seed']}"), grid) for r in seeds])
        mean = np.nanmean(curves, axis=0)
        ax.plot(grid, mean, label=f"PPO, mean of {len(seeds)} seeds")
        if len(seeds) > 1:
            ok = np.isfinite(curves).all(axis=0)
            ci = bootstrap((curves[:, ok],), np.mean, axis=0, confidence_level=0.95, n_resamples=2000,
                           random_state=0, method="percentile").confidence_interval  # fmt: skip
            ax.fill_between(grid[ok], ci.low, ci.high, alpha=0.3, label="95 % bootstrap CI over seeds")
        ylabel = f"episode return (20-episode mean; position scale {position_scale} m)"
        ax.set(title=scenario, xlabel="environment steps (50 Hz)", ylabel=ylabel)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    raise SystemExit(main())
