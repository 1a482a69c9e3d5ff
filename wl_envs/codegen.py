"""Compiled casadi functions, cached on disk.

casadi's virtual machine evaluates the MPC's mapped linearization about ten times slower than
the same function generated as C (`casadi.CodeGenerator`), built with ``gcc -O2`` and loaded
with `casadi.external` (`benchmarks/mpc_benchmark.py` times both); the TO's kernels' local
derivatives (`planners.to.assembly`), built with ``gcc -O0``, about 2.5x. Building takes seconds,
so each library is cached in ``$WL_ENVS_CACHE`` (default: ``<tmp>/wl_envs_codegen``) under a hash
of the function's serialized form, casadi's version and the flags. Without a C compiler (or with
``WL_ENVS_NO_CODEGEN=1``) the function is used as it is, with a warning."""

from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import subprocess
import tempfile
import warnings
from concurrent.futures import ThreadPoolExecutor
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


def compiled(function: ca.Function, flags: tuple[str, ...] = ("-O2",)) -> ca.Function:
    """`function` as compiled C when a compiler is at hand (see the module docstring)."""
    return compiled_many([function], flags)[0]


def compiled_many(functions: list[ca.Function], flags: tuple[str, ...] = ("-O2",), workers: int | None = None):
    """`compiled` for several functions, the missing libraries built in parallel (`workers` gcc
    processes; default: one per core). Without a compiler every function is returned as it is.

    `flags`: gcc's optimization flags, part of the cache key. ``-O2`` for small hot functions (the
    MPC's); ``-O0`` for large generated derivatives, which ``-O1`` speeds up by only ~20 % for
    4-5x the build time (the TO's kernels, `planners.to.assembly`)."""
    libraries = _libraries(functions, tuple(flags), workers)
    return [
        function if library is None else ca.external(function.name(), str(library))
        for function, library in zip(functions, libraries, strict=True)
    ]


def _library(function: ca.Function, flags: tuple[str, ...] = ("-O2",)) -> Path | None:
    return _libraries([function], flags, 1)[0]


def codegen_enabled() -> bool:
    """False with ``WL_ENVS_NO_CODEGEN`` set: functions are then evaluated in casadi's VM."""
    return not os.environ.get("WL_ENVS_NO_CODEGEN")


def library_path(name: str, serialized: str, flags: tuple[str, ...]) -> Path:
    """Where the library of the function `name` of this serialized form, built with `flags`, is
    cached (whether it is built or not)."""
    digest = hashlib.sha256((ca.__version__ + " ".join(flags) + serialized).encode()).hexdigest()[:16]
    return cache_dir() / f"{name}_{digest}.so"


def _compiler() -> str | None:
    """The C compiler, or None without one (or with ``WL_ENVS_NO_CODEGEN``)."""
    if not codegen_enabled():
        return None
    compiler = shutil.which(os.environ.get("CC", "gcc")) or shutil.which("cc")
    if compiler is None:
        warnings.warn("no C compiler found: casadi's derivatives run in its VM (2-8x slower)", stacklevel=4)
    return compiler


def _libraries(functions: list[ca.Function], flags: tuple[str, ...], workers: int | None) -> list[Path | None]:
    """The cached shared library of each function (built on first use: sources generated here,
    compiled by `workers` parallel gcc processes), or Nones without a compiler; None for a
    function whose build failed (with a warning)."""
    compiler = _compiler()
    if compiler is None:
        return [None] * len(functions)
    folder = cache_dir()
    folder.mkdir(parents=True, exist_ok=True)
    libraries = [library_path(f.name(), f.serialize(), flags) for f in functions]
    missing = {lib: f for lib, f in zip(libraries, functions, strict=True) if not lib.exists()}
    if missing:
        with tempfile.TemporaryDirectory(dir=folder) as work:
            jobs = []
            for library, function in missing.items():
                source = library.with_suffix(".c").name
                gen = ca.CodeGenerator(source, {"with_header": False})
                gen.add(function)
                gen.generate(work + os.sep)
                jobs.append((library, Path(work) / source))

            def build(job):
                library, source = job
                target = source.with_suffix(".so")
                result = subprocess.run(
                    [compiler, *flags, "-shared", "-fPIC", str(source), "-o", str(target)],
                    capture_output=True,
                    text=True,
                )
                if result.returncode != 0:
                    return library, result.stderr.strip()[:200]
                os.replace(target, library)  # atomic: a concurrent process sees the library whole or not at all
                return library, None

            with ThreadPoolExecutor(workers or os.cpu_count() or 1) as pool:
                failed = {lib: err for lib, err in pool.map(build, jobs) if err is not None}
        for library, err in failed.items():
            warnings.warn(f"compiling {missing[library].name()} failed ({err}); using casadi's VM", stacklevel=3)
        libraries = [None if lib in failed else lib for lib in libraries]
    return libraries
