"""Building blocks of the controllers' QPs, in mink's style: a task returns its cost terms, a
constraint its rows, and one assembler stacks them and owns every offset.

    minimize 0.5 x'Hx + g'x   s.t.   lo <= x <= hi,   l <= A x <= u

The decision vector is a sequence of named blocks (`VariableLayout`, e.g. joint accelerations
and contact forces). A term addresses variables by block name (and, where it concerns part of
a block, by columns within it) and numbers its own rows from 0: no term knows where another
term's variables or rows sit, so a task or limit is one object with its own test. `assemble`
builds the dense `QpProblem` the WBC hands `controllers.qp.solve_qp`; the MPC's fixed-pattern
sparse QP has its own assembler (`controllers.mpc_terms.SparseQpAssembler`) on the same idea.

`friction_polygon` is the friction pyramid both QPs use.
"""

from __future__ import annotations

from collections.abc import Iterable
from functools import cache
from typing import NamedTuple

import numpy as np

from controllers.qp import INF, QpProblem
from wl_envs.constants import FRICTION_FACETS

_NEXT, _AFTER = np.array([1, 2, 0]), np.array([2, 0, 1])


def cross3(a: np.ndarray, b: np.ndarray, axis: int = -1) -> np.ndarray:
    """a x b along `axis` (length 3 in both; the other axes broadcast), without `np.cross`'s
    per-call overhead (tens of us): component i is ``a[i+1] b[i+2] - a[i+2] b[i+1]``, indices
    mod 3, np.cross's arithmetic."""
    if np.ndim(a) == 1 and np.ndim(b) == 1:
        return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])
    a, b = np.asarray(a), np.asarray(b)
    return a.take(_NEXT, axis) * b.take(_AFTER, axis) - a.take(_AFTER, axis) * b.take(_NEXT, axis)


@cache
def _facet_directions(facets: int) -> tuple[np.ndarray, np.ndarray, float]:
    angles = 2 * np.pi * np.arange(facets) / facets
    cos, sin = np.cos(angles), np.sin(angles)
    cos.flags.writeable = sin.flags.writeable = False
    return cos, sin, float(np.cos(np.pi / facets))


def friction_polygon(normal: np.ndarray, mu: float, facets: int = FRICTION_FACETS) -> np.ndarray:
    """Rows G of the friction pyramid about the unit `normal`: ``G f <= 0`` for a contact force
    f [any unit] inside the regular `facets`-gon pyramid inscribed in the cone
    ``|f_t| <= mu f . n`` (its vertices lie on the cone). Shape (facets, 3).

    Facet k's outward direction in the tangent plane is ``cos(a_k) t1 + sin(a_k) t2``,
    a_k = 2 pi k / facets, with t1 the world x axis projected on the plane and t2 = n x t1 (for
    n = z: t1 = x, t2 = y); its row bounds the tangential force along that direction by the
    apothem ``mu cos(pi / facets) f . n``.
    """
    n = normal
    t1 = np.array([1.0, 0.0, 0.0]) - n[0] * n
    t1 /= np.sqrt(t1 @ t1)
    t2 = cross3(n, t1)
    cos, sin, apothem = _facet_directions(facets)
    return cos[:, None] * t1 + sin[:, None] * t2 - (mu * apothem) * n


class VariableLayout:
    """The decision vector as named blocks, in order: ``VariableLayout(qdd=22, f=12)``.

    ``layout[name]`` is the block's slice of x; `size` the length of x.
    """

    def __init__(self, **sizes: int):
        self.blocks: dict[str, slice] = {}
        start = 0
        for name, n in sizes.items():
            self.blocks[name] = slice(start, start + int(n))
            start += int(n)
        self.size = start
        self._unbounded = (np.full(start, -INF), np.full(start, INF))

    def __getitem__(self, name: str) -> slice:
        return self.blocks[name]

    def unbounded(self) -> tuple[np.ndarray, np.ndarray]:
        """Fresh (lower, upper) bounds of x, -`INF` and `INF`: copies of arrays made once."""
        return self._unbounded[0].copy(), self._unbounded[1].copy()

    def columns(self, block: str, cols: slice | None) -> slice:
        """Columns of x for `cols` (a slice within `block`, None for all of it)."""
        s = self.blocks[block]
        return s if cols is None else slice(s.start + cols.start, s.start + cols.stop)


class Objective(NamedTuple):
    """A cost term ``0.5 x_b' H x_b + c' x_b`` on the variables x_b of one block.

    Dense (``cols`` None): H Shape (n_b, n_b) over the whole block, c Shape (n_b,).
    Diagonal (``cols`` an integer array of positions within the block): H a scalar or Shape
    (len(cols),), the weights of those variables' squares; c Shape (len(cols),).
    c may be None (no linear term).
    """

    block: str
    H: np.ndarray | float
    c: np.ndarray | None
    cols: np.ndarray | None = None


class Constraint(NamedTuple):
    """Rows ``l <= sum A_b x_b <= u``, Shape (m,) each.

    A: triples (block, cols, matrix): matrix Shape (m, n) multiplies the block's columns
    `cols` (a slice within the block; None for all n_b of them).
    eq: rows held exactly (l = u); soft: rows the solver may violate when nothing else is
    feasible. A bool applies to every row; an array (m,) row by row.
    """

    A: tuple
    l: np.ndarray
    u: np.ndarray
    eq: bool | np.ndarray = False
    soft: bool | np.ndarray = False


class Bounds(NamedTuple):
    """``lo <= x_b[cols] <= hi`` on one block (cols a slice within it, None for all of it);
    bounds of several terms on one variable intersect."""

    block: str
    cols: slice | None
    lo: np.ndarray | float
    hi: np.ndarray | float


def assemble(
    layout: VariableLayout,
    objectives: Iterable[Objective | None],
    constraints: Iterable[Constraint],
    bounds: Iterable[Bounds] = (),
) -> QpProblem:
    """The `QpProblem` of the terms: costs summed in the order given (None entries skipped),
    constraint rows stacked in the order given, bounds intersected (unbounded: +-`INF`)."""
    n = layout.size
    H = np.zeros((n, n))
    diagonal = H.reshape(-1)[:: n + 1]  # a view: H's diagonal entries, added to in place
    g = np.zeros(n)
    blocks = layout.blocks
    for o in objectives:
        if o is None:
            continue
        s = blocks[o.block]
        if o.cols is None:
            H[s, s] += o.H
            if o.c is not None:
                g[s] += o.c
        else:
            idx = o.cols if s.start == 0 else o.cols + s.start
            diagonal[idx] += o.H
            if o.c is not None:
                g[idx] += o.c
    lo, hi = layout.unbounded()
    for b in bounds:
        s = layout.columns(b.block, b.cols)
        lo[s] = np.maximum(lo[s], b.lo)
        hi[s] = np.minimum(hi[s], b.hi)
    constraints = list(constraints)
    m = sum(len(c.l) for c in constraints)
    A = np.zeros((m, n))
    eq, soft = np.zeros(m, bool), np.zeros(m, bool)
    r = 0
    for c in constraints:
        k = len(c.l)
        for block, cols, matrix in c.A:
            A[r : r + k, layout.columns(block, cols)] = matrix
        eq[r : r + k] = c.eq
        soft[r : r + k] = c.soft
        r += k
    lower = np.concatenate([c.l for c in constraints])
    upper = np.concatenate([c.u for c in constraints])
    return QpProblem(H, g, lo, hi, A, lower, upper, eq, soft)
