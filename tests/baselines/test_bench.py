"""`wl-bench`: one row per episode scored by the shared metric; resumable after a kill; failures
recorded; the same tasks on Ray; user controllers scored beside the built-in ones."""

from __future__ import annotations

import gzip
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

import baselines.bench as bench
from baselines.bench import Task, main

COLUMNS = {
    "scenario",
    "controller",
    "reference",
    "condition",
    "seed",
    "tracking_error_m",
    "orientation_error_rad",
    "wheel_error_m",
    "success",
    "fell",
    "mpc_solve_ms_median",
    "wbc_solve_ms_median",
    "realtime_factor",
}
SMALL = ["--scenarios", "Drive", "--controllers", "wbc_only", "--references", "to", "--conditions", "nominal,push",
         "--seeds", "2"]  # fmt: skip


def test_writes_episodes_tables_and_resumes(tmp_path, capsys):
    out = tmp_path / "bench"
    assert main([*SMALL, "--workers", "1", "--out", str(out)]) == 0
    df = pd.read_csv(out / "episodes.csv")
    assert COLUMNS <= set(df.columns)
    assert len(df) == 4 and (df["status"] == "ok").all() and df["success"].all()
    nominal = df[df["condition"] == "nominal"]
    assert (nominal["tracking_error_m"] < 0.01).all() and (nominal["coverage"] == 1.0).all()
    pushed = df[df["condition"] == "push"]
    assert pushed["tracking_error_m"].mean() > 1.2 * nominal["tracking_error_m"].mean()  # the push is felt
    assert pushed["tracking_error_m"].nunique() == 2 and nominal["tracking_error_m"].nunique() == 2  # seeds differ
    table = (out / "tracking_table.md").read_text()
    assert "| Drive |" in table and "(100%, n=2)" in table
    assert (out / "figures" / "Drive" / "wbc_only_to_push.png").exists()
    meta = json.loads((out / "run.json").read_text())
    assert {"mujoco", "casadi", "pinocchio", "osqp", "gymnasium", "numpy"} <= set(meta["versions"])
    capsys.readouterr()
    assert main([*SMALL, "--workers", "1", "--out", str(out), "--publish", str(tmp_path / "results")]) == 0
    assert "0 episodes to run, 4 already" in capsys.readouterr().out
    # a new run directory seeded from the published folder has every episode: nothing runs again,
    # and its tables are the published ones to the byte
    again = tmp_path / "again"
    assert main([*SMALL, "--workers", "1", "--out", str(again), "--restore", str(tmp_path / "results")]) == 0
    assert "restored 4 episodes" in (text := capsys.readouterr().out) and "0 episodes to run, 4 already" in text
    for name in ("tracking_table.md", "cells.csv", "paired_differences.csv", "timing_table.md"):
        assert (again / name).read_bytes() == (tmp_path / "results" / name).read_bytes(), name
    # the rows as text are published compressed, without a timestamp: the same rows, the same bytes
    published = tmp_path / "results" / "episodes.csv.gz"
    assert gzip.decompress(published.read_bytes()) == (again / "episodes.csv").read_bytes()
    assert not (tmp_path / "results" / "episodes.csv").exists()
    first = published.read_bytes()
    assert main([*SMALL, "--workers", "1", "--out", str(again), "--publish", str(tmp_path / "results")]) == 0
    assert published.read_bytes() == first


def test_a_crashing_task_is_recorded_and_the_rest_go_on(tmp_path, monkeypatch):
    def broken(env):
        raise RuntimeError("controller exploded")

    monkeypatch.setitem(bench.CONTROLLERS, "broken", broken)
    out = tmp_path / "bench"
    code = main(["--scenarios", "Drive", "--controllers", "broken,wbc_only", "--references", "to",
                 "--conditions", "nominal", "--workers", "1", "--no-figures", "--out", str(out)])  # fmt: skip
    assert code == 1
    df = pd.read_csv(out / "episodes.csv")
    assert set(df["status"]) == {"ok", "failed"}
    assert "controller exploded" in df.loc[df["controller"] == "broken", "error"].iloc[0]
    assert "1 task(s) failed" in (out / "tracking_table.md").read_text()


