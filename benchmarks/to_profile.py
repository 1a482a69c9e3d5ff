"""Where a TO solve's time goes, for one scenario, and what the usual remedies change.

1. **The default solve** (`planners.to.solver.plan`): building the problem (``nlp_build_s``: the
   Python graph with the kernels' calls recorded and the assembly of the derivatives from them,
   `planners.to.assembly`), IPOPT's setup (``solver_setup_s``), casadi function evaluations
   inside IPOPT (the Lagrangian's Hessian apart), and the rest of IPOPT (its linear algebra with
   MUMPS).
2. **Per constraint family**: rows, the size of its expression graph, the nonzeros of its
   Jacobian and of its Lagrangian Hessian, and the size of the Hessian's graph (what IPOPT's setup
   generates and every iteration evaluates) with the time to generate it alone.
3. **Solver variants** on the same NLP from the same start: the assembled derivatives (`plan`'s)
   against casadi's differentiation of the inlined graph in IPOPT's setup; the linear solvers this casadi's
   IPOPT offers (MUMPS, SPRAL; the HSL ones where the library is found), and IPOPT's
   limited-memory (L-BFGS) Hessian, which TOWR uses, instead of the exact one; and the phase
   durations fixed at the gait's (`TOConfig.optimize_durations`), TOWR's default; and the base
   states at the wheels' moving times lifted into variables (`TOConfig.lift_base_states`). Each: setup,
   solve, iterations, status (or why it is unavailable), and whether the plan passes the fine-grid
   check.

4. **Kernels** (`planners.to.kernels`), the per-point Functions the rows are built of, with the
   lifted base states: per kernel, its calls, inputs, outputs and graph nodes, and its local
   derivatives (the Jacobian of its outputs and the Hessian of a weighted sum of them in its own
   inputs, what a TOWR-like assembly of the NLP's derivatives from its points needs): their graph
   size and generation time, and one evaluation at every calling point in casadi's virtual
   machine and compiled (all kernels in one C file, ``gcc -O1``; its compile time). And the
   same NLP on MX symbols, the kernels left as calls, solved as `plan` solves: its graph, setup,
   solve and the size of casadi's Hessian graph.

Writes ``results/to_profile.json`` and ``results/to_profile.md``. About 6 min on one core for
TrotForward. Run: ``python benchmarks/to_profile.py [--scenario TrotForward] [--out results]``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import tempfile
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
    ("mumps", "assembled", {}),
    ("mumps", "exact", {}),
    ("spral", "exact", {}),
    ("ma27", "exact", {}),
    ("ma57", "exact", {}),
    ("mumps", "limited-memory", {}),
    ("mumps", "exact", {"optimize_durations": False}),
    ("mumps", "exact", {"lift_base_states": True}),
)
"""(linear solver, Hessian, `TOConfig` overrides) tried in section 3; the first is `plan`'s
default (the exact derivatives assembled from the kernels' points, `planners.to.assembly`), the
others give IPOPT casadi's differentiation of the inlined graph (``exact``) or L-BFGS.
``optimize_durations=False`` fixes the phase durations at the gait's (TOWR's default):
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


def build(name: str, record: bool = False, **overrides) -> NlpFormulation:
    """The NLP `plan` builds for `name` from its heuristic guess, `TOConfig` overridden; its kernel
    calls recorded (`plan`'s assembled derivatives) with `record`, else inlined."""
    scenario, robot = make_scenario(name), default_robot_params()
    guess, schedule = to_solver._guess(scenario, robot, robot.total_mass, None)
    model = ControlModel(robot, scenario.terrain.friction)
    return NlpFormulation(scenario, robot, schedule, guess, TOConfig(**overrides), model=model, record_kernels=record)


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


