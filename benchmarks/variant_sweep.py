"""Random scenario variants, planned cold and tracked: how far the TO and the expert carry over the
documented parameter ranges (`wl_envs.scenarios.PARAMETER_RANGES`).

Draws ``--variants`` variants with a fixed seed: round-robin over the registered scenarios, each
parameter uniform in its range. For each variant, in a worker process:

1. **plan**: `planners.to.solver.plan` with the process's solver cache emptied first (so the
   NLP's construction and IPOPT's setup are paid, as by a new process), under the default
   `TOConfig` (its 500-iteration / 60 s CPU caps and the 0.01 s fine-grid check), from each start
   of `STARTS`: *cold* from the gait's heuristic guess, *warm* from the registered scenario's
   shipped plan, and, where both failed, from its shipped relaxed plan (the on-demand planner
   `planners.to.solver.plan_with_fallback` tries them in this order). A plan is *checked* when
   `plan` returns it (converged, or stopped at a cap on an iterate that passes the check), else
   the `PlanningError`'s status and the failed families are recorded;
2. **track**: each checked plan with the expert (rigid-body MPC) and the wheel-aware expert
   (`expert_wheels`), nominal conditions, from the reference's start (``reset(seed=0)``).

One JSON file per variant and start under ``--runs`` (written atomically; a rerun resumes), the
summary in ``results/variant_sweep.{md,csv}``: per start and scenario the share planned and
checked, each expert's success over the variants (and over the planned ones), and the median
build, solve and iteration counts; and the fallback's.

Run: ``python benchmarks/variant_sweep.py [--variants 56] [--seed 0] [--workers 2]
[--runs runs/variant_sweep] [--out results] [--scenarios A,B] [--name variant_sweep]``. About 1.5 min
per variant and start on one core. The committed ``results/variant_sweep.md`` was drawn over the seven
scenarios registered then (``--scenarios TrotForward,TrotCurve,PaceForward,OverlapWalkCurve,Gap,Stairs,Drive``
draws it again); ``results/variant_sweep_terrains.md`` over the slope and rough scenarios
(``--scenarios Slope,SlopeTrot,Rough --variants 15 --runs runs/variant_sweep_terrains --name
variant_sweep_terrains``).
"""

from __future__ import annotations

import argparse
import json
import time
from functools import partial
from pathlib import Path

import numpy as np
import pandas as pd

from baselines.executor import execute_all
from wl_envs.files import atomic_write
from wl_envs.scenarios import PARAMETER_RANGES, SCENARIOS


def draw_variants(n: int, seed: int, names: list[str] | None = None) -> list[dict]:
    """`n` variants ``{"index", "scenario", "params"}``: the scenarios `names` (default: every
    registered one) in turn, parameters uniform."""
    rng = np.random.default_rng(seed)
    names = list(SCENARIOS) if names is None else list(names)
    out = []
    for i in range(n):
        name = names[i % len(names)]
        params = {k: round(float(rng.uniform(lo, hi)), 4) for k, (lo, hi) in PARAMETER_RANGES[name].items()}
        out.append({"index": i, "scenario": name, "params": params})
    return out


def _track(scenario, trajectory, model: str) -> dict:
    from controllers.expert import ExpertPolicy
    from controllers.mpc import MpcConfig
    from controllers.policy import rollout
    from wl_envs.env import WheeledLeggedEnv

    env = WheeledLeggedEnv(scenario, reference=trajectory)
    policy = ExpertPolicy(env, mpc_config=MpcConfig(model=model))
    _, _, info = rollout(env, policy, seed=0)
    row = {"success": bool(info.get("is_success", False)), "error_m": float(env.tracking_errors().position_m)}
    env.close()
    return row


STARTS = ("heuristic", "shipped", "shipped_relaxed")
"""Where each variant's TO starts: the gait's heuristic guess, the registered scenario's shipped
plan, and its shipped relaxed plan (`wl_envs.reference.nearest_shipped_reference`): the starts of
`planners.to.solver.plan_with_fallback`, in its order. The first two are tried on every variant,
the third where both failed (as the fallback does)."""

SHIPPED_SOURCES = {"shipped": "to", "shipped_relaxed": "relaxed"}
"""The shipped set each shipped start takes its plan from (by `Trajectory.source`)."""


