"""The benchmark's tables (Markdown): the main view, paired differences, the full long table,
and solve times. Every number comes from `baselines.bench.stats` over the episode rows."""

from __future__ import annotations

import numpy as np
import pandas as pd

import wl_envs
from baselines.bench.conditions import CONDITIONS, REFERENCES
from baselines.bench.controllers import BASELINE, CONTROLLERS, action_mode
from baselines.bench.episode import KEY
from baselines.bench.stats import Estimate, cell_summary, paired_differences

# the thesis's Table 3.1 (mean Euclidean base distance [m]): simulation rows with the MPC, the
# WBC-only trot (§3.6), and the hardware rows (planned with half the true mass, §3.4)
THESIS_SIM = {"Gap": 0.0600, "PaceForward": 0.0749, "OverlapWalkCurve": 0.0588, "TrotForward": 0.0717}
THESIS_SIM_WBC_ONLY = {"TrotForward": 0.1308}
THESIS_HARDWARE = {"Gap": 0.0862, "TrotForward": 0.0642, "TrotCurve": 0.1759}

MAIN_VIEW = (("to", "nominal"), ("to", "hardware"), ("relaxed", "nominal"), ("relaxed", "hardware"))
"""The (reference, condition) columns of the compact view."""


def ordered(values, order) -> list:
    """`values` in `order`, the ones `order` lacks sorted after."""
    present = set(values)
    return [v for v in order if v in present] + sorted(present - set(order))


def thesis_cell(scenario: str) -> str:
    parts = []
    if scenario in THESIS_SIM:
        parts.append(f"{THESIS_SIM[scenario]:.4f} (MPC)")
    if scenario in THESIS_SIM_WBC_ONLY:
        parts.append(f"{THESIS_SIM_WBC_ONLY[scenario]:.4f} (WBC only)")
    if scenario in THESIS_HARDWARE:
        parts.append(f"hw {THESIS_HARDWARE[scenario]:.4f}")
    return "; ".join(parts) or "—"


def _summary_cell(s: pd.DataFrame, scenario, controller, reference, condition) -> pd.Series | None:
    sel = s[
        (s["scenario"] == scenario)
        & (s["controller"] == controller)
        & (s["reference"] == reference)
        & (s["condition"] == condition)
    ]
    return None if sel.empty else sel.iloc[0]


def _short(row: pd.Series | None) -> str:
    if row is None:
        return "—"
    text = f"{row['error_mean_m']:.3f}"
    if row["success_rate"] < 1.0:
        text += f" ({100 * row['success_rate']:.0f}%)"
    return text


def _diff(row: pd.Series | None) -> str:
    if row is None or row["n_pairs"] == 0:
        return "—"
    est = Estimate(
        1e3 * row["diff_mean_m"], 1e3 * row["diff_ci_low_m"], 1e3 * row["diff_ci_high_m"], int(row["n_pairs"])
    )
    mark = " **better**" if row["better"] else " worse" if row["worse"] else ""
    return f"{est.format(1)}{mark}"


def main_view(df: pd.DataFrame) -> str:
    """Scenario x (reference, condition): every controller's mean error, and the paired
    differences against the baseline, with the thesis's column."""
    s, d = cell_summary(df), paired_differences(df, BASELINE)
    if s.empty:
        return "No episodes recorded.\n"
    # the torque-mode controllers (the pd-mode learned policies have their own view, `learned_view`)
    controllers = [c for c in ordered(s["controller"], list(CONTROLLERS)) if action_mode(c) == "torque"]
    s = s[s["controller"].isin(controllers)]
    d = d[d["controller"].isin(controllers)] if not d.empty else d
    if s.empty:
        return "No torque-mode controller's episodes recorded.\n"
    columns = [rc for rc in MAIN_VIEW if ((s["reference"] == rc[0]) & (s["condition"] == rc[1])).any()]
    if not columns:
        columns = list(dict.fromkeys(zip(s["reference"], s["condition"], strict=True)))
    heads = [f"{r} · {c}" for r, c in columns]
    scenarios = ordered(s["scenario"], list(wl_envs.SCENARIOS))
    lines = [
        f"Mean Euclidean base error [m] over the reference, **{' / '.join(controllers)}** "
        "(success rate where below 100 %; n seeds per cell in the full table).",
        "",
        "| scenario | " + " | ".join(heads) + " | thesis (Table 3.1) |",
        "|---|" + "---|" * (len(heads) + 1),
    ]
    for scenario in scenarios:
        cells = [" / ".join(_short(_summary_cell(s, scenario, c, r, k)) for c in controllers) for r, k in columns]
        lines.append(f"| {scenario} | " + " | ".join(cells) + f" | {thesis_cell(scenario)} |")
    others = [c for c in controllers if c != BASELINE]
    if d.empty or not others:
        return "\n".join(lines) + "\n"
    all_columns = list(dict.fromkeys(zip(d["reference"], d["condition"], strict=True)))
    extra = [(r, k) for r in REFERENCES for k in ("nominal", "hardware") if (r, k) not in MAIN_VIEW]
    pair_columns = [rc for rc in (*MAIN_VIEW, *extra) if rc in all_columns]
    for c in others:
        lines += [
            "",
            f"**{c} − {BASELINE}**, paired by seed [mm]: mean [95 % bootstrap CI]; **better** / worse where the "
            "interval excludes zero.",
            "",
            "| scenario | " + " | ".join(f"{r} · {k}" for r, k in pair_columns) + " |",
            "|---|" + "---|" * len(pair_columns),
        ]
        for scenario in scenarios:
            cells = [_diff(_summary_cell(d, scenario, c, r, k)) for r, k in pair_columns]
            lines.append(f"| {scenario} | " + " | ".join(cells) + " |")
        n_better = int(d[(d["controller"] == c) & d["better"]].shape[0])
        n_worse = int(d[(d["controller"] == c) & d["worse"]].shape[0])
        lines += ["", f"Over every cell of the full table: {c} better in {n_better}, worse in {n_worse}, "
                  f"of {int((d['controller'] == c).sum())} cells."]  # fmt: skip
    return "\n".join(lines) + "\n"


