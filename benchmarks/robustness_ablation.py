"""What each robustness mechanism of the WBC layer buys, and what it costs: the benchmark's own
episodes (`wl-bench`'s tasks: the same condition draws, start and reference) re-run with one
mechanism switched off or set otherwise, paired by seed, for the expert and the WBC alone.

Mechanisms (`controllers.wbc.WbcConfig`):

- ``friction``: the friction estimate (`controllers.friction_estimate`) against the told
  friction without margin (``friction_adaptation=False``);
- ``contact``: the contact estimate (`controllers.contact_estimate`) against the planned terrain
  trusted (``ground_offset_max_m=0``);
- ``delay``: delay compensation of 12.5 ms (the middle of the benchmark's 0–25 ms actuator
  delay) against none (``delay_estimation=False``; the default now identifies the delay online,
  `controllers.delay_estimate`, measured in ``results/table_change_delay.md``);
- ``mpc_torque`` (the expert only): the MPC's joint-torque limits
  (`controllers.mpc.MpcConfig.torque_limits`) off (the default) against on;
- ``wheel_spin`` (the wheel-aware expert only): the WBC tracking the wheel-aware MPC's rolling
  speeds as wheel-spin targets (`MpcConfig.track_rolling`, the default) against the IK's spin.

Each on the conditions it is for; the friction estimate and the delay compensation also on
``nominal`` (what the margin and a delay assumed where there is none cost; the contact
estimate's nominal cost is the committed table's against its previous version). Episodes are written one
file each under ``--runs`` (atomically; a rerun resumes), the summary to
``results/robustness_ablation.{json,md}``: per (mechanism, condition, controller, setting) the
success rate and mean error; per pair the change in success and the paired error difference
where both settings succeed (mean and 95 % bootstrap interval).

Usage: ``python benchmarks/robustness_ablation.py [--mechanisms friction,contact,delay]
[--seeds 10] [--workers 2] [--runs runs/robustness_ablation] [--out results]``
"""

from __future__ import annotations

import argparse
import json
from functools import partial
from pathlib import Path

import numpy as np
import pandas as pd

import wl_envs  # noqa: F401
from baselines.bench.episode import Task, make_env
from baselines.executor import execute_all
from wl_envs.files import atomic_write
from wl_envs.scenarios import SCENARIOS

MECHANISMS = {
    # name: (conditions, {setting: {"wbc": WbcConfig overrides, "mpc": MpcConfig overrides}}[, controllers]);
    # the first setting is the default (delay: none, the default before the online estimate); the controllers
    # default to CONTROLLERS
    "friction": (("low_friction", "nominal"), {"on": {}, "off": {"wbc": {"friction_adaptation": False}}}),
    "friction_floor": (
        ("hardware", "low_friction", "actuator", "nominal"),
        {"0.5": {}, "0.3": {"wbc": {"friction_min": 0.3}}},
        ("expert", "expert_wheels", "wbc_only"),
    ),
    "contact": (("hardware",), {"on": {}, "off": {"wbc": {"ground_offset_max_m": 0.0}}}),
    "delay": (
        ("actuator", "hardware", "nominal"),
        {"off": {"wbc": {"delay_estimation": False}}, "12.5 ms": {"wbc": {"delay_compensation_s": 0.0125}}},
    ),
    "mpc_torque": (
        ("actuator", "hardware", "nominal"),
        {"off": {}, "on": {"mpc": {"torque_limits": True}}},
        ("expert",),
    ),
    "wheel_spin": (
        ("nominal", "push", "actuator", "hardware"),
        {"planned": {}, "ik": {"mpc": {"track_rolling": False}}},
        ("expert_wheels",),
    ),
}
CONTROLLERS = ("expert", "wbc_only")


def controllers_of(mechanism: str) -> tuple[str, ...]:
    """The controllers a mechanism is measured on (the MPC's settings exist for the expert only)."""
    entry = MECHANISMS[mechanism]
    return entry[2] if len(entry) > 2 else CONTROLLERS


def run_one(job: tuple, runs: str) -> dict:
    """One episode: (mechanism, setting, task) -> its row (written under `runs`)."""
    from baselines.wbc_only import WbcOnlyPolicy
    from controllers.expert import ExpertPolicy
    from controllers.mpc import MpcConfig
    from controllers.policy import rollout
    from controllers.wbc import WbcConfig

    mechanism, setting, task = job
    path = Path(runs) / f"{mechanism}__{setting.replace(' ', '')}__{task.key}.json"
    if path.exists():
        return json.loads(path.read_text())
    env, _ = make_env(task)
    overrides = MECHANISMS[mechanism][1][setting]
    kwargs = {"wbc_config": WbcConfig(**overrides.get("wbc", {}))}
    if task.controller in ("expert", "expert_wheels"):
        model = {"model": "wheels"} if task.controller == "expert_wheels" else {}
        kwargs["mpc_config"] = MpcConfig(**model, **overrides.get("mpc", {}))
    cls = WbcOnlyPolicy if task.controller == "wbc_only" else ExpertPolicy
    policy = cls(env, **kwargs)
    _, _, info = rollout(env, policy, seed=task.env_seed)
    extra = policy.info()
    row = {
        "mechanism": mechanism,
        "setting": setting,
        **task.fields(),
        "success": bool(info.get("is_success", False)),
        "fell": bool(info.get("fell", False)),
        "tracking_error_m": float(env.unwrapped.tracking_errors().position_m),
        "friction_used": float(extra.get("friction_used", float("nan"))),
        "friction_slips": int(extra.get("friction_slips", 0)),
        "mpc_failures": int(extra.get("mpc_failures", 0)),
    }
    env.close()
    atomic_write(path, json.dumps(row))
    return row


