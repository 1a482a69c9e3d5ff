"""The WBC's QP solver, behind one function.

    minimize 0.5 x'Hx + g'x   s.t.   lo <= x <= hi,   l <= A x <= u

with some rows of A marked equality (l = u) and some *soft* (they may be violated when
nothing else is feasible; the WBC marks its torque limits soft). `solve_qp` dispatches to one
of `QP_SOLVERS`:

- ``"daqp"`` (default): dense dual active-set, exact on the active set; native soft rows.
- ``"proxsuite"``: dense proximal interior/ALM (optional dependency); soft rows become hard.
- ``"osqp"``: sparse ADMM; it refactorizes every call here since the values change, and soft
  rows become hard.

daqp is the default because it is the fastest of the three on the WBC's closed-loop QPs and
the only one with soft rows (`benchmarks/wbc_benchmark.py` compares them).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from wl_envs.errors import UnknownNameError

QP_SOLVERS = ("daqp", "proxsuite", "osqp")
INF = 1e30  # what "no bound" is written as (daqp's infinity)
# daqp penalizes a soft row's violation s by s^2 / rho_soft: 1e-10 keeps slack to ~1e-4 N m
# when the hard problem is feasible (its default 1e-6 let trot torques exceed the limit by 0.07 N m)
_DAQP_RHO_SOFT = 1e-10


@dataclass
class QpProblem:
    """One QP; arrays are float64. Shapes: H (n, n), g (n,), lo/hi (n,), A (m, n), l/u (m,),
    eq (m,) bool (rows with l = u held exactly), soft (m,) bool."""

    H: np.ndarray
    g: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    A: np.ndarray
    l: np.ndarray
    u: np.ndarray
    eq: np.ndarray
    soft: np.ndarray


@dataclass
class QpResult:
    """x: the solution (None when the solver failed); ok; status: the solver's own word;
    solve_time_s: wall time of the solver call; iterations."""

    x: np.ndarray | None
    ok: bool
    status: str
    solve_time_s: float
    iterations: int


def _daqp(p: QpProblem) -> QpResult:
    import daqp

    sense = np.zeros(len(p.lo) + len(p.l), dtype=np.int32)
    fixed = p.lo == p.hi
    sense[: len(p.lo)][fixed] = 5
    rows = sense[len(p.lo) :]
    rows[p.eq] = 5
    rows[p.soft & ~p.eq] = 8
    upper = np.concatenate([p.hi, p.u])
    lower = np.concatenate([p.lo, p.l])
    t0 = time.perf_counter()
    x, _, flag, info = daqp.solve(p.H, p.g, p.A, upper, lower, sense, rho_soft=_DAQP_RHO_SOFT)
    dt = time.perf_counter() - t0
    ok = flag in (1, 2) and math.isfinite(np.sum(x))  # 2: optimal with soft rows violated; a NaN or inf sums to one
    return QpResult(np.asarray(x) if ok else None, ok, f"daqp exitflag {flag}", dt, int(info["iterations"]))


def _proxsuite(p: QpProblem) -> QpResult:
    import proxsuite

    n = len(p.g)
    eq = p.eq
    A_in = np.vstack([p.A[~eq], np.eye(n)])
    l_in = np.concatenate([p.l[~eq], np.maximum(p.lo, -INF)])
    u_in = np.concatenate([p.u[~eq], np.minimum(p.hi, INF)])
    qp = proxsuite.proxqp.dense.QP(n, int(eq.sum()), len(l_in))
    qp.settings.eps_abs = 1e-7
    # its default infeasibility thresholds (1e-4) declared a feasible WBC QP (TrotForward, tick 200
    # of `tests/controllers/test_qp.py`) primal infeasible after 30 iterations; 1e-8 solves it
    # in 35, within 2e-7 of daqp
    qp.settings.eps_primal_inf = qp.settings.eps_dual_inf = 1e-8
    t0 = time.perf_counter()
    qp.init(p.H, p.g, p.A[eq], p.l[eq], A_in, l_in, u_in)
    qp.solve()
    dt = time.perf_counter() - t0
    status = qp.results.info.status
    ok = status == proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED and bool(np.all(np.isfinite(qp.results.x)))
    return QpResult(qp.results.x.copy() if ok else None, ok, str(status), dt, int(qp.results.info.iter))


def _osqp(p: QpProblem) -> QpResult:
    import osqp
    from scipy import sparse

    n = len(p.g)
    A = sparse.csc_matrix(np.vstack([np.eye(n), p.A]))
    lo = np.concatenate([np.maximum(p.lo, -np.inf), p.l])
    hi = np.concatenate([np.minimum(p.hi, np.inf), p.u])
    lo[lo <= -INF], hi[hi >= INF] = -np.inf, np.inf
    solver = osqp.OSQP()
    t0 = time.perf_counter()
    solver.setup(
        sparse.triu(sparse.csc_matrix(p.H), format="csc"),
        p.g,
        A,
        lo,
        hi,
        verbose=False,
        eps_abs=1e-5,
        eps_rel=1e-5,
        polishing=True,
        max_iter=20000,
    )
    res = solver.solve(raise_error=False)
    dt = time.perf_counter() - t0
    ok = res.info.status_val == osqp.SolverStatus.OSQP_SOLVED and bool(np.all(np.isfinite(res.x)))
    return QpResult(res.x.copy() if ok else None, ok, res.info.status, dt, int(res.info.iter))


_BACKENDS = {"daqp": _daqp, "proxsuite": _proxsuite, "osqp": _osqp}


def solve_qp(problem: QpProblem, solver: str = "daqp") -> QpResult:
    """Solve `problem` with one of `QP_SOLVERS`; never raises on a failed solve (see `QpResult.ok`)."""
    if solver not in _BACKENDS:
        raise UnknownNameError("QP solver", solver, QP_SOLVERS)
    return _BACKENDS[solver](problem)
