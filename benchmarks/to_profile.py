"""Where a TO solve's time goes, for one scenario, and what the usual remedies change.

1. **The default solve** (`planners.to.solver.plan`): building the problem (the Python graph,
   ``nlp_build_s``, and casadi's derivative generation in IPOPT's setup, ``solver_setup_s``),
   casadi function evaluations inside IPOPT (the Lagrangian's Hessian apart), and the rest of
   IPOPT (its linear algebra with MUMPS).
2. **Per constraint family**: rows, the size of its expression graph, the nonzeros of its
   Jacobian and of its Lagrangian Hessian, and the size of the Hessian's graph (what IPOPT's setup
   generates and every iteration evaluates) with the time to generate it alone.
3. **Solver variants** on the same NLP from the same start: the linear solvers this casadi's
   IPOPT offers (MUMPS, SPRAL; the HSL ones where the library is found), and IPOPT's
   limited-memory (L-BFGS) Hessian, which TOWR uses, instead of the exact one; and the phase
   durations fixed at the gait's (`TOConfig.optimize_durations`), TOWR's default; and the base
   states at the wheels' moving times lifted into variables (`TOConfig.lift_base_states`). Each: setup,
   solve, iterations, status (or why it is unavailable), and whether the plan passes the fine-grid
   check.

Writes ``results/to_profile.json`` and ``results/to_profile.md``. About 5 min on one core for
TrotForward. Run: ``python benchmarks/to_profile.py [--scenario TrotForward] [--out results]``.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import casadi as ca
import numpy as np

from planners.to import solver as to_solver
from planners.to.feasibility import failures, feasibility_report
from planners.to.formulation import NlpFormulation, TOConfig
from wl_envs.files import atomic_write
from wl_envs.robot.control_model import ControlModel
from wl_envs.robot.params import default_robot_params
from wl_envs.scenarios import SCENARIOS, make_scenario

VARIANTS = (
    ("mumps", "exact", {}),
    ("spral", "exact", {}),
    ("ma27", "exact", {}),
    ("ma57", "exact", {}),
    ("mumps", "limited-memory", {}),
    ("mumps", "exact", {"optimize_durations": False}),
    ("mumps", "exact", {"lift_base_states": True}),
)
"""(linear solver, Hessian, `TOConfig` overrides) tried in section 3; the first is `plan`'s
default. ``optimize_durations=False`` fixes the phase durations at the gait's (TOWR's default):
every point of the motion at a fixed time, so no row depends on the switch times;
``lift_base_states`` makes the base state at the wheels' (moving) times auxiliary variables."""


def default_solve(name: str) -> dict:
    """Section 1: `plan`'s own figures in a cold process cache [s]."""
    to_solver._SOLVERS.clear()
    st = to_solver.plan(name).stats
    return {
        "status": st["status"],
        "iterations": st["iterations"],
        "nlp_build_s": st["nlp_build_s"],
        "solver_setup_s": st["solver_setup_s"],
        "solve_s": st["solve_time_s"],
        "hessian_s": st["hessian_time_s"],
        "other_functions_s": st["function_time_s"] - st["hessian_time_s"],
        "ipopt_and_linear_solver_s": st["solve_time_s"] - st["function_time_s"],
        "per_iteration_ms": 1000 * st["solve_time_s"] / max(st["iterations"], 1),
        "n_variables": st["n_variables"],
        "n_constraints": st["n_constraints"],
    }


def build(name: str, **overrides) -> NlpFormulation:
    """The NLP `plan` builds for `name` from its heuristic guess, `TOConfig` overridden."""
    scenario, robot = make_scenario(name), default_robot_params()
    guess, schedule = to_solver._guess(scenario, robot, robot.total_mass, None)
    model = ControlModel(robot, scenario.terrain.friction)
    return NlpFormulation(scenario, robot, schedule, guess, TOConfig(**overrides), model=model)


def family_breakdown(nlp: NlpFormulation) -> list[dict]:
    """Section 2: one row per constraint family, and one for the cost."""
    groups: dict[str, list] = {}
    for expr, _, _, family in nlp._rows:
        groups.setdefault(family, []).append(expr)
    groups["cost"] = [nlp.f]
    rows = []
    for family, exprs in groups.items():
        g = ca.vertcat(*exprs)
        lam = ca.SX.sym("lam", g.numel())
        t0 = time.perf_counter()
        jac = ca.jacobian(g, nlp.w)
        hess, _ = ca.hessian(ca.dot(lam, g), nlp.w)
        hess_fn = ca.Function("family_hessian", [nlp.w, lam], [ca.triu(hess)])
        rows.append(
            {
                "family": family,
                "rows": int(g.numel()),
                "graph_nodes": int(ca.Function("g", [nlp.w], [g]).n_nodes()),
                "jacobian_nnz": int(jac.nnz()),
                "hessian_nnz": int(ca.triu(hess).nnz()),
                "hessian_graph_nodes": int(hess_fn.n_nodes()),
                "differentiation_s": time.perf_counter() - t0,
            }
        )
    return rows


