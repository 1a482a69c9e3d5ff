"""`wl-bench`: scenarios x controllers x conditions x seeds, every episode scored by the one shared
metric (`wl_envs.metrics.tracking_errors`).

Conditions beyond ``nominal`` reproduce in simulation what the thesis met on hardware
(`CONDITIONS`): the TO planned with half the true mass, a lateral push mid-trajectory, noise on
the state estimate, less friction than planned.

**Nothing lost.** Each episode is a task keyed by ``(scenario, controller, condition, seed)``;
its row is written atomically to ``OUT/episodes/<key>.json`` the moment it finishes, and
``OUT/episodes.csv`` is rebuilt from those files (sorted by key) after every episode. A rerun
with the same ``--out`` skips every finished task, so an interrupted run resumed gives the same
tables as an uninterrupted one; a task that raises is recorded with ``status = "failed"`` and its
error, the others go on, and a rerun retries it. Each task's random seed derives from its key
(scenario, condition, seed: every controller meets the same perturbations), never from the worker.

**Outputs** (``--out``, default ``results/``): ``episodes.csv`` (+ ``episodes.parquet`` with
pyarrow), ``tracking_table.md`` (the thesis's Table 3.1 form, with its values beside ours),
``timing_table.md``, ``run.json`` (versions, CPU, date, git commit), ``figures/`` (one per
scenario, controller and condition, seed 0) and, with ``--videos``, ``videos/`` (GIF per
scenario, the expert, nominal).

**Execution**: a local process pool (``--workers``, BLAS/OpenMP threads pinned to 1 per worker),
``--workers 1`` in-process, or ``--backend ray`` (``--address`` for a running cluster).
"""

from __future__ import annotations

import argparse
import functools
import io
import json
import os
import platform
import subprocess
import sys
import time
import traceback
import zlib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
from tqdm import tqdm

import wl_envs
from baselines.executor import execute
from controllers.policy import rollout
from wl_envs.errors import UnknownNameError
from wl_envs.files import atomic_write

KEY = ["scenario", "controller", "condition", "seed"]


# -- controllers ---------------------------------------------------------------------------------
def _wbc_only(env):
    from baselines.wbc_only import WbcOnlyPolicy

    return WbcOnlyPolicy(env)


def _expert(env):
    from controllers.expert import ExpertPolicy

    return ExpertPolicy(env)


def _learned_reference(env):
    from baselines.learned_reference import LearnedReferencePolicy

    return LearnedReferencePolicy(env)


def _learned_reference_supports(scenario: str) -> bool:
    from baselines.learned_reference import supports

    return supports(wl_envs.SCENARIOS[scenario])


CONTROLLERS: dict[str, Callable] = {"expert": _expert, "wbc_only": _wbc_only, "learned_reference": _learned_reference}
# controllers that cover only some scenarios (others are not run, and show "—" in the tables)
SUPPORTS: dict[str, Callable] = {"learned_reference": _learned_reference_supports}


# -- conditions ----------------------------------------------------------------------------------
@dataclass(frozen=True)
class Condition:
    """How an episode's world differs from the plan.

    Attributes:
        name: the condition's name in the tables.
        description: one line for the tables' legend.
        reference_variant: the shipped TO reference set the env tracks (`wl_envs.reference`).
        wrap: ``wrap(env, rng) -> env``, the perturbation as Gymnasium wrappers; `rng` is seeded
            from the task's key.
    """

    name: str
    description: str
    reference_variant: str = "nominal"
    wrap: Callable | None = field(default=None, compare=False)


def _push(env, rng):
    from wl_envs.wrappers import Push

    side = 1.0 if rng.random() < 0.5 else -1.0
    return Push(env, start_s=float(rng.uniform(0.8, 1.4)), duration_s=0.1, force=(0.0, side * 150.0, 0.0))


def _noise(env, rng):
    from wl_envs.wrappers import ObservationNoise

    return ObservationNoise(env)


def _low_friction(env, rng):
    from wl_envs.wrappers import TerrainFriction

    return TerrainFriction(env, mu=0.5)


