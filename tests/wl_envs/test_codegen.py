"""Compiled casadi functions: the numpy call (ctypes on the cached library) gives casadi's own
numbers bit for bit, sparse outputs included, and rejects inputs of the wrong shape."""

from __future__ import annotations

import shutil

import casadi as ca
import numpy as np
import pytest

from wl_envs.codegen import NumpyCall, compiled, compiled_numpy

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None and shutil.which("cc") is None, reason="no C compiler")


def _function() -> ca.Function:
    x = ca.SX.sym("x", 3)
    u = ca.SX.sym("u", 2)
    y = ca.vertcat(ca.sin(x[0]) * u[0], x[1] * x[2] + u[1], ca.exp(-x[2]))  # a Jacobian with structural zeros
    return ca.Function("toy", [x, u], [y, ca.jacobian(y, x), ca.jacobian(y, u)]).map(4)


def test_numpy_call_equals_casadi_bit_for_bit(tmp_path, monkeypatch):
    monkeypatch.setenv("WL_ENVS_CACHE", str(tmp_path))
    f = _function()
    fast = compiled_numpy(f)
    assert isinstance(fast, NumpyCall)
    assert any(not f.sparsity_out(i).is_dense() for i in range(f.n_out()))
    rng = np.random.default_rng(0)
    args = (rng.normal(size=(3, 4)), rng.normal(size=(2, 4)))
    reference = [np.asarray(v) for v in compiled(f)(*args)]
    for ours, theirs in zip(fast(*args), reference, strict=True):
        assert ours.shape == theirs.shape and ours.flags["C_CONTIGUOUS"]
        assert np.array_equal(ours, theirs)
    with pytest.raises(ValueError, match="shape"):
        fast(np.zeros((4, 3)), args[1])