def solver_variant(nlp: NlpFormulation, linear_solver: str, hessian: str, overrides: dict) -> dict:
    """Section 3: one (linear solver, Hessian, config overrides) from the heuristic start (`nlp`
    built with those overrides)."""
    options = to_solver._options(nlp.config)
    options["ipopt.linear_solver"] = linear_solver
    options["ipopt.hessian_approximation"] = hessian
    row = {"linear_solver": linear_solver, "hessian": hessian, "config": overrides}
    try:
        t0 = time.perf_counter()
        solver = ca.nlpsol("to", "ipopt", {"x": nlp.w, "f": nlp.f, "g": nlp.g}, options)
        row["setup_s"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        sol = solver(x0=to_solver._initial_point(nlp, None), lbx=nlp.lbw, ubx=nlp.ubw, lbg=nlp.lbg, ubg=nlp.ubg)
        row["solve_s"] = time.perf_counter() - t0
        w = np.asarray(sol["x"]).ravel()
    except RuntimeError as e:  # IPOPT without that linear solver's library
        return {**row, "status": "unavailable", "error": str(e).strip().splitlines()[-1][:200]}
    st = solver.stats()
    if st["return_status"] == "Invalid_Option":  # this IPOPT build lacks the linear solver
        return {**row, "status": "unavailable", "error": f"IPOPT here has no {linear_solver}: Invalid_Option"}
    functions = sum(v for k, v in st.items() if k.startswith("t_wall_nlp_"))
    row.update(
        {
            "status": st["return_status"],
            "iterations": int(st["iter_count"]),
            "functions_s": functions,
            "ipopt_and_linear_solver_s": row["solve_s"] - functions,
        }
    )
    if hessian == "exact":
        row["hessian_graph_nodes"] = int(solver.get_function("nlp_hess_l").n_nodes())
    if st["success"] or st["return_status"] in to_solver.CAP_STATUSES:
        result = to_solver.TOResult(None, w, nlp.layout.describe(), {}, nlp, None, None)
        row["fine_check_failed"] = sorted(failures(feasibility_report(result, nlp.config.check_dt)))
    return row


def markdown(report: dict) -> str:
    d = report["default"]
    lines = [
        f"# Where the TO's time goes: {report['scenario']} (`benchmarks/to_profile.py`)",
        "",
        f"{d['n_variables']} variables, {d['n_constraints']} constraints; one core "
        f"(OMP_NUM_THREADS={report['omp_num_threads']}), casadi {report['casadi']}.",
        "",
        "## The default solve (cold process cache)",
        "",
        "| build: graph [s] | build: IPOPT setup [s] | solve [s] | iterations | per iteration [ms] "
        "| Hessian evals [s] | other functions [s] | IPOPT + MUMPS [s] |",
        "|---|---|---|---|---|---|---|---|",
        f"| {d['nlp_build_s']:.1f} | {d['solver_setup_s']:.1f} | {d['solve_s']:.2f} | {d['iterations']} | "
        f"{d['per_iteration_ms']:.0f} | {d['hessian_s']:.2f} | {d['other_functions_s']:.2f} | "
        f"{d['ipopt_and_linear_solver_s']:.2f} |",
        "",
        "## Per constraint family",
        "",
        "| family | rows | graph nodes | Jacobian nnz | Hessian nnz (upper) | Hessian graph nodes "
        "| differentiation [s] |",
        "|---|---|---|---|---|---|---|",
    ]
    fams = report["families"]
    total_nodes = sum(r["hessian_graph_nodes"] for r in fams) or 1
    for r in sorted(fams, key=lambda r: -r["hessian_graph_nodes"]):
        share = 100 * r["hessian_graph_nodes"] / total_nodes
        lines.append(
            f"| {r['family']} | {r['rows']} | {r['graph_nodes']:,} | {r['jacobian_nnz']:,} | {r['hessian_nnz']:,} | "
            f"{r['hessian_graph_nodes']:,} ({share:.0f} %) | {r['differentiation_s']:.1f} |"
        )
    lines += [
        "",
        "## Solver variants, same NLP and start",
        "",
        "| linear solver | Hessian | TO config | status | setup [s] | solve [s] | iterations | functions [s] "
        "| IPOPT + linear solver [s] | fine check |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in report["variants"]:
        config = ", ".join(f"{k}={v}" for k, v in r["config"].items()) or "default"
        head = f"| {r['linear_solver']} | {r['hessian']} | {config} |"
        if r["status"] == "unavailable":
            lines.append(f"{head} unavailable ({r['error']}) | | | | | | |")
            continue
        check = "not checked" if "fine_check_failed" not in r else ", ".join(r["fine_check_failed"]) or "passes"
        lines.append(
            f"{head} {r['status']} | {r['setup_s']:.1f} | {r['solve_s']:.2f} | {r['iterations']} | "
            f"{r['functions_s']:.2f} | {r['ipopt_and_linear_solver_s']:.2f} | {check} |"
        )
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--scenario", default="TrotForward", help=f"a registered scenario ({', '.join(SCENARIOS)})")
    ap.add_argument("--out", default="results", help="folder for to_profile.{json,md}")
    args = ap.parse_args(argv)
    if args.scenario not in SCENARIOS:
        ap.error(f"--scenario: unknown {args.scenario!r}; valid: {', '.join(SCENARIOS)}")
    report = {
        "scenario": args.scenario,
        "casadi": ca.__version__,
        "omp_num_threads": os.environ.get("OMP_NUM_THREADS", "unset"),
        "default": default_solve(args.scenario),
    }
    print(json.dumps(report["default"], indent=2), flush=True)
    nlp = build(args.scenario)
    report["families"] = family_breakdown(nlp)
    report["variants"] = []
    for linear_solver, hessian, overrides in VARIANTS:
        variant_nlp = build(args.scenario, **overrides) if overrides else nlp
        report["variants"].append(solver_variant(variant_nlp, linear_solver, hessian, overrides))
        print(json.dumps(report["variants"][-1]), flush=True)
    md = markdown(report)
    out = Path(args.out)
    atomic_write(out / "to_profile.json", json.dumps(report, indent=2) + "\n")
    atomic_write(out / "to_profile.md", md)
    print(md)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
