"""The TO's derivatives assembled from its points, as TOWR assembles them from its constraint
classes, instead of differentiated by casadi as one scalar graph.

Built with ``record_kernels=True``, an `NlpFormulation` records the calls of its batched kernels
(`planners.to.kernels`: the dynamics, kinematic-range, hip-torque and joint-speed points and the
lifted base states) instead of inlining them; every such call's arguments are affine in the
decision vector w (x_n = A_n w + b_n) and every row is affine in the kernels' outputs y, so

    g(w) = g0(w) + G y(w),                      y_n = K(A_n w + b_n)
    dg/dw = dg0/dw + G blockdiag(J_K(x_n)) A
    hess(lam_f f + lam_g' g) = hess(lam_f f + lam_g' g0) + sum_n A_n' hess(mu_n' K)(x_n) A_n,
                                                mu = G' lam_g

with g0 the rows without kernels (the base's continuity, the lifted states' ties: linear), small
graphs casadi differentiates as before (until session 25 the contact rows -- terrain, rolling,
friction, traction, clearances -- were there too, with the terrain inline in every row: the Rough's
Hessian of them was 3.9 M instructions, 6.6 s to read back from the cache); the cost likewise,
f(w) = f0(w) + F y(w) (its per-node terms are kernels too), so mu = G' lam_g + lam_f F'. Each
kernel's local Jacobian and Hessian is generated once, on its own few inputs, and evaluated at all
its points by one mapped call; the products with the constant A, G are sparse linear maps, computed
once in numpy (`_pairs`): the nonzeros of the Jacobian and of the Hessian are one sparse
matrix-vector product each of the local derivatives' nonzeros. IPOPT gets them through `casadi.nlpsol`'s
``grad_f``, ``jac_g`` and ``hess_lag`` options. What is left of casadi's setup is the small
graphs'.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from planners.to.formulation import NlpFormulation
from wl_envs.codegen import codegen_enabled, compiled_many, library_path

if TYPE_CHECKING:
    import scipy.sparse as sp


def _sparse():
    """scipy.sparse, imported on first use: only building an NLP needs it, not loading one from
    the cache (its import was 0.13 s of a cached `wl-plan`)."""
    import scipy.sparse

    return scipy.sparse


CODEGEN_FLAGS = ("-O0",)
"""gcc's flags for the kernels' local derivatives (`wl_envs.codegen`). Measured on TrotForward
(exploratory; its 20 kernels and their 40 local derivatives): ``-O0`` builds in 14 s on two cores
and evaluates the Hessian in 30 ms against 78 ms in casadi's VM; ``-O1`` builds in 62 s for 24 ms."""


def _constant(expr: ca.SX, symbols: ca.SX, what: str) -> ca.DM:
    """`expr` as a number, or a ValueError naming `what` when it depends on `symbols`."""
    if ca.depends_on(expr, symbols):
        raise ValueError(f"{what} is not constant: a batched kernel call's arguments must be affine in w")
    return ca.evalf(expr)


def _scipy(m: ca.DM) -> sp.csr_matrix:
    rows, cols = m.sparsity().get_triplet()
    return _sparse().csr_matrix((np.asarray(m.nonzeros(), float), (rows, cols)), shape=m.shape)


def _pairs(left: sp.csr_matrix, left_rows: np.ndarray, right: sp.csr_matrix, right_rows: np.ndarray):
    """For every r, every pair of an entry of row ``left_rows[r]`` of `left` and one of row
    ``right_rows[r]`` of `right`: (r, the left entry's column, the right entry's column, the
    product of their values)."""
    lp, rp = left.indptr, right.indptr
    n_left = lp[left_rows + 1] - lp[left_rows]
    n_right = rp[right_rows + 1] - rp[right_rows]
    count = n_left * n_right
    r = np.repeat(np.arange(len(left_rows)), count)
    first = np.repeat(np.cumsum(count) - count, count)
    t = np.arange(count.sum()) - first
    a = lp[left_rows[r]] + t // n_right[r]
    b = rp[right_rows[r]] + t % n_right[r]
    return r, left.indices[a], right.indices[b], left.data[a] * right.data[b]


