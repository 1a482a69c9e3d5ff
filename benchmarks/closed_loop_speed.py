"""The closed loop's real-time factor against a baseline revision of this repository, in one run.

The real-time factor is the benchmark's own (`baselines.bench.episode.run_episode`: simulated
time over the wall time of the rollout, the table's ``realtime_factor``): observation, the
controller's tick (MPC, WBC, estimators) and the env's step, at 400 Hz. A host's speed drifts by
tens of percent over an hour, so the code's share is measured as a ratio: `--baseline` (a git
revision) is checked out into a temporary worktree, and each case is run alternately with its
code and this tree's, in fresh processes pinned to one core, `--rounds` times each (the median
is reported). Each case's episode numbers (tracking, orientation and wheel errors, energy) are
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


def _run(tree: Path, cases: list[tuple]) -> list[dict]:
    env = {**os.environ, "PYTHONPATH": str(tree), "OMP_NUM_THREADS": "1", "MUJOCO_GL": "egl"}
    core = str(min(os.sched_getaffinity(0)))
    out = subprocess.run(
        ["taskset", "-c", core, sys.executable, "-c", CHILD, json.dumps(cases), json.dumps(METRICS)],
        env=env, cwd=tree, capture_output=True, text=True, check=True,
    )  # fmt: skip
    return json.loads(out.stdout.strip().splitlines()[-1])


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
    runs: dict[str, list[list[dict]]] = {"baseline": [], "this": []}
    with tempfile.TemporaryDirectory() as tmp:
        with baseline_worktree(args.baseline, ROOT, Path(tmp) / "baseline") as base:
            for r in range(args.rounds):
                for label, tree in (("baseline", base), ("this", ROOT)):
                    t0 = time.perf_counter()
                    runs[label].append(_run(tree, cases))
                    print(f"round {r + 1}/{args.rounds} {label}: {time.perf_counter() - t0:.0f} s", flush=True)
    rows = []
    for i, (scenario, controller, _, condition, _) in enumerate(cases):
        row = {"scenario": scenario, "controller": controller, "condition": condition}
        for label, rounds in runs.items():
            eps = [r[i] for r in rounds]
            row[f"{label}_realtime"] = float(np.median([e["sim_time_s"] / e["wall_s"] for e in eps]))
            row[f"{label}_tick_us"] = float(np.median([1e6 * e["wall_s"] / e["steps"] for e in eps]))
        row["speedup"] = row["this_realtime"] / row["baseline_realtime"]
        row["steps"] = runs["this"][0][i]["steps"]
        row["success"] = bool(runs["this"][0][i]["success"])
        row["largest_relative_difference"] = _largest_difference(runs["this"][0][i], runs["baseline"][0][i])
        rows.append(row)
    by_controller = {
        c: {
            "this_realtime_median": float(np.median([r["this_realtime"] for r in rows if r["controller"] == c])),
            "speedup_median": float(np.median([r["speedup"] for r in rows if r["controller"] == c])),
        }
        for c in args.controllers
    }
    lines = [
        f"# Closed-loop real-time factor against {args.baseline}, same run, one core",
        "",
        f"`benchmarks/closed_loop_speed.py`, {time.strftime('%Y-%m-%d')}: `to` references, seed {args.seed}; "
        f"medians over {args.rounds} alternated fresh processes per revision; the benchmark's real-time factor "
        "(simulated over wall time of the rollout at 400 Hz).",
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