CONDITIONS: dict[str, Condition] = {
    c.name: c
    for c in (
        Condition("nominal", "the plan's robot and terrain, exact state, no disturbance"),
        Condition("mass_mismatch", "the TO planned with half the true mass (thesis §3.4)", "half_mass"),
        Condition("push", "150 N lateral for 0.1 s (15 N s) at a random time in 0.8-1.4 s, random side", wrap=_push),
        Condition("noise", "Gaussian noise on the state estimate (wl_envs.wrappers.DEFAULT_NOISE)", wrap=_noise),
        Condition("low_friction", "terrain friction 0.5 in simulation, 0.8 in the plan", wrap=_low_friction),
    )
}

# the thesis's Table 3.1 (mean Euclidean base distance [m]): simulation rows with the MPC, the
# WBC-only trot (§3.6), and the hardware rows (planned with half the true mass, §3.4)
THESIS_SIM = {"Gap": 0.0600, "PaceForward": 0.0749, "OverlapWalkCurve": 0.0588, "TrotForward": 0.0717}
THESIS_SIM_WBC_ONLY = {"TrotForward": 0.1308}
THESIS_HARDWARE = {"Gap": 0.0862, "TrotForward": 0.0642, "TrotCurve": 0.1759}


@dataclass(frozen=True)
class Task:
    scenario: str
    controller: str
    condition: str
    seed: int

    @property
    def key(self) -> str:
        return f"{self.scenario}__{self.controller}__{self.condition}__{self.seed}"

    @property
    def env_seed(self) -> int:
        """From the key less the controller: every controller meets the same perturbations."""
        return zlib.crc32(f"{self.scenario}/{self.condition}/{self.seed}".encode())


def make_env(scenario: str, condition: str, seed: int):
    """The env of one episode under `condition` (contact forces logged for the figures)."""
    import gymnasium as gym

    from wl_envs.reference import load_reference_variant
    from wl_envs.robot.params import default_robot_params

    cond = CONDITIONS[condition]
    kwargs: dict = {"log_contact_forces": True}
    if cond.reference_variant != "nominal":
        kwargs["reference"] = load_reference_variant(scenario, default_robot_params(), cond.reference_variant)
    env = gym.make(wl_envs.env_id(scenario), **kwargs)
    if cond.wrap is not None:
        env = cond.wrap(env, np.random.default_rng(seed))
    return env


def run_episode(task: Task, figure_dir: Path | None = None, video_dir: Path | None = None) -> dict:
    """One episode; returns its row."""
    env = make_env(task.scenario, task.condition, task.env_seed)
    t0 = time.perf_counter()
    policy = CONTROLLERS[task.controller](env)
    setup_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    steps, _, info = rollout(env, policy, seed=task.env_seed)
    wall = time.perf_counter() - t0
    base = env.unwrapped
    errors = base.tracking_errors()
    sim_time = steps * base.control_dt
    row = {
        "scenario": task.scenario,
        "controller": task.controller,
        "condition": task.condition,
        "seed": task.seed,
        "status": "ok",
        "error": "",
        "tracking_error_m": errors.position_m,
        "orientation_error_rad": errors.orientation_rad,
        "wheel_error_m": errors.wheel_m,
        "max_error_m": errors.max_position_m,
        "coverage": errors.coverage,
        "success": bool(info.get("is_success", False)),
        "fell": bool(info.get("fell", False)),
        "diverged": bool(info.get("diverged", False)),
        "steps": steps,
        "sim_time_s": sim_time,
        "wall_s": wall,
        "realtime_factor": sim_time / wall if wall > 0 else float("nan"),
        "setup_s": setup_s,
        "reference_source": base.reference.source,
        "reference_mass_kg": float(base.reference.meta["mass"]),
        "mpc_solve_ms_median": float("nan"),
        "mpc_solve_ms_p99": float("nan"),
        **policy.info(),
    }
    if figure_dir is not None:
        from baselines.plots import plot_episode

        title = (
            f"{task.scenario} / {task.controller} / {task.condition} / seed {task.seed}: "
            f"mean base error {100 * errors.position_m:.2f} cm" + (", FELL" if row["fell"] else "")
        )
        plot_episode(base, figure_dir / task.scenario / f"{task.controller}_{task.condition}.png", title)
    if video_dir is not None:
        from baselines.plots import render_video

        render_video(base, video_dir / f"{task.scenario}_{task.controller}_{task.condition}.gif")
    env.close()
    return row