def _ci(x: np.ndarray) -> tuple[float, float]:
    if len(x) < 2 or np.ptp(x) == 0:
        return float(np.mean(x)), float(np.mean(x))
    from scipy.stats import bootstrap

    res = bootstrap((x,), np.mean, confidence_level=0.95, n_resamples=2000, random_state=0)
    return float(res.confidence_interval.low), float(res.confidence_interval.high)


def summarize(df: pd.DataFrame) -> tuple[list[dict], str]:
    """Rows of the summary and its Markdown."""
    out, lines = [], []
    order = {m: i for i, m in enumerate(MECHANISMS)}
    df = df.assign(_m=df.mechanism.map(order))
    df = df.sort_values(["_m", "condition", "controller", "setting", "scenario", "seed"])
    for (_, mech, cond, ctrl), g in df.groupby(["_m", "mechanism", "condition", "controller"], sort=False):
        settings = list(MECHANISMS[mech][1])
        a, b = (g[g.setting == s].set_index(["scenario", "seed"]) for s in settings)
        both = a.join(b, lsuffix="_a", rsuffix="_b", how="inner")
        ok = both[both.success_a & both.success_b]
        diff = (ok.tracking_error_m_b - ok.tracking_error_m_a).to_numpy() * 1e3  # mm
        low, high = _ci(diff) if len(diff) else (float("nan"), float("nan"))
        row = {
            "mechanism": mech,
            "condition": cond,
            "controller": ctrl,
            "n": len(both),
            **{f"success_{s}": float(x.success.mean()) for s, x in zip(settings, (a, b), strict=True)},
            **{f"error_m_{s}": float(x.tracking_error_m.mean()) for s, x in zip(settings, (a, b), strict=True)},
            "paired_n": len(diff),
            "error_diff_mm": float(diff.mean()) if len(diff) else float("nan"),
            "error_diff_ci_mm": [low, high],
        }
        out.append(row)
        lines.append(
            f"| {mech} | {cond} | {ctrl} | {len(both)} | "
            + " / ".join(f"{100 * row[f'success_{s}']:.0f} %" for s in settings)
            + f" | {row['error_diff_mm']:+.1f} [{low:+.1f}, {high:+.1f}] (n={len(diff)}) |"
        )
    header = [
        "# Robustness mechanisms: on against off, paired by seed",
        "",
        "Success (first setting / second), and the error of the second setting minus the first [mm] "
        "where both succeed: mean [95 % bootstrap CI] (`benchmarks/robustness_ablation.py`). "
        + "; ".join(f"{m}: {' vs '.join(entry[1])}" for m, entry in MECHANISMS.items())
        + ".",
        "",
        "| mechanism | condition | controller | n | success | error difference [mm] |",
        "|---|---|---|---|---|---|",
    ]
    return out, "\n".join(header + lines) + "\n"


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--mechanisms", default=",".join(MECHANISMS), help=f"comma-separated, of {list(MECHANISMS)}")
    ap.add_argument("--scenarios", default=",".join(SCENARIOS), help="comma-separated registered scenarios")
    ap.add_argument("--seeds", type=int, default=10, help="seeds per cell (the benchmark's first N)")
    ap.add_argument("--workers", type=int, default=2, help="worker processes")
    ap.add_argument("--runs", default="runs/robustness_ablation", help="per-episode files (resumed)")
    ap.add_argument("--out", default="results", help="folder for robustness_ablation.{json,md}")
    args = ap.parse_args(argv)
    mechanisms = [m for m in args.mechanisms.split(",") if m]
    scenarios = [s for s in args.scenarios.split(",") if s]
    for m in mechanisms:
        if m not in MECHANISMS:
            ap.error(f"unknown mechanism {m!r}; valid: {list(MECHANISMS)}")
    for s in scenarios:
        if s not in SCENARIOS:
            ap.error(f"unknown scenario {s!r}; valid: {list(SCENARIOS)}")
    if args.seeds < 1 or args.workers < 1:
        ap.error("--seeds and --workers must be >= 1")
    jobs = [
        (m, setting, Task(scen, ctrl, "to", cond, seed))
        for m in mechanisms
        for cond in MECHANISMS[m][0]
        for setting in MECHANISMS[m][1]
        for ctrl in controllers_of(m)
        for scen in scenarios
        for seed in range(args.seeds)
    ]
    Path(args.runs).mkdir(parents=True, exist_ok=True)
    rows = execute_all(partial(run_one, runs=args.runs), jobs, workers=args.workers, desc="episodes")
    summary, md = summarize(pd.DataFrame(rows))
    out = Path(args.out)
    meta = {"seeds": args.seeds, "scenarios": scenarios, "mechanisms": {m: MECHANISMS[m] for m in mechanisms}}
    atomic_write(out / "robustness_ablation.json", json.dumps({"meta": meta, "cells": summary}, indent=1) + "\n")
    atomic_write(out / "robustness_ablation.md", md)
    print(md)


if __name__ == "__main__":
    main()
