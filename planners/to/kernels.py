"""The TO's per-point computations as shared casadi Functions ("kernels").

A constraint family evaluates the same arithmetic at many points of the motion (a joint-speed
row at every quarter of every swing polynomial, a base state at every wheel node): written as one
casadi Function whose point-specific numbers (times, fractions, a leg's geometry) are inputs, it is
called once per point. On SX symbols the calls are inlined, so the NLP is the same expression
graph as the arithmetic written out; on MX symbols each point is one call node of the shared
Function, so the NLP's graph -- and the derivatives casadi generates for IPOPT, which are
generated once per kernel instead of once per point -- stay small (TOWR's constraint-per-node
classes play this role in C++).

`plan` uses a third way (`planners.to.assembly`): the calls marked ``batch`` are recorded, their
arguments are affine in the decision vector, and the NLP's Jacobian and Hessian are assembled from
each kernel's local derivatives at all its calls.

`Kernels` holds one NLP's kernels: a kernel may close over the NLP's terrain, so they are not
shared between NLPs.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import casadi as ca
import numpy as np


def shape_of(a) -> tuple[int, int]:
    """A value's casadi shape (rows, cols): a number is 1 x 1, a 1-D array a column."""
    if isinstance(a, (ca.SX, ca.MX, ca.DM)):
        return a.shape
    a = np.asarray(a, float)
    if a.ndim == 0:
        return (1, 1)
    if a.ndim == 1:
        return (a.shape[0], 1)
    if a.ndim == 2:
        return a.shape
    raise ValueError(f"a kernel argument must be a scalar, vector or matrix, got shape {a.shape}")


def with_state(point: Callable, before: int, n_state: int, state: Callable) -> Callable:
    """`point` with its base-state arguments (the `n_state` after the first `before`) turned into
    the state by `state` (`planners.to.formulation.NlpFormulation.base_state_source`), so a kernel
    takes the state by its source."""

    def fn(*args):
        return point(*args[:before], *state(*args[before : before + n_state]), *args[before + n_state :])

    return fn


class Kernels:
    """Kernels built on first use and cached by name and argument shapes."""

    def __init__(self):
        self._functions: dict[tuple, ca.Function] = {}
        self.calls: dict[tuple, int] = {}  # per kernel (name, shapes): how many points call it
        self.recording = False
        """While True, a call marked ``batch`` is recorded instead of evaluated: it returns fresh SX
        symbols standing for its outputs (`planners.to.assembly` evaluates the recorded calls of a
        kernel together and assembles the NLP's derivatives from theirs)."""
        self.records: list[tuple[tuple, list, tuple]] = []  # (kernel key, arguments, output symbols)

    def __call__(self, name: str, fn: Callable, args: Sequence, batch: bool = False) -> tuple:
        """`fn(*args)`'s outputs (a tuple), computed by the kernel `name`.

        `fn` is traced once on SX symbols of the arguments' shapes: it must not branch on their
        values (what it branches on belongs in `name`). Arguments may be casadi expressions or
        numbers (a point's constants). `batch`: the call may be recorded (see `recording`); its
        arguments must then be affine in the decision variables."""
        shapes = tuple(shape_of(a) for a in args)
        key = (name, shapes)
        function = self._functions.get(key)
        if function is None:
            symbols = [ca.SX.sym(f"a{k}", *s) for k, s in enumerate(shapes)]
            outputs = fn(*symbols)
            outputs = outputs if isinstance(outputs, (tuple, list)) else (outputs,)
            function = ca.Function(name, symbols, [ca.SX(o) for o in outputs])
            self._functions[key] = function
        self.calls[key] = self.calls.get(key, 0) + 1
        if batch and self.recording:
            n = len(self.records)
            outputs = tuple(ca.SX.sym(f"y{n}_{k}", *function.size_out(k)) for k in range(function.n_out()))
            self.records.append((key, list(args), outputs))
            return outputs
        result = function(*args)
        return result if isinstance(result, tuple) else (result,)

    def __len__(self) -> int:
        return len(self._functions)

    def function(self, key: tuple) -> ca.Function:
        """The kernel of `key` ((name, argument shapes), as in `records`)."""
        return self._functions[key]

    def items(self):
        """((name, argument shapes), Function) per kernel, in the order they were built."""
        return self._functions.items()