LEARNED_VIEW = ("expert", "expert_pd", "bc", "dagger", "ppo")
"""The rows of the learned policies' view: the expert (400 Hz torques), its pd-mode teacher and
the policies learned in the pd mode."""


def learned_view(df: pd.DataFrame, reference: str = "to") -> str:
    """Scenario x controller (`LEARNED_VIEW`) x the conditions the pd mode has, on `reference`:
    mean error (success rate where below 100 %). Empty when no pd-mode controller ran."""
    s = cell_summary(df)
    if s.empty or not (s["controller"].isin(LEARNED_VIEW[1:])).any():
        return ""
    s = s[(s["reference"] == reference) & s["controller"].isin(LEARNED_VIEW)]
    pd_rows = s[s["controller"].map(action_mode) == "pd"]
    conditions = ordered(pd_rows["condition"], list(CONDITIONS))
    lines = [
        f"Mean Euclidean base error [m] on `{reference}` references (success rate where below 100 %): the expert "
        "(400 Hz torques), its answers as 50 Hz pd actions (`expert_pd`, the teacher) and the policies learned in "
        "the pd mode. The pd mode has no `actuator`, `latency` or `hardware` condition (they model torque drives "
        "and sub-20 ms delays); training budgets in `results/imitation_training.json` and `results/ppo_training.json`.",
        "",
        "| scenario | controller | " + " | ".join(conditions) + " |",
        "|---|---|" + "---|" * len(conditions),
    ]
    for scenario in ordered(s["scenario"], list(wl_envs.SCENARIOS)):
        for c in [c for c in LEARNED_VIEW if c in set(s["controller"])]:
            cells = [_short(_summary_cell(s, scenario, c, reference, k)) for k in conditions]
            if all(x == "—" for x in cells):
                continue
            lines.append(f"| {scenario} | {c} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def long_table(df: pd.DataFrame) -> str:
    """Every (reference, condition) block: scenario x controller, mean [95 % CI] (success, n)."""
    s = cell_summary(df)
    lines = [
        "# Tracking performance (base): mean Euclidean distance [m]",
        "",
        "Mean [95 % bootstrap CI] over seeds (success rate: ended within 0.2 m of the goal without falling; "
        "n: episodes). Seeds are samples: each draws the condition's parameters and a perturbed initial state. "
        "Thesis: Table 3.1 of the source thesis (simulation rows with its MPC, the WBC-only trot of its §3.6, "
        "hardware rows planned with half the true mass).",
    ]
    if s.empty:
        return "\n".join(lines) + "\n\nNo episodes recorded.\n"
    controllers = ordered(s["controller"], list(CONTROLLERS))
    for reference in ordered(s["reference"], list(REFERENCES)):
        for condition in ordered(s[s["reference"] == reference]["condition"], list(CONDITIONS)):
            part = s[(s["reference"] == reference) & (s["condition"] == condition)]
            description = CONDITIONS[condition].description if condition in CONDITIONS else ""
            lines += ["", f"## `{reference}` references, `{condition}`: {description}", ""]
            lines.append("| scenario | " + " | ".join(controllers) + " | thesis |")
            lines.append("|---|" + "---|" * (len(controllers) + 1))
            for scenario in ordered(part["scenario"], list(wl_envs.SCENARIOS)):
                cells = []
                for c in controllers:
                    row = _summary_cell(part, scenario, c, reference, condition)
                    if row is None:
                        cells.append("—")
                        continue
                    est = Estimate(row["error_mean_m"], row["error_ci_low_m"], row["error_ci_high_m"], int(row["n"]))
                    cells.append(f"{est.format(4)} ({100 * row['success_rate']:.0f}%, n={est.n})")
                lines.append(f"| {scenario} | " + " | ".join(cells) + f" | {thesis_cell(scenario)} |")
    failed = df[df["status"] != "ok"]
    if len(failed):
        lines += ["", f"{len(failed)} task(s) failed: " + ", ".join(failed[KEY].astype(str).agg("/".join, axis=1))]
    return "\n".join(lines) + "\n"


def tracking_table(df: pd.DataFrame) -> str:
    """``tracking_table.md``: the main view, the learned policies' view, then the long table."""
    learned = learned_view(df)
    return (
        "# Tracking table\n\n## Main view\n\n"
        + main_view(df)
        + ("\n## Learned policies (pd mode, 50 Hz)\n\n" + learned if learned else "")
        + "\n"
        + long_table(df).replace("# Tracking performance", "## Full table: tracking performance", 1)
    )


def timing_table(df: pd.DataFrame) -> str:
    """Solver times and real-time factors per scenario and controller (means over episodes)."""
    ok = df[df["status"] == "ok"]
    lines = [
        "# Solve times and real-time factor (all conditions; medians per episode, averaged)",
        "",
        "| scenario | controller | episodes | MPC median / p99 [ms] | WBC QP median / p99 [ms] "
        "| WBC tick median [ms] | real-time factor |",
        "|---|---|---|---|---|---|---|",
    ]
    for scenario in ordered(ok["scenario"], list(wl_envs.SCENARIOS)):
        for c in ordered(ok["controller"], list(CONTROLLERS)):
            sel = ok[(ok["scenario"] == scenario) & (ok["controller"] == c)]
            if len(sel) == 0:
                continue

            def m(col, sel=sel):
                v = pd.to_numeric(sel[col], errors="coerce") if col in sel else pd.Series([np.nan])
                return float(v.mean())

            def pair(a, b, digits, m=m):
                return "—" if np.isnan(m(a)) else f"{m(a):.{digits}f}" + ("" if b is None else f" / {m(b):.{digits}f}")

            mpc = pair("mpc_solve_ms_median", "mpc_solve_ms_p99", 2)
            wbc = pair("wbc_solve_ms_median", "wbc_solve_ms_p99", 3)
            tick = pair("wbc_tick_ms_median", None, 3)
            lines.append(f"| {scenario} | {c} | {len(sel)} | {mpc} | {wbc} | {tick} | {m('realtime_factor'):.2f} |")
    return "\n".join(lines) + "\n"


def actuation_table(df: pd.DataFrame, reference: str = "to", condition: str = "nominal") -> str:
    """What each controller asks of the actuators per scenario (means over seeds) on one
    (reference, condition): joint speeds against the declared limits, envelope use, power and the
    mechanical cost of transport."""
    ok = df[(df["status"] == "ok") & (df["reference"] == reference) & (df["condition"] == condition)]
    lines = [
        f"# Actuation (`{reference}` references, `{condition}`; means over seeds)",
        "",
        "Max |joint speed| (declared limits: legs 7.5 rad/s, wheels 40 rad/s), share of joint samples at the "
        "DC-motor torque-speed envelope's edge, peak power of one joint, mean total positive mechanical power, "
        "and the mechanical cost of transport E / (m g d).",
        "",
        "| scenario | controller | n | max leg speed [rad/s] | max wheel speed [rad/s] | at envelope edge "
        "| peak joint power [W] | mean power [W] | cost of transport |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    if "max_leg_speed_rad_s" not in ok:
        return "\n".join(lines) + "\n"
    for scenario in ordered(ok["scenario"], list(wl_envs.SCENARIOS)):
        for c in ordered(ok["controller"], list(CONTROLLERS)):
            sel = ok[(ok["scenario"] == scenario) & (ok["controller"] == c)]
            if sel.empty:
                continue
            mean = sel[
                ["max_leg_speed_rad_s", "max_wheel_speed_rad_s", "envelope_fraction", "peak_joint_power_w",
                 "mean_power_w", "cost_of_transport"]
            ].astype(float).mean()  # fmt: skip
            leg, wheel, edge, peak, power, cot = mean.to_numpy()
            lines.append(
                f"| {scenario} | {c} | {len(sel)} | {leg:.1f} | {wheel:.1f} | {100 * edge:.1f} % "
                f"| {peak:.0f} | {power:.0f} | {cot:.3f} |"
            )
    return "\n".join(lines) + "\n"
