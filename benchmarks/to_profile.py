"""Where a TO solve's time goes, for one scenario: building the problem (the Python graph,
``nlp_build_s``, and casadi's derivative generation in IPOPT's setup, ``solver_setup_s``),
casadi function evaluations inside IPOPT, and the rest of IPOPT (its linear algebra with
MUMPS). Writes ``results/to_profile.json``.
Run: ``python benchmarks/to_profile.py [SCENARIO]`` (default TrotForward)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from planners.to.solver import plan


def main(name: str = "TrotForward") -> dict:
    st = plan(name).stats
    row = {
        "scenario": name,
        "build_time_s": st["build_time_s"],
        "nlp_build_s": st["nlp_build_s"],
        "solver_setup_s": st["solver_setup_s"],
        "solve_time_s": st["solve_time_s"],
        "iterations": st["iterations"],
        "function_time_s": st["function_time_s"],
        "hessian_time_s": st["hessian_time_s"],
        "ipopt_and_linear_solver_time_s": st["solve_time_s"] - st["function_time_s"],
        "per_iteration_ms": 1000 * st["solve_time_s"] / max(st["iterations"], 1),
    }
    print(json.dumps(row, indent=2))
    Path("results").mkdir(exist_ok=True)
    Path("results/to_profile.json").write_text(json.dumps(row, indent=2) + "\n")
    return row


if __name__ == "__main__":
    main(*sys.argv[1:])