def run_one(task: tuple[dict, str], runs: str) -> dict:
    """Plan one variant from one start (`STARTS`) and track it (its row, also written under `runs`:
    ``<index>_<scenario>.json`` from the heuristic, ``..._shipped.json`` from the shipped plan)."""
    from planners.to import solver
    from wl_envs.errors import ConfigError, PlanningError
    from wl_envs.reference import nearest_shipped_reference
    from wl_envs.scenarios import make_scenario

    variant, start = task
    suffix = "" if start == "heuristic" else f"_{start}"
    path = Path(runs) / f"{variant['index']:03d}_{variant['scenario']}{suffix}.json"
    if path.exists():
        return {"start": start, **json.loads(path.read_text())}
    scenario = make_scenario(variant["scenario"], **variant["params"])
    solver._SOLVERS.clear()  # a cold plan: the NLP built and IPOPT set up anew
    row = {**variant, "start": start, "params": json.dumps(variant["params"], sort_keys=True)}
    guess = None
    if start != "heuristic":
        nearest = nearest_shipped_reference(scenario, SHIPPED_SOURCES[start])
        if nearest is None:
            raise ConfigError(f"{scenario.name} has no shipped {SHIPPED_SOURCES[start]!r} plan to start from")
        guess = nearest[1]
    t0 = time.perf_counter()
    try:
        result = solver.plan(scenario, initial_guess=guess)
        stats, planned, failed = result.stats, True, ""
    except PlanningError as e:
        stats, planned, failed = dict(e.stats or {}), False, ",".join(getattr(e, "failed", ()) or ()) or e.status
        result = None
    row.update(
        {
            "planned": planned,
            "status": stats.get("status", ""),
            "failed_checks": failed,
            "accepted_at_cap": bool(stats.get("accepted_at_cap", False)),
            "iterations": int(stats.get("iterations", -1)),
            "build_s": float(stats.get("build_time_s", float("nan"))),
            "solve_s": float(stats.get("solve_time_s", float("nan"))),
            "plan_wall_s": time.perf_counter() - t0,
        }
    )
    for name, model in (("expert", "srb"), ("expert_wheels", "wheels")):
        tracked = _track(scenario, result.trajectory, model) if planned else {"success": False, "error_m": float("nan")}
        row[f"{name}_success"], row[f"{name}_error_m"] = tracked["success"], tracked["error_m"]
    atomic_write(path, json.dumps(row))
    return row


def _fallback(df: pd.DataFrame) -> pd.DataFrame:
    """Per variant, what `planners.to.solver.plan_with_fallback` returns: the plan of the first
    start in `STARTS` that gave one, else the last start's failure (its rows, ``start`` saying
    which)."""
    by_start = {start: df[df.start == start].set_index("index") for start in STARTS}
    rows = []
    for index, chosen in by_start[STARTS[0]].iterrows():
        total = chosen.plan_wall_s
        for start in STARTS[1:]:
            if chosen.planned or index not in by_start[start].index:
                break
            chosen = by_start[start].loc[index]
            total += chosen.plan_wall_s
        rows.append({**chosen.to_dict(), "index": index, "total_wall_s": total})
    return pd.DataFrame(rows)


def _group_row(name: str, g: pd.DataFrame) -> dict:
    ok = g[g.planned]
    return {
        "scenario": name,
        "variants": len(g),
        "planned": float(g.planned.mean()),
        "accepted_at_cap": int(g.accepted_at_cap.sum()),
        "expert_success": float(g.expert_success.mean()),
        "expert_wheels_success": float(g.expert_wheels_success.mean()),
        "expert_success_of_planned": float(ok.expert_success.mean()) if len(ok) else float("nan"),
        "expert_wheels_success_of_planned": float(ok.expert_wheels_success.mean()) if len(ok) else float("nan"),
        "median_build_s": float(g.build_s.median()),
        "median_solve_s": float(g.solve_s.median()),
        "median_iterations": float(g.iterations.median()),
        # the wall time until a plan (or the last failure), earlier failed attempts included
        "median_total_wall_s": float(g.get("total_wall_s", g.plan_wall_s).median()),
        "max_total_wall_s": float(g.get("total_wall_s", g.plan_wall_s).max()),
    }


