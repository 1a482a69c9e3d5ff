"""Cold-process `wl-plan` wall time against a baseline revision of this repository, in one run.

`benchmarks/wl_plan_timing.py` gives the absolute figures of one run; this machine's speed drifts
by tens of percent within an hour, so what a change of the code buys is measured here as a ratio:
`--baseline` (a git revision) is checked out into a temporary worktree and each scenario is planned
by new ``python -m planners.cli <name>`` processes pinned to one core, alternately with the
baseline's code and with this tree's, each tree with its own on-demand cache (``$WL_ENVS_CACHE``)
warmed by one untimed plan first (the NLP built and stored, the kernels compiled): the issue's
"cold process, disk cache warm", from the learned start where a family covers the scenario.
The two trees' plans are compared entry by entry (the base motion, wheel motion and forces of
the saved `Trajectory`).

Writes ``results/wl_plan_speedup.{json,md}`` (``--name`` another stem). Run: ``python
benchmarks/wl_plan_speedup.py --baseline fb3a934 [--scenarios A,B] [--rounds 3]``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from common import baseline_worktree  # benchmarks/common.py (scripts run from this folder)

from wl_envs.files import atomic_write
from wl_envs.scenarios import SCENARIOS

ROOT = Path(__file__).resolve().parents[1]
COMPARED = ("base_pos", "base_euler", "wheel_pos", "wheel_force")


def _plan(tree: Path, cache: Path, name: str, out: Path) -> float:
    """Wall time [s] of one cold `wl-plan` process of `tree` planning `name` into `out`."""
    env = {**os.environ, "PYTHONPATH": str(tree), "OMP_NUM_THREADS": "1", "WL_ENVS_CACHE": str(cache)}
    core = str(min(os.sched_getaffinity(0)))
    t0 = time.perf_counter()
    proc = subprocess.run(
        ["taskset", "-c", core, sys.executable, "-W", "ignore", "-m", "planners.cli", name, "--out", str(out)],
        env=env, cwd=tree, capture_output=True, text=True,
    )  # fmt: skip
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(f"{tree.name}: wl-plan {name} failed: {(proc.stdout + proc.stderr).strip()[-400:]}")
    return wall


def _same_plan(a: Path, b: Path) -> bool:
    with np.load(a) as x, np.load(b) as y:
        return all(np.array_equal(x[k], y[k]) for k in COMPARED)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--baseline", required=True, help="git revision to compare against (e.g. a commit hash)")
    parser.add_argument("--scenarios", default=",".join(SCENARIOS), help="comma-separated names (default: all)")
    parser.add_argument("--rounds", type=int, default=3, help="alternations per scenario (timed)")
    parser.add_argument("--out", type=Path, default=ROOT / "results")
    parser.add_argument("--name", default="wl_plan_speedup", help="stem of the files written in --out")
    args = parser.parse_args(argv)
    names = [n.strip() for n in args.scenarios.split(",") if n.strip()]
    unknown = [n for n in names if n not in SCENARIOS]
    if unknown:
        parser.error(f"unknown scenario(s) {unknown}; valid: {', '.join(SCENARIOS)}")
    if args.rounds < 1:
        parser.error(f"--rounds must be at least 1, got {args.rounds}")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        with baseline_worktree(args.baseline, ROOT, tmp / "baseline") as base:
            trees = {"baseline": base, "this": ROOT}
            for name in names:
                walls: dict[str, list[float]] = {label: [] for label in trees}
                plans = {label: tmp / f"{label}_{name}.npz" for label in trees}
                for label, tree in trees.items():  # warm each tree's cache (untimed)
                    _plan(tree, tmp / f"cache_{label}", name, plans[label])
                for _ in range(args.rounds):
                    for label, tree in trees.items():
                        walls[label].append(_plan(tree, tmp / f"cache_{label}", name, plans[label]))
                metas = {label: json.loads(plans[label].with_suffix(".json").read_text()) for label in trees}
                meta = metas["this"]
                row = {
                    "scenario": name,
                    **{f"{label}_s": [round(w, 3) for w in ws] for label, ws in walls.items()},
                    **{f"{label}_median_s": round(statistics.median(ws), 3) for label, ws in walls.items()},
                    "iterations": meta["solver"]["iterations"],
                    "baseline_iterations": metas["baseline"]["solver"]["iterations"],
                    # the last timed plan's own figures: NLP load (build) and IPOPT's function calls [s]
                    **{
                        f"{label}_{key}": round(float(m["solver"].get(field, float("nan"))), 3)
                        for label, m in metas.items()
                        for key, field in (("load_s", "nlp_build_s"), ("functions_s", "function_time_s"))
                    },
                    "initial_guess": meta.get("initial_guess", ""),
                    "same_plan": _same_plan(plans["baseline"], plans["this"]),
                }
                row["ratio"] = round(row["baseline_median_s"] / row["this_median_s"], 3)
                rows.append(row)
                print(json.dumps(row), flush=True)
    lines = [
        f"# Cold-process `wl-plan` wall time against {args.baseline}, same run, one core",
        "",
        f"`benchmarks/wl_plan_speedup.py`, {time.strftime('%Y-%m-%d')}: median of {args.rounds} alternated cold "
        "processes per revision and scenario, each revision with its own warm on-demand cache; the start is the "
        "learned one where a family covers the scenario. *Same plan*: the saved base and wheel motion and forces "
        "equal to the bit.",
        "",
        "*Load*: the NLP's load from the cache; *functions*: IPOPT's calls of the NLP's functions (the last "
        "timed plan's own figures, baseline -> this) [s].",
        "",
        "| scenario | baseline [s] | this [s] | baseline / this | load [s] | functions [s] | start, iterations "
        "(baseline) | same plan |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['scenario']} | {r['baseline_median_s']:.2f} | {r['this_median_s']:.2f} | {r['ratio']:.2f}x "
            f"| {r['baseline_load_s']:.2f} -> {r['this_load_s']:.2f} "
            f"| {r['baseline_functions_s']:.2f} -> {r['this_functions_s']:.2f} "
            f"| {r['initial_guess'] or 'heuristic'}, {r['iterations']} ({r['baseline_iterations']}) "
            f"| {'yes' if r['same_plan'] else 'no'} |"
        )
    if rows:
        saved = [r["baseline_median_s"] - r["this_median_s"] for r in rows]
        lines += [
            "",
            f"Median over the scenarios: {statistics.median(r['ratio'] for r in rows):.2f}x, "
            f"{statistics.median(saved):.2f} s less per plan.",
        ]
    md = "\n".join(lines) + "\n"
    args.out.mkdir(parents=True, exist_ok=True)
    atomic_write(args.out / f"{args.name}.json", json.dumps({"baseline": args.baseline, "rows": rows}, indent=1))
    atomic_write(args.out / f"{args.name}.md", md)
    print(md)
    return 0


if __name__ == "__main__":
    sys.exit(main())
