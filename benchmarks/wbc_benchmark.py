"""The WBC's cost and the WBC-only baseline's tracking, on one core.

For every scenario, one closed-loop episode of the WBC-only baseline (TO reference -> IK -> WBC
at 400 Hz in MuJoCo) records per tick: the whole control tick (state decoding excluded:
dynamics and kinematics, task and QP build, solve), its parts, and the QP. Then:

- tick and solve time, median and p99, and the closed loop's real-time factor (env + policy);
- every QP recorded on TrotForward and Gap solved again by daqp, proxsuite and OSQP: median / p99
  solve time and the largest deviation from daqp's solution; and the closed loop on TrotForward
  with each solver (their tracking errors);
- the WBC-only tracking table (the shared metric), every scenario.

Targets (issue 4): tick median <= 0.6 ms, QP solve <= 0.15 ms, closed loop >= 2.5x real time.
Writes ``results/wbc_benchmark.{json,md}``. Run: ``python benchmarks/wbc_benchmark.py``.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import json
import platform
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
from common import pin_to_one_core  # benchmarks/common.py (scripts run from this folder)

import wl_envs
from baselines.wbc_only import WbcOnlyPolicy
from controllers.qp import QP_SOLVERS, solve_qp
from wl_envs.constants import STANDARD_GRAVITY
from wl_envs.env import WheeledLeggedEnv


def _episode(name: str, solver: str = "daqp", record: bool = False) -> dict:
    env = WheeledLeggedEnv(name)
    policy = WbcOnlyPolicy(env)
    if solver != "daqp":
        policy.wbc.config = replace(policy.wbc.config, solver=solver)
    obs, _ = env.reset(seed=0)
    ticks, solves, kin, build, problems = [], [], [], [], []
    terminated = False
    t0 = time.perf_counter()
    for _ in range(env.max_episode_steps):
        action, _ = policy.predict(obs)
        out = policy.last_output
        ticks.append(out.tick_time_s)
        solves.append(out.solve_time_s)
        kin.append(policy.wbc.last_timing[0])
        build.append(policy.wbc.last_timing[1])
        if record:
            problems.append(policy.wbc.last_problem)
        obs, _, terminated, _, _ = env.step(action)
        if terminated:
            break
    wall = time.perf_counter() - t0
    steps = len(ticks)
    errors = env.tracking_errors()

    def ms(x, q):
        return float(np.percentile(np.asarray(x) * 1e3, q))

    return {
        "scenario": name,
        "solver": solver,
        "fell": bool(terminated),
        "tracking_error_m": errors.position_m,
        "max_error_m": errors.max_position_m,
        "wheel_error_m": errors.wheel_m,
        "failures": policy.wbc.failures,
        "tick_ms_median": ms(ticks, 50),
        "tick_ms_p99": ms(ticks, 99),
        "kinematics_ms_median": ms(kin, 50),
        "build_ms_median": ms(build, 50),
        "solve_ms_median": ms(solves, 50),
        "solve_ms_p99": ms(solves, 99),
        "realtime_factor": steps * env.control_dt / wall,
        "problems": problems,
    }


def _solver_comparison(problems: list) -> dict:
    available = []
    for s in QP_SOLVERS:
        try:
            __import__(s)
            available.append(s)
        except ImportError:
            pass
    reference = [solve_qp(p, "daqp") for p in problems]
    out = {}
    for s in available:
        times, dev, failed = [], 0.0, 0
        for p, ref in zip(problems, reference, strict=True):
            r = solve_qp(p, s)
            times.append(r.solve_time_s)
            if not r.ok or not ref.ok:
                failed += 1
                continue
            dev = max(dev, float(np.abs(r.x - ref.x).max()))
        t = np.asarray(times) * 1e3
        out[s] = {
            "n": len(problems),
            "median_ms": float(np.median(t)),
            "p99_ms": float(np.percentile(t, 99)),
            "max_deviation_from_daqp": dev,
            "failed": failed,
        }
    return out


def _standing_and_driving() -> dict:
    """The issue's physical checks, as figures: 10 s standing (base drift after 0.5 s, total
    normal force against m g) and the Drive reference (mean base error)."""
    from controllers.policy import rollout

    env = WheeledLeggedEnv("Drive", goal_xy=(0.0, 0.0), duration=10.0, log_contact_forces=True, reference="kinematic")
    rollout(env, WbcOnlyPolicy(env))
    log = env.rollout_log()
    k = round(0.5 / env.control_dt)
    mg = env.robot.total_mass * STANDARD_GRAVITY
    drive = WheeledLeggedEnv("Drive")
    rollout(drive, WbcOnlyPolicy(drive))
    return {
        "stand_10s_drift_m": float(np.linalg.norm(log.base_pos[k:] - log.base_pos[k], axis=1).max()),
        "stand_normal_force_rel_error": float(np.abs(log.wheel_force[k:, :, 2].sum(axis=1) / mg - 1).max()),
        "drive_2m_mean_error_m": drive.tracking_errors().position_m,
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=Path("results"))
    parser.add_argument("--scenarios", default=",".join(wl_envs.SCENARIOS))
    args = parser.parse_args(argv)
    pinned = pin_to_one_core()
    episodes = [_episode(n, record=n in ("TrotForward", "Gap")) for n in args.scenarios.split(",")]
    problems = [p for e in episodes for p in e.pop("problems")]
    comparison = _solver_comparison(problems)
    closed_loop = {}
    for s in comparison:
        e = _episode("TrotForward", solver=s)
        e.pop("problems")
        closed_loop[s] = e

    ticks = np.array([e["tick_ms_median"] for e in episodes])
    physics = _standing_and_driving()
    results = {
        "physics_checks": physics,
        "episodes": episodes,
        "qp_solvers_on_recorded_qps": comparison,
        "closed_loop_trotforward_per_solver": closed_loop,
        "tick_ms_median_worst_scenario": float(ticks.max()),
        "solve_ms_median_worst_scenario": float(max(e["solve_ms_median"] for e in episodes)),
        "realtime_factor_min": float(min(e["realtime_factor"] for e in episodes)),
        "cpu": platform.processor() or platform.machine(),
        "affinity": pinned,
        "date": time.strftime("%Y-%m-%d"),
    }
    lines = [
        "## WBC-only closed loop, one core (targets: tick <= 0.6 ms, solve <= 0.15 ms, >= 2.5x real time)",
        "",
        "| scenario | fell | mean error [m] | max [m] | tick median / p99 [ms] | kin / build / solve median [ms] "
        "| solve p99 [ms] | real-time factor |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for e in episodes:
        lines.append(
            f"| {e['scenario']} | {'yes' if e['fell'] else 'no'} | {e['tracking_error_m']:.4f} | "
            f"{e['max_error_m']:.4f} | {e['tick_ms_median']:.3f} / {e['tick_ms_p99']:.3f} | "
            f"{e['kinematics_ms_median']:.3f} / {e['build_ms_median']:.3f} / {e['solve_ms_median']:.3f} | "
            f"{e['solve_ms_p99']:.3f} | {e['realtime_factor']:.2f} |"
        )
    lines += [
        "",
        f"## QP solvers on the {len(problems)} QPs recorded on TrotForward and Gap",
        "",
        "| solver | median [ms] | p99 [ms] | max deviation from daqp | failed "
        "| TrotForward closed loop: error [m], fell |",
        "|---|---|---|---|---|---|",
    ]
    for s, c in comparison.items():
        cl = closed_loop[s]
        lines.append(
            f"| {s} | {c['median_ms']:.3f} | {c['p99_ms']:.3f} | {c['max_deviation_from_daqp']:.2e} | {c['failed']} "
            f"| {cl['tracking_error_m']:.4f}, {'yes' if cl['fell'] else 'no'} |"
        )
    lines += [
        "",
        f"Standing 10 s: base drift {1e3 * physics['stand_10s_drift_m']:.4f} mm, total normal force within "
        f"{100 * physics['stand_normal_force_rel_error']:.4f} % of m g; Drive (2 m): mean base error "
        f"{1e3 * physics['drive_2m_mean_error_m']:.2f} mm.",
    ]
    table = "\n".join(lines) + "\n"
    print(table)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "wbc_benchmark.json").write_text(json.dumps(results, indent=2) + "\n")
    (args.out / "wbc_benchmark.md").write_text(table)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
