"""Benchmark of the trajectory optimization on every scenario.

Per scenario: IPOPT status, iterations, solve and build wall time (median of `--repeats`),
numbers of variables and constraints, and the feasibility check's violations on the fine
(0.01 s) and coarse (0.04 s) grids. Writes ``results/to_benchmark.{json,md}``, the trajectories
and their figures to ``results/to/``, and (with ``--install``) copies those that pass the
fine-grid check into the package's cached references (``wl_envs/data/references``), which the
envs then track. Run: ``python benchmarks/to_benchmark.py [--repeats 3] [--scenarios A,B] [--install]``.
"""

from __future__ import annotations

import argparse
import json
import shutil
import statistics
import time
from pathlib import Path

from planners.plots import plot_trajectory
from planners.to.feasibility import feasibility_report, passes
from planners.to.solver import plan
from wl_envs.errors import PlanningError
from wl_envs.reference import cached_reference_path
from wl_envs.scenarios import SCENARIOS, make_scenario


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenarios", default=",".join(SCENARIOS), help="comma-separated names (default: all)")
    parser.add_argument("--repeats", type=int, default=1, help="solves per scenario for the median time (default 1)")
    parser.add_argument("--out", type=Path, default=Path("results"), help="output folder (default results/)")
    parser.add_argument("--install", action="store_true", help="ship the references that pass the fine-grid check")
    args = parser.parse_args(argv)
    rows = {}
    for name in args.scenarios.split(","):
        times, builds, result, error = [], [], None, None
        for _ in range(args.repeats):
            try:
                result = plan(make_scenario(name))
                times.append(result.stats["solve_time_s"])
                builds.append(result.stats["build_time_s"])
            except PlanningError as e:
                error = e
                break
        if result is None:
            rows[name] = {
                "status": error.status,
                "success": False,
                "iterations": error.stats.get("iterations"),
                "solve_time_s": error.stats.get("solve_time_s"),
            }
            print(f"{name}: FAILED {error.status}")
            continue
        fine, coarse = feasibility_report(result, 0.01), feasibility_report(result, 0.04)
        ok = passes(fine)
        result.trajectory.meta["feasibility"] = {"dt_0.01": fine, "dt_0.04": coarse, "passes": ok}
        path = result.trajectory.save(args.out / "to" / name)
        plot_trajectory(result.trajectory, path.with_suffix(".png"))
        if args.install and ok:
            target = cached_reference_path(name)
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy(path, target)
            shutil.copy(path.with_suffix(".json"), target.with_suffix(".json"))
        st = result.stats
        rows[name] = {
            "status": st["status"],
            "success": True,
            "iterations": st["iterations"],
            "solve_time_s": statistics.median(times),
            "build_time_s": statistics.median(builds),
            "n_variables": st["n_variables"],
            "n_constraints": st["n_constraints"],
            "fine": fine,
            "coarse": coarse,
            "passes_fine_check": ok,
        }
        print(
            f"{name}: {st['status']}, {st['iterations']} it, {statistics.median(times):.2f} s, fine check "
            f"{'passes' if ok else 'fails'} (dynamics {fine['dynamics_linear']:.3f} / {coarse['dynamics_linear']:.3f} "
            f"m g at 0.01 / 0.04 s)"
        )
    header = (
        "| scenario | status | iterations | solve [s] | build [s] | variables | constraints | dynamics lin. "
        "0.01 s / 0.04 s [m g] | dynamics ang. 0.01 s | terrain [m] | friction [N] | rolling [m/s] | "
        "kin. range [m] | fine check |\n|---" + "|---" * 13 + "|\n"
    )
    lines = []
    for name, r in rows.items():
        if not r["success"]:
            lines.append(
                f"| {name} | {r['status']} | {r['iterations']} | — | — | — | — | — | — | — | — | — | — | fails |"
            )
            continue
        f, c = r["fine"], r["coarse"]
        lines.append(
            f"| {name} | {r['status']} | {r['iterations']} | {r['solve_time_s']:.2f} | {r['build_time_s']:.1f} | "
            f"{r['n_variables']} | {r['n_constraints']} | {f['dynamics_linear']:.3f} / {c['dynamics_linear']:.3f} | "
            f"{f['dynamics_angular']:.3f} | {f['terrain']:.1e} | {f['friction']:.2f} | {f['rolling']:.3f} | "
            f"{f['kinematic_range']:.3f} | {'passes' if r['passes_fine_check'] else 'fails'} |"
        )
    table = header + "\n".join(lines)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "to_benchmark.json").write_text(json.dumps(rows, indent=2) + "\n")
    (args.out / "to_benchmark.md").write_text(
        f"# TO benchmark ({time.strftime('%Y-%m-%d')}, median of {args.repeats})\n\n{table}\n"
    )
    print(table)
    return rows


if __name__ == "__main__":
    main()
