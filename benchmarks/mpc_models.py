"""The two MPC models on the committed table: the single rigid body with the plan's contact points
(`expert`) against the wheel-aware model (`expert_wheels`, `controllers.mpc.MpcConfig.model`),
both against the WBC alone (`wbc_only`).

Reads ``results/episodes.parquet`` (the table's own episodes: same seeds, draws and starts for
every controller) and writes ``results/mpc_models.{md,csv}``: per reference quality and condition,
each controller's survival over the scenarios; per cell, the paired difference
``expert_wheels - expert`` of the tracking error (mean and 95 % bootstrap interval over seeds,
`baselines.bench.stats`); and per condition, in how many scenarios each MPC model is better /
worse than the WBC alone, paired, with the interval excluding zero.

Run: ``python benchmarks/mpc_models.py [--episodes results/episodes.parquet] [--out results]``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import pandas as pd

from baselines.bench.stats import paired_differences
from wl_envs.files import atomic_write

MODELS = ("expert", "expert_wheels")
BASELINE = "wbc_only"


def survival(df: pd.DataFrame) -> pd.DataFrame:
    """Success rate [%] and n per (reference, condition, controller)."""
    ok = df[df.status == "ok"]
    g = ok.groupby(["reference", "condition", "controller"]).success.agg(["mean", "size"]).reset_index()
    return g.rename(columns={"mean": "success", "size": "n"})


def summarize(df: pd.DataFrame) -> tuple[pd.DataFrame, str]:
    df = df[df.controller.isin([*MODELS, BASELINE])]
    cells = df[df.controller == "expert_wheels"][["scenario", "reference", "condition"]].drop_duplicates()
    df = df.merge(cells, on=["scenario", "reference", "condition"])
    wheels_vs_rigid = paired_differences(df[df.controller.isin(MODELS)], baseline="expert")
    vs_wbc = paired_differences(df, baseline=BASELINE)
    surv = survival(df)
    lines = [
        "# MPC models on the table: rigid body (`expert`) vs wheel-aware (`expert_wheels`)",
        "",
        "From `results/episodes.parquet` (`benchmarks/mpc_models.py`). Survival over the table's scenarios, "
        "and in how many scenarios each model's error is lower / higher than the WBC alone's, paired by "
        "seed, the 95 % bootstrap interval excluding zero.",
        "",
        "| reference | condition | n per controller | survival expert / expert_wheels / wbc_only "
        "| vs WBC alone: expert better / worse | expert_wheels better / worse |",
        "|---|---|---|---|---|---|",
    ]
    rows = []
    for (ref, cond), part in surv.groupby(["reference", "condition"], sort=True):
        s = part.set_index("controller")
        if not all(c in s.index for c in (*MODELS, BASELINE)):
            continue
        counts = {}
        for model in MODELS:
            v = vs_wbc[(vs_wbc.controller == model) & (vs_wbc.reference == ref) & (vs_wbc.condition == cond)]
            counts[model] = (int(v.better.sum()), int(v.worse.sum()))
        rows.append(
            {
                "reference": ref,
                "condition": cond,
                "n": int(s.loc["expert", "n"]),
                **{f"success_{c}": float(s.loc[c, "success"]) for c in (*MODELS, BASELINE)},
                **{f"{m}_better_than_wbc": counts[m][0] for m in MODELS},
                **{f"{m}_worse_than_wbc": counts[m][1] for m in MODELS},
            }
        )
        lines.append(
            f"| {ref} | {cond} | {int(s.loc['expert', 'n'])} | "
            + " / ".join(f"{100 * s.loc[c, 'success']:.0f} %" for c in (*MODELS, BASELINE))
            + f" | {counts['expert'][0]} / {counts['expert'][1]} | {counts['expert_wheels'][0]} / "
            f"{counts['expert_wheels'][1]} |"
        )
    lines += [
        "",
        "**expert_wheels − expert**, paired by seed [mm]: mean [95 % CI]; **better** / worse where the interval "
        "excludes zero.",
        "",
        "| reference | condition | scenario | n | difference [mm] |",
        "|---|---|---|---|---|",
    ]
    for r in wheels_vs_rigid.sort_values(["reference", "condition", "scenario"]).itertuples():
        verdict = " **better**" if r.better else (" worse" if r.worse else "")
        lines.append(
            f"| {r.reference} | {r.condition} | {r.scenario} | {r.n_pairs} | {1e3 * r.diff_mean_m:+.1f} "
            f"[{1e3 * r.diff_ci_low_m:+.1f}, {1e3 * r.diff_ci_high_m:+.1f}]{verdict} |"
        )
    n_better, n_worse = int(wheels_vs_rigid.better.sum()), int(wheels_vs_rigid.worse.sum())
    total = len(wheels_vs_rigid)
    lines += ["", f"expert_wheels better than expert in {n_better}, worse in {n_worse}, of {total} cells."]
    return pd.DataFrame(rows), "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--episodes", type=Path, default=Path("results/episodes.parquet"))
    ap.add_argument("--out", type=Path, default=Path("results"))
    args = ap.parse_args(argv)
    if not args.episodes.exists():
        ap.error(f"{args.episodes} does not exist (run wl-bench --full --publish results first)")
    df = pd.read_parquet(args.episodes)
    if "expert_wheels" not in set(df.controller):
        ap.error(f"{args.episodes} has no expert_wheels episodes (wl-bench --controllers expert_wheels)")
    table, md = summarize(df)
    atomic_write(args.out / "mpc_models.csv", table.to_csv(index=False))
    atomic_write(args.out / "mpc_models.md", md)
    print(md)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
