"""The benchmark's summary figure: paired differences against the baseline, per scenario, with
their 95 % intervals, one panel per (reference, condition)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

import wl_envs
from baselines.bench.conditions import CONDITIONS, REFERENCES
from baselines.bench.controllers import CONTROLLERS
from baselines.bench.tables import MAIN_VIEW, ordered


def _finish(fig, axes, used: int, legend: str, path: Path, title: str) -> Path:
    """Hide the unused panels, add the legend and title, save `fig` to `path` and close it."""
    for ax in list(axes.flat)[used:]:
        ax.set_visible(False)
    axes.flat[0].legend(fontsize=7, loc=legend)
    fig.suptitle(title)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _panel_order(present) -> list[tuple[str, str]]:
    """The main view's (reference, condition) panels, then the other references' nominal and
    hardware, then every other condition in its registry order."""
    first = [*MAIN_VIEW, *[(r, k) for r in REFERENCES for k in ("nominal", "hardware")]]
    rest = [(r, k) for r in REFERENCES for k in CONDITIONS if (r, k) in present]
    return list(dict.fromkeys([*first, *rest]))


def plot_paired_differences(diffs: pd.DataFrame, path: Path, max_panels: int = 12) -> Path:
    """A forest plot of `paired_differences` (controller − baseline [cm], mean and 95 % CI):
    left of zero the controller tracks better."""
    present = list(dict.fromkeys(zip(diffs["reference"], diffs["condition"], strict=True)))
    columns = [c for c in _panel_order(present) if c in present][:max_panels]
    scenarios = ordered(diffs["scenario"], list(wl_envs.SCENARIOS))
    controllers = ordered(diffs["controller"], list(CONTROLLERS))
    ncol = min(4, len(columns))
    nrow = int(np.ceil(len(columns) / ncol))
    fig, axes = plt.subplots(nrow, ncol, figsize=(3.6 * ncol, 0.35 * len(scenarios) * nrow + 1.2 * nrow),
                             squeeze=False, constrained_layout=True)  # fmt: skip
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for ax, (reference, condition) in zip(axes.flat, columns, strict=False):
        part = diffs[(diffs["reference"] == reference) & (diffs["condition"] == condition)]
        for j, controller in enumerate(controllers):
            sel = part[part["controller"] == controller].set_index("scenario").reindex(scenarios)
            y = np.arange(len(scenarios)) + 0.15 * (j - (len(controllers) - 1) / 2)
            mean = 100 * sel["diff_mean_m"].to_numpy(dtype=float)
            low = 100 * sel["diff_ci_low_m"].to_numpy(dtype=float)
            high = 100 * sel["diff_ci_high_m"].to_numpy(dtype=float)
            err = np.vstack([mean - low, high - mean])
            ax.errorbar(mean, y, xerr=np.where(np.isfinite(err), err, 0), fmt="o", ms=4, color=colors[j % 10],
                        label=f"{controller} − {part['baseline'].iloc[0] if len(part) else ''}")  # fmt: skip
        ax.axvline(0.0, color="k", lw=0.8)
        ax.set_yticks(np.arange(len(scenarios)), scenarios if ax in axes[:, 0] else [""] * len(scenarios))
        ax.invert_yaxis()
        ax.set_title(f"{reference} · {condition}", fontsize=9)
        ax.set_xlabel("paired error difference [cm]")
    return _finish(fig, axes, len(columns), "lower right", path,
                   "Paired by seed: controller − baseline (left of 0: better), mean and 95 % bootstrap CI")  # fmt: skip


def plot_survival(cells: pd.DataFrame, path: Path) -> Path:
    """Success rate per scenario and controller, with a tick at its 95 % interval's lower end, one
    panel per (reference, condition) of the main view (and the kinematic references), from
    `cell_summary`'s rows."""
    present = list(dict.fromkeys(zip(cells["reference"], cells["condition"], strict=True)))
    columns = [c for c in _panel_order(present) if c in present and c[1] in ("nominal", "hardware")]
    scenarios = ordered(cells["scenario"], list(wl_envs.SCENARIOS))
    controllers = ordered(cells["controller"], list(CONTROLLERS))
    ncol = min(3, len(columns))
    nrow = int(np.ceil(len(columns) / ncol))
    fig, axes = plt.subplots(nrow, ncol, figsize=(4.6 * ncol, 2.8 * nrow), squeeze=False, constrained_layout=True)
    width = 0.8 / max(len(controllers), 1)
    for ax, (reference, condition) in zip(axes.flat, columns, strict=False):
        part = cells[(cells["reference"] == reference) & (cells["condition"] == condition)]
        for j, controller in enumerate(controllers):
            sel = part[part["controller"] == controller].set_index("scenario").reindex(scenarios)
            x = np.arange(len(scenarios)) + width * (j - (len(controllers) - 1) / 2)
            rate = 100 * sel["success_rate"].to_numpy(dtype=float)
            ax.bar(x, rate, width, label=controller)
            if "success_ci_low" in sel:  # the lower end of each rate's 95 % interval (`stats.rate_ci`)
                low = 100 * sel["success_ci_low"].to_numpy(dtype=float)
                ax.plot(x, low, "_", color="0.15", markersize=max(2.0, 60 * width), markeredgewidth=1.0)
        ax.set_xticks(np.arange(len(scenarios)), scenarios, rotation=40, ha="right", fontsize=8)
        ax.set_ylim(0, 105)
        ax.set_ylabel("success [%]")
        ax.set_title(f"{reference} · {condition}", fontsize=9)
    return _finish(fig, axes, len(columns), "lower left", path,
                   "Survival: episodes that end within 0.2 m of the goal without falling "
                   "(tick: the lower end of the 95 % Wilson interval)")  # fmt: skip
