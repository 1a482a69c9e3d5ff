"""The warm-start dataset: TO solutions of a family's randomized members.

One sample per file, ``DIR/<family>/<index>.npz`` (written atomically; a rerun skips what exists):
``params`` (3,), ``w`` (the solution's decision vector, or IPOPT's last iterate when it failed),
``lam_g`` and ``lam_x`` (its constraint and bound multipliers; empty when it failed),
``success`` (solved and passing the fine-grid check), ``iterations``, ``solve_time_s``, ``status``,
``initial_guess`` (the start of the plan kept), the derivatives of the solution and
its multipliers with respect to the parameters (``dw_dp`` (nw, 3), ``dlam_g_dp``, ``dlam_x_dp``,
float32, from `planners.to.solver.goal_sensitivity`; ``sensitivity_ok`` False and zeros where a
re-solve failed), and the solution's Trajectory arrays (``traj_*``). Splits follow the sample index
(`families.split_of`).
"""

from __future__ import annotations

import dataclasses
import functools
import logging
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

from baselines.executor import execute
from baselines.warmstart.families import PARAMS, Family, family, split_of
from wl_envs.errors import ConfigError, PlanningError
from wl_envs.files import atomic_savez
from wl_envs.trajectory import ARRAY_SHAPES

log = logging.getLogger("baselines.warmstart")

DATASET_CPU_TIME_S = 600.0
"""IPOPT's CPU-time cap for a dataset solve [s]: 10x the planner's, so that the iteration cap ends
a solve, whatever the machine's speed."""

# stored derivative -> the key of `planners.to.solver.goal_sensitivity`'s result
SENSITIVITY_KEYS = {"dw_dp": "w", "dlam_g_dp": "lam_g", "dlam_x_dp": "lam_x"}


def solve_sample(index: int, family_name: str, out: str, sensitivities: bool = True) -> dict:
    """Solve sample `index` of the family as the on-demand planner does without a learned start
    (`planners.to.solver.plan_with_fallback`: from the heuristic initialization, else from the
    shipped plans; ``initial_guess`` says which), a member of a pinned-schedule family on its
    base's schedule from the base's solution (`_solve_pinned`), and store it; with
    `sensitivities` False, without the goal derivatives (zeros, ``sensitivity_ok`` False: the
    `tangent` baseline is then not evaluated), which cost 6-7 warm re-solves (~40 % more time)."""
    from planners.to.formulation import TOConfig
    from planners.to.solver import GOAL_PARAMS, goal_sensitivity, plan_with_fallback

    assert PARAMS == GOAL_PARAMS  # the family's parameters are the goal's

    fam = family(family_name)
    params = fam.sample(index)
    scenario = fam.scenario(params)
    row = {"index": index, "family": family_name}
    try:
        # the heuristic start, else the shipped plans' (a gap or a stair the heuristic misses),
        # never a learned one: the dataset is what the learned start is trained on; bounded by
        # the iteration cap, not by CPU time (a loaded machine stopped Gap members at 60 s)
        config = dataclasses.replace(TOConfig(), max_cpu_time=DATASET_CPU_TIME_S)
        if fam.pinned_schedule:
            result = _solve_pinned(fam, scenario, config)
        else:
            result = plan_with_fallback(scenario, config=config, learned=False)
        w, stats, traj = result.w, result.stats, result.trajectory
        arrays = {f"traj_{k}": getattr(traj, k) for k in ARRAY_SHAPES}
        arrays.update(lam_g=result.lam_g, lam_x=result.lam_x, sensitivity_ok=sensitivities)
        zero = np.zeros((result.w.size, 3))
        sens = {"w": zero, "lam_g": np.zeros((result.lam_g.size, 3)), "lam_x": zero}
        try:
            if sensitivities:
                sens = goal_sensitivity(result)
        except PlanningError:
            arrays["sensitivity_ok"] = False
        arrays.update({key: sens[name].astype(np.float32) for key, name in SENSITIVITY_KEYS.items()})
    except PlanningError as e:  # IPOPT failed, or its plan failed the fine-grid check: not a sample
        w, arrays = e.last_iterate, {"lam_g": np.zeros(0), "lam_x": np.zeros(0)}
        stats = {**e.stats, "success": False, "status": str(e.stats.get("status") or e.status or "")}
    atomic_savez(
        Path(out) / family_name / f"{index}.npz",
        params=params,
        w=np.asarray(w, float),
        success=bool(stats.get("success", False)),
        iterations=int(stats.get("iterations", -1)),
        solve_time_s=float(stats.get("solve_time_s", np.nan)),
        status=str(stats.get("status", "")),
        initial_guess=str(stats.get("initial_guess", "heuristic")),
        **arrays,
    )
    row.update(success=bool(stats.get("success", False)), iterations=int(stats.get("iterations", -1)))
    return row


