"""The decision vector: named blocks with bounds and an initial guess, and the variable sets of
the phase-based parameterization (TOWR's `variables/`).

`VariableLayout.describe()` documents the vector block by block, so a caller (the learned warm
start) can build or read a full decision vector.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np


@dataclass
class Block:
    """One named block of the decision vector (row-major within its shape)."""

    name: str
    shape: tuple[int, ...]
    start: int
    symbol: ca.SX | ca.MX
    lb: np.ndarray
    ub: np.ndarray
    x0: np.ndarray

    @property
    def size(self) -> int:
        return int(np.prod(self.shape))

    @property
    def slice(self) -> slice:
        return slice(self.start, self.start + self.size)


@dataclass
class VariableLayout:
    """An ordered set of blocks forming the NLP's decision vector."""

    blocks: dict[str, Block] = field(default_factory=dict)
    size: int = 0
    symbols: type = ca.SX
    """The symbols' type: ``casadi.SX`` (scalar graphs) or ``casadi.MX`` (the kernels stay calls:
    `planners.to.kernels`)."""

    def add(self, name: str, shape: tuple[int, ...], x0, lb=-np.inf, ub=np.inf):
        """Add a block; returns its symbol shaped (rows, cols) for 2-D shapes, a column otherwise."""
        if name in self.blocks:
            raise ValueError(f"variable block {name!r} exists")
        n = int(np.prod(shape))
        sym = self.symbols.sym(name, n)
        full = np.broadcast_to
        block = Block(
            name,
            tuple(shape),
            self.size,
            sym,
            full(np.asarray(lb, float), shape).ravel().copy(),
            full(np.asarray(ub, float), shape).ravel().copy(),
            full(np.asarray(x0, float), shape).ravel().copy(),
        )
        self.blocks[name] = block
        self.size += n
        return sym

    def rows(self, name: str) -> list:
        """The block's symbol split into rows of its last dimension (e.g. nodes of a 3-D spline)."""
        block = self.blocks[name]
        width = block.shape[-1]
        return [block.symbol[k * width : (k + 1) * width] for k in range(block.size // width)]

    @property
    def symbol(self):
        return ca.vertcat(*(b.symbol for b in self.blocks.values()))

    def vector(self, attr: str) -> np.ndarray:
        return np.concatenate([getattr(b, attr) for b in self.blocks.values()])

    def value(self, w: np.ndarray, name: str) -> np.ndarray:
        """The block `name` of a decision vector `w`, in its shape."""
        block = self.blocks[name]
        return np.asarray(w)[block.slice].reshape(block.shape)

    def describe(self) -> list[dict]:
        """Block by block: name, start index, size and shape."""
        return [
            {"name": b.name, "start": b.start, "size": b.size, "shape": list(b.shape)} for b in self.blocks.values()
        ]