def kernel_breakdown(name: str, workdir: Path) -> dict:
    """Section 4: the kernels of `name`'s lifted NLP and their local derivatives, and its MX build."""
    nlp = build(name, lift_base_states=True)
    rows, mapped = [], []
    for (kernel, _), function in nlp.row_kernels:
        calls = nlp.kernels.calls[(kernel, _)]
        inputs = function.sx_in()
        x = ca.vertcat(*(ca.vec(a) for a in inputs))
        outputs = ca.vertcat(*(ca.vec(o) for o in function.call(inputs)))
        lam = ca.SX.sym("lam", outputs.numel())
        t0 = time.perf_counter()
        hessian, _ = ca.hessian(ca.dot(lam, outputs), x)
        local = ca.Function(f"d_{kernel}", [*inputs, lam], [ca.triu(hessian), ca.jacobian(outputs, x)])
        generation = time.perf_counter() - t0
        batch = local.map(calls)
        args = [np.random.default_rng(0).random(batch.size_in(k)) for k in range(batch.n_in())]
        t0 = time.perf_counter()
        for _ in range(5):
            batch(*args)
        vm = (time.perf_counter() - t0) / 5
        mapped.append((batch, args))
        rows.append(
            {
                "kernel": kernel,
                "calls": calls,
                "inputs": int(x.numel()),
                "outputs": int(outputs.numel()),
                "graph_nodes": int(function.n_nodes()),
                "derivative_graph_nodes": int(local.n_nodes()),
                "generation_s": generation,
                "vm_all_calls_s": vm,
            }
        )
    # every kernel's local derivatives at every calling point, compiled into one library
    generator = ca.CodeGenerator("to_kernels.c")
    for batch, _ in mapped:
        generator.add(batch)
    source = Path(generator.generate(str(workdir) + os.sep))
    t0 = time.perf_counter()
    subprocess.run(["gcc", "-fPIC", "-shared", "-O1", str(source), "-o", str(workdir / "to_kernels.so")], check=True)
    compile_s = time.perf_counter() - t0
    for row, (batch, args) in zip(rows, mapped, strict=True):
        compiled = ca.external(batch.name(), str(workdir / "to_kernels.so"))
        t0 = time.perf_counter()
        for _ in range(20):
            compiled(*args)
        row["compiled_all_calls_s"] = (time.perf_counter() - t0) / 20
    report = {"kernels": rows, "compile_s": compile_s, "source_mb": source.stat().st_size / 1e6}
    # the same NLP on MX symbols
    t0 = time.perf_counter()
    scenario, robot = make_scenario(name), default_robot_params()
    guess, schedule = to_solver._guess(scenario, robot, robot.total_mass, None)
    mx = NlpFormulation(
        scenario, robot, schedule, guess, nlp.config, ControlModel(robot, scenario.terrain.friction), symbols=ca.MX
    )
    report["mx_graph_build_s"] = time.perf_counter() - t0
    report["sx_graph_nodes"] = int(ca.Function("fg", [nlp.w], [nlp.f, nlp.g]).n_nodes())
    report["mx_graph_nodes"] = int(ca.Function("fg", [mx.w], [mx.f, mx.g]).n_nodes())
    t0 = time.perf_counter()
    solver = ca.nlpsol("to", "ipopt", {"x": mx.w, "f": mx.f, "g": mx.g}, to_solver._options(mx.config))
    report["mx_setup_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    solver(x0=to_solver._initial_point(mx, None), lbx=mx.lbw, ubx=mx.ubw, lbg=mx.lbg, ubg=mx.ubg)
    report["mx_solve_s"] = time.perf_counter() - t0
    st = solver.stats()
    report["mx_status"], report["mx_iterations"] = st["return_status"], int(st["iter_count"])
    report["mx_hessian_s"] = float(st.get("t_wall_nlp_hess_l", 0.0))
    report["mx_hessian_graph_nodes"] = int(solver.get_function("nlp_hess_l").n_nodes())
    return report


def linear_solver_available(name: str) -> bool:
    """Whether this casadi's IPOPT has the linear solver `name` (tried on a one-variable NLP, so
    an unavailable one costs no setup of the TO)."""
    x = ca.SX.sym("x")
    options = {"ipopt.print_level": 0, "print_time": False, "ipopt.linear_solver": name}
    try:
        solver = ca.nlpsol("probe", "ipopt", {"x": x, "f": (x - 1) ** 2}, options)
        solver(x0=0.0)
    except RuntimeError:
        return False
    return solver.stats()["return_status"] != "Invalid_Option"


def solver_variant(nlp: NlpFormulation, linear_solver: str, hessian: str, overrides: dict) -> dict:
    """Section 3: one (linear solver, Hessian, config overrides) from the heuristic start (`nlp`
    built with those overrides)."""
    options = to_solver._options(nlp.config)
    options["ipopt.linear_solver"] = linear_solver
    row = {"linear_solver": linear_solver, "hessian": hessian, "config": overrides}
    if not linear_solver_available(linear_solver):
        return {**row, "status": "unavailable", "error": f"IPOPT here has no {linear_solver}: Invalid_Option"}
    try:
        t0 = time.perf_counter()
        if hessian == "assembled":
            problem, derivatives = nlp.assembled().functions()
            solver = ca.nlpsol("to", "ipopt", problem, options | derivatives)
        else:
            options["ipopt.hessian_approximation"] = hessian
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
    if hessian != "limited-memory":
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
    for r in report["variants"]:
        if "build_s" in r:
            lines += [
                "",
                f"``assembled``: the derivatives IPOPT gets assembled from the kernels' points "
                f"(`planners.to.assembly`, `plan`'s default), built with the graph in {r['build_s']:.1f} s; "
                "``exact``: casadi's differentiation of the inlined graph in IPOPT's setup.",
            ]
    k = report.get("kernels")
    if k:
        lines += [
            "",
            "## Kernels (lifted base states)",
            "",
            "| kernel | calls | inputs | outputs | graph nodes | local derivatives: nodes | generation [ms] "
            "| all calls, VM [ms] | all calls, compiled [ms] |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        for r in k["kernels"]:
            lines.append(
                f"| {r['kernel']} | {r['calls']} | {r['inputs']} | {r['outputs']} | {r['graph_nodes']:,} | "
                f"{r['derivative_graph_nodes']:,} | {1000 * r['generation_s']:.0f} | "
                f"{1000 * r['vm_all_calls_s']:.2f} | {1000 * r['compiled_all_calls_s']:.2f} |"
            )
        total = {key: sum(r[key] for r in k["kernels"]) for key in ("generation_s", "vm_all_calls_s")}
        compiled = sum(r["compiled_all_calls_s"] for r in k["kernels"])
        lines += [
            f"| all | {sum(r['calls'] for r in k['kernels'])} | | | | | {1000 * total['generation_s']:.0f} | "
            f"{1000 * total['vm_all_calls_s']:.2f} | {compiled * 1000:.2f} |",
            "",
            f"Compiling every kernel's local derivatives: {k['source_mb']:.1f} MB of C, {k['compile_s']:.1f} s "
            "(gcc -O1).",
            "",
            f"The same NLP on MX symbols, the kernels left as calls: {k['mx_graph_nodes']:,} graph nodes "
            f"(SX: {k['sx_graph_nodes']:,}), built in {k['mx_graph_build_s']:.1f} s; IPOPT setup "
            f"{k['mx_setup_s']:.1f} s, solve {k['mx_solve_s']:.2f} s ({k['mx_status']}, {k['mx_iterations']} "
            f"iterations, Hessian evaluations {k['mx_hessian_s']:.2f} s), casadi's Hessian graph "
            f"{k['mx_hessian_graph_nodes']:,} nodes.",
        ]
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
        if hessian == "assembled":
            t0 = time.perf_counter()
            variant_nlp = build(args.scenario, record=True, **overrides)
            variant_nlp.assembled().functions()
            assembly_s = time.perf_counter() - t0
        else:
            variant_nlp = build(args.scenario, **overrides) if overrides else nlp
            assembly_s = None
        report["variants"].append(solver_variant(variant_nlp, linear_solver, hessian, overrides))
        if assembly_s is not None:  # the graph with the kernels recorded, and their assembly
            report["variants"][-1]["build_s"] = assembly_s
        print(json.dumps(report["variants"][-1]), flush=True)
    with tempfile.TemporaryDirectory() as workdir:
        report["kernels"] = kernel_breakdown(args.scenario, Path(workdir))
    print(json.dumps({k: v for k, v in report["kernels"].items() if k != "kernels"}), flush=True)
    md = markdown(report)
    out = Path(args.out)
    atomic_write(out / "to_profile.json", json.dumps(report, indent=2) + "\n")
    atomic_write(out / "to_profile.md", md)
    print(md)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
