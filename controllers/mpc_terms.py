"""The MPC's cost and constraint terms and the assembler of its fixed-pattern sparse QP.

Variables (`controllers.qp_terms.VariableLayout`): block ``x``, the predicted states
x_1 .. x_N (N x 12: [p, Theta, v, omega], `controllers.mpc`; N x 24 with the wheels' contact
points appended in the wheel-aware model), then block ``u``, the contact forces u_0 .. u_N-1
(N x 3 per wheel, world frame, in units of `F_SCALE`), and in the wheel-aware model block ``s``,
the wheels' rolling speeds s_0 .. s_N-1 (N x 1 per wheel [m/s]). x_0 is the measured state, not
a variable.

OSQP keeps its factorization's pattern between updates, so a constraint gives its sparsity
pattern once (`pattern`: local rows, columns of z) and, at every update, its values in that
order with the rows' bounds (`values`). A cost acts knot by knot on one block with a constant
Hessian (`hessian`) and a linear term per update (`linear`). `SparseQpAssembler` stacks the rows
(it owns the row offsets), sums the costs and maps the values to OSQP's CSC order.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import sparse

from controllers.qp_terms import VariableLayout, friction_polygon
from wl_envs.constants import GRAVITY_W

F_SCALE = 100.0
"""The QP's force unit [N]."""


@dataclass
class MpcStep:
    """What the terms read at one update; knot j is at ``t + j knot_dt``.

    Attributes:
        x0: Shape (12,): the measured state (yaw unwrapped next to the reference's).
        x_ref: Shape (N+1, 12): the reference state at the knots.
        contact: Shape (N, n_wheels) bool: each interval's contact state (at its midpoint).
        mid: Shape (N,): the reference sample index at each interval's midpoint.
        f_ref: Shape (N, n_wheels, 3): reference forces at the knots [N], zero in the air.
        base_acc_ref: Shape (N, 3): reference base acceleration at the knots [m/s^2].
        models: per interval k, (Phi_k, G_k, c_k): the local model
            ``x_k+1 = Phi_k x_k + G_k u_k + c_k`` (u in units of F_SCALE; with the rolling
            speeds s_k [m/s] after the forces in the wheel-aware model).
        s_ref: Shape (N, n_wheels): the reference's rolling speeds [m/s] (wheel-aware model).
        guess: the previous plan shifted to this update's knots, in the QP's variables (the
            linearization point and OSQP's warm start), or None before the first plan.
    """

    x0: np.ndarray
    x_ref: np.ndarray
    contact: np.ndarray
    mid: np.ndarray
    f_ref: np.ndarray
    base_acc_ref: np.ndarray
    models: list
    s_ref: np.ndarray | None = None
    guess: np.ndarray | None = None

    @property
    def u_ref(self) -> np.ndarray:
        """The reference forces in the QP's unit. Shape (N, 3 n_wheels)."""
        return self.f_ref.reshape(len(self.f_ref), -1) / F_SCALE


def _knot_columns(layout: VariableLayout, block: str, k: int, size: int) -> np.ndarray:
    start = layout[block].start + k * size
    return np.arange(start, start + size)


def _wheel_forces(layout: VariableLayout, n_knots: int, n_wheels: int):
    """The 3 columns of z of each wheel's force, knot by knot, wheel by wheel."""
    for k in range(n_knots):
        u_k = _knot_columns(layout, "u", k, 3 * n_wheels)
        for leg in range(n_wheels):
            yield u_k[3 * leg : 3 * leg + 3]


# -- costs -------------------------------------------------------------------------------------
class StateTracking:
    """``sum_k 0.5 (x_k - x_ref,k)' Q (x_k - x_ref,k)``, the last knot's weighted by `terminal`.
    `weights`: Q's diagonal (`MpcConfig` weights), or Q itself (symmetric; the wheel-aware model
    couples each contact point with the base position)."""

    block = "x"

    def __init__(self, weights: np.ndarray, terminal: float, n_knots: int):
        weights = np.asarray(weights, float)
        self.terminal, self.n = terminal, n_knots
        self.Q = np.diag(weights) if weights.ndim == 1 else weights
        self._diagonal = weights.ndim == 1
        self.q_diag = np.diag(self.Q).copy()

    def hessian(self, k: int) -> np.ndarray:
        return self.terminal * self.Q if k == self.n - 1 else self.Q

    def linear(self, step: MpcStep) -> np.ndarray:
        if self._diagonal:
            c = -(self.q_diag[None, :] * step.x_ref[1:]).copy()
        else:
            c = -(step.x_ref[1:] @ self.Q)
        c[-1] *= self.terminal
        return c


