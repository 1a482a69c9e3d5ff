"""Statistics of the benchmark's cells: means with 95 % bootstrap intervals, success rates with
their 95 % intervals, and paired (same seed, same perturbation) differences between controllers.

Intervals of means are scipy's bootstrap (`scipy.stats.bootstrap`, BCa, 9,999 resamples, a fixed
seed so that a table is reproducible). A cell whose values are all equal has a zero-width
interval; one with fewer than 2 values has none (NaN). A success rate's interval is Wilson's score
interval (`scipy.stats.binomtest`): a bootstrap of 20 successes out of 20 would read [1, 1], while
Wilson's says what 20 seeds can tell, [0.84, 1].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy import stats

CONFIDENCE = 0.95
RESAMPLES = 9999
_SEED = 0


@dataclass(frozen=True)
class Estimate:
    """A mean and its 95 % bootstrap interval over `n` values."""

    mean: float
    low: float
    high: float
    n: int

    @property
    def excludes_zero(self) -> bool:
        return bool(self.n >= 2 and (self.low > 0 or self.high < 0))

    def format(self, digits: int = 3) -> str:
        if self.n == 0:
            return "—"
        if not np.isfinite(self.low):
            return f"{self.mean:.{digits}f}"
        return f"{self.mean:.{digits}f} [{self.low:.{digits}f}, {self.high:.{digits}f}]"


def mean_ci(values) -> Estimate:
    """The mean of `values` with its 95 % bootstrap (BCa) interval."""
    x = np.asarray(values, dtype=float)
    x = x[np.isfinite(x)]
    n = len(x)
    if n == 0:
        return Estimate(float("nan"), float("nan"), float("nan"), 0)
    mean = float(x.mean())
    if n < 2:
        return Estimate(mean, float("nan"), float("nan"), n)
    if np.ptp(x) == 0:
        return Estimate(mean, mean, mean, n)
    res = stats.bootstrap(
        (x,),
        np.mean,
        confidence_level=CONFIDENCE,
        n_resamples=RESAMPLES,
        method="BCa",
        rng=np.random.default_rng(_SEED),
    )
    low, high = float(res.confidence_interval.low), float(res.confidence_interval.high)
    if not (np.isfinite(low) and np.isfinite(high)):  # BCa degenerates on near-constant samples
        res = stats.bootstrap(
            (x,), np.mean, confidence_level=CONFIDENCE, n_resamples=RESAMPLES, method="percentile",
            rng=np.random.default_rng(_SEED),
        )  # fmt: skip
        low, high = float(res.confidence_interval.low), float(res.confidence_interval.high)
    return Estimate(mean, low, high, n)


def rate_ci(successes: int, n: int) -> tuple[float, float]:
    """The 95 % Wilson score interval of a success rate of `successes` out of `n` (NaN for n = 0)."""
    if n == 0:
        return float("nan"), float("nan")
    ci = stats.binomtest(int(successes), int(n)).proportion_ci(confidence_level=CONFIDENCE, method="wilson")
    return float(ci.low), float(ci.high)


CELL = ["scenario", "controller", "reference", "condition"]


def cell_summary(df: pd.DataFrame) -> pd.DataFrame:
    """One row per (scenario, controller, reference, condition) of the ``ok`` episodes: n, mean
    tracking error [m] with its interval, success rate with its interval (`rate_ci`), fall rate."""
    ok = df[df["status"] == "ok"]
    rows = []
    for key, part in ok.groupby(CELL, sort=False):
        est = mean_ci(part["tracking_error_m"])
        success = part["success"].astype(bool)
        low, high = rate_ci(int(success.sum()), len(success))
        rows.append(
            {
                **dict(zip(CELL, key, strict=True)),
                "n": est.n,
                "error_mean_m": est.mean,
                "error_ci_low_m": est.low,
                "error_ci_high_m": est.high,
                "success_rate": float(success.mean()),
                "success_ci_low": low,
                "success_ci_high": high,
                "fall_rate": float(part["fell"].astype(bool).mean()),
            }
        )
    return pd.DataFrame(rows)


def paired_differences(df: pd.DataFrame, baseline: str) -> pd.DataFrame:
    """Per (scenario, controller, reference, condition), the mean over seeds of the controller's
    tracking error minus `baseline`'s on the same seed, with its interval (negative: the
    controller tracks better). Only seeds both ran enter."""
    ok = df[df["status"] == "ok"]
    base = ok[ok["controller"] == baseline].set_index(["scenario", "reference", "condition", "seed"])
    rows = []
    for key, part in ok[ok["controller"] != baseline].groupby(CELL, sort=False):
        scenario, _, reference, condition = key
        idx = pd.MultiIndex.from_arrays(
            [[scenario] * len(part), [reference] * len(part), [condition] * len(part), part["seed"]]
        )
        paired = base.reindex(idx)["tracking_error_m"].to_numpy(dtype=float)
        diff = part["tracking_error_m"].to_numpy(dtype=float) - paired
        est = mean_ci(diff)
        rows.append(
            {
                **dict(zip(CELL, key, strict=True)),
                "baseline": baseline,
                "n_pairs": est.n,
                "diff_mean_m": est.mean,
                "diff_ci_low_m": est.low,
                "diff_ci_high_m": est.high,
                "better": est.excludes_zero and est.mean < 0,
                "worse": est.excludes_zero and est.mean > 0,
            }
        )
    return pd.DataFrame(rows)