_BASE_SOLUTIONS: dict = {}


def base_solution(family_name: str, config):
    """The pinned family's base scenario solved on its own schedule, once per process and config:
    from the heuristic start, else from its shipped plan sampled on that schedule; its layout is
    every member's (`Family.schedule`). Raises the last `PlanningError`."""
    key = (family_name, repr(config))
    if key not in _BASE_SOLUTIONS:
        _BASE_SOLUTIONS[key] = _solve_base(family(family_name), config)
    return _BASE_SOLUTIONS[key]


def _solve_base(fam: Family, config):
    from planners.to.solver import plan
    from wl_envs.reference import nearest_shipped_reference
    from wl_envs.scenarios import SCENARIOS

    scenario = SCENARIOS[fam.base]
    try:
        return plan(scenario, config=config, schedule=fam.schedule())
    except PlanningError as e:
        shipped = nearest_shipped_reference(scenario, config.source)
        if shipped is None:
            raise
        log.warning("%s from the heuristic start: %s; from its shipped plan", scenario.name, e.status)
        return plan(scenario, config=config, schedule=fam.schedule(), initial_guess=shipped[1])


def _solve_pinned(fam: Family, scenario, config):
    """A member of a pinned-schedule family on the base's schedule: from the base's solution and its
    multipliers (a primal-dual warm start; the members are the base with its goal moved by
    centimetres), else from the heuristic start on that schedule. Raises the last `PlanningError`."""
    from planners.to.solver import plan

    base = base_solution(fam.name, config)
    schedule = fam.schedule()
    starts = (
        (f"base:{fam.base}", {"initial_guess": base.w, "multipliers": (base.lam_g, base.lam_x)}),
        ("heuristic", {}),
    )
    error = None
    for label, kwargs in starts:
        try:
            result = plan(scenario, config=config, schedule=schedule, **kwargs)
        except PlanningError as e:
            log.warning("%s from %s: %s", scenario.name, label, e.status)
            error = e
            continue
        result.stats["initial_guess"] = label
        return result
    raise error


def generate(
    family_name: str,
    n: int,
    out: Path,
    backend: str = "process",
    workers: int = 1,
    progress=None,
    sensitivities: bool = True,
) -> int:
    """Solve samples 0 .. n-1 that are not stored yet; returns how many were solved now."""
    fam: Family = family(family_name)
    todo = [i for i in range(n) if not (Path(out) / fam.name / f"{i}.npz").exists()]
    fn = functools.partial(solve_sample, family_name=fam.name, out=str(out), sensitivities=sensitivities)
    execute(fn, todo, progress or (lambda r: None), backend, workers)
    return len(todo)


