"""Build the benchmark's tasks, run the missing ones, and write the tables: the one path behind
`wl-bench` and the Python API (`evaluate`)."""

from __future__ import annotations

import functools
import json
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

import pandas as pd
from tqdm import tqdm

import wl_envs
from baselines.bench.conditions import CONDITIONS, REFERENCES, task_reference
from baselines.bench.controllers import action_mode, resolve, spec_of, split_spec, supports
from baselines.bench.episode import RESET_NOISE, Task, run_task
from baselines.bench.records import frame, scan, write_episodes
from baselines.bench.tables import actuation_table, timing_table, tracking_table
from baselines.executor import execute
from wl_envs.errors import ConfigError, UnknownNameError
from wl_envs.files import atomic_write
from wl_envs.scenarios import canonical_spec, split_specs


@dataclass(frozen=True)
class Block:
    """A product of reference qualities x conditions x seeds 0 .. seeds-1 (a preset is a union)."""

    references: tuple[str, ...]
    conditions: tuple[str, ...]
    seeds: int


ALL_CONDITIONS = tuple(CONDITIONS)
PRESETS: dict[str, tuple[Block, ...]] = {
    # a few minutes on 2 cores: the main view's cells, one seed
    "quick": (Block(("to", "relaxed"), ("nominal", "hardware"), 1),),
    # the main view and the kinematic references with 10 seeds nominal and 20 under `hardware`
    # (its draws of friction, payload, actuators, delay and estimator make a 10-seed survival
    # cell move by a seed's draw), every other condition on the TO's references with 10
    "full": (
        Block(("to", "relaxed", "kinematic"), ("nominal",), 10),
        Block(("to", "relaxed", "kinematic"), ("hardware",), 20),
        Block(("to",), tuple(c for c in ALL_CONDITIONS if c not in ("nominal", "hardware")), 10),
    ),
}


def parse_names(value: str | Iterable[str], valid, kind: str) -> list[str]:
    """A comma list (or 'all') checked against `valid`: no empty list, no duplicates."""
    if isinstance(value, str):
        names = list(valid) if value.strip() == "all" else [v.strip() for v in value.split(",") if v.strip()]
    else:
        names = list(value)
    if not names:
        raise ConfigError(f"no {kind} given; valid {kind}s are: {', '.join(valid)} (or 'all')")
    for n in names:
        if n not in valid:
            raise UnknownNameError(kind, n, valid)
    duplicates = sorted({n for n in names if names.count(n) > 1})
    if duplicates:
        raise ConfigError(f"{kind} listed twice: {', '.join(duplicates)}")
    return names


def parse_scenarios(value: str | Iterable[str]) -> list[str]:
    """Scenario specs (a comma list, 'all', or an iterable; `wl_envs.scenarios.split_specs`), each
    validated and written in its canonical form (`canonical_spec`): the rows' ``scenario``."""
    if isinstance(value, str):
        value = list(wl_envs.SCENARIOS) if value.strip() == "all" else split_specs(value)
    names = [canonical_spec(s) for s in value]
    if not names:
        raise ConfigError(f"no scenario given; valid scenarios are: {', '.join(wl_envs.SCENARIOS)} (or 'all')")
    duplicates = sorted({n for n in names if names.count(n) > 1})
    if duplicates:
        raise ConfigError(f"scenario listed twice: {', '.join(duplicates)}")
    return names


def parse_controllers(specs: Iterable[str | Callable]) -> list[tuple[str, str]]:
    """``(name, target)`` per controller spec or module-level factory; names must be unique."""
    out = []
    for spec in specs:
        name, target = split_spec(spec) if isinstance(spec, str) else (spec.__name__, spec_of(spec))
        resolve(target)  # an unimportable factory fails here, before any episode runs
        out.append((name, target))
    names = [n for n, _ in out]
    duplicates = sorted({n for n in names if names.count(n) > 1})
    if not out:
        raise ConfigError("no controller given")
    if duplicates:
        raise ConfigError(
            f"controller name listed twice: {', '.join(duplicates)} (rename one with name=module:factory)"
        )
    return out


def make_tasks(scenarios: list[str], controllers: list[tuple[str, str]], blocks: Iterable[Block]) -> list[Task]:
    """Every task of the blocks, conditions first (so a partial run covers every scenario), in a
    fixed order; cells a condition or controller does not cover are left out."""
    tasks, seen = [], set()
    for block in blocks:
        for condition in block.conditions:
            for reference in block.references:
                if reference not in CONDITIONS[condition].references:
                    continue
                for name, target in controllers:
                    if action_mode(target) not in CONDITIONS[condition].action_modes:
                        continue
                    for scenario in scenarios:
                        if not supports(target, scenario, reference):
                            continue
                        for seed in range(block.seeds):
                            task = Task(scenario, name, reference, condition, seed, target)
                            if task.key not in seen:
                                seen.add(task.key)
                                tasks.append(task)
    return tasks


