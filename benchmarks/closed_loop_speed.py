"""The closed loop's real-time factor against a baseline revision of this repository, in one run.

The real-time factor is the benchmark's own (`baselines.bench.episode.run_episode`: simulated
time over the wall time of the rollout, the table's ``realtime_factor``): observation, the
controller's tick (MPC, WBC, estimators) and the env's step, at 400 Hz. This host's speed drifts
by tens of percent within seconds to minutes, so the code's share is measured as a ratio of two
runs made at the same time: `--baseline` (a git revision) is checked out into a temporary
worktree, and each case runs in two fresh processes at once, the baseline's code pinned to one
core and this tree's to the other, the cores swapped every round (`--rounds`; medians
reported). Each case's episode numbers (tracking, orientation and wheel errors, energy) are
compared between the revisions: a speed-up that changes no number says so.

Writes ``results/<name>.{json,md}``. Run:
``python benchmarks/closed_loop_speed.py --baseline f480ef6``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from common import baseline_worktree  # benchmarks/common.py (scripts run from this folder)

ROOT = Path(__file__).resolve().parents[1]
CONTROLLERS = ("expert", "expert_wheels", "wbc_only")
SCENARIOS = ("TrotForward", "Gap", "Drive")
CONDITIONS = ("nominal", "hardware")
METRICS = ("tracking_error_m", "orientation_error_rad", "wheel_error_m", "energy_j")

CHILD = """
import json, sys
from baselines.bench.episode import Task, run_episode
cases = json.loads(sys.argv[1])
run_episode(Task(*cases[0]))  # warm: first-call costs (imports, compiled functions) are not the loop's
out = []
for case in cases:
    row = run_episode(Task(*case))
    out.append({k: row[k] for k in ("wall_s", "sim_time_s", "steps", "success", *json.loads(sys.argv[2]))})
print(json.dumps(out))
"""


def _start(tree: Path, cases: list[tuple], core: int) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": str(tree), "OMP_NUM_THREADS": "1", "MUJOCO_GL": "egl"}
    return subprocess.Popen(
        ["taskset", "-c", str(core), sys.executable, "-c", CHILD, json.dumps(cases), json.dumps(METRICS)],
        env=env, cwd=tree, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip


def _result(process: subprocess.Popen) -> list[dict]:
    out, err = process.communicate()
    if process.returncode != 0:
        raise RuntimeError(f"benchmark child failed ({process.returncode}): {err[-2000:]}")
    return json.loads(out.strip().splitlines()[-1])


def _largest_difference(a: dict, b: dict) -> float:
    """The largest relative difference of the episode numbers of two runs of one case."""
    return max(abs(a[k] - b[k]) / max(abs(b[k]), 1e-12) for k in METRICS)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--baseline", required=True, help="git revision to compare against (e.g. a commit hash)")
    parser.add_argument("--rounds", type=int, default=3, help="alternations per case (default 3)")
    parser.add_argument("--controllers", nargs="+", default=list(CONTROLLERS), metavar="NAME")
    parser.add_argument("--scenarios", nargs="+", default=list(SCENARIOS), metavar="NAME")
    parser.add_argument("--conditions", nargs="+", default=list(CONDITIONS), metavar="NAME")
    parser.add_argument("--seed", type=int, default=0, help="the benchmark seed of every case (default 0)")
    parser.add_argument("--name", default="closed_loop_speed", help="output file stem under --out")
    parser.add_argument("--out", type=Path, default=ROOT / "results")
    args = parser.parse_args(argv)
    if args.rounds < 1:
        parser.error(f"--rounds must be >= 1, got {args.rounds}")
    cases = [
        (s, c, "to", cond, args.seed) for c in args.controllers for s in args.scenarios for cond in args.conditions
    ]
    cores = sorted(os.sched_getaffinity(0))
    if len(cores) < 2:
        parser.error("needs two cores (the two revisions run at the same time, one per core)")
    runs: dict[str, list[list[dict]]] = {"baseline": [[] for _ in cases], "this": [[] for _ in cases]}
    with tempfile.TemporaryDirectory() as tmp:
        with baseline_worktree(args.baseline, ROOT, Path(tmp) / "baseline") as base:
            for r in range(args.rounds):
                t0 = time.perf_counter()
                a, b = (cores[0], cores[1]) if r % 2 == 0 else (cores[1], cores[0])
                for i, case in enumerate(cases):
                    both = {"baseline": _start(base, [case], a), "this": _start(ROOT, [case], b)}
                    for label, process in both.items():
                        runs[label][i].append(_result(process)[0])
                print(f"round {r + 1}/{args.rounds}: {time.perf_counter() - t0:.0f} s", flush=True)
    rows = []
    for i, (scenario, controller, _, condition, _) in enumerate(cases):
        row = {"scenario": scenario, "controller": controller, "condition": condition}
        for label, eps in runs.items():
            row[f"{label}_realtime"] = float(np.median([e["sim_time_s"] / e["wall_s"] for e in eps[i]]))
            row[f"{label}_tick_us"] = float(np.median([1e6 * e["wall_s"] / e["steps"] for e in eps[i]]))
        # the ratio of each round's simultaneous pair, then the median over rounds
        pairs = zip(runs["baseline"][i], runs["this"][i], strict=True)
        row["speedup"] = float(np.median([b["wall_s"] / t["wall_s"] for b, t in pairs]))
        row["steps"] = runs["this"][i][0]["steps"]
        row["success"] = bool(runs["this"][i][0]["success"])
        row["largest_relative_difference"] = _largest_difference(runs["this"][i][0], runs["baseline"][i][0])
        rows.append(row)
    by_controller = {
        c: {
            "this_realtime_median": float(np.median([r["this_realtime"] for r in rows if r["controller"] == c])),
            "speedup_median": float(np.median([r["speedup"] for r in rows if r["controller"] == c])),
        }
        for c in args.controllers
    }
    lines = [
        f"# Closed-loop real-time factor against {args.baseline}, at the same time, one core each",
        "",
        f"`benchmarks/closed_loop_speed.py`, {time.strftime('%Y-%m-%d')}: `to` references, seed {args.seed}; "
        f"{args.rounds} rounds, each case in two processes at once (one per core, swapped every round); "
        "the benchmark's real-time factor (simulated over wall time of the rollout at 400 Hz), median over the "
        "rounds; the speed-up is the median of the rounds' simultaneous ratios.",
        "",
        "| controller | scenario | condition | real-time factor baseline / this | tick [us] baseline / this "
        "| speed-up | numbers equal? |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        same = "bit" if r["largest_relative_difference"] == 0 else f"within {r['largest_relative_difference']:.1e}"
        lines.append(
            f"| {r['controller']} | {r['scenario']} | {r['condition']} | {r['baseline_realtime']:.2f} / "
            f"{r['this_realtime']:.2f} | {r['baseline_tick_us']:.0f} / {r['this_tick_us']:.0f} | "
            f"{r['speedup']:.2f}x | {same} |"
        )
    lines += ["", "| controller | real-time factor, median | speed-up, median |", "|---|---|---|"]
    lines += [
        f"| {c} | {v['this_realtime_median']:.2f} | {v['speedup_median']:.2f}x |" for c, v in by_controller.items()
    ]
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / f"{args.name}.md").write_text("\n".join(lines) + "\n")
    meta = {
        "baseline": args.baseline,
        "rounds": args.rounds,
        "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
    }
    (args.out / f"{args.name}.json").write_text(
        json.dumps({**meta, "by_controller": by_controller, "rows": rows}, indent=2) + "\n"
    )
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
