"""`wl-bench`: the command line of the benchmark (`baselines.bench.runner`)."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import wl_envs
from baselines.bench.conditions import CONDITIONS, REFERENCES
from baselines.bench.controllers import CONTROLLERS
from baselines.bench.episode import RESET_NOISE
from baselines.bench.records import restore
from baselines.bench.runner import PRESETS, Block, make_tasks, parse_controllers, parse_names, parse_scenarios, run
from baselines.executor import BACKENDS
from wl_envs.errors import PlanningError, WlEnvsError

DEFAULT_OUT = {"quick": Path("runs/bench-quick"), "full": Path("runs/bench-full")}


def _describe(blocks) -> str:
    return "; ".join(f"{'/'.join(b.references)} x {'/'.join(b.conditions)} x {b.seeds} seeds" for b in blocks)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="wl-bench",
        description="Score controllers on the wl_envs scenarios: scenario x controller x reference quality x "
        "condition x seed. Writes episodes/ (one JSON row per episode; an interrupted run resumes), "
        "episodes.csv, cells.csv, paired_differences.csv, tracking_table.md, timing_table.md, run.json, figures/.",
        epilog="presets: quick = " + _describe(PRESETS["quick"]) + "; full = " + _describe(PRESETS["full"])
        + ". --references/--conditions/--seeds replace the preset's blocks with one block.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )  # fmt: skip
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument("--quick", action="store_true", help="the default preset (a few minutes on 2 cores)")
    mode.add_argument("--full", action="store_true", help="the committed table's preset (about 2 h on 2 cores)")
    parser.add_argument(
        "--scenarios",
        default="all",
        help=f"comma list or 'all' ({', '.join(wl_envs.SCENARIOS)}); a custom scenario as NAME:key=value,... "
        "(Gap:gap_width=0.3,goal_x=2.2) or a .json scenario file, its TO reference planned on first use and cached",
    )
    parser.add_argument(
        "--controllers",
        default="all",
        help=f"comma list of built-in names ({', '.join(CONTROLLERS)}), 'all', importable factories "
        "module.path:factory (env -> policy with predict/reset), or name=module.path:factory",
    )
    parser.add_argument("--references", default=None, help=f"comma list or 'all' ({', '.join(REFERENCES)})")
    parser.add_argument("--conditions", default=None, help=f"comma list or 'all' ({', '.join(CONDITIONS)})")
    parser.add_argument("--seeds", type=int, default=None, help="seeds 0 .. N-1 per cell")
    parser.add_argument("--out", type=Path, default=None, help="output folder (default runs/bench-<preset>)")
    parser.add_argument("--backend", choices=BACKENDS, default="process", help="executor")
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="parallel episodes")
    parser.add_argument("--address", default=None, help="Ray cluster address (with --backend ray)")
    parser.add_argument("--fresh", action="store_true", help="discard the episodes already recorded in OUT")
    parser.add_argument(
        "--restore",
        type=Path,
        default=None,
        metavar="RESULTS",
        help="first seed OUT with the episodes (and figures) published in RESULTS (e.g. results/), so that "
        "the run adds only the tasks the committed table lacks",
    )
    parser.add_argument("--no-figures", action="store_true", help="skip the per-episode figures (seed 0)")
    parser.add_argument("--videos", action=argparse.BooleanOptionalAction, default=None,
                        help="GIF of the expert, seed 0, nominal and hardware (default: with --full)")  # fmt: skip
    parser.add_argument(
        "--publish",
        type=Path,
        default=None,
        metavar="RESULTS",
        help="after the run, copy its tables and curated figures into RESULTS (e.g. results/; never by default)",
    )
    parser.add_argument(
        "--reset-noise",
        type=float,
        default=RESET_NOISE,
        help="reset_noise_scale of every episode (m, rad; 0: start exactly on the reference)",
    )
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    preset = "full" if args.full else "quick"
    try:
        scenarios = parse_scenarios(args.scenarios)
        specs = list(CONTROLLERS) if args.controllers.strip() == "all" else args.controllers.split(",")
        controllers = parse_controllers([s for s in specs if s.strip()])
        blocks = PRESETS[preset]
        if args.references is not None or args.conditions is not None or args.seeds is not None:
            seeds = args.seeds if args.seeds is not None else max(b.seeds for b in blocks)
            if seeds < 1:
                parser.error(f"--seeds must be >= 1, got {seeds}")
            references = parse_names(args.references or ",".join(blocks[0].references), REFERENCES, "reference")
            conditions = parse_names(args.conditions or ",".join(blocks[0].conditions), CONDITIONS, "condition")
            blocks = (Block(tuple(references), tuple(conditions), seeds),)
    except WlEnvsError as e:
        parser.error(str(e))
    if args.workers < 1:
        parser.error(f"--workers must be >= 1, got {args.workers}")
    if not 0 <= args.reset_noise <= 0.1:
        parser.error(f"--reset-noise must be in [0, 0.1] (m, rad), got {args.reset_noise}")
    if args.backend == "ray":
        try:
            import ray  # noqa: F401
        except ImportError:
            parser.error("--backend ray needs Ray: pip install -e '.[cluster]'")
    elif args.address:
        parser.error("--address is for --backend ray")
    out = args.out or DEFAULT_OUT[preset]
    try:
        (out / "episodes").mkdir(parents=True, exist_ok=True)
    except OSError as e:
        parser.error(f"--out {out}: cannot create it ({e.strerror})")
    if not os.access(out / "episodes", os.W_OK):
        parser.error(f"--out {out}: not writable")
    if args.publish is not None and args.publish.resolve() == out.resolve():
        parser.error("--publish must name another folder than --out (the run directory keeps its episodes)")
    videos = args.videos if args.videos is not None else preset == "full"
    if args.restore is not None:
        if args.fresh:
            parser.error("--restore and --fresh contradict each other: --fresh discards what --restore brings")
        try:
            restored = restore(args.restore, out)
        except WlEnvsError as e:
            parser.error(str(e))
        print(f"wl-bench: restored {restored} episodes from {args.restore / 'episodes.parquet'} into {out}")
    tasks = make_tasks(scenarios, controllers, blocks)
    try:
        _, failed = run(
            tasks, out, workers=args.workers, backend=args.backend, address=args.address,
            figures=not args.no_figures, videos=videos, fresh=args.fresh, reset_noise_scale=args.reset_noise,
        )  # fmt: skip
    except KeyboardInterrupt:
        print("wl-bench: interrupted; the finished episodes are kept, a rerun with the same --out resumes",
              file=sys.stderr)  # fmt: skip
        return 130
    except PlanningError as e:
        print(f"wl-bench: {e}", file=sys.stderr)
        return 2
    print((out / "tracking_table.md").read_text())
    print(f"wl-bench: tables in {out}")
    if args.publish is not None:
        from baselines.bench.publish import publish

        print(f"wl-bench: published {len(publish(out, args.publish))} files to {args.publish}")
    return 1 if failed else 0
