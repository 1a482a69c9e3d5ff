"""`wl-data`: record a controller's episodes as a Minari dataset, and describe one."""

from __future__ import annotations

import argparse
import sys

from tqdm import tqdm

from baselines.bench.conditions import REFERENCES
from baselines.bench.controllers import CONTROLLERS
from baselines.bench.episode import RESET_NOISE
from wl_envs.errors import WlEnvsError


def _size_mb(dataset) -> float:
    from pathlib import Path

    root = Path(dataset.storage.data_path)
    return sum(p.stat().st_size for p in root.rglob("*") if p.is_file()) / 1e6


def _record(args) -> int:
    from baselines.data.record import record_dataset, recording_summary

    bar = tqdm(unit="episode", disable=args.quiet)

    def progress(done, total):
        bar.total = total
        bar.update(done - bar.n)

    try:
        dataset = record_dataset(
            args.dataset_id, args.scenarios, args.conditions, args.seeds, args.controller, args.reference,
            args.reset_noise, args.description, progress, args.first_seed, args.action_noise,
        )  # fmt: skip
    except WlEnvsError as e:
        print(f"wl-data: {e}", file=sys.stderr)
        return 2
    finally:
        bar.close()
    s = recording_summary(dataset)
    print(
        f"wl-data: recorded {args.dataset_id}: {dataset.total_episodes} episodes, {dataset.total_steps} steps, "
        f"{_size_mb(dataset):.1f} MB in {dataset.storage.data_path}; {s['wall_s']:.1f} s wall, "
        f"{s['steps_per_s']:.0f} steps/s"
    )
    print(f"  load it with: minari.load_dataset({args.dataset_id!r})")
    return 0


def _info(args) -> int:
    import minari

    from baselines.data.record import recording_summary

    try:
        dataset = minari.load_dataset(args.dataset_id)
    except (FileNotFoundError, ValueError) as e:
        local = ", ".join(minari.list_local_datasets()) or "none"
        print(f"wl-data: cannot load {args.dataset_id!r} ({e}); local datasets: {local}", file=sys.stderr)
        return 2
    s = recording_summary(dataset)
    print(f"{args.dataset_id}: {dataset.total_episodes} episodes, {dataset.total_steps} steps, "
          f"{_size_mb(dataset):.1f} MB in {dataset.storage.data_path}")  # fmt: skip
    print(f"  observations {dataset.observation_space}, actions {dataset.action_space}")
    for key in ("controller", "reference", "scenarios", "conditions", "seeds", "info_keys"):
        if key in s:
            print(f"  {key}: {s[key]}")
    if s:
        print(f"  recorded in {s['wall_s']:.1f} s wall ({s['steps_per_s']:.0f} steps/s)")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="wl-data", description="Expert demonstrations as Minari datasets ($MINARI_DATASETS_PATH)."
    )
    sub = parser.add_subparsers(dest="command", required=True)
    rec = sub.add_parser("record", help="run a controller over scenarios x conditions x seeds and store every step")
    rec.add_argument("dataset_id", help="Minari id, (namespace/)name-v(version), e.g. wl_envs/expert-v0")
    rec.add_argument("--scenarios", default="Drive,TrotForward", help="comma list of scenario specs or 'all'")
    rec.add_argument("--conditions", default="nominal", help="comma list of wl-bench conditions")
    rec.add_argument("--seeds", type=int, default=2, help="benchmark seeds 0..N-1 of each pair (default 2)")
    rec.add_argument("--controller", default="expert", choices=list(CONTROLLERS), help="the demonstrator")
    rec.add_argument("--reference", default="to", choices=list(REFERENCES), help="reference quality tracked")
    rec.add_argument("--first-seed", type=int, default=0, help="first benchmark seed (the table scores 0, 1, ...)")
    rec.add_argument(
        "--action-noise",
        type=float,
        default=0.0,
        help="std of exploration noise on the applied actions (labels kept in infos['expert_action'])",
    )
    rec.add_argument("--reset-noise", type=float, default=RESET_NOISE, help="reset_noise_scale (m, rad)")
    rec.add_argument("--description", default="", help="the dataset's description")
    rec.add_argument("--quiet", action="store_true", help="no progress bar")
    rec.set_defaults(run=_record)
    info = sub.add_parser("info", help="describe a local dataset")
    info.add_argument("dataset_id")
    info.set_defaults(run=_info)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return args.run(args)


if __name__ == "__main__":
    sys.exit(main())
