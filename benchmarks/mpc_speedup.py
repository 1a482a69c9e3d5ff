"""The MPC update's wall time against a baseline revision of this repository, in one run.

Machine speed on a shared host drifts by tens of percent over an hour, so a speed-up is only
measured as a ratio against a baseline timed in the same run: this script checks out `--baseline`
(a git revision) into a temporary worktree and times, alternately in fresh processes pinned to one
core, one episode of each (scenario, MPC model) with the baseline's code and with this tree's.
The time is each `FeedbackMpc.update` call from outside (reference, linearization, QP update and
solve, gains: the same span for both, whatever each revision's own `MpcStats` counts).

Writes ``results/mpc_speedup.{json,md}``. Run: ``python benchmarks/mpc_speedup.py --baseline dbc4f47``.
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
CASES = [(s, m) for m in ("srb", "wheels") for s in ("TrotForward", "Gap")]

CHILD = """
import json, sys, time
import controllers.mpc as M
from controllers.expert import ExpertPolicy
from wl_envs.env import WheeledLeggedEnv
scenario, model = sys.argv[1], sys.argv[2]
times = []
update = M.FeedbackMpc.update
def timed(self, *args, **kwargs):
    t0 = time.perf_counter()
    out = update(self, *args, **kwargs)
    times.append(time.perf_counter() - t0)
    return out
M.FeedbackMpc.update = timed
env = WheeledLeggedEnv(scenario)
policy = ExpertPolicy(env, mpc_config=M.MpcConfig(model=model))
obs, _ = env.reset(seed=0)
t0, steps = time.perf_counter(), 0
for _ in range(env.max_episode_steps):
    obs, _, terminated, _, _ = env.step(policy.predict(obs)[0])
    steps += 1
    if terminated:
        break
wall = time.perf_counter() - t0
print(json.dumps({"times": times, "realtime": steps * env.control_dt / wall,
                  "error_m": env.tracking_errors().position_m}))
"""


def _episode(tree: Path, scenario: str, model: str) -> dict:
    env = {**os.environ, "PYTHONPATH": str(tree), "OMP_NUM_THREADS": "1", "MUJOCO_GL": "egl"}
    core = str(min(os.sched_getaffinity(0)))
    out = subprocess.run(
        ["taskset", "-c", core, sys.executable, "-c", CHILD, scenario, model],
        env=env, cwd=tree, capture_output=True, text=True, check=True,
    )  # fmt: skip
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--baseline", required=True, help="git revision to compare against (e.g. a commit hash)")
    parser.add_argument("--rounds", type=int, default=3, help="alternations per case")
    parser.add_argument("--out", type=Path, default=ROOT / "results")
    args = parser.parse_args(argv)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        with baseline_worktree(args.baseline, ROOT, Path(tmp) / "baseline") as base:
            for scenario, model in CASES:
                runs = {"baseline": [], "this": []}
                for _ in range(args.rounds):
                    for label, tree in (("baseline", base), ("this", ROOT)):
                        runs[label].append(_episode(tree, scenario, model))
                row = {"scenario": scenario, "model": model}
                for label, eps in runs.items():
                    medians = [np.median(e["times"]) * 1e3 for e in eps]
                    p99s = [np.percentile(e["times"], 99) * 1e3 for e in eps]
                    row[f"{label}_median_ms"] = float(np.median(medians))
                    row[f"{label}_p99_ms"] = float(np.median(p99s))
                    row[f"{label}_realtime"] = float(np.median([e["realtime"] for e in eps]))
                    row[f"{label}_error_m"] = eps[0]["error_m"]
                row["ratio"] = row["this_median_ms"] / row["baseline_median_ms"]
                rows.append(row)
                print(row, flush=True)
    lines = [
        f"# MPC update time against {args.baseline}, same run, one core",
        "",
        f"`benchmarks/mpc_speedup.py`, {time.strftime('%Y-%m-%d')}: medians over {args.rounds} alternated episodes "
        "(seed 0) of each revision; the whole `FeedbackMpc.update` call, gains included, for both.",
        "",
        "| scenario | model | baseline median / p99 [ms] | this median / p99 [ms] | ratio | real-time factor "
        "baseline / this | error [m] baseline / this |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['scenario']} | {r['model']} | {r['baseline_median_ms']:.2f} / {r['baseline_p99_ms']:.2f} | "
            f"{r['this_median_ms']:.2f} / {r['this_p99_ms']:.2f} | {r['ratio']:.2f} | "
            f"{r['baseline_realtime']:.2f} / {r['this_realtime']:.2f} | "
            f"{r['baseline_error_m']:.4f} / {r['this_error_m']:.4f} |"
        )
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "mpc_speedup.md").write_text("\n".join(lines) + "\n")
    (args.out / "mpc_speedup.json").write_text(json.dumps({"baseline": args.baseline, "rows": rows}, indent=2) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
