"""Helpers shared by the benchmark scripts."""

from __future__ import annotations

import contextlib
import os
import subprocess
from pathlib import Path


def pin_to_one_core() -> str:
    """Restrict this process to one CPU (timings "on one core"); says what it did."""
    if hasattr(os, "sched_setaffinity"):
        core = min(os.sched_getaffinity(0))
        os.sched_setaffinity(0, {core})
        return f"pinned to core {core}"
    return "not pinned"


@contextlib.contextmanager
def baseline_worktree(revision: str, root: Path, folder: Path):
    """A detached git worktree of `revision` of the repository at `root`, at `folder` (yields it),
    removed afterwards: the baseline tree of a same-run speed comparison."""
    subprocess.run(["git", "worktree", "add", "--detach", "-f", str(folder), revision], cwd=root,
                   check=True, capture_output=True)  # fmt: skip
    try:
        yield folder
    finally:
        subprocess.run(["git", "worktree", "remove", "--force", str(folder)], cwd=root, capture_output=True)
