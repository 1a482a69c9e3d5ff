"""How much any primal warm start can save IPOPT on this TO: iterations from the heuristic
initialization, from the solution itself, from the solution perturbed by 2 % (multiplicative
Gaussian), and from the exact primal *and* dual solution (IPOPT's warm-start mode), on held-out
members of the warm-start families. The bound behind `results/warmstart_eval.csv`.

Writes ``results/warmstart_limits.json``. Run: ``python benchmarks/warmstart_limits.py``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import casadi as ca
import numpy as np

from baselines.warmstart.families import family
from planners.to.solver import _solver, plan

WARM = {
    "ipopt.warm_start_init_point": "yes",
    "ipopt.mu_init": 1e-5,
    "ipopt.warm_start_bound_push": 1e-9,
    "ipopt.warm_start_mult_bound_push": 1e-9,
    "ipopt.warm_start_slack_bound_push": 1e-9,
}


def _iterations(solver: ca.Function, nlp, x0, **duals) -> int:
    solver(x0=np.clip(x0, nlp.lbw, nlp.ubw), lbx=nlp.lbw, ubx=nlp.ubw, lbg=nlp.lbg, ubg=nlp.ubg, **duals)
    return int(solver.stats()["iter_count"])


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=Path(__file__).resolve().parents[1] / "results")
    args = parser.parse_args(argv)
    rows = []
    for name in ("drive", "trot"):
        for index in (0, 10):  # test-split members
            fam = family(name)
            result = plan(fam.scenario(fam.sample(index)))
            nlp, w = result.nlp, result.w
            options = {
                "ipopt.print_level": 0,
                "print_time": False,
                "ipopt.tol": 1e-6,
                "ipopt.constr_viol_tol": 1e-6,
                "ipopt.acceptable_tol": 1e-2,
                "ipopt.acceptable_constr_viol_tol": 1e-6,
                "ipopt.acceptable_iter": 5,
                "ipopt.mu_strategy": "adaptive",
                "ipopt.max_iter": 500,
            }
            cold = _solver(nlp, options)
            sol = cold(x0=w, lbx=nlp.lbw, ubx=nlp.ubw, lbg=nlp.lbg, ubg=nlp.ubg)
            rng = np.random.default_rng(index)
            perturbed = w * (1 + 0.02 * rng.standard_normal(w.shape))
            warm = _solver(nlp, {**options, **WARM})
            row = {
                "family": name,
                "index": index,
                "heuristic": result.stats["iterations"],
                "from_solution": _iterations(cold, nlp, w),
                "from_solution_2pct": _iterations(cold, nlp, perturbed),
                "from_primal_dual": _iterations(
                    warm, nlp, np.asarray(sol["x"]).ravel(), lam_g0=sol["lam_g"], lam_x0=sol["lam_x"]
                ),
                "from_primal_dual_2pct": _iterations(warm, nlp, perturbed, lam_g0=sol["lam_g"], lam_x0=sol["lam_x"]),
            }
            print(row, flush=True)
            rows.append(row)
    out = {"rows": rows, "date": time.strftime("%Y-%m-%d")}
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "warmstart_limits.json").write_text(json.dumps(out, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