def run_task(task: Task, out: str, figures: bool, videos: bool) -> dict:
    """Run one task and write its row to ``out/episodes/<key>.json``; never raises."""
    out_dir = Path(out)
    want_figure = figures and task.seed == 0
    want_video = videos and task.seed == 0 and task.controller == "expert" and task.condition == "nominal"
    try:
        row = run_episode(
            task, out_dir / "figures" if want_figure else None, out_dir / "videos" if want_video else None
        )
    except Exception as e:  # recorded, the run goes on
        row = {
            "scenario": task.scenario,
            "controller": task.controller,
            "condition": task.condition,
            "seed": task.seed,
            "status": "failed",
            "error": f"{type(e).__name__}: {e} | {traceback.format_exc(limit=3).splitlines()[-3:]}",
        }
    atomic_write(out_dir / "episodes" / f"{task.key}.json", json.dumps(row, default=float) + "\n")
    return row


# -- tables --------------------------------------------------------------------------------------
def load_episodes(out: Path) -> pd.DataFrame:
    """Every recorded episode in ``out/episodes``, sorted by key."""
    rows = [json.loads(p.read_text()) for p in sorted((out / "episodes").glob("*.json"))]
    if not rows:
        return pd.DataFrame(columns=[*KEY, "status"])
    df = pd.DataFrame(rows)
    df["seed"] = df["seed"].astype(int)
    front = [*KEY, "status"]
    return df[front + [c for c in df.columns if c not in front]].sort_values(KEY, ignore_index=True)


def write_episodes(df: pd.DataFrame, out: Path) -> None:
    """``episodes.csv`` (and ``episodes.parquet`` where pyarrow is installed), atomically."""
    atomic_write(out / "episodes.csv", df.to_csv(index=False, float_format="%.6g"))
    try:
        buffer = io.BytesIO()
        df.to_parquet(buffer, index=False)
        atomic_write(out / "episodes.parquet", buffer.getvalue())
    except ImportError:
        pass


def _ordered(values, order):
    return [v for v in order if v in set(values)] + sorted(set(values) - set(order))


