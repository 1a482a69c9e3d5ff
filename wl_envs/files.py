"""Atomic file writes: a reader (or a killed run) sees the old file or the new one, never a torn one.

One place for the project's every cached or resumable file: trajectories, the generated MJCF,
the benchmark's episode rows and tables, the warm-start dataset.
"""

from __future__ import annotations

import io
import os
import tempfile
from pathlib import Path

import numpy as np


def atomic_write(path: str | os.PathLike, data: str | bytes) -> Path:
    """Write `data` (text or bytes) to `path` through a temporary file in the same folder."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb" if isinstance(data, bytes) else "w") as f:
            f.write(data)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path


def atomic_savez(path: str | os.PathLike, **arrays) -> Path:
    """`numpy.savez` of `arrays` to `path`, atomically."""
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    return atomic_write(path, buffer.getvalue())
