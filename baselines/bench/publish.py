"""Copy a benchmark run's tables and a curated set of its figures into the committed results
folder (``wl-bench --publish results``): what a reader needs, not the run's working state.

Left in the run directory: ``episodes/`` (one file per episode; ``episodes.csv`` and
``episodes.parquet`` hold the same rows) and the per-episode figures and videos outside
`CURATED`; the rows as text are published gzip-compressed, ``episodes.csv.gz`` (`COMPRESSED`).
The curated figures show the cells where the table's story is told: the scenarios with swings,
jumps and steps, on the kinematic references (the thesis's claim) and under ``hardware``, for the
expert and the baseline; the baseline on two relaxed references; the ramps and the rough ground
under ``hardware``; videos of the expert under ``hardware`` (the other scenarios' videos stay in
the run directory: each GIF is 0.8-1.3 MB).
"""

from __future__ import annotations

import gzip
import shutil
from pathlib import Path

from wl_envs.files import atomic_write

TABLES = (
    "tracking_table.md",
    "timing_table.md",
    "actuation_table.md",
    "cells.csv",
    "paired_differences.csv",
    "episodes.csv",
    "episodes.parquet",
    "run.json",
    "figures/paired_differences.png",
    "figures/survival.png",
)
COMPRESSED = ("episodes.csv",)
"""Tables published as ``<name>.gz`` (gzip without a timestamp: a republish of the same rows writes
the same bytes): the 9,540 rows' CSV is 6.9 MB as text and 2.0 MB compressed, and
``pd.read_csv`` reads it as it is (the parquet beside it needs pyarrow)."""
CURATED_SCENARIOS = ("TrotForward", "PaceForward", "Gap", "Stairs")
CURATED_CELLS = (("kinematic", "nominal"), ("to", "hardware"))
TERRAIN_SCENARIOS = ("Slope", "SlopeTrot", "Rough")
CURATED = (
    *(
        f"figures/{s}/{c}_{r}_{k}.png"
        for s in CURATED_SCENARIOS
        for r, k in CURATED_CELLS
        for c in ("expert", "wbc_only")
    ),
    # the relaxed references, tracked by the WBC alone: why the expert's advantage is small there
    "figures/TrotForward/wbc_only_relaxed_nominal.png",
    "figures/Gap/wbc_only_relaxed_nominal.png",
    # the slope and rough terrains under hardware: the expert on each; the trot down the ramp, the
    # table's hardest cell for the MPC, with the baseline and as a video
    *(f"figures/{s}/expert_to_hardware.png" for s in TERRAIN_SCENARIOS),
    "figures/SlopeTrot/wbc_only_to_hardware.png",
    *(f"videos/{s}_expert_to_hardware.gif" for s in ("Gap", "Stairs", "SlopeTrot")),
)


def publish(run_dir: Path, results: Path) -> list[Path]:
    """Copy the tables and `CURATED` files that `run_dir` holds into `results`; returns them.

    The tracking figures and videos published before are replaced, so that ``results`` holds
    one curated set, never a mix of runs."""
    run_dir, results = Path(run_dir), Path(results)
    for old in ("figures", "videos"):
        if (results / old).is_dir():
            shutil.rmtree(results / old)
    written = []
    for name in (*TABLES, *CURATED):
        src = run_dir / name
        if not src.exists():
            continue
        dst = results / name
        dst.parent.mkdir(parents=True, exist_ok=True)
        if name in COMPRESSED:
            dst.unlink(missing_ok=True)  # an uncompressed copy from before
            dst = dst.with_name(dst.name + ".gz")
            atomic_write(dst, gzip.compress(src.read_bytes(), compresslevel=9, mtime=0))
        else:
            shutil.copyfile(src, dst)
        written.append(dst)
    return written