class ForceTracking:
    """``w/2 |u_k - u_ref,k|^2``: penalizes force changes the plan did not ask for [per
    (F_SCALE N)^2]."""

    block = "u"

    def __init__(self, weight: float, n_u: int):
        self.weight, self.H = weight, weight * np.eye(n_u)

    def hessian(self, k: int) -> np.ndarray:
        return self.H

    def linear(self, step: MpcStep) -> np.ndarray:
        return -(self.weight * step.u_ref)


class RollingTracking:
    """``w/2 |s_k - s_ref,k|^2`` on the wheels' rolling speeds [(m/s)^-2] (block ``s``, the
    wheel-aware model); in the air it alone sets s, which moves no contact point there."""

    block = "s"

    def __init__(self, weight: float, n_wheels: int):
        self.weight, self.H = weight, weight * np.eye(n_wheels)

    def hessian(self, k: int) -> np.ndarray:
        return self.H

    def linear(self, step: MpcStep) -> np.ndarray:
        return -(self.weight * step.s_ref)


class BaseAcceleration:
    """``w/2 |S u_k - (a_ref,k - g)|^2``: the "wild motions" term, on the base acceleration the
    forces give (``S u = sum f / m``) against the reference's [(m/s^2)^-2]."""

    block = "u"

    def __init__(self, weight: float, S: np.ndarray):
        self.weight, self.S = weight, S
        self.H = weight * S.T @ S

    def hessian(self, k: int) -> np.ndarray:
        return self.H

    def linear(self, step: MpcStep) -> np.ndarray:
        a_ref = step.base_acc_ref - GRAVITY_W  # what sum f / m must give
        return -(self.weight * (a_ref @ self.S))


# -- constraints -------------------------------------------------------------------------------
class SrbDynamics:
    """The local model as equalities, one block row per interval:
    ``x_k+1 - Phi_k x_k - G_k u_k = c_k`` (``+ Phi_0 x_0`` on the right for k = 0). `inputs`:
    the input blocks and their sizes per knot, in the order of G's columns (default: ``u`` alone).
    `structure`: optional boolean masks (nx x nx, nx x nu) of the entries of Phi and G that can be
    nonzero (the linearization's structural sparsity); entries outside them are left out of A's
    pattern, which shrinks OSQP's factorization. Default: Phi and G dense."""

    def __init__(
        self,
        n_knots: int,
        nx: int,
        nu: int,
        inputs: tuple[tuple[str, int], ...] | None = None,
        structure: tuple[np.ndarray, np.ndarray] | None = None,
    ):
        self.inputs = inputs or (("u", nu),)
        if sum(size for _, size in self.inputs) != nu:
            raise ValueError(f"input blocks {self.inputs} do not add up to nu = {nu}")
        self.n, self.nx, self.nu = n_knots, nx, nu
        self.n_rows = n_knots * nx
        if structure is None:
            structure = (np.ones((nx, nx), bool), np.ones((nx, nu), bool))
        phi, g = (np.asarray(m, bool) for m in structure)
        if phi.shape != (nx, nx) or g.shape != (nx, nu):
            raise ValueError(f"structure masks must be ({nx}, {nx}) and ({nx}, {nu}); got {phi.shape}, {g.shape}")
        self._phi, self._g = phi, g
        self._dense = bool(phi.all() and g.all())

    def pattern(self, layout: VariableLayout) -> tuple[np.ndarray, np.ndarray]:
        nx, rows, cols = self.nx, [], []
        phi_rows, phi_cols = np.nonzero(self._phi)  # row-major, as `values` reads them
        g_rows, g_cols = np.nonzero(self._g)
        for k in range(self.n):
            r = k * nx + np.arange(nx)
            rows.append(r)
            cols.append(_knot_columns(layout, "x", k, nx))  # x_k+1
            if k > 0:
                rows.append(r[phi_rows])
                cols.append(_knot_columns(layout, "x", k - 1, nx)[phi_cols])  # x_k
            inputs = np.concatenate([_knot_columns(layout, block, k, size) for block, size in self.inputs])
            rows.append(r[g_rows])
            cols.append(inputs[g_cols])
        return np.concatenate(rows), np.concatenate(cols)

    def values(self, step: MpcStep) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        nx, n = self.nx, self.n
        Phi = np.stack([m[0] for m in step.models])
        G = np.stack([m[1] for m in step.models])
        rhs = np.concatenate([m[2] for m in step.models])
        rhs[0:nx] = step.models[0][2] + Phi[0] @ step.x0
        phi = -Phi.reshape(n, -1) if self._dense else -Phi[:, self._phi]
        g = -G.reshape(n, -1) if self._dense else -G[:, self._g]
        # per interval: x_k+1's identity, then -Phi_k (from k = 1), then -G_k
        rows = np.concatenate([np.ones((n, nx)), phi, g], axis=1)
        first = np.concatenate([np.ones(nx), g[0]])
        return np.concatenate([first, rows[1:].reshape(-1)]), rhs, rhs