def test_task_seed_derives_from_the_key_not_the_controller():
    a, b = Task("Gap", "expert", "to", "noise", 3), Task("Gap", "wbc_only", "kinematic", "noise", 3)
    assert a.env_seed == b.env_seed != Task("Gap", "expert", "to", "noise", 4).env_seed


def test_pd_mode_controllers_run_in_their_mode_and_skip_the_torque_only_conditions():
    from baselines.bench.controllers import action_mode
    from baselines.bench.episode import make_env
    from baselines.bench.runner import PRESETS, make_tasks, parse_controllers

    controllers = parse_controllers(["expert", "expert_pd", "bc", "ppo"])
    tasks = make_tasks(["Drive", "Gap"], controllers, PRESETS["full"])
    by = {n: {(t.scenario, t.reference, t.condition) for t in tasks if t.controller == n} for n, _ in controllers}
    torque_only = {"actuator", "latency", "hardware"}
    assert torque_only <= {c for _, _, c in by["expert"]}
    for name in ("expert_pd", "bc", "ppo"):
        assert action_mode(name) == "pd" and not torque_only & {c for _, _, c in by[name]}
    assert {r for _, r, _ in by["expert_pd"]} == {"to", "relaxed", "kinematic"}
    assert {r for _, r, _ in by["bc"]} == {"to"} and {s for s, _, _ in by["ppo"]} == {"Drive"}  # its checkpoints
    assert len({c for _, _, c in by["bc"]}) == 9
    env, _ = make_env(Task("Drive", "bc", "to", "push", 0, "bc"))
    assert env.unwrapped.action_mode == "pd" and env.unwrapped.control_dt == 0.02