@dataclass
class Dataset:
    """Arrays of the stored samples of one family (successful solves only).

    Attributes: index (n,), params (n, 3), w (n, nw), lam_g (n, ng), lam_x (n, nw),
    iterations (n,), solve_time_s (n,), split (n,) of "train" / "val" / "test", and the
    derivatives with respect to the parameters dw_dp (n, nw, 3), dlam_g_dp (n, ng, 3),
    dlam_x_dp (n, nw, 3) (zeros where `sensitivity_ok` (n,) is False).
    """

    family: str
    index: np.ndarray
    params: np.ndarray
    w: np.ndarray
    lam_g: np.ndarray
    lam_x: np.ndarray
    iterations: np.ndarray
    solve_time_s: np.ndarray
    split: np.ndarray
    dw_dp: np.ndarray
    dlam_g_dp: np.ndarray
    dlam_x_dp: np.ndarray
    sensitivity_ok: np.ndarray

    def _arrays(self) -> list[str]:
        return [f.name for f in fields(self) if f.name != "family"]

    def subset(self, mask: np.ndarray) -> Dataset:
        """The samples where `mask` (n,) is True."""
        return Dataset(self.family, *(getattr(self, k)[mask] for k in self._arrays()))

    def part(self, name: str) -> Dataset:
        return self.subset(self.split == name)

    def __len__(self) -> int:
        return len(self.index)

    @staticmethod
    def concat(*parts: Dataset) -> Dataset:
        keys = parts[0]._arrays()
        return Dataset(parts[0].family, *(np.concatenate([getattr(p, k) for p in parts]) for k in keys))


def load(family_name: str, root: Path) -> Dataset:
    """The successful samples stored under ``root/<family>/`` (an empty Dataset when none) of
    the layout a learned start predicts, the heuristic start's: a plan from a shipped start
    solves an NLP whose schedule comes from that plan's contact flags, of another size on the
    SlopeTrot (1,720 or 1,672 variables against 1,612), and is left out, logged.
    Raises `ConfigError` for a sample stored before the sensitivities were (regenerate it)."""
    files = sorted((Path(root) / family_name).glob("*.npz"), key=lambda p: int(p.stem))
    sizes = {}
    for p in files:
        with np.load(p) as z:
            if bool(z["success"]):
                sizes[p] = (int(z["w"].size), str(z["initial_guess"]) if "initial_guess" in z else "heuristic")
    heuristic = {n for n, start in sizes.values() if start == "heuristic"}
    layout = max(heuristic or {n for n, _ in sizes.values()} or {0})
    dropped = [p for p, (n, _) in sizes.items() if n != layout]
    if dropped:
        log.info("%s: %d of %d solved samples have another layout than the heuristic start's %d variables "
                 "(solved from a shipped plan): left out", family_name, len(dropped), len(sizes), layout)  # fmt: skip
    rows = []
    for p in files:
        if p not in sizes or p in dropped:
            continue
        with np.load(p) as z:
            if "dw_dp" not in z:
                raise ConfigError(
                    f"{p} has no sensitivities (a dataset from before they were stored): delete it, or the "
                    f"folder, and run `wl-warmstart generate` again"
                )
            rows.append(
                (int(p.stem), z["params"], z["w"], z["lam_g"], z["lam_x"], int(z["iterations"]),
                 float(z["solve_time_s"]), *(z[k].astype(float) for k in SENSITIVITY_KEYS),
                 bool(z["sensitivity_ok"]))
            )  # fmt: skip
    if not rows:
        empty = np.zeros(0)
        return Dataset(family_name, empty.astype(int), np.zeros((0, 3)), *(np.zeros((0, 0)),) * 3, empty, empty,
                       empty.astype(str), *(np.zeros((0, 0, 3)),) * 3, empty.astype(bool))  # fmt: skip
    index = np.array([r[0] for r in rows])
    columns = [np.stack([r[k] for r in rows]) for k in range(1, 5)]
    return Dataset(
        family_name,
        index,
        *columns,
        np.array([r[5] for r in rows]),
        np.array([r[6] for r in rows]),
        np.array([split_of(i) for i in index]),
        *(np.stack([r[k] for r in rows]) for k in (7, 8, 9)),
        np.array([r[10] for r in rows]),
    )
