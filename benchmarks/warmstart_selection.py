"""The warm-start model's design, measured on the validation split (never the test split, which
`wl-warmstart eval` reports): IPOPT's iterations from the heuristic (as stored in the dataset)
and from each candidate initialization --
  learned         the model as `wl-warmstart train` fits it: an MLP's decision vector (every
                  entry), multipliers from the 3 nearest training samples
  learned_k1      the same decision vector, the nearest training sample's multipliers
  pca8            an MLP onto 8 principal components of the decision vector, multipliers as `learned`
  nearest         the nearest training sample's own decision vector and multipliers
  tangent         the same moved to first order along the sample's derivatives (dataset `d*_dp`)
  tangent_w       the tangent decision vector, multipliers as `learned`
  learned_primal  the learned decision vector alone (no multipliers)
and, with ``--dense`` where the dataset holds 2n samples, `learned` trained on 2n instead of n.
``heuristic`` is the dataset's own solve (from the heuristic, or from a shipped plan where that
failed; a pinned-schedule family's from its base's solution: `baselines.warmstart.dataset.solve_sample`),
and every candidate is solved on the family's schedule (`Family.schedule`); a start whose solve fails counts as infinite
iterations in the medians. Datasets without derivatives (``generate --no-sensitivities``) skip
the tangent candidates; ``--inits`` names the candidates to solve from.

Needs a dataset (``wl-warmstart generate --n 100``, or ``--n 200`` for ``--dense``). Writes
``results/warmstart_selection_<family>.json``. Run from ``benchmarks/``:
``PYTHONPATH=.. python warmstart_selection.py --family drive --data ../runs/warmstart``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from baselines.warmstart.dataset import load
from baselines.warmstart.evaluate import nearest, tangent
from baselines.warmstart.families import family
from baselines.warmstart.model import WarmStartModel
from planners.to.solver import plan
from wl_envs.errors import PlanningError


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--family", required=True)
    parser.add_argument("--data", type=Path, required=True)
    parser.add_argument("--n", type=int, default=100, help="use samples 0 .. n-1 (default 100)")
    parser.add_argument("--dense", action="store_true", help="also train on samples 0 .. 2n-1")
    parser.add_argument("--out", type=Path, default=Path(__file__).resolve().parents[1] / "results")
    parser.add_argument("--inits", default=None, help="comma list of the candidates to solve from (default: all)")
    args = parser.parse_args(argv)
    fam = family(args.family)
    full = load(args.family, args.data)
    data = full.subset(full.index < args.n)
    train, val = data.part("train"), data.part("val")
    chosen = None if args.inits is None else set(args.inits.split(","))
    model, _ = WarmStartModel.fit(train, val)
    pca = WarmStartModel.fit(train, val, n_components=8)[0] if chosen is None or "pca8" in chosen else None
    dense = None
    if args.dense:
        big = full.subset(full.index < 2 * args.n)
        dense, _ = WarmStartModel.fit(big.part("train"), val)
    rows = []
    for j, params in enumerate(val.params):
        scenario = fam.scenario(params)
        w = model.predict(params)
        near_w, *near_lam = nearest(train, params)
        tan_w, *tan_lam = tangent(train, params)
        inits = {
            "learned": (w, model.multipliers(params)),
            "learned_k1": (w, model.multipliers(params, k=1)),
            "pca8": (pca.predict(params), model.multipliers(params)) if pca is not None else None,
            "nearest": (near_w, near_lam),
            "tangent": (tan_w, tan_lam) if train.sensitivity_ok.any() else None,
            "tangent_w": (tan_w, model.multipliers(params)) if train.sensitivity_ok.any() else None,
            "learned_primal": (w, None),
        }
        if dense is not None:
            inits["learned_dense"] = (dense.predict(params), dense.multipliers(params))
        # the dataset's own solve: from the heuristic, or where that failed from a shipped plan
        row = {"index": int(val.index[j]), "heuristic": int(val.iterations[j])}
        for name, start in inits.items():
            if start is None or (chosen is not None and name not in chosen):
                continue
            try:
                row[name] = plan(scenario, initial_guess=start[0], multipliers=start[1],
                                 schedule=fam.schedule()).stats["iterations"]  # fmt: skip
            except PlanningError as e:  # not a plan: counted as a failure, its iterations kept apart
                row[name] = None
                row[f"{name}_failed"] = f"{e.status} after {e.stats.get('iterations')}"
        print(row, flush=True)
        rows.append(row)
    keys = [k for k in rows[0] if k != "index" and not k.endswith("_failed")]
    summary = {
        name: {k: float(fn([r[k] if r[k] is not None else np.inf for r in rows])) for k in keys}
        for name, fn in (("median", np.median), ("mean", np.mean), ("max", np.max))
    }
    print(summary)
    out = {"family": args.family, "n_train": len(train), "n_val": len(val), "rows": rows, **summary,
           "date": time.strftime("%Y-%m-%d")}  # fmt: skip
    if dense is not None:
        out["n_train_dense"] = dense.meta["n_train"]
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / f"warmstart_selection_{args.family}.json").write_text(json.dumps(out, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