def test_killed_run_resumes_to_the_same_table(tmp_path):
    args = ["--scenarios", "Drive,TrotForward", "--controllers", "wbc_only", "--references", "to",
            "--conditions", "nominal,noise", "--seeds", "2", "--workers", "1", "--no-figures"]  # fmt: skip
    cmd = [sys.executable, "-m", "baselines.bench", *args]
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[2])}
    reference = tmp_path / "uninterrupted"
    subprocess.run([*cmd, "--out", str(reference)], check=True, env=env, capture_output=True)
    killed = tmp_path / "killed"
    proc = subprocess.Popen([*cmd, "--out", str(killed)], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while len(list((killed / "episodes").glob("*.json"))) < 3 and time.time() < deadline:
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    done_before = len(list((killed / "episodes").glob("*.json")))
    assert 3 <= done_before < 8, "the run should have been killed midway"
    subprocess.run([*cmd, "--out", str(killed)], check=True, env=env, capture_output=True)
    assert (killed / "tracking_table.md").read_text() == (reference / "tracking_table.md").read_text()
    cols = ["scenario", "controller", "condition", "seed", "tracking_error_m", "success"]
    assert pd.read_csv(killed / "episodes.csv")[cols].equals(pd.read_csv(reference / "episodes.csv")[cols])


def test_ray_backend_runs_the_same_tasks(tmp_path):
    ray = pytest.importorskip("ray")
    out_ray, out_local = tmp_path / "ray", tmp_path / "local"
    args = ["--scenarios", "Drive", "--controllers", "wbc_only", "--references", "to", "--conditions", "nominal,noise",
            "--no-figures"]  # fmt: skip
    try:
        assert main([*args, "--backend", "ray", "--workers", "2", "--out", str(out_ray)]) == 0
    finally:
        ray.shutdown()
    assert main([*args, "--workers", "1", "--out", str(out_local)]) == 0
    cols = ["scenario", "condition", "seed", "tracking_error_m"]
    assert pd.read_csv(out_ray / "episodes.csv")[cols].equals(pd.read_csv(out_local / "episodes.csv")[cols])


def test_unknown_names_are_listed(capsys):
    with pytest.raises(SystemExit):
        main(["--conditions", "moon"])
    assert "valid conditions are" in capsys.readouterr().err


CELL_COLS = ["scenario", "reference", "condition", "seed", "tracking_error_m", "max_error_m", "success"]


def test_a_controller_from_outside_the_package_lands_beside_ours(tmp_path):
    out = tmp_path / "bench"
    code = main(["--scenarios", "Drive", "--controllers",
                 "wbc_only,mine=tests.baselines.external_controller:make_policy", "--references", "to",
                 "--conditions", "nominal,push", "--seeds", "2", "--workers", "1", "--no-figures",
                 "--out", str(out)])  # fmt: skip
    assert code == 0
    df = pd.read_csv(out / "episodes.csv")
    mine = df[df["controller"] == "mine"].reset_index(drop=True)
    ours = df[df["controller"] == "wbc_only"].reset_index(drop=True)
    assert len(mine) == 4 and (mine["external_calls"] == 960).all()  # 2.4 s at 400 Hz, its own info() column
    # the same controller under another name, on the same seeds and draws: the same episodes, to the digit
    pd.testing.assert_frame_equal(mine[CELL_COLS], ours[CELL_COLS])
    diffs = pd.read_csv(out / "paired_differences.csv")
    assert (diffs.loc[diffs["controller"] == "mine", "diff_mean_m"] == 0).all()
    assert "mine" in (out / "tracking_table.md").read_text()


def test_the_python_api_scores_a_factory_and_a_policy_that_falls(tmp_path):
    from baselines.bench import evaluate
    from tests.baselines.external_controller import Limp

    df = evaluate([Limp, "wbc_only"], scenarios="TrotForward", out=tmp_path / "api")
    limp = df[df["controller"] == "Limp"].iloc[0]
    assert limp["fell"] and not limp["success"] and limp["tracking_error_m"] > 0.1
    assert df[df["controller"] == "wbc_only"].iloc[0]["tracking_error_m"] < 0.02


def test_bad_controllers_are_refused_before_running(tmp_path, capsys):
    for spec, message in (
        ("nosuchmodule.x:f", "cannot import controller module 'nosuchmodule.x'"),
        ("tests.baselines.external_controller:missing", "has no attribute 'missing'"),
        ("expert,expert", "listed twice: expert"),
        ("mpc", "valid controllers are"),
        ("", "no controller given"),
    ):
        with pytest.raises(SystemExit):
            main(["--controllers", spec, "--out", str(tmp_path)])
        assert message in capsys.readouterr().err
    out = tmp_path / "np"
    assert main(["--scenarios", "Drive", "--controllers", "tests.baselines.external_controller:not_a_policy",
                 "--references", "to", "--conditions", "nominal", "--workers", "1", "--no-figures",
                 "--out", str(out)]) == 1  # fmt: skip
    assert "lacks predict, reset" in pd.read_csv(out / "episodes.csv")["error"].iloc[0]


@pytest.mark.parametrize("condition", list(bench.CONDITIONS))
def test_same_seed_same_world_for_every_controller_different_seeds_differ(condition):
    import numpy as np

    from baselines.bench import make_env

    def start(task):
        env, params = make_env(task)
        obs, _ = env.reset(seed=task.env_seed)
        return obs, params, env.unwrapped

    a, pa, ea = start(Task("Gap", "expert", "to", condition, 1))
    b, pb, eb = start(Task("Gap", "wbc_only", "to", condition, 1))
    c, pc, _ = start(Task("Gap", "expert", "to", condition, 2))
    assert np.array_equal(a, b) and pa == pb  # the same start, the same draw, for both controllers
    assert np.array_equal(ea.model.body_mass, eb.model.body_mass) and ea.sim_terrain == eb.sim_terrain
    assert np.abs(a - c).max() > 1e-3  # another initial state
    assert pa != pc or condition in ("nominal", "mass_mismatch", "noise", "low_friction")  # another draw


def test_resume_sets_aside_untrusted_episode_files(tmp_path, capsys):
    out = tmp_path / "bench"
    args = [*SMALL[:-1], "1", "--workers", "1", "--no-figures", "--out", str(out)]
    assert main(args) == 0
    episodes = out / "episodes"
    good = sorted(episodes.glob("*.json"))
    assert len(good) == 2
    good[0].write_bytes(b"\xff\xfe")  # unreadable
    row = json.loads(good[1].read_text())
    row["tracking_error_m"] = float("nan")
    good[1].write_text(json.dumps(row))
    (episodes / "stray.json").write_text(json.dumps({"status": "ok"}))
    (episodes / f".{good[0].name}.abc.tmp").write_text("torn")
    capsys.readouterr()
    assert main(args) == 0
    printed = capsys.readouterr().out
    assert "2 episodes to run" in printed and "is not a finite number" in printed and "missing" in printed
    assert not list(episodes.glob(".*.tmp")) and len(list(episodes.glob("*.invalid"))) == 3
    df = pd.read_csv(out / "episodes.csv")
    assert len(df) == 2 and df["tracking_error_m"].notna().all()


def test_bootstrap_intervals_and_paired_differences():
    import numpy as np

    from baselines.bench.stats import mean_ci, paired_differences

    rng = np.random.default_rng(0)
    x = rng.normal(1.0, 0.1, 40)
    est = mean_ci(x)
    assert est.low < x.mean() < est.high and est.n == 40
    half = 1.96 * x.std(ddof=1) / np.sqrt(40)  # the normal approximation the bootstrap should agree with
    assert abs((est.high - est.low) / 2 - half) < 0.25 * half
    assert mean_ci([0.3, 0.3, 0.3]).low == 0.3 and np.isnan(mean_ci([0.3]).low)
    rows = [{"scenario": "Drive", "controller": c, "reference": "to", "condition": "nominal", "seed": s,
             "status": "ok", "tracking_error_m": e + (0.01 if c == "a" else 0.0)}
            for s, e in enumerate(x[:10]) for c in ("a", "wbc_only")]  # fmt: skip
    d = paired_differences(pd.DataFrame(rows), "wbc_only").iloc[0]
    assert d["n_pairs"] == 10 and abs(d["diff_mean_m"] - 0.01) < 1e-12 and d["worse"] and not d["better"]


def test_survival_intervals_are_wilsons_and_reach_the_cells():
    import numpy as np

    from baselines.bench.stats import cell_summary, rate_ci

    def wilson(k, n, z=1.959963984540054):  # the score interval in closed form
        p = k / n
        centre, half = (p + z * z / (2 * n)), z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
        return (centre - half) / (1 + z * z / n), (centre + half) / (1 + z * z / n)

    for k, n in ((20, 20), (19, 20), (17, 20), (0, 5), (3, 10)):
        assert np.allclose(rate_ci(k, n), wilson(k, n), atol=1e-12)
    low, high = rate_ci(20, 20)
    assert high == 1.0 and 0.83 < low < 0.84  # 20 of 20 seeds cannot tell 95 % from 100 %
    assert all(np.isnan(rate_ci(0, 0)))
    rows = [{"scenario": "Gap", "controller": "x", "reference": "to", "condition": "hardware", "seed": s,
             "status": "ok", "tracking_error_m": 0.05, "success": s != 3, "fell": s == 3}
            for s in range(20)]  # fmt: skip
    cell = cell_summary(pd.DataFrame(rows)).iloc[0]
    assert cell["success_rate"] == 0.95
    assert np.allclose((cell["success_ci_low"], cell["success_ci_high"]), wilson(19, 20))


def _children(pid: int) -> list[int]:
    path = Path(f"/proc/{pid}/task/{pid}/children")
    return [int(c) for c in path.read_text().split()] if path.exists() else []


def _alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0] not in ("Z", "X")
    except OSError:
        return False


