"""`wl-bench`: one row per episode scored by the shared metric; resumable after a kill; failures
recorded; the same tasks on Ray."""

from __future__ import annotations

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
SMALL = ["--scenarios", "Drive", "--controllers", "wbc_only", "--conditions", "nominal,push", "--seeds", "2"]


def test_writes_episodes_tables_and_resumes(tmp_path, capsys):
    out = tmp_path / "bench"
    assert main([*SMALL, "--workers", "1", "--out", str(out)]) == 0
    df = pd.read_csv(out / "episodes.csv")
    assert COLUMNS <= set(df.columns)
    assert len(df) == 4 and (df["status"] == "ok").all() and df["success"].all()
    nominal = df[df["condition"] == "nominal"]
    assert (nominal["tracking_error_m"] < 0.01).all() and (nominal["coverage"] == 1.0).all()
    pushed = df[df["condition"] == "push"]
    assert (pushed["tracking_error_m"] > nominal["tracking_error_m"].max()).all()  # the push is felt
    assert pushed["tracking_error_m"].nunique() == 2  # seeds draw different pushes
    table = (out / "tracking_table.md").read_text()
    assert "| Drive |" in table and "± " in table
    assert (out / "figures" / "Drive" / "wbc_only_push.png").exists()
    meta = json.loads((out / "run.json").read_text())
    assert {"mujoco", "casadi", "pinocchio", "osqp", "gymnasium", "numpy"} <= set(meta["versions"])
    capsys.readouterr()
    assert main([*SMALL, "--workers", "1", "--out", str(out)]) == 0
    assert "0 episodes to run, 4 already" in capsys.readouterr().out


def test_a_crashing_task_is_recorded_and_the_rest_go_on(tmp_path, monkeypatch):
    def broken(env):
        raise RuntimeError("controller exploded")

    monkeypatch.setitem(bench.CONTROLLERS, "broken", broken)
    out = tmp_path / "bench"
    code = main(["--scenarios", "Drive", "--controllers", "broken,wbc_only", "--conditions", "nominal",
                 "--workers", "1", "--no-figures", "--out", str(out)])  # fmt: skip
    assert code == 1
    df = pd.read_csv(out / "episodes.csv")
    assert set(df["status"]) == {"ok", "failed"}
    assert "controller exploded" in df.loc[df["controller"] == "broken", "error"].iloc[0]
    assert "1 task(s) failed" in (out / "tracking_table.md").read_text()


def test_task_seed_derives_from_the_key_not_the_controller():
    a, b = Task("Gap", "expert", "noise", 3), Task("Gap", "wbc_only", "noise", 3)
    assert a.env_seed == b.env_seed != Task("Gap", "expert", "noise", 4).env_seed


def test_killed_run_resumes_to_the_same_table(tmp_path):
    args = ["--scenarios", "Drive,TrotForward", "--controllers", "wbc_only", "--conditions", "nominal,noise",
            "--seeds", "2", "--workers", "1", "--no-figures"]  # fmt: skip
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
    args = ["--scenarios", "Drive", "--controllers", "wbc_only", "--conditions", "nominal,noise", "--no-figures"]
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
