"""The QP solvers behind `solve_qp` agree on the WBC's own QPs."""

from __future__ import annotations

import numpy as np
import pytest

from baselines.wbc_only import WbcOnlyPolicy
from controllers.qp import QP_SOLVERS, solve_qp
from wl_envs.env import WheeledLeggedEnv
from wl_envs.errors import UnknownNameError


def _recorded_problems(n_ticks=240, every=40):
    env = WheeledLeggedEnv("TrotForward")
    policy = WbcOnlyPolicy(env)
    obs, _ = env.reset(seed=0)
    problems = []
    for i in range(n_ticks):
        action, _ = policy.predict(obs)
        if i % every == 0:
            problems.append(policy.wbc.last_problem)
        obs, *_ = env.step(action)
    return problems


@pytest.mark.parametrize("solver", [s for s in QP_SOLVERS if s != "daqp"])
def test_solvers_agree_with_daqp(solver):
    """Same optimum (objective to 2e-6, relative), same accelerations and same net contact
    force. The forces themselves may differ along the internal force between two wheels in
    contact, a direction the cost barely sees once friction rows are active: OSQP's 1e-5
    tolerance leaves up to ~4 N there (TrotForward, the WBC's QPs on the DC envelope; the
    objective differs by up to 3.8e-3 out of 3232, 1.2e-6). Where daqp needs its soft rows (the torque limits;
    the other solvers make them hard), the others must report the hard problem infeasible."""
    if solver == "proxsuite":
        pytest.importorskip("proxsuite")
    nv = 22  # the WBC's x = (qdd, f): 22 accelerations, then 3 force components per wheel
    agreed = 0
    for p in _recorded_problems():
        ref = solve_qp(p, "daqp")
        other = solve_qp(p, solver)
        assert ref.ok, ref.status
        soft = p.soft
        slack = np.maximum(np.maximum(p.A[soft] @ ref.x - p.u[soft], p.l[soft] - p.A[soft] @ ref.x), 0.0).max(initial=0)
        if slack > 1e-3:  # daqp needed its soft rows (torque limits): hard, the problem has no solution
            assert not other.ok, f"{solver} solved a QP whose torque rows daqp could only meet with {slack} N m slack"
            continue
        assert other.ok, other.status
        agreed += 1
        cost = [0.5 * r.x @ p.H @ r.x + p.g @ r.x for r in (ref, other)]
        assert abs(cost[1] - cost[0]) <= 2e-6 * abs(cost[0]), f"{solver}'s optimum differs from daqp's"
        scale = np.abs(ref.x).max()
        assert np.abs(other.x[:nv] - ref.x[:nv]).max() <= 1e-3 * scale, f"{solver}'s accelerations differ"
        net = [r.x[nv:].reshape(-1, 3).sum(axis=0) for r in (ref, other)]
        assert np.abs(net[1] - net[0]).max() <= 1e-3 * scale, f"{solver}'s net contact force differs"
        eq = p.eq
        assert np.abs(p.A[eq] @ ref.x - p.l[eq]).max() <= 1e-8  # daqp holds the equalities exactly
    assert agreed >= 4  # of the 6 recorded ticks


def test_unknown_solver_lists_the_valid_ones():
    p = _recorded_problems(1, 1)[0]
    with pytest.raises(UnknownNameError, match="daqp"):
        solve_qp(p, "cplex")