def _start_two_workers(out: Path, wait_for: int, **popen) -> subprocess.Popen:
    """wl-bench with 2 workers in a subprocess, once `wait_for` episodes are on disk."""
    cmd = [sys.executable, "-m", "baselines.bench", "--scenarios", "Drive,TrotForward", "--controllers", "wbc_only",
           "--references", "to", "--conditions", "nominal,push", "--seeds", "4", "--workers", "2", "--no-figures",
           "--out", str(out)]  # fmt: skip
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[2])}
    # a terminal's SIGINT disposition: launched in the background (``cmd &``), pytest and its
    # children inherit SIGINT ignored, and Python then installs no KeyboardInterrupt handler
    popen.setdefault("preexec_fn", lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, **popen)
    deadline = time.time() + 120
    while len(list((out / "episodes").glob("*.json"))) < wait_for and time.time() < deadline:
        time.sleep(0.05)
    return proc


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="parent-death signal is Linux's")
def test_killing_the_parent_ends_its_workers(tmp_path):
    out = tmp_path / "bench"
    proc = _start_two_workers(out, 1)
    workers = _children(proc.pid)
    assert len(workers) >= 2  # the pool's workers (and the resource tracker)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    deadline = time.time() + 10
    while any(_alive(w) for w in workers) and time.time() < deadline:
        time.sleep(0.05)
    assert not any(_alive(w) for w in workers)
    written = len(list((out / "episodes").glob("*.json")))
    time.sleep(3)
    assert len(list((out / "episodes").glob("*.json"))) == written  # nobody writes after the kill


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="process groups and /proc")
def test_ctrl_c_stops_within_seconds_with_tables_that_match_the_episodes(tmp_path):
    out = tmp_path / "bench"
    proc = _start_two_workers(out, 2, start_new_session=True)
    t0 = time.time()
    os.killpg(proc.pid, signal.SIGINT)  # what a terminal's Ctrl-C sends: the whole foreground group
    assert proc.wait(timeout=30) == 130
    assert time.time() - t0 < 5
    written = len(list((out / "episodes").glob("*.json")))
    time.sleep(2)
    assert len(list((out / "episodes").glob("*.json"))) == written
    assert len(pd.read_csv(out / "episodes.csv")) == written  # the tables hold what is on disk


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--scenarios", ""], "no scenario given; valid scenarios are"),
        (["--scenarios", "Drive,Drive"], "scenario listed twice: Drive"),
        (["--scenarios", "Gap:gap_width=0.3,gap_width=0.4"], "'gap_width' given twice"),
        (["--scenarios", "Gap:gap_width=x"], "gap_width='x' is not a number"),
        (["--scenarios", "Drive:goal_x=1,Drive:goal_x=1.0"], "scenario listed twice: Drive:goal_x=1.0"),
        (["--references", "towr"], "unknown reference 'towr'; valid references are: kinematic, relaxed, to"),
        (["--seeds", "0"], "--seeds must be >= 1, got 0"),
        (["--workers", "0"], "--workers must be >= 1, got 0"),
        (["--reset-noise", "-1"], "--reset-noise must be in [0, 0.1]"),
        (["--address", "ray://x"], "--address is for --backend ray"),
        (["--restore", "/nonexistent"], "--restore /nonexistent: no episodes.parquet there"),
        (["--restore", "results", "--fresh"], "--restore and --fresh contradict each other"),
    ],
)
def test_bad_arguments_are_rejected_before_any_episode(argv, message, tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(bench.cli, "run", lambda *a, **k: pytest.fail("ran before rejecting its arguments"))
    with pytest.raises(SystemExit) as exit_:
        main([*argv, "--out", str(tmp_path / "out")])
    assert exit_.value.code == 2 and message in capsys.readouterr().err


def test_a_custom_scenario_runs_end_to_end_on_its_planned_reference(tmp_path, reference_cache):
    """Issue 19, item 3: a scenario with overrides is planned once (into the cache), tracked, and
    scored under its canonical spec; its rows sort beside the registered scenarios."""
    from wl_envs.reference import reference_key
    from wl_envs.scenarios import parse_scenario

    out = tmp_path / "bench"
    spec = "Drive:goal_x=0.8,duration=1"
    argv = ["--scenarios", f"Drive,{spec}", "--controllers", "wbc_only", "--references", "to", "--conditions",
            "nominal", "--seeds", "1", "--no-figures", "--out", str(out)]  # fmt: skip
    assert main(argv) == 0
    df = pd.read_csv(out / "episodes.csv")
    assert sorted(df["scenario"]) == ["Drive", "Drive:duration=1.0,goal_x=0.8"] and df["success"].all()
    custom = df[df["scenario"] != "Drive"].iloc[0]
    assert custom["tracking_error_m"] < 0.01  # tracked, a 0.8 m drive in 1 s
    from planners.to.formulation import TOConfig
    from wl_envs.robot.params import default_robot_params

    key = reference_key(parse_scenario(spec), default_robot_params(), TOConfig())
    assert (reference_cache / f"{key}.npz").exists()
    assert "| Drive:duration=1.0,goal_x=0.8 |" in (out / "tracking_table.md").read_text()


def test_a_bare_run_never_writes_into_results(monkeypatch, tmp_path):
    seen = {}

    def fake_run(tasks, out, **kwargs):
        seen["out"] = out
        raise KeyboardInterrupt

    monkeypatch.setattr(bench.cli, "run", fake_run)
    monkeypatch.chdir(tmp_path)
    assert main([]) == 130
    assert seen["out"] == Path("runs/bench-quick") and not (tmp_path / "results").exists()


def test_logging_the_contact_forces_for_a_figure_changes_no_number(tmp_path):
    """`run_episode` logs the wheels' contact forces only when it draws the figure; the row is the
    same to the bit either way (the log reads MuJoCo's constraint forces, it sets nothing)."""
    task = Task("Drive", "wbc_only", "to", "hardware", 1)
    plain, drawn = bench.run_episode(task), bench.run_episode(task, figure_dir=tmp_path)
    assert (tmp_path / "Drive" / "wbc_only_to_hardware.png").stat().st_size > 0
    timing = {"wall_s", "realtime_factor", "setup_s"} | {k for k in plain if k.endswith("_ms_median") or "_ms_p" in k}
    numbers = {k for k, v in plain.items() if k not in timing and isinstance(v, (int, float, str, bool))}

    def text(row):  # json: a NaN reads as a NaN
        return json.dumps({k: row[k] for k in numbers}, sort_keys=True)

    assert len(numbers) > 20 and text(plain) == text(drawn)


@pytest.mark.parametrize(
    "task",
    [
        Task("TrotForward", "expert", "to", "nominal", 0),
        Task("Drive", "wbc_only", "to", "hardware", 1),
        Task("Drive", "expert", "to", "hardware", 1),  # the latency draws: the MPC's update grid
        Task("Gap", "expert_wheels", "to", "nominal", 0),
        Task("Gap", "expert_pd", "to", "nominal", 3),
        Task("PaceForward", "dagger", "to", "push", 2),
        Task("Stairs", "expert_wheels", "relaxed", "hardware", 17),  # one of session 27's added seeds
    ],
    ids=lambda t: t.key,
)
def test_the_committed_table_reproduces(task):
    """A rerun of a committed episode (`results/episodes.parquet`, full precision) gives its numbers back: the shipped
    references, the controllers and the simulation are what made the table (MuJoCo, OSQP and DAQP
    are deterministic on one machine), so a change to any of them shows here until the table is
    regenerated. The tolerance is relative 1e-6, not the bit: on another machine of the same kind
    (2026-12-25, AVX-512) the same code and packages gave these episodes back within 3e-9
    (Gap, wheel-aware expert) and 3e-8 (Gap, pd teacher) relative, the rounding of a different
    CPU grown by a closed loop; a change to the code moves them by far more."""
    committed = pd.read_parquet(Path(__file__).resolve().parents[2] / "results" / "episodes.parquet")
    key = {k: getattr(task, k) for k in bench.KEY}
    row = committed[(committed[list(key)] == pd.Series(key)).all(axis=1)]
    assert len(row) == 1, task.key
    fresh = bench.run_episode(task)
    for column in ("tracking_error_m", "orientation_error_rad", "wheel_error_m", "energy_j", "max_leg_speed_rad_s"):
        assert fresh[column] == pytest.approx(float(row[column].iloc[0]), rel=1e-6, abs=1e-12), column
    assert fresh["success"] == bool(row["success"].iloc[0])