def _nonzero_map(shape, base: ca.Sparsity, rows, cols, sources, coefficients, n_sources: int, upper: bool):
    """The union of `base` with the entries (rows, cols) (those with row <= col when `upper`), and
    the sparse matrix M that maps the vector of sources to the entries' values in the union's
    nonzero order (duplicates summed), with the selection P of `base`'s nonzeros in it."""
    if upper:
        keep = rows <= cols
        rows, cols, sources, coefficients = rows[keep], cols[keep], sources[keep], coefficients[keep]
    sp = _sparse()
    base_rows, base_cols = (np.asarray(v, dtype=np.int64) for v in base.get_triplet())
    pattern = sp.csc_matrix(
        (np.ones(len(rows) + len(base_rows)), (np.r_[rows, base_rows], np.r_[cols, base_cols])), shape=shape
    )
    pattern.sum_duplicates()
    pattern.sort_indices()
    union = ca.Sparsity(shape[0], shape[1], pattern.indptr.tolist(), pattern.indices.tolist())
    index = sp.csc_matrix((np.arange(pattern.nnz) + 1.0, pattern.indices, pattern.indptr), shape=shape)

    def position(r, c):
        if len(r) == 0:  # no such entries (scipy's fancy indexing returns a matrix, not an array)
            return np.zeros(0, np.int64)
        return np.asarray(index[r, c]).ravel().astype(np.int64) - 1

    M = sp.csr_matrix((coefficients, (position(rows, cols), sources)), shape=(pattern.nnz, n_sources))
    M.sum_duplicates()
    P = sp.csr_matrix(
        (np.ones(len(base_rows)), (position(base_rows, base_cols), np.arange(len(base_rows)))),
        shape=(pattern.nnz, len(base_rows)),
    )
    return union, _casadi(M), _casadi(P)


def _pack(value):
    """`value` for pickling: a DM or Sparsity as plain lists (casadi's own serialized form of a
    800 k-entry map is 38 MB of text and takes 0.5 s to read back; from lists, a DM of the
    TrotForward Hessian's 782 k-entry map is built in 0.03 s, from a numpy array in 0.09 s)."""
    if isinstance(value, (ca.DM, ca.Sparsity)):
        sparsity = value.sparsity() if isinstance(value, ca.DM) else value
        packed = {"shape": sparsity.shape, "colind": sparsity.colind(), "row": sparsity.row()}
        if isinstance(value, ca.DM):
            packed["nonzeros"] = value.nonzeros()  # a list: casadi reads one 3x faster than an array
        return ("casadi", packed)
    return value


def _unpack(value):
    if isinstance(value, tuple) and len(value) == 2 and value[0] == "casadi":
        p = value[1]
        sparsity = ca.Sparsity(p["shape"][0], p["shape"][1], p["colind"], p["row"])
        return ca.DM(sparsity, p["nonzeros"]) if "nonzeros" in p else sparsity
    return value


def _casadi(m: sp.csr_matrix) -> ca.DM:
    m = m.tocsc()
    m.sort_indices()
    return ca.DM(ca.Sparsity(m.shape[0], m.shape[1], m.indptr.tolist(), m.indices.tolist()), m.data.tolist())