def write_tables(df: pd.DataFrame, out: Path, metadata: dict | None = None) -> str:
    """episodes.csv/.parquet, tracking_table.md, cells.csv, paired_differences.csv, timing_table.md,
    actuation_table.md, run.json, and the summary figures; returns the tracking table."""
    from baselines.bench.controllers import BASELINE
    from baselines.bench.stats import cell_summary, paired_differences

    write_episodes(df, out)
    table = tracking_table(df)
    atomic_write(out / "tracking_table.md", table)
    atomic_write(out / "timing_table.md", timing_table(df))
    atomic_write(out / "actuation_table.md", actuation_table(df))
    cells = cell_summary(df)
    atomic_write(out / "cells.csv", cells.to_csv(index=False, float_format="%.6g"))
    diffs = paired_differences(df, BASELINE)
    atomic_write(out / "paired_differences.csv", diffs.to_csv(index=False, float_format="%.6g"))
    if metadata is not None:
        atomic_write(out / "run.json", json.dumps(metadata, indent=2) + "\n")
    if not cells.empty:
        from baselines.bench.figures import plot_paired_differences, plot_survival

        plot_survival(cells, out / "figures" / "survival.png")
        if not diffs.empty:
            plot_paired_differences(diffs, out / "figures" / "paired_differences.png")
    return table


def prepare_references(tasks: Iterable[Task], quiet: bool = False) -> None:
    """Find or plan, once and here, the TO references of the custom scenarios among `tasks`
    (`wl_envs.reference.resolve_reference` caches them on disk; every worker then loads them
    instead of planning the same one). Raises `PlanningError` when one cannot be planned, before
    any episode runs."""
    from wl_envs.robot.params import default_robot_params

    seen = set()
    for task in tasks:
        condition = CONDITIONS[task.condition]
        key = (task.scenario, task.reference, condition.reference_variant)
        if ":" not in task.scenario or task.reference == "kinematic" or key in seen:
            continue
        seen.add(key)
        if not quiet:
            print(f"wl-bench: the {task.reference} reference of {task.scenario} ({condition.reference_variant})")
        task_reference(task.scenario, task.reference, condition, default_robot_params())


def run(
    tasks: list[Task],
    out: Path,
    *,
    workers: int = 1,
    backend: str = "process",
    address: str | None = None,
    figures: bool = True,
    videos: bool = False,
    fresh: bool = False,
    reset_noise_scale: float = RESET_NOISE,
    quiet: bool = False,
) -> tuple[pd.DataFrame, list[dict]]:
    """Run the `tasks` not yet recorded in ``out/episodes`` and write the tables over every
    trusted row there. Returns (all rows, the rows of tasks that failed in this run)."""
    from baselines.bench.metadata import run_metadata

    episodes = out / "episodes"
    episodes.mkdir(parents=True, exist_ok=True)
    if fresh:
        for p in episodes.glob("*.json"):
            p.unlink()
    rows, problems = scan(episodes)
    for message in problems:
        print(f"wl-bench: {message}")
    todo = [t for t in tasks if rows.get(t.key, {}).get("status") != "ok"]
    if not quiet:
        print(f"wl-bench: {len(todo)} episodes to run, {len(tasks) - len(todo)} already recorded in {episodes}")
    prepare_references(todo, quiet)
    failed: list[dict] = []
    bar = tqdm(total=len(todo), unit="episode", disable=quiet or not todo)
    last_write = [time.monotonic()]

    def on_done(row: dict) -> None:
        rows["__".join(str(row[k]) for k in ("scenario", "controller", "reference", "condition", "seed"))] = row
        if row["status"] != "ok":
            failed.append(row)
            tqdm.write(f"{row['scenario']}/{row['controller']}/{row['reference']}/{row['condition']}/{row['seed']}: "
                       f"{row['error']}")  # fmt: skip
        if time.monotonic() - last_write[0] > 30:  # the csv follows the run; the episode files are the truth
            write_episodes(frame(rows), out)
            last_write[0] = time.monotonic()
        bar.set_postfix_str(f"{row['scenario']}/{row['controller']}/{row['reference']}/{row['condition']}")
        bar.update()

    work = functools.partial(
        run_task, out=str(out), figures=figures, videos=videos, reset_noise_scale=reset_noise_scale
    )
    try:
        execute(work, todo, on_done, backend, workers, address)
    finally:
        bar.close()
        # from disk: a worker may have written an episode whose result never reached us (Ctrl-C)
        df = frame(scan(episodes)[0])
        write_tables(df, out, {**run_metadata(), "tasks": len(tasks), "reset_noise_scale": reset_noise_scale})
    return df, failed


def evaluate(
    controllers: Iterable[str | Callable] = ("expert", "wbc_only"),
    scenarios: str | Iterable[str] = "all",
    references: str | Iterable[str] = ("to",),
    conditions: str | Iterable[str] = ("nominal",),
    seeds: int = 1,
    out: str | Path = "runs/bench",
    **kwargs,
) -> pd.DataFrame:
    """Score `controllers` on the benchmark from Python; returns every row in ``out``.

    Each controller is a built-in name, a ``module:factory`` spec, a ``name=module:factory``
    spec, or a module-level factory ``env -> policy`` (the policy offers ``predict`` and
    ``reset``). Keyword arguments go to `run` (``workers``, ``figures``, ``videos``, ...). The
    tables in ``out`` hold the built-in rows you ran beside yours::

        from baselines.bench import evaluate
        df = evaluate(["expert", "wbc_only", "mypkg.policies:make_policy"], scenarios="Drive,TrotForward",
                      references="to,relaxed", conditions="nominal,hardware", seeds=5)
    """
    if seeds < 1:
        raise ConfigError(f"seeds must be >= 1, got {seeds}")
    block = Block(
        tuple(parse_names(references, REFERENCES, "reference")),
        tuple(parse_names(conditions, CONDITIONS, "condition")),
        int(seeds),
    )
    tasks = make_tasks(parse_scenarios(scenarios), parse_controllers(controllers), [block])
    df, _ = run(tasks, Path(out), **{"figures": False, **kwargs})
    return df
