"""`wl-plan`: solves, prints, saves a loadable Trajectory, rejects bad input with the valid names."""

from __future__ import annotations

import pytest

import planners.cli
from planners.cli import main
from tests.conftest import rejected
from wl_envs.trajectory import Trajectory


def test_plans_and_saves(tmp_path, capsys):
    out = tmp_path / "drive.npz"
    assert main(["Drive", "--out", str(out), "--plot"]) == 0
    printed = capsys.readouterr().out
    assert "Solve_Succeeded" in printed and "check (0.01 s grid) passes" in printed
    trajectory = Trajectory.load(out)
    assert trajectory.source == "to" and trajectory.meta["solver"]["success"]
    assert trajectory.meta["feasibility"]["dt_0.01"]["dynamics_linear"] < 0.08
    assert out.with_suffix(".png").stat().st_size > 10_000  # a figure, not an empty file


def test_unknown_scenario_lists_the_valid_ones(capsys):
    err = _rejected(["Moonwalk"], capsys)
    assert "Moonwalk" in err and "TrotForward" in err and "Gap" in err


# -- issue 16: arguments are checked before the ~13 s build and solve --------------------------
@pytest.fixture
def no_solve(monkeypatch):
    """Make any solve fail the test: each rejection must come before it."""

    def solve(*args, **kwargs):
        raise AssertionError("wl-plan solved before rejecting its arguments")

    monkeypatch.setattr(planners.cli, "plan", solve)


def _rejected(argv, capsys) -> str:
    return rejected(main, argv, capsys)


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["Drive", "--check-dt", "0"], "argument --check-dt: must be a step in [0.001, 0.04] s (default 0.01), got '0"),
        (["Drive", "--check-dt", "-0.01"], "argument --check-dt: must be a step in [0.001, 0.04] s"),  # was "passes"
        (["Drive", "--check-dt", "nan"], "argument --check-dt: must be a step in [0.001, 0.04] s"),
        (["Drive", "--check-dt", "1e-9"], "argument --check-dt: must be a step in [0.001, 0.04] s"),
        (["Drive", "--max-cpu-time", "0"], "argument --max-cpu-time: must be a finite number > 0, got '0'"),
        (["Drive", "--max-cpu-time", "inf"], "argument --max-cpu-time: must be a finite number > 0, got 'inf'"),
        (["Drive", "--mass-scale", "-1"], "argument --mass-scale: must be a finite number > 0, got '-1'"),
        (["--all", "--out", "x.npz"], "--out and --cache are for one SCENARIO; give --out-dir with --all"),
        (["Drive", "--out-dir", "x"], "--out-dir is for --all; give --out with one SCENARIO"),
        (
            ["Drive", "--out", "/proc/wl/Drive.npz"],
            "--out: cannot write the trajectory to '/proc/wl/Drive.npz': cannot",
        ),
        (["--all", "--initial-guess", "Drive.npz"], "--initial-guess is for one SCENARIO"),
        (
            ["Gap:gap_width=abc"],
            "argument scenario: scenario spec 'Gap:gap_width=abc': gap_width='abc' is not a number",
        ),
        (["Gap:gap_width=-0.3"], "argument scenario: gap_width must be in (0, 2) m, got -0.3"),
        (["Gap:gap_wdth=0.3"], "argument scenario: unknown scenario argument(s) ['gap_wdth'] for 'Gap'; accepted:"),
        (["Gap:"], "argument scenario: scenario spec 'Gap:': no key=value after ':'"),
        (["Drive:goal_x=1", "--cache", "--out", "x.npz"], "give --out or --cache, not both"),
        (["Drive", "--initial-guess", "/no/such.npz"], "--initial-guess: cannot read a Trajectory from '/no/such.npz'"),
    ],
)
def test_bad_arguments_are_rejected_before_solving(argv, message, capsys, no_solve):
    assert message in _rejected(argv, capsys)


def test_an_unwritable_out_is_rejected_before_solving(tmp_path, capsys, no_solve):
    (tmp_path / "file").write_text("")
    err = _rejected(["Drive", "--out", str(tmp_path / "file" / "Drive.npz")], capsys)
    assert err.endswith(
        f"--out: cannot write the trajectory to '{tmp_path}/file/Drive.npz': {tmp_path}/file is not a folder"
    )
    err = _rejected(["Drive", "--out", str(tmp_path)], capsys)
    assert err.endswith(f"{tmp_path} is a folder, not a file")
    err = _rejected(["--all", "--out-dir", str(tmp_path / "file")], capsys)
    assert err.endswith(
        f"--out-dir: cannot write the trajectories to '{tmp_path}/file': {tmp_path}/file is a file, not a folder"
    )
    assert not (tmp_path / "Drive.npz").exists()


def test_a_custom_scenario_is_planned_and_cached_where_envs_find_it(tmp_path, monkeypatch, capsys):
    """Issue 19, items 2-3: ``wl-plan NAME:key=value,... --cache`` plans the variant into the
    on-demand cache; ``gym.make`` with the same overrides then tracks that plan without planning."""
    import gymnasium as gym

    import planners.to.solver as solver_module
    import wl_envs  # noqa: F401

    monkeypatch.setenv("WL_ENVS_CACHE", str(tmp_path))
    assert main(["Drive:duration=1.0,goal_x=0.8", "--cache"]) == 0
    assert "Drive-custom: Solve_Succeeded" in capsys.readouterr().out
    (cached,) = (tmp_path / "references").glob("*.npz")
    monkeypatch.setattr(solver_module, "plan", lambda *a, **k: pytest.fail("planned again"))
    env = gym.make("wl_envs/Drive-v0", duration=1.0, goal_xy=(0.8, 0.0))
    assert env.unwrapped.reference.source == "to"
    assert (env.unwrapped.reference.base_pos == Trajectory.load(cached).base_pos).all()
