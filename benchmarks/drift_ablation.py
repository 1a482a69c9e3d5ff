"""What the odometry drift of the `hardware` condition costs on the Gap: the benchmark's own
`hardware` episodes (`wl-bench`'s tasks: the same condition draws, start and reference) re-run
with the estimated position's drift held at zero and everything else as drawn.

Under `hardware` the controllers read `wl_envs.wrappers.sensing.StateEstimate`'s estimate, whose
base position drifts by the integral of its velocity error (a bias of up to 0.05 m/s per axis
and a random walk): the controllers track the reference in the estimated frame, so the true
base lags or leads by the drift, 5-10 cm by the jump. The Gap's plan lands the hind wheels 8 cm
beyond the gap's edge (`wl_envs.gaits.terrain_schedule`'s margin), so a drift of that size puts
them on the edge or in the gap, and no controller that senses only its own body can see it.

``drift=off`` zeroes the estimate's position error after every step (`StateEstimate.position_error`;
one step's error, about 0.1 mm, re-enters before it is zeroed): the velocity estimate keeps its
bias and noise, and every random draw is the same as with ``drift=on`` (the table's episode).
Recorded per episode: success, fall, the mean tracking error, and at the hind wheels' planned
touchdown after the gap: the estimate's position error along x [m], the true base's lag behind
the reference along x [m] and the hind wheels' landing margin, the smaller of their true x less
the simulated gap's far edge [m] (negative: short of the edge).

Episodes are written one file each under ``--runs`` (atomically; a rerun resumes), the summary to
``results/drift_ablation.{json,md}``.

Usage: ``python benchmarks/drift_ablation.py [--controllers expert_wheels,expert,wbc_only]
[--seeds 10] [--workers 2] [--runs runs/drift_ablation] [--out results]``
"""

from __future__ import annotations

import argparse
import json
from functools import partial
from pathlib import Path

import numpy as np
import pandas as pd

from wl_envs.files import atomic_write

DRIFT = ("on", "off")
HIND = (2, 3)  # LH, RH in the wheel order


def _run(args: tuple, runs: Path) -> dict:
    from baselines.bench.controllers import resolve
    from baselines.bench.episode import Task, make_env
    from controllers.policy import rollout
    from wl_envs.wrappers.sensing import StateEstimate

    controller, reference, seed, drift = args
    task = Task("Gap", controller, reference, "hardware", seed)
    path = runs / f"{task.key}__drift_{drift}.json"
    if path.exists():
        return json.loads(path.read_text())
    env, _ = make_env(task)
    estimate, layer = None, env
    while estimate is None and hasattr(layer, "env"):
        estimate = layer if isinstance(layer, StateEstimate) else None
        layer = layer.env
    if estimate is None:
        raise RuntimeError("the hardware condition's env has no StateEstimate layer")
    errors = []
    step = estimate.step

    def recorded_step(action):
        out = step(action)
        errors.append(float(estimate.position_error[0]))
        if drift == "off":
            estimate.position_error = np.zeros(2)
        return out

    estimate.step = recorded_step
    policy = resolve(controller)(env)
    _, _, info = rollout(env, policy, seed=task.env_seed)
    base = env.unwrapped
    log, ref = base.rollout_log(), base.reference
    gap_end = base.sim_terrain.gap_end if hasattr(base.sim_terrain, "gap_end") else base.sim_terrain.base.gap_end
    # the hind wheels' planned touchdown after the gap: the end of their last swing
    lifted = ~ref.contact[:, HIND[0]]
    touchdown = float(ref.t[min(np.flatnonzero(lifted)[-1] + 1, len(ref.t) - 1)]) if lifted.any() else float("nan")
    t = log.t[1 : len(errors) + 1]
    k = min(int(np.searchsorted(t, touchdown)), len(t) - 1) if len(t) else 0
    reached = len(t) > 0 and t[-1] >= touchdown
    row = {
        "controller": controller,
        "reference": reference,
        "seed": seed,
        "drift": drift,
        "success": bool(info.get("is_success", False)),
        "fell": bool(info.get("fell", False)),
        "tracking_error_m": float(base.tracking_errors().position_m),
        "touchdown_s": touchdown,
        "estimate_error_x_m": float(np.interp(touchdown, t, errors)) if reached else float("nan"),
        "base_lag_x_m": float(np.interp(touchdown, ref.t, ref.base_pos[:, 0]) - log.base_pos[1 + k, 0])
        if reached
        else float("nan"),
        "hind_margin_m": float(min(log.wheel_centre[1 + k, i, 0] for i in HIND) - gap_end) if reached else float("nan"),
    }
    env.close()
    runs.mkdir(parents=True, exist_ok=True)
    atomic_write(path, json.dumps(row))
    return row


