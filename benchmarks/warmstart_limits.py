"""How good a warm start must be for IPOPT on this TO: iterations from the heuristic
initialization; from the solution itself, primal only (IPOPT re-centres it) and with its
multipliers (IPOPT's primal-dual warm start, `planners.to.solver.WARM_START_OPTIONS`); and from
the solution and multipliers of a neighbouring problem whose goal is shifted by delta in x, y
(m) and yaw (rad) -- a stand-in for a learned guess of that accuracy. On held-out members of the
warm-start families. The bound behind `results/warmstart_eval.csv`.

Writes ``results/warmstart_limits.json``. Run: ``python benchmarks/warmstart_limits.py``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from baselines.warmstart.families import family
from planners.to.solver import plan

DELTAS = (0.01, 0.05, 0.15)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=Path(__file__).resolve().parents[1] / "results")
    args = parser.parse_args(argv)
    rows = []
    for name in ("drive", "trot"):
        fam = family(name)
        for index in (0, 10):  # test-split members
            params = fam.sample(index)
            scenario = fam.scenario(params)
            result = plan(scenario)
            row = {
                "family": name,
                "index": index,
                "heuristic": result.stats["iterations"],
                "from_solution_primal": plan(scenario, initial_guess=result.w).stats["iterations"],
                "from_solution_primal_dual": plan(
                    scenario, initial_guess=result.w, multipliers=(result.lam_g, result.lam_x)
                ).stats["iterations"],
            }
            for delta in DELTAS:
                near = plan(fam.scenario(params + delta))
                warm = plan(scenario, initial_guess=near.w, multipliers=(near.lam_g, near.lam_x))
                row[f"from_neighbour_{delta:g}_primal_dual"] = warm.stats["iterations"]
            print(row, flush=True)
            rows.append(row)
    out = {"deltas": DELTAS, "rows": rows, "date": time.strftime("%Y-%m-%d")}
    summary = {k: float(np.median([r[k] for r in rows])) for k in rows[0] if k not in ("family", "index")}
    out["median"] = summary
    print("median:", summary)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "warmstart_limits.json").write_text(json.dumps(out, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
