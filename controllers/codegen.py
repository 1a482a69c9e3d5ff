"""Compiled casadi functions, cached on disk.

casadi's virtual machine evaluates the MPC's mapped linearization about ten times slower than
the same function generated as C (`casadi.CodeGenerator`), built with ``gcc -O2`` and loaded
with `casadi.external` (`benchmarks/mpc_benchmark.py` times both). Building takes seconds, so
the library is cached in ``$WL_ENVS_CACHE`` (default: ``<tmp>/wl_envs_codegen``) under a hash
of the function's serialized form. Without a C compiler (or with ``WL_ENVS_NO_CODEGEN=1``) the
function is used as it is, with a warning.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import subprocess
import tempfile
import warnings
from pathlib import Path

import casadi as ca
import numpy as np


class NumpyCall:
    """A compiled casadi function called through ctypes on numpy buffers, so no casadi ``DM`` is
    built or converted (for the wheel-aware MPC's linearization that conversion cost 2 ms of a
    10 ms update). Inputs dense; a sparse output's nonzeros are scattered into a dense array
    (column-major, as casadi stores them). The library is `compiled`'s own, so the numbers are bit
    for bit the same. Returns a tuple of arrays of the function's output shapes (C-ordered)."""

    def __init__(self, library: Path, function: ca.Function):
        lib = ctypes.CDLL(str(library))
        name = function.name()
        self.name = name
        self._eval = getattr(lib, name)
        self._eval.restype = ctypes.c_int
        self._eval.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int]
        sizes = [ctypes.c_longlong() for _ in range(4)]
        getattr(lib, f"{name}_work")(*(ctypes.byref(v) for v in sizes))
        n_arg, n_res, n_iw, n_w = (max(1, int(v.value)) for v in sizes)
        self._iw = np.zeros(n_iw, dtype=np.int64)
        self._w = np.zeros(n_w)
        self._arg = (ctypes.c_void_p * n_arg)()
        self._res = (ctypes.c_void_p * n_res)()
        self._mem = 0
        if hasattr(lib, f"{name}_checkout"):
            getattr(lib, f"{name}_incref")()
            checkout = getattr(lib, f"{name}_checkout")
            checkout.restype = ctypes.c_int
            self._mem = int(checkout())
        self._lib = lib  # keeps the library loaded
        self.shape_in = [function.size_in(i) for i in range(function.n_in())]
        self.shape_out = [function.size_out(i) for i in range(function.n_out())]
        if not all(function.sparsity_in(i).is_dense() for i in range(function.n_in())):
            raise ValueError(f"{name}: NumpyCall needs dense inputs")
        # per output: None when dense, else the column-major positions of its nonzeros
        self._where = []
        for i in range(function.n_out()):
            sp = function.sparsity_out(i)
            self._where.append(None if sp.is_dense() else np.asarray(sp.find(), dtype=np.int64))

    def __call__(self, *args) -> tuple[np.ndarray, ...]:
        if len(args) != len(self.shape_in):
            raise ValueError(f"{self.name} takes {len(self.shape_in)} inputs, got {len(args)}")
        keep = []
        for i, (a, shape) in enumerate(zip(args, self.shape_in, strict=True)):
            a = np.asfortranarray(a, dtype=float)
            if a.shape != shape:
                raise ValueError(f"{self.name}: input {i} must have shape {shape}, got {a.shape}")
            keep.append(a)
            self._arg[i] = a.ctypes.data
        buffers = [
            np.empty(shape, order="F") if where is None else np.empty(len(where))
            for shape, where in zip(self.shape_out, self._where, strict=True)
        ]
        for i, b in enumerate(buffers):
            self._res[i] = b.ctypes.data
        arg, res = ctypes.addressof(self._arg), ctypes.addressof(self._res)
        rc = self._eval(arg, res, self._iw.ctypes.data, self._w.ctypes.data, self._mem)
        if rc != 0:
            raise RuntimeError(f"compiled {self.name} returned {rc}")
        outs = []
        for b, shape, where in zip(buffers, self.shape_out, self._where, strict=True):
            if where is not None:
                dense = np.zeros(shape, order="F")
                dense.reshape(-1, order="F")[where] = b  # a view: Fortran-ordered
                b = dense
            # C order, as numpy's conversion of a DM gives: BLAS may round differently on
            # Fortran-ordered operands, and the MPC's numbers are kept bit for bit
            outs.append(np.ascontiguousarray(b))
        return tuple(outs)


def compiled_numpy(function: ca.Function):
    """`function` compiled (as `compiled`) and called on numpy arrays: ``fn(*arrays) -> tuple of
    arrays`` (`NumpyCall`). Without a compiler, casadi's VM with its outputs converted."""
    library = _library(function)
    if library is None:

        def call(*args):
            out = function(*args)
            return tuple(np.asarray(o) for o in (out if isinstance(out, tuple) else (out,)))

        return call
    return NumpyCall(library, function)


def cache_dir() -> Path:
    return Path(os.environ.get("WL_ENVS_CACHE", Path(tempfile.gettempdir()) / "wl_envs_codegen"))


def compiled(function: ca.Function) -> ca.Function:
    """`function` as compiled C when a compiler is at hand (see the module docstring)."""
    library = _library(function)
    return function if library is None else ca.external(function.name(), str(library))


def _library(function: ca.Function) -> Path | None:
    """The cached shared library of `function` (built on first use), or None without a compiler
    (or with ``WL_ENVS_NO_CODEGEN``)."""
    if os.environ.get("WL_ENVS_NO_CODEGEN"):
        return None
    compiler = shutil.which(os.environ.get("CC", "gcc")) or shutil.which("cc")
    if compiler is None:
        warnings.warn("no C compiler found: the MPC's derivatives run in casadi's VM (~8x slower)", stacklevel=3)
        return None
    digest = hashlib.sha256((ca.__version__ + function.serialize()).encode()).hexdigest()[:16]
    folder = cache_dir()
    folder.mkdir(parents=True, exist_ok=True)
    name = function.name()
    library = folder / f"{name}_{digest}.so"
    if not library.exists():
        with tempfile.TemporaryDirectory(dir=folder) as work:
            source = f"{name}_{digest}.c"
            gen = ca.CodeGenerator(source, {"with_header": False})
            gen.add(function)
            gen.generate(work + os.sep)
            target = Path(work) / library.name
            result = subprocess.run(
                [compiler, "-O2", "-shared", "-fPIC", str(Path(work) / source), "-o", str(target)],
                capture_output=True,
                text=True,
            )
            if result.returncode != 0:
                warnings.warn(
                    f"compiling {name} failed ({result.stderr.strip()[:200]}); using casadi's VM", stacklevel=3
                )
                return None
            os.replace(target, library)
    return library