class KernelGroup:
    """The recorded calls of one kernel: their arguments as x = A w + b (columns per call) and the
    kernel's local derivatives (nonzeros, in their sparsity's order)."""

    def __init__(self, function: ca.Function, calls: list[list], w: ca.SX):
        self.function, self.n = function, len(calls)
        self.shapes = [function.size_in(k) for k in range(function.n_in())]
        columns = [ca.veccat(*(a if isinstance(a, ca.SX) else ca.DM(a) for a in args)) for args in calls]
        x = ca.vec(ca.horzcat(*columns))
        self.x = x  # the calls' arguments, call by call [SX of w]
        self.n_in = columns[0].numel()
        self.A = ca.sparsify(_constant(ca.jacobian(x, w), w, f"{function.name()}'s argument map"))
        self.b = np.asarray(ca.evalf(ca.substitute(x, w, ca.DM.zeros(w.shape)))).ravel()
        inputs = function.sx_in()
        # the inputs that vary with w at some call (not a point's constants): the local derivatives' own
        self.A_csr = _scipy(self.A)
        counts = np.diff(self.A_csr.indptr).reshape(self.n, self.n_in)
        self.variable = np.flatnonzero(counts.any(axis=0))
        flat = ca.vertcat(*(ca.vec(a) for a in inputs))[self.variable.tolist()]
        outputs = ca.vertcat(*(ca.vec(o) for o in function.call(inputs)))
        self.n_out = outputs.numel()
        jac = ca.jacobian(outputs, flat)
        mu = ca.SX.sym("mu", self.n_out)
        hess = ca.triu(ca.hessian(ca.dot(mu, outputs), flat)[0])  # symmetric: its upper triangle (`_maps`)
        self.jac_sparsity, self.hess_sparsity = jac.sparsity(), hess.sparsity()
        name = function.name()
        self.local_jac = ca.Function(f"{name}_jac", inputs, [ca.vertcat(*jac.nonzeros())])
        self.local_hess = ca.Function(f"{name}_hess", [*inputs, mu], [ca.vertcat(*hess.nonzeros())])

    _STATE = ("function", "n", "shapes", "n_in", "n_out", "A", "b", "variable", "jac_sparsity", "hess_sparsity",
              "local_jac", "local_hess")  # fmt: skip

    _FUNCTIONS = ("function", "local_jac", "local_hess")

    def state(self) -> dict:
        """What `AssembledNlp.functions` needs of the group (`AssembledNlp.state`); the functions
        serialized, and deserialized on first use (`__getattr__`): where the local derivatives'
        compiled libraries are cached, only the kernel itself is."""
        state = {k: _pack(getattr(self, k)) for k in self._STATE if k not in self._FUNCTIONS}
        state["serialized"] = {k: getattr(self, k).serialize() for k in self._FUNCTIONS}
        state["names"] = {k: getattr(self, k).name() for k in self._FUNCTIONS}
        return state

    @classmethod
    def from_state(cls, state: dict) -> KernelGroup:
        self = cls.__new__(cls)
        for k, v in state.items():
            setattr(self, k, v if k in ("serialized", "names") else _unpack(v))
        return self

    def __getattr__(self, name: str):
        # only for a group loaded by `from_state`, whose functions are kept serialized until used
        serialized = self.__dict__.get("serialized")
        if serialized is None or name not in serialized:
            raise AttributeError(name)
        function = ca.Function.deserialize(serialized[name])
        setattr(self, name, function)
        return function

    def library(self, which: str, flags: tuple[str, ...]):
        """Where the compiled library of the group's function `which` (one of `_FUNCTIONS`) is
        cached (`wl_envs.codegen.library_path`), from its serialized form: nothing deserialized."""
        serialized = self.__dict__.get("serialized")
        if serialized is None:
            function = getattr(self, which)
            return library_path(function.name(), function.serialize(), flags)
        return library_path(self.names[which], serialized[which], flags)

    def name_of(self, which: str) -> str:
        names = self.__dict__.get("names")
        return names[which] if names is not None else getattr(self, which).name()

    def arguments(self, w: ca.MX) -> list[ca.MX]:
        """The kernel's inputs at every call, side by side (`casadi.Function.map`'s layout)."""
        x = ca.reshape(ca.mtimes(self.A, w) + self.b, self.n_in, self.n)
        out, row = [], 0
        for rows, cols in self.shapes:
            out.append(ca.reshape(x[row : row + rows * cols, :], rows, cols * self.n))
            row += rows * cols
        return out

    def outputs(self, arguments: list[ca.MX]) -> ca.MX:
        """The kernel's outputs at every call (`arguments`: as `arguments` gives them), call by
        call (one column each, flattened)."""
        results = self.function.map(self.n)(*arguments)
        results = results if isinstance(results, tuple) else (results,)
        return ca.vec(ca.vertcat(*(ca.reshape(r, -1, self.n) for r in results)))

    def local_entries(self, sparsity: ca.Sparsity, width: int, rows_are_inputs: bool):
        """Per call n and local nonzero k (n-major, as the mapped nonzeros' columns): the entry's
        row and column in call n's block of outputs (or inputs, with `rows_are_inputs`; `width`:
        the block's row count) x inputs (the columns are among `variable`)."""
        rows, cols = (np.asarray(v, dtype=np.int64) for v in sparsity.get_triplet())  # also when empty
        rows = self.variable[rows] if rows_are_inputs else rows
        calls = np.repeat(np.arange(self.n), len(rows))
        return calls * width + np.tile(rows, self.n), calls * self.n_in + np.tile(self.variable[cols], self.n)


