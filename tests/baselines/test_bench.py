"""`wl-bench`: one row per episode, scored by the shared metric, resumable."""

from __future__ import annotations

import pandas as pd
import pytest

from baselines.bench import main

COLUMNS = {"scenario", "controller", "condition", "seed", "tracking_error_m", "success", "wbc_solve_ms_median"}


def test_writes_episodes_and_resumes(tmp_path, capsys):
    out = tmp_path / "bench"
    assert main(["--scenarios", "Drive", "--controllers", "wbc_only", "--seeds", "2", "--out", str(out)]) == 0
    df = pd.read_csv(out / "episodes.csv")
    assert COLUMNS <= set(df.columns)
    assert len(df) == 2 and df["success"].all() and (df["tracking_error_m"] < 0.01).all()
    assert (df["coverage"] == 1.0).all()
    assert (out / "summary.md").read_text().count("| Drive |") == 1
    assert (out / "plots" / "Drive_wbc_only_nominal_1.png").exists()
    capsys.readouterr()
    assert main(["--scenarios", "Drive", "--controllers", "wbc_only", "--seeds", "2", "--out", str(out)]) == 0
    assert "0 episodes to run, 2 already" in capsys.readouterr().out
    assert len(pd.read_csv(out / "episodes.csv")) == 2


def test_unknown_names_are_listed(capsys):
    with pytest.raises(SystemExit):
        main(["--scenarios", "Moon"])
    assert "valid scenarios are" in capsys.readouterr().err
