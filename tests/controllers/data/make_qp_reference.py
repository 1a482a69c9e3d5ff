"""Regenerate ``qp_reference.npz``: the WBC's and the MPC's QP matrices at recorded states.

The stored file was made with the code before the QPs were assembled from task and constraint
objects (commit c81b2a9: constant torque caps, the references shipped then; TrotForward's is
kept as ``TrotForward_792d824``); `tests/controllers/test_qp_terms.py` checks that today's
assembly gives the same matrices with those caps and that reference. Rerun only for an intended change of a QP:
``python tests/controllers/data/make_qp_reference.py``.
"""

from __future__ import annotations

from dataclasses import fields
from pathlib import Path
from typing import ClassVar

import numpy as np
import osqp

import controllers.mpc as mpc_module
from controllers.expert import ExpertPolicy
from controllers.mpc import FeedbackMpc, MpcConfig
from controllers.wbc import WbcTarget
from wl_envs.env import WheeledLeggedEnv
from wl_envs.rotations import matrix_to_euler

OUT = Path(__file__).with_name("qp_reference.npz")
WBC_TICKS = {"TrotForward": (0, 130, 301, 455), "Stairs": (0, 200, 420, 700)}
MPC_CASES = ((False, 0.0), (False, 0.55), (True, 0.55))  # (torque_limits, t [s])
_OSQP = osqp.OSQP


def _wbc_records(name: str, out: dict) -> ExpertPolicy:
    env = WheeledLeggedEnv(name, reset_noise_scale=0.02)
    policy = ExpertPolicy(env)
    wbc = policy.wbc
    seen = {}
    inner = wbc.compute

    def recording(q, v, target):
        result = inner(q, v, target)
        seen[wbc.ticks - 1] = (q.copy(), v.copy(), target, wbc.last_problem)
        return result

    wbc.compute = recording
    obs, _ = env.reset(seed=1)
    policy.reset()
    for _ in range(max(WBC_TICKS[name]) + 1):
        obs, *_ = env.step(policy.predict(obs)[0])
    for tick in WBC_TICKS[name]:
        q, v, target, p = seen[tick]
        key = f"wbc/{name}/{tick}"
        out[f"{key}/q"], out[f"{key}/v"] = q, v
        for f in fields(WbcTarget):
            out[f"{key}/target/{f.name}"] = np.asarray(getattr(target, f.name))
        for f in ("H", "g", "lo", "hi", "A", "l", "u", "eq", "soft"):
            out[f"{key}/{f}"] = getattr(p, f)
    out[f"wbc/{name}/mu"] = np.float64(wbc.control_model.friction)
    return policy


class _Recording:
    """Stands in for osqp.OSQP and records what the MPC hands it."""

    last: ClassVar[dict] = {}

    def __init__(self):
        self._inner = _OSQP()

    def setup(self, P, q, A, l, u, **kw):
        _Recording.last = {"q": q.copy(), "l": l.copy(), "u": u.copy()}
        for name, m in (("P", P), ("A", A)):  # CSC, as OSQP receives them
            _Recording.last |= {f"{name}_data": m.data.copy(), f"{name}_indices": m.indices, f"{name}_indptr": m.indptr}
        return self._inner.setup(P, q, A, l, u, **kw)

    def __getattr__(self, name):
        return getattr(self._inner, name)


def _mpc_records(policy: ExpertPolicy, out: dict) -> None:
    ref = policy.reference
    rng = np.random.default_rng(0)
    mpc_module.osqp.OSQP = _Recording
    try:
        for torque_limits, t in MPC_CASES:
            mpc = FeedbackMpc(policy.control_model, ref, MpcConfig(torque_limits=torque_limits))
            k = ref.index(t)
            x = np.concatenate([ref.base_pos[k], matrix_to_euler(ref.base_R[k]), ref.base_vel[k], ref.base_omega[k]])
            x = x + rng.normal(0.0, 0.01, 12)
            assert mpc.update(t, x)
            key = f"mpc/{int(torque_limits)}/{t}"
            out[f"{key}/x"] = x
            for name, value in _Recording.last.items():
                out[f"{key}/{name}"] = value
            out[f"{key}/plan_u"], out[f"{key}/plan_K0"] = mpc.plan.u, mpc.plan.K[0]
    finally:
        mpc_module.osqp.OSQP = _OSQP


def main() -> None:
    out: dict = {}
    _wbc_records("Stairs", out)
    policy = _wbc_records("TrotForward", out)
    _mpc_records(policy, out)
    np.savez_compressed(OUT, **out)
    print(f"wrote {OUT} ({OUT.stat().st_size / 1024:.0f} KiB, {len(out)} arrays)")


if __name__ == "__main__":
    main()