class AssembledNlp:
    """An `NlpFormulation` built with ``record_kernels=True`` as casadi functions for IPOPT: the
    MX cost and rows (`x`, `f`, `g`) and the assembled ``grad_f``, ``jac_g`` and ``hess_lag``."""

    def __init__(self, nlp: NlpFormulation):
        if not nlp.kernels.records:
            raise ValueError("the NLP has no recorded kernel calls: build it with record_kernels=True")
        w = nlp.w
        grouped: dict[tuple, list] = {}
        for key, args, outputs in nlp.kernels.records:
            grouped.setdefault(key, []).append((args, outputs))
        self.groups = [
            KernelGroup(nlp.kernels.function(key), [args for args, _ in calls], w) for key, calls in grouped.items()
        ]
        placeholders = ca.vertcat(
            *(ca.vertcat(*(ca.vec(o) for o in outputs)) for calls in grouped.values() for _, outputs in calls)
        )
        both = ca.vertcat(w, placeholders)
        self.G = ca.sparsify(_constant(ca.jacobian(nlp.g, placeholders), both, "the rows' map of the kernel outputs"))
        self.F = ca.sparsify(_constant(ca.jacobian(nlp.f, placeholders), both, "the cost's map of the kernel outputs"))
        zero = ca.DM.zeros(placeholders.shape)
        g0, f0 = ca.substitute(nlp.g, placeholders, zero), ca.substitute(nlp.f, placeholders, zero)
        self.n_w, self.n_g = w.numel(), nlp.g.numel()
        lam_f, lam_g = ca.SX.sym("lam_f"), ca.SX.sym("lam_g", self.n_g)
        self._f0 = ca.Function("f0", [w], [f0])
        self._grad0 = ca.Function("grad0", [w], [ca.gradient(f0, w)])
        self._g0 = ca.Function("g0", [w], [g0])
        jac0 = ca.jacobian(g0, w)
        hess0 = ca.triu(ca.hessian(lam_f * f0 + ca.dot(lam_g, g0), w)[0])
        self._jac0 = ca.Function("jac0", [w], [ca.vertcat(*jac0.nonzeros())])
        self._hess0 = ca.Function("hess0", [w, lam_f, lam_g], [ca.vertcat(*hess0.nonzeros())])
        self._maps(jac0.sparsity(), hess0.sparsity())
        self.graph = ca.Function("nlp", [w, placeholders], [nlp.f, nlp.g, *(grp.x for grp in self.groups)])
        """The structure (`NlpFormulation.graph_hash`): the cost, the rows and every kernel call's arguments."""
        self.nlp = nlp
        self._functions: tuple | None = None  # (compiled, functions)

    _STATE = ("n_w", "n_g", "G", "F", "_f0", "_g0", "_grad0", "_jac0", "_hess0", "jac_sparsity", "M_jac", "P_jac",
              "M_grad", "hess_sparsity", "M_hess", "P_hess")  # fmt: skip

    def state(self) -> dict:
        """What `functions` needs, picklable (`planners.to.nlp_cache`): no expression graph."""
        return {"groups": [grp.state() for grp in self.groups], **{k: _pack(getattr(self, k)) for k in self._STATE}}

    @classmethod
    def from_state(cls, state: dict) -> AssembledNlp:
        """The assembly of `state` (as `state` gives it), without its NLP (`nlp` and `graph` None)."""
        self = cls.__new__(cls)
        self.groups = [KernelGroup.from_state(g) for g in state["groups"]]
        for k in self._STATE:
            setattr(self, k, _unpack(state[k]))
        self.nlp = self.graph = self._functions = None
        return self

    def _maps(self, jac0: ca.Sparsity, hess0: ca.Sparsity) -> None:
        """The constant sparse maps from the local derivatives' nonzeros to the NLP's."""
        G_t = _scipy(self.G.T)  # rows: the kernel outputs, columns: the NLP's rows
        F_t = _scipy(self.F.T)  # the cost's, one column
        jac_parts, hess_parts, grad_parts = [[], [], [], []], [[], [], [], []], [[], [], []]
        y_offset = jac_offset = hess_offset = 0
        for grp in self.groups:
            A = grp.A_csr
            # Jacobian: d g_r / d w_q += G[r, y] J_local[i, j] A[x_j, q], y the call's output i
            out_rows, in_rows = grp.local_entries(grp.jac_sparsity, grp.n_out, rows_are_inputs=False)
            r, g_rows, w_cols, coef = _pairs(G_t, y_offset + out_rows, A, in_rows)
            for part, v in zip(jac_parts, (g_rows, w_cols, jac_offset + r, coef), strict=True):
                part.append(v)
            # gradient of the cost: d f / d w_q += F[y] J_local[i, j] A[x_j, q]
            r, _, w_cols, coef = _pairs(F_t, y_offset + out_rows, A, in_rows)
            for part, v in zip(grad_parts, (w_cols, jac_offset + r, coef), strict=True):
                part.append(v)
            # Hessian: H[p, q] += A[x_i, p] H_local[i, j] A[x_j, q]; the local Hessian is its upper
            # triangle, so an entry off its diagonal stands for (i, j) and (j, i)
            rows, cols = grp.local_entries(grp.hess_sparsity, grp.n_in, rows_are_inputs=True)
            source = np.arange(len(rows))
            off = rows != cols
            rows, cols, source = np.r_[rows, cols[off]], np.r_[cols, rows[off]], np.r_[source, source[off]]
            r, p, q, coef = _pairs(A, rows, A, cols)
            for part, v in zip(hess_parts, (p, q, hess_offset + source[r], coef), strict=True):
                part.append(v)
            y_offset += grp.n_out * grp.n
            jac_offset += grp.jac_sparsity.nnz() * grp.n
            hess_offset += grp.hess_sparsity.nnz() * grp.n
        cols, sources, coef = (np.concatenate(v) for v in grad_parts)
        self.M_grad = _casadi(_sparse().csr_matrix((coef, (cols, sources)), shape=(self.n_w, jac_offset)))
        jac = [np.concatenate(v) for v in jac_parts]
        hess = [np.concatenate(v) for v in hess_parts]
        self.jac_sparsity, self.M_jac, self.P_jac = _nonzero_map(
            (self.n_g, self.n_w), jac0, *jac, jac_offset, upper=False
        )
        self.hess_sparsity, self.M_hess, self.P_hess = _nonzero_map(
            (self.n_w, self.n_w), hess0, *hess, hess_offset, upper=True
        )

    def functions(self, compiled: bool = True) -> tuple[dict, dict]:
        """(the NLP `{x, f, g}` on MX symbols, the ``grad_f``, ``jac_g`` and ``hess_lag`` options;
        built once).

        `compiled`: the kernels' local derivatives as compiled C (`wl_envs.codegen`, cached on
        disk by their serialized form, so the scenarios that share a kernel share its library;
        casadi's VM without a compiler), else in casadi's VM. The kernels themselves stay in the
        VM (a twentieth of the time): IPOPT's interface differentiates f and g once at setup for
        its final multipliers, and a compiled function has no derivatives."""
        if self._functions is None or self._functions[0] != compiled:
            self._functions = (compiled, self._build_functions(compiled))
        return self._functions[1]

    def local_derivatives(self, compiled: bool) -> list[tuple[ca.Function, ca.Function]]:
        """Per group: the kernel's local Jacobian and Hessian (compiled: see `functions`)."""
        which = ("local_jac", "local_hess")
        out: list[list] = [[None, None] for _ in self.groups]
        todo = []  # (group, function) not loaded from the cache
        for i, grp in enumerate(self.groups):
            for j, name in enumerate(which):
                library = grp.library(name, CODEGEN_FLAGS) if compiled and codegen_enabled() else None
                if library is not None and library.exists():
                    out[i][j] = ca.external(grp.name_of(name), str(library))
                else:
                    todo.append((i, j, getattr(grp, name)))
        functions = [f for _, _, f in todo]
        if compiled and functions:
            functions = compiled_many(functions, CODEGEN_FLAGS)
        for (i, j, _), f in zip(todo, functions, strict=True):
            out[i][j] = f
        return [tuple(fns) for fns in out]

    def _ranges(self, which: str) -> list[tuple[int, int]]:
        """Per group, its (start, end) among the kernel outputs y (``"y"``) or among the local
        Jacobians' nonzeros (``"jac"``), call by call."""
        out, start = [], 0
        for grp in self.groups:
            size = grp.n * (grp.n_out if which == "y" else grp.jac_sparsity.nnz())
            out.append((start, start + size))
            start += size
        return out

    def _cost_groups(self) -> list[int]:
        """The groups whose outputs the cost reads (F has a nonzero in their range of y)."""
        columns = np.asarray(self.F.sparsity().get_col())
        return [k for k, (a, b) in enumerate(self._ranges("y")) if np.any((columns >= a) & (columns < b))]

    def _build_functions(self, compiled: bool) -> tuple[dict, dict]:
        x, p = ca.MX.sym("x", self.n_w), ca.MX.sym("p", 0)
        lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", self.n_g)
        kernels = self.local_derivatives(compiled)
        args = [grp.arguments(x) for grp in self.groups]
        outputs = [grp.outputs(a) for grp, a in zip(self.groups, args, strict=True)]
        g = self._g0(x) + ca.mtimes(self.G, ca.vertcat(*outputs))
        jacs = [ca.vec(jac.map(grp.n)(*a)) for grp, a, (jac, _) in zip(self.groups, args, kernels, strict=True)]
        jac_locals = ca.vertcat(*jacs)
        # the cost and its gradient from the kernels the cost reads (its per-node terms), not
        # every kernel: IPOPT evaluates them about twice per iteration (`_cost_groups`)
        cost = self._cost_groups()
        f = self._f0(x)
        grad = self._grad0(x)
        if cost:
            y_ranges, jac_ranges = self._ranges("y"), self._ranges("jac")
            y_cols = np.concatenate([np.arange(*y_ranges[k]) for k in cost]).tolist()
            j_cols = np.concatenate([np.arange(*jac_ranges[k]) for k in cost]).tolist()
            f = f + ca.mtimes(self.F[:, y_cols], ca.vertcat(*(outputs[k] for k in cost)))
            grad = grad + ca.mtimes(self.M_grad[:, j_cols], ca.vertcat(*(jacs[k] for k in cost)))
        mus, row = [], 0
        mu_all = ca.mtimes(self.G.T, lam_g) + lam_f * self.F.T
        for grp in self.groups:
            size = grp.n_out * grp.n
            mus.append(ca.reshape(mu_all[row : row + size], grp.n_out, grp.n))
            row += size
        hess_locals = ca.vertcat(
            *(
                ca.vec(hess.map(grp.n)(*a, mu))
                for grp, a, (_, hess), mu in zip(self.groups, args, kernels, mus, strict=True)
            )
        )
        jac = ca.MX(self.jac_sparsity, ca.mtimes(self.M_jac, jac_locals) + ca.mtimes(self.P_jac, self._jac0(x)))
        hess_nz = ca.mtimes(self.M_hess, hess_locals) + ca.mtimes(self.P_hess, self._hess0(x, lam_f, lam_g))
        jac_g = ca.Function("jac_g", [x, p], [g, jac], ["x", "p"], ["g", "jac_g_x"])
        grad_f = ca.Function("grad_f", [x, p], [f, grad], ["x", "p"], ["f", "grad_f_x"])
        hess_lag = ca.Function(
            "hess_lag",
            [x, p, lam_f, lam_g],
            [ca.MX(self.hess_sparsity, hess_nz)],
            ["x", "p", "lam_f", "lam_g"],
            ["hess_gamma_x_x"],
        )
        return {"x": x, "f": f, "g": g}, {"grad_f": grad_f, "jac_g": jac_g, "hess_lag": hess_lag}
