"""The warm-start dataset: TO solutions of a family's randomized members.

One sample per file, ``DIR/<family>/<index>.npz`` (written atomically; a rerun skips what exists):
``params`` (3,), ``w`` (the solution's decision vector, or IPOPT's last iterate when it failed),
``success``, ``iterations``, ``solve_time_s``, ``status``, and the solution's Trajectory arrays
(``traj_*``). Splits follow the sample index (`families.split_of`).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from baselines.executor import execute
from baselines.warmstart.families import Family, family, split_of
from wl_envs.errors import PlanningError
from wl_envs.files import atomic_savez
from wl_envs.trajectory import ARRAY_SHAPES


def solve_sample(index: int, family_name: str, out: str) -> dict:
    """Solve sample `index` of the family from the heuristic initialization and store it."""
    from planners.to.solver import plan

    fam = family(family_name)
    params = fam.sample(index)
    scenario = fam.scenario(params)
    row = {"index": index, "family": family_name}
    try:
        result = plan(scenario)
        w, stats, traj = result.w, result.stats, result.trajectory
        arrays = {f"traj_{k}": getattr(traj, k) for k in ARRAY_SHAPES}
    except PlanningError as e:
        w, stats, arrays = e.last_iterate, e.stats, {}
    atomic_savez(
        Path(out) / family_name / f"{index}.npz",
        params=params,
        w=np.asarray(w, float),
        success=bool(stats.get("success", False)),
        iterations=int(stats.get("iterations", -1)),
        solve_time_s=float(stats.get("solve_time_s", np.nan)),
        status=str(stats.get("status", "")),
        **arrays,
    )
    row.update(success=bool(stats.get("success", False)), iterations=int(stats.get("iterations", -1)))
    return row


def generate(family_name: str, n: int, out: Path, backend: str = "process", workers: int = 1, progress=None) -> int:
    """Solve samples 0 .. n-1 that are not stored yet; returns how many were solved now."""
    fam: Family = family(family_name)
    todo = [i for i in range(n) if not (Path(out) / fam.name / f"{i}.npz").exists()]
    execute(functools.partial(solve_sample, family_name=fam.name, out=str(out)), todo, progress or (lambda r: None),
            backend, workers)  # fmt: skip
    return len(todo)


@dataclass
class Dataset:
    """Arrays of the stored samples of one family (successful solves only).

    Attributes: index (n,), params (n, 3), w (n, nw), iterations (n,), solve_time_s (n,),
    split (n,) of "train" / "val" / "test".
    """

    family: str
    index: np.ndarray
    params: np.ndarray
    w: np.ndarray
    iterations: np.ndarray
    solve_time_s: np.ndarray
    split: np.ndarray

    def part(self, name: str) -> Dataset:
        m = self.split == name
        return Dataset(
            self.family, self.index[m], self.params[m], self.w[m], self.iterations[m], self.solve_time_s[m],
            self.split[m],
        )  # fmt: skip

    def __len__(self) -> int:
        return len(self.index)

    @staticmethod
    def concat(*parts: Dataset) -> Dataset:
        return Dataset(
            parts[0].family,
            *(np.concatenate([getattr(p, k) for p in parts]) for k in ("index", "params", "w", "iterations")),
            np.concatenate([p.solve_time_s for p in parts]),
            np.concatenate([p.split for p in parts]),
        )


def load(family_name: str, root: Path) -> Dataset:
    files = sorted((Path(root) / family_name).glob("*.npz"), key=lambda p: int(p.stem))
    rows = []
    for p in files:
        with np.load(p) as z:
            if bool(z["success"]):
                rows.append((int(p.stem), z["params"], z["w"], int(z["iterations"]), float(z["solve_time_s"])))
    if not rows:
        empty = np.zeros(0)
        return Dataset(
            family_name, empty.astype(int), np.zeros((0, 3)), np.zeros((0, 0)), empty, empty, empty.astype(str)
        )
    index = np.array([r[0] for r in rows])
    return Dataset(
        family_name,
        index,
        np.stack([r[1] for r in rows]),
        np.stack([r[2] for r in rows]),
        np.array([r[3] for r in rows]),
        np.array([r[4] for r in rows]),
        np.array([split_of(i) for i in index]),
    )