def summarize(df: pd.DataFrame) -> str:
    lines = [
        "# The Gap under `hardware`: the estimated position's drift on and off",
        "",
        "The table's `hardware` episodes of the Gap re-run with the state estimate's position drift held at zero "
        "(`benchmarks/drift_ablation.py`; every other draw the same). Success and mean tracking error per setting; "
        "at the hind wheels' planned touchdown after the gap (drift on): the estimate's position error along x, the "
        "true base's lag behind the reference and the hind wheels' landing margin beyond the gap's far edge "
        "(medians over the episodes that reached it; the plan's margin is 0.08 m less the wheel's radius of travel).",
        "",
        "| controller | reference | n | success, drift on | success, drift off | error on / off [m] "
        "| estimate error at touchdown [m] | base lag [m] | hind margin [m] | failed on with margin < 0.02 m |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for (controller, reference), g in df.groupby(["controller", "reference"], sort=False):
        on, off = g[g.drift == "on"], g[g.drift == "off"]
        failed = on[~on.success]
        lines.append(
            f"| {controller} | {reference} | {len(on)} | {on.success.mean():.0%} | {off.success.mean():.0%} "
            f"| {on.tracking_error_m.mean():.3f} / {off.tracking_error_m.mean():.3f} "
            f"| {on.estimate_error_x_m.median():+.3f} | {on.base_lag_x_m.median():+.3f} "
            f"| {on.hind_margin_m.median():+.3f} (off: {off.hind_margin_m.median():+.3f}) "
            f"| {int((failed.hind_margin_m < 0.02).sum())} of {len(failed)} |"
        )
    on, off = df[df.drift == "on"], df[df.drift == "off"]
    corr = on[["estimate_error_x_m", "base_lag_x_m"]].dropna().corr().iloc[0, 1]
    lines += [
        "",
        f"Over all {len(on)} episodes: success {on.success.mean():.0%} with the drift, "
        f"{off.success.mean():.0%} without; "
        f"the base lag at the hind touchdown follows the estimate's error (correlation {corr:.2f}).",
    ]
    return "\n".join(lines) + "\n"


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--controllers", default="expert_wheels,expert,wbc_only", help="comma list of built-in names")
    ap.add_argument("--references", default="to,relaxed", help="comma list of reference qualities")
    ap.add_argument("--seeds", type=int, default=10, help="seeds 0 .. N-1 (the table's)")
    ap.add_argument("--workers", type=int, default=2, help="parallel episodes")
    ap.add_argument("--runs", default="runs/drift_ablation", help="per-episode files (resumed)")
    ap.add_argument("--out", default="results", help="folder of drift_ablation.{json,md}")
    args = ap.parse_args(argv)
    if args.seeds < 1 or args.workers < 1:
        ap.error(f"--seeds and --workers must be at least 1, got {args.seeds} and {args.workers}")
    tasks = [
        (c, r, s, d)
        for c in args.controllers.split(",")
        for r in args.references.split(",")
        for s in range(args.seeds)
        for d in DRIFT
    ]
    from concurrent.futures import ProcessPoolExecutor

    from tqdm import tqdm

    run = partial(_run, runs=Path(args.runs))
    with ProcessPoolExecutor(args.workers) as pool:
        rows = list(tqdm(pool.map(run, tasks), total=len(tasks), desc="drift ablation"))
    df = pd.DataFrame(rows)
    md = summarize(df)
    out = Path(args.out)
    atomic_write(out / "drift_ablation.json", json.dumps({"episodes": rows}, indent=1) + "\n")
    atomic_write(out / "drift_ablation.md", md)
    print(md)


if __name__ == "__main__":
    main()
