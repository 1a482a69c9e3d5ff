"""Imitation of the expert (issue 20, item 2), in the pd action mode: the pd teacher delivers the
expert's torques and tracks; behaviour cloning on a small recorded Minari dataset lowers the
held-out loss and its policy drives Drive; a DAgger round labels the learner's own states with
the teacher's actions; the shipped checkpoints drive in the benchmark."""

from __future__ import annotations

from types import SimpleNamespace

import minari
import numpy as np
import pytest
import torch

from baselines.bench.episode import Task, make_env, run_episode
from baselines.data.record import record_dataset
from baselines.imitation.bc import BCPolicy, episodes_of, fit, load, save, shipped_policy, shipped_scenarios
from baselines.imitation.dagger import dagger
from baselines.imitation.teacher import PdTeacher
from controllers.policy import rollout
from wl_envs.errors import ConfigError, UnknownNameError
from wl_envs.robot.indices import WHEEL_JOINT_SLOTS
from wl_envs.scene import PdGains


def test_the_pd_teacher_delivers_the_experts_torques_and_tracks():
    env, _ = make_env(Task("Drive", "expert_pd", "to", "nominal", 0))
    assert env.unwrapped.action_mode == "pd"
    teacher = PdTeacher(env, anchor_s=0.0)
    obs, _ = env.reset(seed=3)
    teacher.reset()
    command = teacher.command(obs)
    # at h = 0 the leg drives' PD law at the measured state gives exactly the expert's torques
    _, qpos, qvel = env.unwrapped.decode_observation(obs)
    idx, g = env.unwrapped.index, PdGains()
    legs = ~np.isin(np.arange(16), WHEEL_JOINT_SLOTS)
    pd_torque = g.kp * (command - qpos[idx.qpos_joint]) - g.kd * qvel[idx.qvel_joint]
    np.testing.assert_allclose(pd_torque[legs], teacher.expert.last_output.tau[legs], atol=1e-3)
    # and the teacher, at 50 Hz, tracks Drive about as the expert does at 400 Hz (2.1 mm)
    steps, terminated, info = rollout(env, PdTeacher(env), seed=0)
    assert steps == 120 and not terminated and info["is_success"]
    assert env.unwrapped.tracking_errors().position_m < 0.004
    with pytest.raises(ConfigError, match="'pd'-mode env"):
        PdTeacher(make_env(Task("Drive", "expert", "to", "nominal", 0))[0])
    with pytest.raises(UnknownNameError, match="valid anchors"):
        PdTeacher(env, anchor="joints")


@pytest.fixture(scope="module")
def demonstrations(tmp_path_factory):
    """Six pd-teacher episodes on Drive with DART noise, as a Minari dataset (seeds 1000-1005)."""
    mp = pytest.MonkeyPatch()
    mp.setenv("MINARI_DATASETS_PATH", str(tmp_path_factory.mktemp("minari")))
    record_dataset("wl_envs/teacher-test-v0", "Drive", "nominal", 6, "expert_pd", first_seed=1000, action_noise=0.05)
    yield minari.load_dataset("wl_envs/teacher-test-v0")
    mp.undo()


def test_the_recorded_labels_are_the_teachers_and_the_applied_actions_carry_the_noise(demonstrations):
    ep = next(demonstrations.iterate_episodes())
    labels = ep.infos["expert_action"]
    assert ep.actions.shape == (120, 16) and labels.shape == (121, 16) and np.isnan(labels[0]).all()
    noise = ep.actions - labels[1:]
    assert 0.03 < noise.std() < 0.06  # sigma 0.05, less where the clipping cut
    assert ep.infos["seed"][0] == 1000 and ep.infos["mpc_updates"][-1] >= 47  # 20 Hz over 2.4 s, at 50 Hz calls
    obs, lab = episodes_of(demonstrations)[0]
    np.testing.assert_array_equal(lab, labels[1:])
    assert obs.shape == (120, 60)


def test_behaviour_cloning_on_the_dataset_drives_drive_and_round_trips(demonstrations, tmp_path):
    torch.manual_seed(0)
    result = fit(episodes_of(demonstrations), hidden=(128, 128), epochs=40, seed=0)
    assert result.samples == 5 * 120 and min(result.val_loss) < 0.05 * result.initial_val_loss
    env, _ = make_env(Task("Drive", "bc", "to", "nominal", 0))
    policy = BCPolicy(env, result.net, action_mode="pd")
    base = env.unwrapped
    x0 = float(base.reference.base_pos[0, 0])
    _, terminated, _ = rollout(env, policy, seed=5)
    # measured: 2.0 m driven, 1-2 cm mean error, from 600 samples
    assert not terminated and float(base.data.qpos[0]) - x0 > 1.0
    assert base.tracking_errors().position_m < 0.05
    path = save(result.net, tmp_path / "bc.pt", {"action_mode": "pd"})
    net, meta = load(path)
    assert meta == {"action_mode": "pd"}
    obs = torch.as_tensor(episodes_of(demonstrations)[0][0][:50])
    with torch.no_grad():
        np.testing.assert_array_equal(net(obs).numpy(), result.net(obs).numpy())
    with pytest.raises(ValueError, match="non-finite"):
        policy.predict(np.full(60, np.nan))
    with pytest.raises(ConfigError, match="acts in the 'pd' action mode"):
        BCPolicy(make_env(Task("Drive", "expert", "to", "nominal", 0))[0], net, action_mode="pd")
    with pytest.raises(ConfigError, match="cannot read a BC checkpoint"):
        load(tmp_path / "missing.pt")


def test_a_dagger_round_labels_the_learners_states_with_the_teachers_actions(demonstrations):
    """With beta 0 the learner drives every step; the labels are what a fresh teacher, fed the
    same observations in order, answers."""
    episodes = episodes_of(demonstrations)
    net = fit(episodes, hidden=(64, 64), epochs=5, seed=0).net
    task = Task("Drive", "dagger", "to", "nominal", 7)
    _, rounds, aggregate = dagger(episodes, net, [task], betas=(0.0,), epochs=2)
    (r,) = rounds
    assert r.beta == 0.0 and r.learner_steps == r.steps > 0 and len(aggregate) == len(episodes) + 1
    obs, labels = aggregate[-1]
    env, _ = make_env(task)
    teacher = PdTeacher(env)
    teacher.reset()
    again = np.stack([teacher.predict(o)[0] for o in obs])
    np.testing.assert_array_equal(again, labels)


@pytest.mark.parametrize("kind", ["bc", "dagger"])
def test_the_shipped_networks_drive_the_benchmarks_drive_and_trot(kind):
    """The shipped checkpoints (benchmarks/imitation_training.py --ship) on a benchmark task:
    measured 3-9 mm on Drive and TrotForward (the expert: 2.1 and 6.8 mm)."""
    assert {"Drive", "TrotForward"} <= set(shipped_scenarios(kind))
    for scenario in ("Drive", "TrotForward"):
        row = run_episode(Task(scenario, kind, "to", "nominal", 0, kind))
        assert row["status"] == "ok" and row["success"] and row["tracking_error_m"] < 0.015
    fake = SimpleNamespace(unwrapped=SimpleNamespace(scenario=SimpleNamespace(name="Moonwalk")))
    with pytest.raises(UnknownNameError, match="checkpoint scenario"):
        shipped_policy(fake, kind)
