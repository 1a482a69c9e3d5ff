"""`wl-bench`: run controllers on scenarios under conditions, score every episode with the one
shared metric (`wl_envs.metrics.tracking_errors`), and write ``episodes.csv``.

Each episode is one row, keyed by ``(scenario, controller, condition, seed)``. The file is
rewritten atomically after every episode, so an interrupted run loses at most the episode in
progress, and a rerun with the same ``--out`` skips the rows already there (``--fresh`` starts
over). ``summary.md`` holds the tracking table (mean over seeds); ``plots/`` one figure per
episode (desired vs measured base path and the error over time).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import gymnasium as gym
import pandas as pd
from tqdm import tqdm

import wl_envs
from wl_envs.errors import UnknownNameError, WlEnvsError

KEY = ["scenario", "controller", "condition", "seed"]


def _wbc_only(env):
    from baselines.wbc_only import WbcOnlyPolicy

    return WbcOnlyPolicy(env)


def _expert(env):
    from controllers.expert import ExpertPolicy

    return ExpertPolicy(env)


CONTROLLERS: dict[str, Callable] = {"expert": _expert, "wbc_only": _wbc_only}


@dataclass(frozen=True)
class Condition:
    """How an episode's world differs from the nominal one.

    Attributes:
        name: the condition's name in the table.
        env_kwargs: keyword arguments of `gym.make` (e.g. ``reset_noise_scale``).
        description: one line for the table's legend.
    """

    name: str
    env_kwargs: dict = field(default_factory=dict)
    description: str = ""


CONDITIONS: dict[str, Condition] = {
    c.name: c
    for c in (
        Condition("nominal", {}, "the reference's start state, the planner's robot, no noise"),
        Condition(
            "reset_noise", {"reset_noise_scale": 0.02}, "uniform 0.02 rad / 0.02 m noise on the start posture and base"
        ),
    )
}


def _parse_list(value: str, valid, kind: str) -> list[str]:
    names = list(valid) if value == "all" else [v.strip() for v in value.split(",") if v.strip()]
    for n in names:
        if n not in valid:
            raise UnknownNameError(kind, n, valid)
    return names


def run_episode(scenario: str, controller: str, condition: str, seed: int, plot_dir: Path | None = None) -> dict:
    """One episode; returns its row of ``episodes.csv``."""
    cond = CONDITIONS[condition]
    env = gym.make(f"wl_envs/{scenario}-v0", **cond.env_kwargs)
    t0 = time.perf_counter()
    policy = CONTROLLERS[controller](env)
    setup_s = time.perf_counter() - t0
    obs, _ = env.reset(seed=seed)
    policy.reset()
    info: dict = {}
    steps, terminated, truncated = 0, False, False
    t0 = time.perf_counter()
    while not (terminated or truncated):
        action, _ = policy.predict(obs, deterministic=True)
        obs, _, terminated, truncated, info = env.step(action)
        steps += 1
    wall = time.perf_counter() - t0
    base = env.unwrapped
    errors = base.tracking_errors()
    sim_time = steps * base.control_dt
    row = {
        "scenario": scenario,
        "controller": controller,
        "condition": condition,
        "seed": int(seed),
        "tracking_error_m": errors.position_m,
        "max_error_m": errors.max_position_m,
        "orientation_error_rad": errors.orientation_rad,
        "wheel_error_m": errors.wheel_m,
        "coverage": errors.coverage,
        "success": bool(info.get("is_success", False)),
        "fell": bool(info.get("fell", False)),
        "diverged": bool(info.get("diverged", False)),
        "steps": steps,
        "sim_time_s": sim_time,
        "wall_s": wall,
        "realtime_factor": sim_time / wall if wall > 0 else float("nan"),
        "setup_s": setup_s,
        "reference_source": base.reference.source,
        **policy.info(),
    }
    if plot_dir is not None:
        from baselines.plots import plot_episode

        plot_episode(base, plot_dir / f"{scenario}_{controller}_{condition}_{seed}.png", title=row)
    env.close()
    return row


def _write_atomic(df: pd.DataFrame, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        df.to_csv(tmp, index=False, float_format="%.6g")
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def summary_table(df: pd.DataFrame) -> str:
    """The tracking table in Markdown: mean base error [m] over seeds, scenario x controller,
    one block per condition, with falls counted."""
    blocks = []
    for condition, part in df.groupby("condition", sort=False):
        mean = part.pivot_table(index="scenario", columns="controller", values="tracking_error_m", aggfunc="mean")
        falls = part.pivot_table(index="scenario", columns="controller", values="fell", aggfunc="sum")
        n = part.pivot_table(index="scenario", columns="controller", values="seed", aggfunc="count")
        order = list(dict.fromkeys(part["scenario"]))
        mean, falls, n = (t.reindex(order) for t in (mean, falls, n))
        cols = list(dict.fromkeys(part["controller"]))
        lines = [
            f"### condition `{condition}`: mean base tracking error [m] (falls / episodes)",
            "",
            "| scenario | " + " | ".join(cols) + " |",
            "|---|" + "---|" * len(cols),
        ]
        for scen in mean.index:
            cells = [f"{mean.loc[scen, c]:.4f} ({int(falls.loc[scen, c])}/{int(n.loc[scen, c])})" for c in cols]
            lines.append(f"| {scen} | " + " | ".join(cells) + " |")
        blocks.append("\n".join(lines))
    return "\n\n".join(blocks) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="wl-bench",
        description="Run controllers on the wl_envs scenarios and write episodes.csv (one row per episode), "
        "summary.md (the tracking table) and per-episode plots. Interrupted runs resume.",
    )
    parser.add_argument("--scenarios", default="all", help=f"comma list or 'all' ({', '.join(wl_envs.SCENARIOS)})")
    parser.add_argument("--controllers", default="all", help=f"comma list or 'all' ({', '.join(CONTROLLERS)})")
    parser.add_argument("--conditions", default="nominal", help=f"comma list or 'all' ({', '.join(CONDITIONS)})")
    parser.add_argument("--seeds", type=int, default=1, help="seeds 0 .. N-1 per (scenario, controller, condition)")
    parser.add_argument("--out", type=Path, default=Path("results/bench"), help="output folder (results/bench)")
    parser.add_argument("--fresh", action="store_true", help="discard rows already in OUT/episodes.csv")
    parser.add_argument("--no-plots", action="store_true", help="skip the per-episode figures")
    args = parser.parse_args(argv)
    try:
        scenarios = _parse_list(args.scenarios, wl_envs.SCENARIOS, "scenario")
        controllers = _parse_list(args.controllers, CONTROLLERS, "controller")
        conditions = _parse_list(args.conditions, CONDITIONS, "condition")
    except UnknownNameError as e:
        parser.error(str(e))
    if args.seeds < 1:
        parser.error(f"--seeds must be >= 1, got {args.seeds}")

    csv = args.out / "episodes.csv"
    df = pd.read_csv(csv) if csv.exists() and not args.fresh else pd.DataFrame(columns=KEY)
    done = set(map(tuple, df[KEY].astype({"seed": int}).astype(str).values.tolist())) if len(df) else set()
    todo = [
        (s, c, k, seed)
        for k in conditions
        for c in controllers
        for s in scenarios
        for seed in range(args.seeds)
        if (s, c, k, str(seed)) not in done
    ]
    print(f"wl-bench: {len(todo)} episodes to run, {len(done)} already in {csv}")
    plot_dir = None if args.no_plots else args.out / "plots"
    rows = df.to_dict("records") if len(df) else []
    failed = 0
    for s, c, k, seed in (bar := tqdm(todo, unit="episode", disable=not todo)):
        bar.set_description(f"{s}/{c}/{k}/{seed}")
        try:
            row = run_episode(s, c, k, seed, plot_dir)
        except WlEnvsError as e:
            failed += 1
            tqdm.write(f"{s}/{c}/{k}/{seed}: {type(e).__name__}: {e}")
            continue
        rows.append(row)
        _write_atomic(pd.DataFrame(rows), csv)
    if rows:
        table = summary_table(pd.DataFrame(rows))
        (args.out / "summary.md").write_text(table)
        print(table)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