class ForceCones:
    """Per knot and wheel, rows on its force: its components bounded (normal force in
    [0, f_max], all zero for a wheel in the air), then the friction pyramid (`friction_polygon`)
    about the vertical with coefficient mu.

    Two encodings of "zero force in the air", the same feasible set:

    - ``air_rows=False`` (3 + facets rows): the three component rows' *bounds* change with the
      contact: ``(-inf, inf), (-inf, inf), [0, f_max]`` in contact, ``[0, 0]`` in the air.
    - ``air_rows=True`` (4 + facets rows): three rows ``a f = 0`` whose *coefficient* ``a`` is 1
      in the air and 0 in contact, then ``f_z`` in ``[0, f_max]``. Every row's bounds, and so its
      kind for OSQP (equality, inequality, free), stay the same from one update to the next.
      OSQP gives equality rows a step size 1000 times the others', and a change of a row's kind
      changes the KKT matrix's diagonal: OSQP then factorizes it once more in `update` before
      the factorization the new A values need anyway. Measured on the wheel-aware model's QPs
      of one TrotForward episode (OSQP 1.1, replayed): 0.5 ms of a 3.2 ms update-and-solve,
      with the same iteration counts.
    """

    def __init__(self, n_knots: int, n_wheels: int, mu: float, fz_max: float, facets: int, air_rows: bool = False):
        self.n, self.n_wheels, self.air_rows = n_knots, n_wheels, bool(air_rows)
        self._head = 4 if self.air_rows else 3  # the component rows before the pyramid's
        per = self._head + facets
        self.n_rows = n_knots * n_wheels * per
        self._facets = facets
        self.set_friction(mu)
        below, above = np.full(facets, -np.inf), np.zeros(facets)  # the pyramid's rows: G f <= 0
        if self.air_rows:
            self._lower = np.tile(np.r_[0.0, 0.0, 0.0, 0.0, below], n_knots * n_wheels)
            self._upper = np.tile(np.r_[0.0, 0.0, 0.0, fz_max, above], n_knots * n_wheels)
        else:
            self._lower = np.r_[-np.inf, -np.inf, 0.0, below], np.r_[0.0, 0.0, 0.0, below]  # (contact, air)
            self._upper = np.r_[np.inf, np.inf, fz_max, above], np.r_[0.0, 0.0, 0.0, above]

    def set_friction(self, mu: float) -> None:
        """A new friction coefficient (the pyramids' values; the sparsity stays)."""
        self.mu = float(mu)
        pyramid = friction_polygon(np.array([0.0, 0.0, 1.0]), self.mu, self._facets)
        block = np.concatenate([np.ones(self._head), pyramid.reshape(-1)])  # component rows, then the facets
        self._data = np.tile(block, self.n * self.n_wheels)

    def pattern(self, layout: VariableLayout) -> tuple[np.ndarray, np.ndarray]:
        rows, cols, r, h = [], [], 0, self._head
        for c in _wheel_forces(layout, self.n, self.n_wheels):
            rows += [r + np.arange(h), r + h + np.repeat(np.arange(self._facets), 3)]  # components, pyramid
            cols += [c if h == 3 else np.r_[c, c[2]], np.tile(c, self._facets)]
            r += h + self._facets
        return np.concatenate(rows), np.concatenate(cols)

    def values(self, step: MpcStep) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        c = step.contact.reshape(-1, 1)
        if self.air_rows:
            data = self._data.reshape(len(c), -1).copy()
            data[:, :3] = ~c  # a = 1 in the air
            return data.reshape(-1), self._lower, self._upper
        return (
            self._data,
            np.where(c, *self._lower).reshape(-1),
            np.where(c, *self._upper).reshape(-1),
        )


