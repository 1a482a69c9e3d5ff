"""Expert demonstrations as a Minari dataset (issue 20, item 1): recorded through the benchmark's
own episodes, loaded back by ``minari.load_dataset`` with the recorded shapes, and the actions are
the expert's own on the recorded observations."""

from __future__ import annotations

import minari
import numpy as np
import pytest

from baselines.bench.episode import Task, make_env
from baselines.data.cli import main
from baselines.data.record import INFO_KEYS, record_dataset, recording_summary
from controllers.expert import ExpertPolicy
from wl_envs.errors import UnknownNameError


@pytest.fixture
def datasets(tmp_path, monkeypatch):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path))
    return tmp_path


def test_a_recorded_dataset_round_trips_with_its_shapes_and_the_experts_actions(datasets):
    record_dataset("wl_envs/expert-test-v0", "Drive", "nominal,push", seeds=1)
    dataset = minari.load_dataset("wl_envs/expert-test-v0")
    assert dataset.total_episodes == 2 and dataset.total_steps == 2 * 960  # 2.4 s at 400 Hz, each
    assert dataset.observation_space.shape == (60,) and dataset.action_space.shape == (16,)
    summary = recording_summary(dataset)
    assert summary["scenarios"] == ["Drive"] and summary["conditions"] == ["nominal", "push"]
    assert summary["steps"] == 1920 and summary["steps_per_s"] > 0
    nominal, pushed = dataset.iterate_episodes()
    for ep in (nominal, pushed):
        assert ep.observations.shape == (961, 60) and ep.observations.dtype == np.float32
        assert ep.actions.shape == (960, 16) and np.abs(ep.actions).max() <= 1.0
        assert ep.rewards.shape == (960,) and np.isfinite(ep.rewards).all()
        assert not ep.terminations.any() and ep.truncations[-1] and not ep.truncations[:-1].any()
        assert set(ep.infos) == set(INFO_KEYS) and ep.infos["mpc_force"].shape == (961, 12)
        assert np.isnan(ep.infos["mpc_force"][0]).all() and ep.infos["mpc_updates"][-1] >= 40  # 20 Hz over 2.4 s
        # the MPC's planned forces carry the robot's weight (48.8 kg) while all wheels roll
        weight = ep.infos["mpc_force"][100].reshape(4, 3)[:, 2].sum()
        assert weight == pytest.approx(48.8 * 9.81, rel=0.1)
        assert ep.infos["tracking_error"][-1] < 0.02
        np.testing.assert_array_equal(ep.infos["expert_action"][1:], ep.actions)  # recorded without noise
    assert (nominal.infos["condition"] == 0).all() and (pushed.infos["condition"] == 1).all()
    during = slice(320, 800)  # 150 N for 0.1 s at 0.8-1.4 s (400 Hz steps 320-560), and the recovery
    assert pushed.infos["tracking_error"][during].max() > 2 * nominal.infos["tracking_error"][during].max()
    # the actions are the expert's: a fresh expert labels the recorded observations alike
    env, _ = make_env(Task("Drive", "expert", "to", "nominal", 0))
    expert = ExpertPolicy(env)
    expert.reset()
    labels = np.stack([np.clip(expert.predict(o)[0], -1.0, 1.0) for o in nominal.observations[:-1]])
    np.testing.assert_array_equal(labels, nominal.actions)


def test_the_command_line_records_and_describes(datasets, capsys):
    assert main(["record", "wl_envs/cli-test-v0", "--scenarios", "Drive", "--seeds", "1", "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "recorded wl_envs/cli-test-v0: 1 episodes, 960 steps" in out and "steps/s" in out
    assert main(["info", "wl_envs/cli-test-v0"]) == 0
    assert "1 episodes, 960 steps" in capsys.readouterr().out
    assert main(["info", "wl_envs/none-v0"]) == 2
    assert "local datasets: wl_envs/cli-test-v0" in capsys.readouterr().err
    # an existing id, an unknown scenario or condition: refused before any episode
    assert main(["record", "wl_envs/cli-test-v0", "--quiet"]) == 2
    assert "exists" in capsys.readouterr().err
    with pytest.raises(UnknownNameError, match="valid conditions"):
        record_dataset("wl_envs/x-v0", "Drive", "moon")
    with pytest.raises(UnknownNameError, match="valid scenarios"):
        record_dataset("wl_envs/x-v0", "Moonwalk")
