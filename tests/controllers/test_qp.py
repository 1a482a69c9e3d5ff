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
    if solver == "proxsuite":
        pytest.importorskip("proxsuite")
    for p in _recorded_problems():
        ref = solve_qp(p, "daqp")
        other = solve_qp(p, solver)
        assert ref.ok and other.ok, (ref.status, other.status)
        scale = np.abs(ref.x).max()
        assert np.abs(other.x - ref.x).max() <= 1e-3 * scale, f"{solver} differs from daqp"
        eq = p.eq
        assert np.abs(p.A[eq] @ ref.x - p.l[eq]).max() <= 1e-8  # daqp holds the equalities exactly


def test_unknown_solver_lists_the_valid_ones():
    p = _recorded_problems(1, 1)[0]
    with pytest.raises(UnknownNameError, match="daqp"):
        solve_qp(p, "cplex")