def tracking_table(df: pd.DataFrame) -> str:
    """Mean Euclidean base distance [m], mean ± std over seeds, and success rate, per scenario and
    controller, one block per condition, the thesis's values beside."""
    ok = df[df["status"] == "ok"]
    lines = ["# Tracking performance (base): mean Euclidean distance [m]", ""]
    lines.append(
        "Mean ± standard deviation over seeds (success rate: ended within 0.2 m of the goal without "
        "falling). Thesis: Table 3.1 of the source thesis (simulation rows with its MPC; the WBC-only "
        "trot of its §3.6; hardware rows, planned with half the true mass, under `mass_mismatch`)."
    )
    controllers = _ordered(ok["controller"], list(CONTROLLERS))
    for condition in _ordered(ok["condition"], list(CONDITIONS)):
        part = ok[ok["condition"] == condition]
        lines += ["", f"## `{condition}`: {CONDITIONS[condition].description}", ""]
        lines.append("| scenario | " + " | ".join(controllers) + " | thesis |")
        lines.append("|---|" + "---|" * (len(controllers) + 1))
        for scenario in _ordered(part["scenario"], list(wl_envs.SCENARIOS)):
            cells = []
            for c in controllers:
                sel = part[(part["scenario"] == scenario) & (part["controller"] == c)]
                if len(sel) == 0:
                    cells.append("—")
                    continue
                err = sel["tracking_error_m"].astype(float)
                std = err.std(ddof=0)
                cells.append(
                    f"{err.mean():.4f} ± {std:.4f} ({100 * sel['success'].astype(bool).mean():.0f}%, n={len(sel)})"
                )
            thesis = []
            if condition == "nominal":
                if scenario in THESIS_SIM:
                    thesis.append(f"{THESIS_SIM[scenario]:.4f} (MPC)")
                if scenario in THESIS_SIM_WBC_ONLY:
                    thesis.append(f"{THESIS_SIM_WBC_ONLY[scenario]:.4f} (WBC only)")
            if condition == "mass_mismatch" and scenario in THESIS_HARDWARE:
                thesis.append(f"{THESIS_HARDWARE[scenario]:.4f} (hardware)")
            lines.append(f"| {scenario} | " + " | ".join(cells) + f" | {', '.join(thesis) or '—'} |")
    failed = df[df["status"] != "ok"]
    if len(failed):
        lines += ["", f"{len(failed)} task(s) failed: " + ", ".join(failed[KEY].astype(str).agg("/".join, axis=1))]
    return "\n".join(lines) + "\n"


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
    for scenario in _ordered(ok["scenario"], list(wl_envs.SCENARIOS)):
        for c in _ordered(ok["controller"], list(CONTROLLERS)):
            sel = ok[(ok["scenario"] == scenario) & (ok["controller"] == c)]
            if len(sel) == 0:
                continue

            def m(col, sel=sel):
                v = pd.to_numeric(sel[col], errors="coerce") if col in sel else pd.Series([np.nan])
                return float(v.mean())

            mpc = (
                "—"
                if np.isnan(m("mpc_solve_ms_median"))
                else f"{m('mpc_solve_ms_median'):.2f} / {m('mpc_solve_ms_p99'):.2f}"
            )
            lines.append(
                f"| {scenario} | {c} | {len(sel)} | {mpc} "
                f"| {m('wbc_solve_ms_median'):.3f} / {m('wbc_solve_ms_p99'):.3f} "
                f"| {m('wbc_tick_ms_median'):.3f} | {m('realtime_factor'):.2f} |"
            )
    return "\n".join(lines) + "\n"


