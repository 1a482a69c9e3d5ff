"""`wl-plan`: solves, prints, saves a loadable Trajectory, rejects bad input with the valid names."""

from __future__ import annotations

from planners.cli import main
from wl_envs.trajectory import Trajectory


def test_plans_and_saves(tmp_path, capsys):
    out = tmp_path / "drive.npz"
    assert main(["Drive", "--out", str(out), "--plot"]) == 0
    printed = capsys.readouterr().out
    assert "Solve_Succeeded" in printed and "fine-grid (0.01 s) check passes" in printed
    trajectory = Trajectory.load(out)
    assert trajectory.source == "to" and trajectory.meta["solver"]["success"]
    assert trajectory.meta["feasibility"]["dt_0.01"]["dynamics_linear"] < 0.08
    assert out.with_suffix(".png").stat().st_size > 10_000  # a figure, not an empty file


def test_unknown_scenario_lists_the_valid_ones(capsys):
    assert main(["Moonwalk"]) == 2
    err = capsys.readouterr().err
    assert "Moonwalk" in err and "TrotForward" in err and "Gap" in err