class LegTorqueLimits:
    """Per knot and leg, its joint torques ``tau = g_leg + T_leg f`` within (lower, upper) [N m];
    T_leg = -J_c,leg^T and g_leg (the legs' own weight) at the reference's IK posture at each
    interval's midpoint (`controllers.mpc._leg_torque_maps`). `lower`, `upper`: Shape (16,), or
    (n reference samples, 16) for limits that change along the reference (a torque–speed
    envelope at the reference's joint speeds), read at each interval's midpoint."""

    def __init__(
        self, n_knots: int, torque_map: np.ndarray, torque_offset: np.ndarray, lower: np.ndarray, upper: np.ndarray
    ):
        self.n = n_knots
        self.map, self.offset = torque_map, torque_offset
        shape = (len(torque_offset), torque_offset.shape[1] * torque_offset.shape[2])
        self.lower, self.upper = np.broadcast_to(lower, shape), np.broadcast_to(upper, shape)
        self.n_wheels, self.n_joints = torque_map.shape[1], torque_map.shape[2]
        self.n_rows = n_knots * self.n_wheels * self.n_joints

    def pattern(self, layout: VariableLayout) -> tuple[np.ndarray, np.ndarray]:
        rows, cols, r = [], [], 0
        for c in _wheel_forces(layout, self.n, self.n_wheels):
            rows.append(r + np.repeat(np.arange(self.n_joints), 3))  # each joint's row on the force
            cols.append(np.tile(c, self.n_joints))
            r += self.n_joints
        return np.concatenate(rows), np.concatenate(cols)

    def values(self, step: MpcStep) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        tmap = self.map[step.mid] * F_SCALE  # (N, wheels, joints, 3): tau_leg = g_leg + map f_leg
        g = self.offset[step.mid].reshape(self.n, -1)
        return tmap.reshape(-1), (self.lower[step.mid] - g).reshape(-1), (self.upper[step.mid] - g).reshape(-1)


# -- assembly ----------------------------------------------------------------------------------
class SparseQpAssembler:
    """``minimize 0.5 z'Pz + q'z  s.t.  l <= A z <= u`` from `costs` and `constraints` (rows
    stacked in the order given) over `layout`, with N knots per block.

    P is constant: block diagonal, each knot's block the sum of its block's costs' Hessians, kept
    as its upper triangle without zeros (OSQP factorizes every stored entry, zero or not). A's
    pattern is fixed at construction; `assemble` gives its values in CSC order (`indices`,
    `indptr`), so OSQP can update them in place.
    """

    def __init__(self, layout: VariableLayout, n_knots: int, costs, constraints):
        self.layout, self.n, self.costs, self.constraints = layout, n_knots, list(costs), list(constraints)
        rows, cols, r = [], [], 0
        for c in self.constraints:
            ri, ci = c.pattern(layout)
            rows.append(ri + r)
            cols.append(ci)
            r += c.n_rows
        self.n_rows = r
        rows, cols = np.concatenate(rows), np.concatenate(cols)
        order = sparse.coo_matrix(
            (np.arange(1, len(rows) + 1, dtype=float), (rows, cols)), shape=(r, layout.size)
        ).tocsc()
        self._perm = order.data.astype(int) - 1  # csc data = coo data[perm]
        self.indices, self.indptr = order.indices.copy(), order.indptr.copy()
        self.knot_hessians = {block: self._knot_hessian(block) for block in layout.blocks}
        blocks = [self.knot_hessians[b][k] for b in layout.blocks for k in range(n_knots)]
        self.P = sparse.triu(sparse.block_diag(blocks), format="csc")
        self.P.eliminate_zeros()

    def _knot_size(self, block: str) -> int:
        s = self.layout[block]
        return (s.stop - s.start) // self.n

    def _knot_hessian(self, block: str) -> list[np.ndarray]:
        out = []
        for k in range(self.n):
            H = None
            for cost in self.costs:
                if cost.block == block:
                    H = cost.hessian(k) if H is None else H + cost.hessian(k)
            out.append(np.zeros((self._knot_size(block),) * 2) if H is None else H)
        return out

    def assemble(self, step: MpcStep) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(q, A's values in CSC order, l, u) at one update."""
        linear = []
        for block in self.layout.blocks:
            c = None
            for cost in self.costs:
                if cost.block == block:
                    c = cost.linear(step) if c is None else c + cost.linear(step)
            linear.append(np.zeros(self.layout[block].stop - self.layout[block].start) if c is None else c.reshape(-1))
        data, lower, upper = zip(*(c.values(step) for c in self.constraints), strict=True)
        Ax = np.concatenate(data)[self._perm]
        return np.concatenate(linear), Ax, np.concatenate(lower), np.concatenate(upper)

    def matrix(self, Ax: np.ndarray) -> sparse.csc_matrix:
        """A from its values in CSC order."""
        return sparse.csc_matrix((Ax, self.indices, self.indptr), shape=(self.n_rows, self.layout.size))
