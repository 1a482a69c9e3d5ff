"""Helpers shared by the benchmark scripts."""

from __future__ import annotations

import os


def pin_to_one_core() -> str:
    """Restrict this process to one CPU (timings "on one core"); says what it did."""
    if hasattr(os, "sched_setaffinity"):
        core = min(os.sched_getaffinity(0))
        os.sched_setaffinity(0, {core})
        return f"pinned to core {core}"
    return "not pinned"
