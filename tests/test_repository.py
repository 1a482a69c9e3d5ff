"""The repository stays lean: the committed results/ hold tables, CSV/parquet, run metadata and a
curated set of figures, within a size budget."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
RESULTS_BUDGET_MB = 13.5  # 12.3 MB measured with the 9,540-episode table of session 27 (20 seeds under hardware,
# 10 under the other conditions: episodes.csv.gz 2.0 MB, as text 6.9 MB; .parquet 1.9 MB; 13.0 MB at 5,360 episodes
# with the CSV as text); curated figures 4.0 MB, 3 videos 2.4 MB. The other videos stay in the run directory
# (0.8-1.3 MB each)


def _tracked(folder: str) -> list[Path]:
    try:
        out = subprocess.run(["git", "ls-files", "-z", folder], cwd=ROOT, capture_output=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout")
    return [ROOT / p for p in out.decode().split("\0") if p]


def test_committed_results_stay_within_budget_and_hold_no_run_state():
    files = [p for p in _tracked("results") if p.exists()]
    size_mb = sum(p.stat().st_size for p in files) / 2**20
    assert size_mb <= RESULTS_BUDGET_MB, f"results/ is {size_mb:.1f} MB, budget {RESULTS_BUDGET_MB} MB"
    assert not [p for p in files if "episodes" in p.relative_to(ROOT / "results").parts[:-1]]  # no per-episode files
    shipped = {p.name: p.read_bytes() for p in (ROOT / "wl_envs" / "data" / "references").glob("*.npz")}
    duplicates = [p for p in files if p.suffix == ".npz" and shipped.get(p.name) == p.read_bytes()]
    assert not duplicates, f"copies of shipped references in results/: {duplicates}"