def summarize(df: pd.DataFrame) -> tuple[pd.DataFrame, str]:
    """The summary table (one row per start and scenario, and the fallback's) and its markdown."""
    if "start" not in df:
        df = df.assign(start="heuristic")
    parts = [(start, df[df.start == start]) for start in STARTS[:2] if (df.start == start).any()]
    if len(parts) == 2:
        parts.append(("fallback", _fallback(df)))
    rows = []
    for start, part in parts:
        groups = [(name, part[part.scenario == name]) for name in SCENARIOS if (part.scenario == name).any()]
        groups.append(("all", part))
        rows += [{"start": start, **_group_row(name, g)} for name, g in groups]
    table = pd.DataFrame(rows)
    n = int((df.start == "heuristic").sum())
    lines = [
        "# Random scenario variants: planned cold, checked, tracked",
        "",
        f"{n} variants drawn uniformly from `wl_envs.scenarios.PARAMETER_RANGES` (`benchmarks/variant_sweep.py`), "
        "each planned in a cleared process cache (the NLP built and IPOPT set up anew) by the default TO from two "
        "starts: the gait's heuristic guess (*heuristic*, cold) and the registered scenario's shipped plan "
        "(*shipped*, warm; `wl_envs.reference.nearest_shipped_reference`); *fallback* is what the on-demand "
        "planner (`planners.to.solver.plan_with_fallback`) returns: the heuristic start's plan, else the shipped "
        "start's, else the plan from the scenario's shipped relaxed plan (*shipped_relaxed*, tried where both "
        "failed; its build and solve count in the fallback's medians, and the last column adds the earlier failed "
        "attempts' wall time). "
        "Each plan passes the 0.01 s check or counts as not planned; then the expert (rigid-body MPC) and the "
        "wheel-aware expert track it, nominal. Success: no fall and within 0.2 m of the goal; over all variants "
        "(a variant without a plan counts as a failure) and, in brackets, over the planned ones.",
        "",
        "| start | scenario | variants | planned and checked | at the cap | expert | expert_wheels "
        "| build / solve [s] (median) | IPOPT iterations (median) | wall until planned [s] (median / max) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['start']} | {r['scenario']} | {r['variants']} | {100 * r['planned']:.0f} % | "
            f"{r['accepted_at_cap']} | "
            f"{100 * r['expert_success']:.0f} % ({100 * r['expert_success_of_planned']:.0f} %) | "
            f"{100 * r['expert_wheels_success']:.0f} % ({100 * r['expert_wheels_success_of_planned']:.0f} %) | "
            f"{r['median_build_s']:.1f} / {r['median_solve_s']:.1f} | {r['median_iterations']:.0f} | "
            f"{r['median_total_wall_s']:.0f} / {r['max_total_wall_s']:.0f} |"
        )
    failed = df[~df.planned].sort_values(["index", "start"])
    if len(failed):
        lines += ["", "Plans that failed:", "", "| start | scenario | parameters | status | failed checks |"]
        lines.append("|---|---|---|---|---|")
        for r in failed.itertuples():
            lines.append(f"| {r.start} | {r.scenario} | `{r.params}` | {r.status} | {r.failed_checks} |")
    return table, "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--variants", type=int, default=56, help="how many variants (round-robin over the scenarios)")
    ap.add_argument("--seed", type=int, default=0, help="the draw's seed")
    ap.add_argument("--workers", type=int, default=2, help="worker processes (each plan holds ~2.5 GB)")
    ap.add_argument("--runs", default="runs/variant_sweep", help="per-variant files (resumed)")
    ap.add_argument("--out", default="results", help="folder for <name>.{md,csv}")
    ap.add_argument("--scenarios", default="all", help="comma list of registered scenarios drawn in turn (default all)")
    ap.add_argument("--name", default="variant_sweep", help="the summary files' stem")
    ap.add_argument("--starts", choices=[*STARTS, "all"], default="all", help="the TO's initial guesses (STARTS)")
    args = ap.parse_args(argv)
    if args.variants < 1 or args.workers < 1:
        ap.error("--variants and --workers must be >= 1")
    names = list(SCENARIOS) if args.scenarios == "all" else [n.strip() for n in args.scenarios.split(",") if n.strip()]
    unknown = [n for n in names if n not in SCENARIOS]
    if unknown or not names:
        ap.error(f"--scenarios: unknown {unknown or 'empty list'}; valid: {', '.join(SCENARIOS)} (or all)")
    variants = draw_variants(args.variants, args.seed, names)
    Path(args.runs).mkdir(parents=True, exist_ok=True)
    starts = list(STARTS[:2]) if args.starts == "all" else [args.starts]
    tasks = [(v, start) for start in starts for v in variants]
    rows = execute_all(partial(run_one, runs=args.runs), tasks, workers=args.workers, desc="plans")
    if args.starts == "all":  # the fallback's last start, where the first two failed
        planned = {r["index"] for r in rows if r["planned"]}
        tasks = [(v, STARTS[2]) for v in variants if v["index"] not in planned]
        rows += execute_all(partial(run_one, runs=args.runs), tasks, workers=args.workers, desc="relaxed starts")
    table, md = summarize(pd.DataFrame(rows).sort_values(["index", "start"]))
    out = Path(args.out)
    atomic_write(out / f"{args.name}.csv", table.to_csv(index=False))
    atomic_write(out / f"{args.name}.md", md)
    print(md)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
