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

with g0 the rows without kernels (terrain, friction, ...), small graphs casadi differentiates as
before; the cost likewise, f(w) = f0(w) + F y(w) (its per-node terms are kernels too), so
mu = G' lam_g + lam_f F'. Each kernel's local Jacobian and Hessian is generated once, on its own
few inputs, and evaluated at all its points by one mapped call; the products with the constant
A, G are sparse linear maps. IPOPT gets them through `casadi.nlpsol`'s ``jac_g`` and ``hess_lag``
options. What is left of casadi's setup is the small graphs'.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from planners.to.formulation import NlpFormulation


def _constant(expr: ca.SX, symbols: ca.SX, what: str) -> ca.DM:
    """`expr` as a number, or a ValueError naming `what` when it depends on `symbols`."""
    if ca.depends_on(expr, symbols):
        raise ValueError(f"{what} is not constant: a batched kernel call's arguments must be affine in w")
    return ca.evalf(expr)


class KernelGroup:
    """The recorded calls of one kernel: their arguments as x = A w + b (columns per call) and the
    kernel's local derivatives."""

    def __init__(self, function: ca.Function, calls: list[list], w: ca.SX):
        self.function, self.n = function, len(calls)
        self.shapes = [function.size_in(k) for k in range(function.n_in())]
        columns = [ca.vertcat(*(ca.vec(ca.SX(a)) for a in args)) for args in calls]
        x = ca.vec(ca.horzcat(*columns))
        self.x = x  # the calls' arguments, call by call [SX of w]
        self.n_in = columns[0].numel()
        self.A = ca.sparsify(_constant(ca.jacobian(x, w), w, f"{function.name()}'s argument map"))
        self.b = np.asarray(ca.evalf(ca.substitute(x, w, ca.DM.zeros(w.shape)))).ravel()
        inputs = function.sx_in()
        flat = ca.vertcat(*(ca.vec(a) for a in inputs))
        outputs = ca.vertcat(*(ca.vec(o) for o in function.call(inputs)))
        self.n_out = outputs.numel()
        jac = ca.jacobian(outputs, flat)
        mu = ca.SX.sym("mu", self.n_out)
        hess, _ = ca.hessian(ca.dot(mu, outputs), flat)
        self.jac_sparsity, self.hess_sparsity = jac.sparsity(), hess.sparsity()
        name = function.name()
        self.local_jac = ca.Function(f"{name}_jac", inputs, [ca.vertcat(*jac.nonzeros())])
        self.local_hess = ca.Function(f"{name}_hess", [*inputs, mu], [ca.vertcat(*hess.nonzeros())])

    def arguments(self, w: ca.MX) -> list[ca.MX]:
        """The kernel's inputs at every call, side by side (`casadi.Function.map`'s layout)."""
        x = ca.reshape(ca.mtimes(self.A, w) + self.b, self.n_in, self.n)
        out, row = [], 0
        for rows, cols in self.shapes:
            out.append(ca.reshape(x[row : row + rows * cols, :], rows, cols * self.n))
            row += rows * cols
        return out

    def outputs(self, w: ca.MX) -> ca.MX:
        """The kernel's outputs at every call, call by call (one column each, flattened)."""
        results = self.function.map(self.n)(*self.arguments(w))
        results = results if isinstance(results, tuple) else (results,)
        return ca.vec(ca.vertcat(*(ca.reshape(r, -1, self.n) for r in results)))

    def jacobian_block(self, local: ca.SX) -> ca.SX:
        """dy/dw of the group's outputs from the local Jacobians' nonzeros (columns per call)."""
        blocks = [ca.SX(self.jac_sparsity, local[:, k]) for k in range(self.n)]
        return ca.mtimes(ca.diagcat(*blocks), self.A)

    def hessian_block(self, local: ca.SX) -> ca.SX:
        """sum_n A_n' H_n A_n from the local Hessians' nonzeros (columns per call)."""
        blocks = [ca.SX(self.hess_sparsity, local[:, k]) for k in range(self.n)]
        return ca.mtimes(self.A.T, ca.mtimes(ca.diagcat(*blocks), self.A))


class AssembledNlp:
    """An `NlpFormulation` built with ``record_kernels=True`` as casadi functions for IPOPT: the
    MX cost and rows (`x`, `f`, `g`) and the assembled ``jac_g`` and ``hess_lag``."""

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
        self._g0 = ca.Function("g0", [w], [g0])
        jac_locals = [ca.SX.sym(f"jl{k}", grp.local_jac.size1_out(0), grp.n) for k, grp in enumerate(self.groups)]
        hess_locals = [ca.SX.sym(f"hl{k}", grp.local_hess.size1_out(0), grp.n) for k, grp in enumerate(self.groups)]
        jac = ca.jacobian(g0, w) + ca.mtimes(
            self.G, ca.vertcat(*(grp.jacobian_block(jl) for grp, jl in zip(self.groups, jac_locals, strict=True)))
        )
        self._jac = ca.Function("jac_assembly", [w, *jac_locals], [jac])
        hess, _ = ca.hessian(lam_f * f0 + ca.dot(lam_g, g0), w)
        for grp, hl in zip(self.groups, hess_locals, strict=True):
            hess = hess + grp.hessian_block(hl)
        self._hess = ca.Function("hess_assembly", [w, lam_f, lam_g, *hess_locals], [ca.triu(hess)])
        self.graph = ca.Function("nlp", [w, placeholders], [nlp.f, nlp.g, *(grp.x for grp in self.groups)])
        """The structure (`NlpFormulation.graph_hash`): the cost, the rows and every kernel call's arguments."""
        self.nlp = nlp
        self._functions = None

    def functions(self) -> tuple[dict, dict]:
        """(the NLP `{x, f, g}` on MX symbols, the ``jac_g`` and ``hess_lag`` options; built once)."""
        if self._functions is None:
            self._functions = self._build_functions()
        return self._functions

    def _build_functions(self) -> tuple[dict, dict]:
        x, p = ca.MX.sym("x", self.n_w), ca.MX.sym("p", 0)
        lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", self.n_g)
        y = ca.vertcat(*(grp.outputs(x) for grp in self.groups))
        g = self._g0(x) + ca.mtimes(self.G, y)
        jac_locals = [grp.local_jac.map(grp.n)(*grp.arguments(x)) for grp in self.groups]
        mus, row = [], 0
        mu_all = ca.mtimes(self.G.T, lam_g) + lam_f * self.F.T
        for grp in self.groups:
            size = grp.n_out * grp.n
            mus.append(ca.reshape(mu_all[row : row + size], grp.n_out, grp.n))
            row += size
        hess_locals = [
            grp.local_hess.map(grp.n)(*grp.arguments(x), mu) for grp, mu in zip(self.groups, mus, strict=True)
        ]
        jac_g = ca.Function("jac_g", [x, p], [g, self._jac(x, *jac_locals)], ["x", "p"], ["g", "jac_g_x"])
        hess_lag = ca.Function(
            "hess_lag",
            [x, p, lam_f, lam_g],
            [self._hess(x, lam_f, lam_g, *hess_locals)],
            ["x", "p", "lam_f", "lam_g"],
            ["hess_gamma_x_x"],
        )
        f = self._f0(x) + ca.mtimes(self.F, y)
        return {"x": x, "f": f, "g": g}, {"jac_g": jac_g, "hess_lag": hess_lag}
