"""`wl-warmstart generate | train | eval`: the learned TO warm-start, end to end.

wl-warmstart generate --family trot --n 200 --data runs/warmstart     # TO solves, resumable
wl-warmstart train --family trot --data runs/warmstart --out trot.npz  # MLP, prints losses
wl-warmstart eval --family trot --data runs/warmstart --checkpoint trot.npz --out results
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

from tqdm import tqdm

from baselines.executor import BACKENDS
from baselines.warmstart.families import FAMILIES
from baselines.warmstart.inference import PREDICTORS, SUFFIX
from wl_envs.errors import WlEnvsError
from wl_envs.files import check_writable


def _at_least(low: int):
    """An argparse type: an integer >= `low`."""

    def parse(value: str) -> int:
        try:
            n = int(value)
        except ValueError:
            n = None
        if n is None or n < low:
            raise argparse.ArgumentTypeError(f"must be an integer >= {low}, got {value!r}")
        return n

    return parse


def _families(value: str) -> list[str]:
    names = list(FAMILIES) if value == "all" else value.split(",")
    bad = [n for n in names if n not in FAMILIES]
    if bad:
        raise argparse.ArgumentTypeError(f"unknown family {bad[0]!r}; valid families are: {', '.join(FAMILIES)}")
    return names


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="wl-warmstart", description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument(
        "--family", type=_families, default=list(FAMILIES), help=f"comma list or all ({', '.join(FAMILIES)})"
    )
    common.add_argument("--data", type=Path, default=Path("runs/warmstart"), help="dataset folder")
    common.add_argument("--workers", type=_at_least(1), default=os.cpu_count() or 1)
    common.add_argument("--backend", choices=BACKENDS, default="process")
    g = sub.add_parser("generate", parents=[common], help="solve the TO of N randomized members per family")
    g.add_argument("--n", type=_at_least(1), default=200, help="samples per family (10%% test, 10%% validation)")
    g.add_argument(
        "--no-sensitivities",
        dest="sensitivities",
        action="store_false",
        help="skip the goal derivatives (~40%% of the time; `eval` then leaves out the tangent baseline)",
    )
    t = sub.add_parser("train", parents=[common], help="fit the model; --out is a file (one family) or a folder")
    t.add_argument(
        "--out",
        type=Path,
        default=Path("runs/warmstart-checkpoints"),
        help="checkpoint path or folder (default runs/warmstart-checkpoints; the shipped ones are replaced only "
        "when you name their folder, baselines/warmstart/checkpoints)",
    )
    t.add_argument("--components", type=_at_least(0), default=0, help="PCA components (default 0: the direct MLP)")
    t.add_argument("--epochs", type=_at_least(1), default=3000)
    t.add_argument(
        "--predictor",
        choices=PREDICTORS,
        default="mlp",
        help="what predicts the decision vector: the network (default) or the nearest training sample's solution "
        "with its multipliers (baselines.warmstart.inference.PREDICTORS)",
    )
    e = sub.add_parser(
        "eval",
        parents=[common],
        help="heuristic vs learned vs nearest neighbour (and the learned primal guess alone) on the test split",
    )
    e.add_argument("--checkpoint", type=Path, default=None, help="checkpoint file or folder (default: shipped)")
    e.add_argument(
        "--out",
        type=Path,
        default=Path("runs/warmstart-eval"),
        help="where warmstart_eval*.csv go (default runs/warmstart-eval; the committed ones: --out results)",
    )
    args = parser.parse_args(argv)
    try:
        _validate(args, {"generate": g, "train": t, "eval": e}[args.command])
        return {"generate": _generate, "train": _train, "eval": _eval}[args.command](args)
    except WlEnvsError as err:
        print(f"wl-warmstart: {err}", file=sys.stderr)
        return 2


def _validate(args, parser: argparse.ArgumentParser) -> None:
    """Reject, as `parser.error` does (exit 2), what would fail only after solves or training:
    a missing dataset, missing checkpoints, outputs that cannot be written."""
    if args.command == "generate":
        problem = check_writable(args.data, folder=True)
        if problem:
            parser.error(f"argument --data: cannot write the dataset to {str(args.data)!r}: {problem}")
        return
    if not args.data.is_dir():
        parser.error(
            f"argument --data: no dataset folder {str(args.data)!r}; "
            f"run `wl-warmstart generate --data {args.data}` first"
        )
    if args.command == "train":
        single = len(args.family) == 1 and args.out is not None and args.out.suffix == SUFFIX
        if args.out is not None:
            problem = check_writable(args.out, folder=not single)
            if problem:
                parser.error(f"argument --out: cannot write the checkpoint(s) to {str(args.out)!r}: {problem}")
        return
    from baselines.warmstart.dataset import load

    for name in args.family:
        test = load(name, args.data).part("test")
        if not len(test):
            parser.error(
                f"argument --data: {str(args.data / name)!r} holds no successful test samples of family "
                f"{name!r}; run `wl-warmstart generate --family {name} --data {args.data}` first"
            )
        path = _checkpoint_path(args.checkpoint, name, len(args.family) == 1)
        if not path.is_file():
            parser.error(f"argument --checkpoint: no checkpoint {str(path)!r} for family {name!r}")
    problem = check_writable(args.out, folder=True)
    if problem:
        parser.error(f"argument --out: cannot write the results to {str(args.out)!r}: {problem}")


def _generate(args) -> int:
    from baselines.warmstart.dataset import generate

    for name in args.family:
        bar = tqdm(desc=f"{name}", unit="solve")
        n = generate(name, args.n, args.data, args.backend, args.workers, progress=lambda r, bar=bar: bar.update(),
                     sensitivities=args.sensitivities)  # fmt: skip
        bar.close()
        print(f"{name}: {n} solved now, {args.n} in {args.data / name}")
    return 0


def _checkpoint_path(base: Path | None, name: str, single: bool) -> Path:
    from baselines.warmstart.model import shipped_checkpoint

    if base is None:
        return shipped_checkpoint(name)
    return base if (single and base.suffix == SUFFIX) else base / f"{name}{SUFFIX}"


def _train(args) -> int:
    from baselines.warmstart.dataset import load
    from baselines.warmstart.model import WarmStartModel

    for name in args.family:
        data = load(name, args.data)
        train, val = data.part("train"), data.part("val")
        if len(train) < 3:
            print(
                f"{name}: only {len(train)} training samples in {args.data / name}; run generate first", file=sys.stderr
            )
            return 2
        model, hist = WarmStartModel.fit(train, val, n_components=args.components, epochs=args.epochs,
                                         predictor=args.predictor)  # fmt: skip
        other = 8 if args.components == 0 else 0
        _, hist_other = WarmStartModel.fit(train, val, n_components=other, epochs=args.epochs)
        path = model.save(_checkpoint_path(args.out, name, len(args.family) == 1))
        print(
            f"{name}: {len(train)} train / {len(val)} val; validation loss (standardized MSE) "
            f"{hist['val_loss_init']:.3f} at init -> {hist['val_loss']:.4f} "
            f"(PCA floor {hist['pca_floor_val_loss']:.4f}); "
            f"with {other or 'no'} PCA components instead: {hist_other['val_loss']:.4f}; "
            f"{args.predictor} predictor: {hist['predictor_val_loss']:.4f}; "
            f"{hist['train_time_s']:.1f} s; saved {path}"
        )
    return 0


def _eval(args) -> int:
    import pandas as pd

    from baselines.warmstart.evaluate import evaluate, summarize

    ckpts = {n: _checkpoint_path(args.checkpoint, n, len(args.family) == 1) for n in args.family}
    bar = tqdm(desc="eval", unit="sample")
    samples = evaluate(args.family, args.data, ckpts, args.workers, args.backend, progress=lambda r: bar.update())
    bar.close()
    args.out.mkdir(parents=True, exist_ok=True)
    samples, meta = _merge(args.out, samples, ckpts)
    samples.to_csv(args.out / "warmstart_eval_samples.csv", index=False, float_format="%.6g")
    overall = summarize(samples)
    overall.to_csv(args.out / "warmstart_eval.csv", index=False, float_format="%.6g")
    by_family = summarize(samples, by_family=True)
    by_family.to_csv(args.out / "warmstart_eval_by_family.csv", index=False, float_format="%.6g")
    (args.out / "warmstart_eval.json").write_text(json.dumps(meta, indent=2) + "\n")
    with pd.option_context("display.width", 200):
        print(overall.to_string(index=False))
        print(by_family.to_string(index=False))
    return 0


def _merge(out: Path, samples, ckpts: dict):
    """`samples` merged into the evaluation already in `out` (its other families' rows kept: one
    family can be re-run, or a new one added, without re-running the rest), and the metadata:
    the families, their checkpoints and the day each was evaluated."""
    import pandas as pd

    today = time.strftime("%Y-%m-%d")
    meta = {"families": [], "checkpoints": {}, "dates": {}}
    old_csv, old_json = out / "warmstart_eval_samples.csv", out / "warmstart_eval.json"
    if old_csv.is_file() and old_json.is_file():
        old = pd.read_csv(old_csv)
        meta.update({k: v for k, v in json.loads(old_json.read_text()).items() if k in meta})
        kept = old[~old["family"].isin(list(ckpts))]
        samples = pd.concat([kept, samples], ignore_index=True).sort_values(["family", "index", "init"],
                                                                            ignore_index=True)  # fmt: skip
    for name, path in ckpts.items():
        meta["checkpoints"][name] = str(path)
        meta["dates"][name] = today
    meta["families"] = sorted(samples["family"].unique().tolist())
    meta["checkpoints"] = {k: meta["checkpoints"][k] for k in meta["families"]}
    meta["dates"] = {k: meta["dates"].get(k, "") for k in meta["families"]}
    meta["date"] = max(meta["dates"].values())
    meta["note"] = (
        "families evaluated on different days (`dates`): compare iterations across families, not seconds; "
        "`wl-warmstart eval --family F` re-runs one family and merges it here"
    )
    return samples, meta


if __name__ == "__main__":
    sys.exit(main())
