"""Behaviour cloning and DAgger of the expert in the ``pd`` action mode, per scenario: the
demonstrations recorded as a Minari dataset, the fits, the DAgger rounds, their costs, and the
checkpoints the benchmark's ``bc`` and ``dagger`` controllers ship.

Per scenario:

1. ``record``: `--demos` episodes of the pd teacher (``expert_pd``, `baselines.imitation.teacher`)
   on the nominal condition, from seeds 1000, 1001, ... (the table scores seeds 0, 1, ...), with
   exploration noise of `--action-noise` on the applied actions (DART; the labels are the
   teacher's own actions), as the Minari dataset ``wl_envs/expert_pd-<scenario>-v0`` under
   ``--runs/minari`` (``minari.load_dataset`` reads it with ``MINARI_DATASETS_PATH`` set there);
2. ``bc``: `baselines.imitation.bc.fit` on the dataset's episodes (`--hidden`, `--epochs`);
3. ``dagger``: `--rounds` rounds from the BC network, each `--round-episodes` episodes driven by
   the learner alone (beta 0) from seeds 2000 + ..., labelled by the teacher, refit on all;
4. on the `--torque` scenarios, the same recording and fit in the torque mode, on the expert's own
   400 Hz torques (``wl_envs/expert-<scenario>-v0``): the other action mode, measured.

Each BC network is tried on the benchmark's first `--eval-seeds` nominal starts (success, falls,
error); the table scores the shipped ones on every seed and condition.

Every stage is written under ``--runs/<scenario>/`` when it ends (the dataset, ``bc.pt``,
``dagger_<round>.pt`` with the aggregate data in ``dagger_<round>.npz``); a rerun resumes after
the last one written. The costs (wall time of each stage on this machine, steps, samples, losses,
the learner's falls in each round) go to ``results/imitation_training.json``; ``--ship`` copies the
networks to ``baselines/imitation/checkpoints/{bc,dagger}/<scenario>.pt``.

Usage: ``python benchmarks/imitation_training.py [--scenarios all] [--demos 40] [--rounds 2]
[--ship]``
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import time
from pathlib import Path

import numpy as np

from wl_envs.files import atomic_write

TEACHERS = {"pd": "expert_pd", "torque": "expert"}
"""The demonstrator of each action mode: the pd teacher, or the expert's own 400 Hz torques."""


def stage_bc(args, scenario: str, run: Path, mode: str = "pd") -> dict:
    """Record the dataset of `mode` (if absent) and fit BC on it (if its network is absent);
    their costs, and the network's episodes on the benchmark's first `--eval-seeds` starts."""
    import minari

    from baselines.data.record import record_dataset, recording_summary
    from baselines.imitation.bc import episodes_of, fit, load, save

    teacher = TEACHERS[mode]
    dataset_id = f"wl_envs/{teacher}-{scenario}-v0"
    path = run / ("bc.pt" if mode == "pd" else f"bc_{mode}.pt")
    if dataset_id not in minari.list_local_datasets():
        print(f"{scenario}: recording {args.demos} {teacher} episodes", flush=True)
        record_dataset(dataset_id, scenario, "nominal", args.demos, teacher, first_seed=1000,
                       action_noise=args.action_noise)  # fmt: skip
    dataset = minari.load_dataset(dataset_id)
    recording = recording_summary(dataset)
    if not path.exists():
        result = fit(episodes_of(dataset), hidden=args.hidden, epochs=args.epochs, seed=0)
        meta = {"action_mode": mode, "scenario": scenario, "dataset": dataset_id, "epochs": args.epochs,
                "samples": result.samples, "wall_s": result.wall_s, "initial_val_loss": result.initial_val_loss,
                "best_val_loss": min(result.val_loss), "final_train_loss": result.train_loss[-1]}  # fmt: skip
        save(result.net, path, meta)
    net, meta = load(path)
    size = sum(f.stat().st_size for f in Path(dataset.storage.data_path).rglob("*") if f.is_file())
    return {"dataset": {"id": dataset_id, "episodes": dataset.total_episodes, "steps": dataset.total_steps,
                        "MB": size / 1e6, **{k: recording[k] for k in ("wall_s", "steps_per_s", "action_noise")}},
            "bc": meta | {"checkpoint_kB": path.stat().st_size / 1e3},
            "eval_nominal": evaluate(scenario, net, mode, args.eval_seeds)}  # fmt: skip


def evaluate(scenario: str, net, mode: str, seeds: int) -> dict:
    """The network on the benchmark's nominal starts (seeds 0 .. seeds - 1, `to` reference):
    success rate, falls, mean base error [m] and the time to the first fall [s]."""
    from baselines.bench.episode import Task, make_env
    from baselines.imitation.bc import BCPolicy
    from controllers.policy import rollout

    rows = []
    for seed in range(seeds):
        task = Task(scenario, "bc", "to", "nominal", seed)
        env, _ = make_env(task, action_mode=mode)
        steps, terminated, info = rollout(env, BCPolicy(env, net, action_mode=mode), seed=task.env_seed)
        base = env.unwrapped
        rows.append((bool(info.get("is_success", False)), terminated, base.tracking_errors().position_m,
                     steps * base.control_dt))  # fmt: skip
        env.close()
    falls = [t for _, fell, _, t in rows if fell]
    return {"seeds": seeds, "success_rate": float(np.mean([r[0] for r in rows])), "falls": len(falls),
            "tracking_error_m": float(np.mean([r[2] for r in rows])),
            "first_fall_s": min(falls) if falls else None}  # fmt: skip


