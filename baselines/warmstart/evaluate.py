"""Held-out evaluation: IPOPT from the heuristic initialization vs the learned guess (the
network's decision vector with multipliers from the model's memory, `WarmStartModel`) vs the
nearest training sample's solution and multipliers (in standardized parameters; the
"memory of motion" baseline) vs the same moved to first order along its stored derivatives
(`tangent`), and the learned decision vector alone; each result re-checked on the fine grid.
The primal-dual guesses start IPOPT in its warm-start mode (`planners.to.solver.WARM_START_OPTIONS`).

Each test sample is one task (`baselines.executor`); its solves run in the same worker,
after one untimed solve that sets up IPOPT for the family's NLP, so that no initialization pays
the setup.
"""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np
import pandas as pd

from baselines.executor import execute
from baselines.warmstart.dataset import Dataset, load
from baselines.warmstart.families import family
from baselines.warmstart.model import WarmStartModel

INITS = ("heuristic", "learned", "nearest", "tangent", "learned_primal")


def _nearest_index(train: Dataset, params: np.ndarray) -> int:
    scale = train.params.std(0) + 1e-9
    return int(np.argmin(np.linalg.norm((train.params - params) / scale, axis=1)))


def nearest(train: Dataset, params: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(w, lam_g, lam_x) of the training sample nearest to `params` (standardized distance)."""
    i = _nearest_index(train, params)
    return train.w[i], train.lam_g[i], train.lam_x[i]


def tangent(train: Dataset, params: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The nearest training sample's (w, lam_g, lam_x) moved to `params` to first order, along
    its stored derivatives (`planners.to.solver.goal_sensitivity`): the memory of motion with
    a tangential predictor."""
    i = _nearest_index(train, params)
    dp = np.asarray(params, float) - train.params[i]
    return (
        train.w[i] + train.dw_dp[i] @ dp,
        train.lam_g[i] + train.dlam_g_dp[i] @ dp,
        train.lam_x[i] + train.dlam_x_dp[i] @ dp,
    )


def initializations(model: WarmStartModel, train: Dataset, params: np.ndarray) -> tuple[dict, dict]:
    """The initial guesses for `params`, each None (the heuristic) or (w, lam_g, lam_x) (lam None:
    a primal guess only), and whether each fell back to the heuristic (the learned ones do on
    non-finite or out-of-range output). `learned_primal` is the learned decision vector without
    its multipliers: what the multipliers add."""
    learned = model.predict_warm_start(params)
    inits = {
        "heuristic": None,
        "learned": learned,
        "nearest": nearest(train, params),
        "tangent": tangent(train, params),
        "learned_primal": None if learned is None else (learned[0], None, None),
    }
    if not train.sensitivity_ok.any():  # a dataset generated without derivatives: no tangent
        del inits["tangent"]
    return inits, {name: name.startswith("learned") and learned is None for name in inits}


def evaluate_sample(index: int, family_name: str, data_root: str, checkpoint: str) -> list[dict]:
    from planners.to.feasibility import feasibility_report, passes
    from planners.to.solver import plan
    from wl_envs.errors import PlanningError

    fam = family(family_name)
    params = fam.sample(index)
    scenario = fam.scenario(params)
    train = load(family_name, Path(data_root)).part("train")
    inits, fallback = initializations(WarmStartModel.load(checkpoint), train, params)
    try:
        plan(scenario)  # untimed: sets up IPOPT for this structure in this worker
    except PlanningError:
        pass
    rows = []
    for name in (n for n in INITS if n in inits):
        guess = inits[name]
        row = {"family": family_name, "index": index, "init": name, "fallback": fallback[name]}
        w, lam_g, lam_x = guess if guess is not None else (None, None, None)
        # the heuristic on the member's own schedule (what the planner does without a family);
        # the other starts on the family's (a pinned family's: its base's)
        schedule = None if guess is None else fam.schedule()
        try:
            result = plan(scenario, initial_guess=w, multipliers=None if lam_g is None else (lam_g, lam_x),
                          schedule=schedule)  # fmt: skip
            ok = passes(feasibility_report(result, 0.01))
            row.update(success=ok, solver_success=True, iterations=result.stats["iterations"],
                       time_s=result.stats["solve_time_s"])  # fmt: skip
        except PlanningError as e:
            row.update(success=False, solver_success=False, iterations=e.stats.get("iterations", np.nan),
                       time_s=e.stats.get("solve_time_s", np.nan))  # fmt: skip
        rows.append(row)
    return rows


def evaluate(
    family_names, data_root: Path, checkpoints: dict, workers: int = 1, backend: str = "process", progress=None
):
    """Per-sample rows for every test sample of each family (a DataFrame)."""
    rows: list[dict] = []

    def done(result):
        rows.extend(result)
        if progress:
            progress(result)

    for name in family_names:
        test = load(name, data_root).part("test")
        fn = functools.partial(
            evaluate_sample, family_name=name, data_root=str(data_root), checkpoint=str(checkpoints[name])
        )
        execute(fn, [int(i) for i in test.index], done, backend, workers)
    return pd.DataFrame(rows).sort_values(["family", "index", "init"], ignore_index=True)


def summarize(samples: pd.DataFrame, by_family: bool = False) -> pd.DataFrame:
    """One row per initialization (and family): n, success_rate (solved and passing the
    fine-grid check), iterations_median, time_s_median, and the iteration ratio to the heuristic."""
    keys = ["family", "init"] if by_family else ["init"]
    out = (
        samples.groupby(keys, sort=False)
        .agg(
            n=("success", "size"),
            success_rate=("success", "mean"),
            iterations_median=("iterations", "median"),
            time_s_median=("time_s", "median"),
            fallbacks=("fallback", "sum"),
        )
        .reset_index()
    )
    heur = out[out["init"] == "heuristic"].set_index(keys[:-1] or None) if by_family else None
    if by_family:
        out["iterations_ratio_vs_heuristic"] = [
            heur.loc[f, "iterations_median"] / it for f, it in zip(out["family"], out["iterations_median"], strict=True)
        ]
    else:
        h = float(out.loc[out["init"] == "heuristic", "iterations_median"].iloc[0])
        out["iterations_ratio_vs_heuristic"] = h / out["iterations_median"]
    order = {n: i for i, n in enumerate(INITS)}
    return out.sort_values(keys, key=lambda c: c.map(order) if c.name == "init" else c, ignore_index=True)
