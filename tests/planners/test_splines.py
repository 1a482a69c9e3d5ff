"""The splines' casadi fast path (one cached Function per shape) builds the same arithmetic as the
plain expressions: equal values, bit for bit, on symbols and on numbers."""

from __future__ import annotations

import casadi as ca
import numpy as np

from planners.to.splines import _hermite, _rotation_matrix, hermite, rotation_matrix


def test_hermite_and_rotation_on_symbols_equal_the_plain_expressions():
    rng = np.random.default_rng(0)
    x0, v0, x1, v1 = (ca.SX.sym(n, 3) for n in ("x0", "v0", "x1", "v1"))
    d, s, e = ca.SX.sym("d"), ca.SX.sym("s"), ca.SX.sym("e", 3)
    fast = ca.Function("fast", [x0, v0, x1, v1, d, s, e], [*hermite(x0, v0, x1, v1, d, s), rotation_matrix(e)])
    plain = ca.Function("plain", [x0, v0, x1, v1, d, s, e], [*_hermite(x0, v0, x1, v1, d, s), _rotation_matrix(e)])
    for _ in range(5):
        nodes = [rng.normal(size=3) for _ in range(4)]
        args = [*nodes, rng.uniform(0.05, 0.3), rng.uniform(0.0, 0.3), rng.normal(size=3)]
        for a, b in zip(fast(*args), plain(*args), strict=True):
            assert np.array_equal(np.asarray(a), np.asarray(b))
    # numbers take the plain path; a numeric duration with symbolic nodes takes the fast one
    nodes = [rng.normal(size=3) for _ in range(4)]
    assert np.array_equal(hermite(*nodes, 0.2, 0.05)[0], _hermite(*nodes, 0.2, 0.05)[0])
    mixed = ca.Function("mixed", [x0], [hermite(x0, v0 * 0, x1 * 0, v1 * 0, 0.2, 0.05)[0]])
    assert np.array_equal(np.asarray(mixed(nodes[0])).ravel(), _hermite(nodes[0], 0, 0, 0, 0.2, 0.05)[0])