def stage_dagger(args, scenario: str, run: Path) -> list[dict]:
    """DAgger rounds after the last one written; every round's measurements."""
    import minari

    from baselines.bench.episode import Task
    from baselines.imitation.bc import episodes_of, load, save
    from baselines.imitation.dagger import dagger

    done = sorted(int(p.stem.split("_")[1]) for p in run.glob("dagger_*.pt"))
    start = done[-1] + 1 if done else 0
    if start == 0:
        net, _ = load(run / "bc.pt")
        aggregate = episodes_of(minari.load_dataset(f"wl_envs/expert_pd-{scenario}-v0"))
    else:
        net, _ = load(run / f"dagger_{start - 1}.pt")
        data = np.load(run / f"dagger_{start - 1}.npz")
        aggregate = [(data[f"obs{i}"], data[f"label{i}"]) for i in range(int(data["n"]))]
    for r in range(start, args.rounds):
        tasks = [Task(scenario, "dagger", "to", "nominal", 2000 + 100 * r + j) for j in range(args.round_episodes)]
        net, (stats,), aggregate = dagger(aggregate, net, tasks, betas=(0.0,), epochs=args.dagger_epochs,
                                          seed=r, hidden=args.hidden)  # fmt: skip
        meta = {"action_mode": "pd", "scenario": scenario, "round": r, "beta": stats.beta,
                "episodes": stats.episodes, "steps": stats.steps, "fell": stats.fell,
                "distance_m": stats.distance_m, "val_loss": stats.val_loss, "wall_s": stats.wall_s,
                "samples": sum(len(o) for o, _ in aggregate)}  # fmt: skip
        arrays = {f"obs{i}": o for i, (o, _) in enumerate(aggregate)} | {
            f"label{i}": a for i, (_, a) in enumerate(aggregate)
        }
        tmp = run / f"dagger_{r}.tmp.npz"
        np.savez_compressed(tmp, n=len(aggregate), **arrays)
        tmp.replace(run / f"dagger_{r}.npz")
        save(net, run / f"dagger_{r}.pt", meta)  # written last: it marks the round done
        print(f"{scenario}: DAgger round {r}: the learner fell in {stats.fell}/{stats.episodes} episodes, "
              f"val loss {stats.val_loss:.2e}, {stats.wall_s:.0f} s", flush=True)  # fmt: skip
    return [load(run / f"dagger_{r}.pt")[1] for r in range(args.rounds)]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--scenarios", default="all", help="comma-separated registered scenarios, or 'all'")
    ap.add_argument("--demos", type=int, default=40, help="teacher episodes recorded per scenario")
    ap.add_argument("--action-noise", type=float, default=0.05, help="DART noise on the applied actions")
    ap.add_argument("--hidden", type=lambda s: tuple(int(x) for x in s.split(",")), default=(128, 128),
                    help="hidden layer widths, e.g. 128,128")  # fmt: skip
    ap.add_argument("--epochs", type=int, default=60, help="BC epochs")
    ap.add_argument("--rounds", type=int, default=2, help="DAgger rounds")
    ap.add_argument("--round-episodes", type=int, default=10, help="learner episodes per DAgger round")
    ap.add_argument("--dagger-epochs", type=int, default=30, help="refit epochs per DAgger round")
    ap.add_argument("--eval-seeds", type=int, default=5, help="benchmark starts each BC network is tried on")
    ap.add_argument("--torque", default="Drive,TrotForward",
                    help="scenarios where BC is also fit in the torque mode, on the expert's own torques ('' for none)")
    ap.add_argument("--runs", default="runs/imitation", help="run folder (resumed)")
    ap.add_argument("--out", default="results", help="where imitation_training.json goes")
    ap.add_argument("--ship", action="store_true", help="copy the networks to baselines/imitation/checkpoints")
    args = ap.parse_args(argv)

    runs = Path(args.runs).resolve()
    os.environ["MINARI_DATASETS_PATH"] = str(runs / "minari")
    import torch

    from baselines.imitation.bc import CHECKPOINTS
    from wl_envs.scenarios import SCENARIOS

    torch.set_num_threads(1)
    scenarios = list(SCENARIOS) if args.scenarios == "all" else [s for s in args.scenarios.split(",") if s]
    summary = {"settings": {k: v for k, v in vars(args).items() if k not in ("runs", "out", "ship")}, "scenarios": {}}
    for scenario in scenarios:
        run = runs / scenario
        run.mkdir(parents=True, exist_ok=True)
        t0 = time.perf_counter()
        entry = stage_bc(args, scenario, run)
        entry["dagger"] = stage_dagger(args, scenario, run)
        if scenario in args.torque.split(","):
            entry["torque"] = stage_bc(args, scenario, run, "torque")
        summary["scenarios"][scenario] = entry
        print(f"{scenario}: done ({time.perf_counter() - t0:.0f} s this run)", flush=True)
        if args.ship:
            for kind, src in (("bc", run / "bc.pt"), ("dagger", run / f"dagger_{args.rounds - 1}.pt")):
                (CHECKPOINTS / kind).mkdir(parents=True, exist_ok=True)
                shutil.copyfile(src, CHECKPOINTS / kind / f"{scenario}.pt")
    atomic_write(Path(args.out) / "imitation_training.json", json.dumps(summary, indent=1, default=float) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
