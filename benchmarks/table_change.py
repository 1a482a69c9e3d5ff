"""What a change did to the committed table: the episodes of two revisions of
``results/episodes.parquet``, paired by task (scenario, controller, reference, condition, seed).

Per (controller, condition): episodes, success before and after, detected slips per episode
before and after (`controllers.friction_estimate`), and the error after minus before [mm] where
both succeed, mean and 95 % bootstrap interval (`baselines.bench.stats.mean_ci`, the table's), over the episodes that
changed and the others alike (an unchanged episode contributes a zero). Writes
``<out>/table_change.{json,md}``.

Usage: ``python benchmarks/table_change.py --before 90d9f1a [--after HEAD] [--controllers ...]``
"""

from __future__ import annotations

import argparse
import io
import json
import subprocess
from pathlib import Path

import numpy as np
import pandas as pd

from baselines.bench.stats import mean_ci
from wl_envs.files import atomic_write

KEY = ["scenario", "controller", "reference", "condition", "seed"]
ROOT = Path(__file__).resolve().parents[1]


def table_at(revision: str) -> pd.DataFrame:
    """The committed episodes at a git revision."""
    try:
        blob = subprocess.check_output(["git", "show", f"{revision}:results/episodes.parquet"], cwd=ROOT)
    except subprocess.CalledProcessError as e:
        raise SystemExit(f"no results/episodes.parquet at revision {revision!r}") from e
    return pd.read_parquet(io.BytesIO(blob))


def compare(before: pd.DataFrame, after: pd.DataFrame, controllers: list[str]) -> list[dict]:
    both = before.merge(after, on=KEY, suffixes=("_a", "_b"))
    both = both[both.controller.isin(controllers)]
    rows = []
    for (ctrl, cond), g in both.groupby(["controller", "condition"], sort=True):
        ok = g[g.success_a & g.success_b]
        diff = (ok.tracking_error_m_b - ok.tracking_error_m_a).to_numpy() * 1e3
        est = mean_ci(diff)
        changed = ~np.isclose(g.tracking_error_m_a, g.tracking_error_m_b, rtol=0, atol=0, equal_nan=True)
        rows.append(
            {
                "controller": ctrl,
                "condition": cond,
                "n": len(g),
                "changed": int(changed.sum()),
                "success_before": float(g.success_a.mean()),
                "success_after": float(g.success_b.mean()),
                "slips_before": float(g.friction_slips_a.fillna(0).mean()),
                "slips_after": float(g.friction_slips_b.fillna(0).mean()),
                "paired_n": est.n,
                "error_diff_mm": est.mean,
                "error_diff_ci_mm": [est.low, est.high],
            }
        )
    return rows


def markdown(rows: list[dict], before: str, after: str) -> str:
    lines = [
        f"# The table at {after} against {before}, paired by task",
        "",
        "`benchmarks/table_change.py`. Success before / after; slips detected per episode before / after; "
        "the error after minus before [mm] where both succeed: mean [95 % bootstrap CI] (n).",
        "",
        "| controller | condition | episodes | changed | success | slips per episode | error difference [mm] |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        low, high = r["error_diff_ci_mm"]
        lines.append(
            f"| {r['controller']} | {r['condition']} | {r['n']} | {r['changed']} | "
            f"{100 * r['success_before']:.1f} / {100 * r['success_after']:.1f} % | "
            f"{r['slips_before']:.2f} / {r['slips_after']:.2f} | "
            f"{r['error_diff_mm']:+.2f} [{low:+.2f}, {high:+.2f}] (n={r['paired_n']}) |"
        )
    return "\n".join(lines) + "\n"


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--before", required=True, help="git revision of the table before the change")
    ap.add_argument("--after", default="HEAD", help="git revision of the table after it (default HEAD)")
    ap.add_argument(
        "--controllers",
        default="expert,expert_wheels,wbc_only,learned_reference",
        help="comma-separated controllers to compare",
    )
    ap.add_argument("--out", default="results", help="folder for table_change.{json,md}")
    args = ap.parse_args(argv)
    controllers = [c for c in args.controllers.split(",") if c]
    before, after = table_at(args.before), table_at(args.after)
    known = sorted(set(before.controller) | set(after.controller))
    bad = [c for c in controllers if c not in known]
    if bad:
        ap.error(f"unknown controller(s) {bad}; in these tables: {known}")
    rows = compare(before, after, controllers)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    meta = {"before": args.before, "after": args.after, "rows": rows}
    atomic_write(out / "table_change.json", json.dumps(meta, indent=1) + "\n")
    md = markdown(rows, args.before, args.after)
    atomic_write(out / "table_change.md", md)
    print(md)


if __name__ == "__main__":
    main()