def run_metadata() -> dict:
    """Versions, CPU, date and git commit of this run."""
    import casadi
    import gymnasium
    import mujoco
    import osqp
    import pinocchio

    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        commit = subprocess.run(
            ["git", "rev-parse", "HEAD"], capture_output=True, text=True, cwd=Path(__file__).parent, check=True
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        commit = "unknown"
    from importlib.metadata import version

    return {
        "versions": {
            "python": platform.python_version(),
            "mujoco": mujoco.__version__,
            "casadi": casadi.__version__,
            "ipopt": "via casadi " + casadi.__version__,
            "pinocchio": pinocchio.__version__,
            "osqp": osqp.__version__,
            "daqp": version("daqp"),
            "gymnasium": gymnasium.__version__,
            "numpy": np.__version__,
            "pandas": pd.__version__,
            "wl_envs": wl_envs.__version__,
        },
        "cpu": cpu,
        "cpu_count": os.cpu_count(),
        "platform": platform.platform(),
        "date": time.strftime("%Y-%m-%d %H:%M:%S %Z"),
        "git_commit": commit,
    }


# -- execution -----------------------------------------------------------------------------------
QUICK = {"conditions": "all", "seeds": 1, "videos": False}
FULL = {"conditions": "all", "seeds": 5, "videos": True}


def _parse_list(value: str, valid, kind: str) -> list[str]:
    names = list(valid) if value == "all" else [v.strip() for v in value.split(",") if v.strip()]
    for n in names:
        if n not in valid:
            raise UnknownNameError(kind, n, valid)
    return names


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="wl-bench",
        description="Run controllers on the wl_envs scenarios under conditions and write the tracking table "
        "(episodes.csv, tracking_table.md, timing_table.md, run.json, figures/). Interrupted runs resume.",
    )
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument("--quick", action="store_true", help="default: every condition, 1 seed, no videos")
    mode.add_argument("--full", action="store_true", help="every condition, 5 seeds, videos (the committed table)")
    parser.add_argument("--scenarios", default="all", help=f"comma list or 'all' ({', '.join(wl_envs.SCENARIOS)})")
    parser.add_argument("--controllers", default="all", help=f"comma list or 'all' ({', '.join(CONTROLLERS)})")
    parser.add_argument("--conditions", default=None, help=f"comma list or 'all' ({', '.join(CONDITIONS)})")
    parser.add_argument("--seeds", type=int, default=None, help="seeds 0 .. N-1 (quick: 1, full: 5)")
    parser.add_argument("--out", type=Path, default=Path("results"), help="output folder (default results/)")
    parser.add_argument("--backend", choices=("process", "ray"), default="process", help="executor (default process)")
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="parallel episodes (default: CPUs)")
    parser.add_argument("--address", default=None, help="Ray cluster address (with --backend ray)")
    parser.add_argument("--fresh", action="store_true", help="discard the episodes already recorded in OUT")
    parser.add_argument("--no-figures", action="store_true", help="skip the per-episode figures")
    parser.add_argument("--videos", action=argparse.BooleanOptionalAction, default=None, help="GIF per scenario")
    args = parser.parse_args(argv)
    preset = FULL if args.full else QUICK
    conditions_arg = args.conditions or preset["conditions"]
    seeds = args.seeds if args.seeds is not None else preset["seeds"]
    videos = args.videos if args.videos is not None else preset["videos"]
    try:
        scenarios = _parse_list(args.scenarios, wl_envs.SCENARIOS, "scenario")
        controllers = _parse_list(args.controllers, CONTROLLERS, "controller")
        conditions = _parse_list(conditions_arg, CONDITIONS, "condition")
    except UnknownNameError as e:
        parser.error(str(e))
    if seeds < 1:
        parser.error(f"--seeds must be >= 1, got {seeds}")
    if args.workers < 1:
        parser.error(f"--workers must be >= 1, got {args.workers}")

    out: Path = args.out
    (out / "episodes").mkdir(parents=True, exist_ok=True)
    if args.fresh:
        for p in (out / "episodes").glob("*.json"):
            p.unlink()
    finished = set()
    for p in (out / "episodes").glob("*.json"):
        try:
            if json.loads(p.read_text()).get("status") == "ok":
                finished.add(p.stem)
        except (OSError, json.JSONDecodeError):
            p.unlink()  # a torn file cannot exist (atomic writes), but never trust one
    tasks = [
        Task(s, c, k, seed)
        for k in conditions
        for c in controllers
        for s in scenarios
        for seed in range(seeds)
        if Task(s, c, k, seed).key not in finished and (c not in SUPPORTS or SUPPORTS[c](s))
    ]
    print(f"wl-bench: {len(tasks)} episodes to run, {len(finished)} already recorded in {out / 'episodes'}")
    bar = tqdm(total=len(tasks), unit="episode", disable=not tasks)
    failed = []

    def on_done(row: dict) -> None:
        if row["status"] != "ok":
            failed.append(row)
            tqdm.write(f"{row['scenario']}/{row['controller']}/{row['condition']}/{row['seed']}: {row['error']}")
        write_episodes(load_episodes(out), out)
        bar.set_postfix_str(f"{row['scenario']}/{row['controller']}/{row['condition']}")
        bar.update()

    try:
        work = functools.partial(run_task, out=str(out), figures=not args.no_figures, videos=videos)
        execute(work, tasks, on_done, args.backend, args.workers, args.address)
    finally:
        bar.close()
    df = load_episodes(out)
    write_episodes(df, out)
    table = tracking_table(df)
    atomic_write(out / "tracking_table.md", table)
    atomic_write(out / "timing_table.md", timing_table(df))
    atomic_write(out / "run.json", json.dumps(run_metadata(), indent=2) + "\n")
    print(table)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
