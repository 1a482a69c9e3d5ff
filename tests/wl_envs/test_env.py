"""The Gymnasium environment: API contract, determinism, robustness, and the robot's physics."""

from __future__ import annotations

import os
import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import wl_envs
from wl_envs.constants import STANDARD_GRAVITY
from wl_envs.env import REWARD_TERMS, WheeledLeggedEnv
from wl_envs.robot.indices import WHEEL_JOINT_SLOTS
from wl_envs.scenarios import SCENARIOS

IDS = [f"wl_envs/{name}-v0" for name in SCENARIOS]


def _rollout(env, actions, seed):
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for a in actions:
        obs, reward, terminated, truncated, _info = env.step(a)
        out.append(np.r_[obs, reward])
        if terminated or truncated:
            break
    return np.array(out[1:])


@pytest.mark.parametrize("env_id", IDS)
def test_gymnasium_check_env(env_id):
    for mode in ("torque", "pd"):
        env = gym.make(env_id, action_mode=mode)
        check_env(env.unwrapped, skip_render_check=True)
        env.close()


@pytest.mark.parametrize("env_id", IDS)
def test_sb3_strictness(env_id):
    env = gym.make(env_id, action_mode="pd")
    sb3_env_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    sb3_env_checker.check_env(env, warn=True)
    env.reset(seed=0)
    _, reward, terminated, truncated, info = env.step(env.action_space.sample())
    assert type(reward) is float and type(terminated) is bool and type(truncated) is bool
    assert type(info["is_success"]) is bool
    env.close()


def test_same_seed_same_rollout_and_reset_is_independent():
    env = gym.make(
        "wl_envs/TrotForward-v0", action_mode="pd", duration=5.0, reset_noise_scale=0.02, reference="kinematic"
    )
    rng = np.random.default_rng(0)
    actions = rng.uniform(-0.3, 0.3, size=(200, 16))
    first = _rollout(env, actions, seed=11)
    second = _rollout(env, actions, seed=11)
    assert len(first) == 200
    np.testing.assert_array_equal(first, second)
    # what happened before a reset does not leak into the state after it
    fresh = gym.make(
        "wl_envs/TrotForward-v0", action_mode="pd", duration=5.0, reset_noise_scale=0.02, reference="kinematic"
    )
    obs_fresh, _ = fresh.reset(seed=5)
    obs_used, _ = env.reset(seed=5)
    np.testing.assert_array_equal(obs_fresh, obs_used)
    np.testing.assert_array_equal(env.unwrapped.data.qvel, fresh.unwrapped.data.qvel)
    other, _ = env.reset(seed=6)
    assert not np.array_equal(other, obs_used)  # the noise does depend on the seed


def test_reset_noise_perturbs_within_its_scale_and_keeps_the_wheels_out_of_the_ground():
    exact = gym.make("wl_envs/Stairs-v0").unwrapped
    exact.reset(seed=0)
    r = exact.index.qpos_root
    nominal_pos, nominal_clearance = exact.data.qpos[r : r + 3].copy(), exact._wheel_clearance()
    env = gym.make("wl_envs/Stairs-v0", reset_noise_scale=0.02).unwrapped
    clearances, offsets = [], []
    for seed in range(1, 6):
        env.reset(seed=seed)
        offsets.append(env.data.qpos[r : r + 2] - nominal_pos[:2])
        clearances.append(env._wheel_clearance())
    offsets = np.array(offsets)
    assert np.abs(offsets).max() <= 0.02 and np.abs(offsets).max() > 0.005  # uniform in +-2 cm of x, y
    np.testing.assert_allclose(clearances, nominal_clearance, atol=1e-9)  # the lowest wheel where it was
    assert nominal_clearance > -1e-3


def test_pickling_mid_episode_continues_identically():
    env = gym.make("wl_envs/Gap-v0", action_mode="pd")
    env.reset(seed=3)
    actions = np.random.default_rng(1).uniform(-0.5, 0.5, size=(30, 16))
    for a in actions[:10]:
        env.step(a)
    clone = pickle.loads(pickle.dumps(env))
    for a in actions[10:]:
        o1, r1, *_ = env.step(a)
        o2, r2, *_ = clone.step(a)
        np.testing.assert_array_equal(o1, o2)
        assert r1 == r2
    e1, e2 = env.unwrapped.tracking_errors(), clone.unwrapped.tracking_errors()
    assert e1 == e2


def test_reward_is_the_sum_of_its_terms():
    env = gym.make("wl_envs/PaceForward-v0")
    env.reset(seed=0)
    rng = np.random.default_rng(2)
    for _ in range(50):
        _, reward, terminated, truncated, info = env.step(rng.uniform(-1, 1, 16))
        assert reward == sum(info[k] for k in REWARD_TERMS)
        assert info["reward_tracking_position"] > 0  # tracking terms come first and are positive
        if terminated or truncated:
            break


@pytest.mark.parametrize("bad", [np.full(16, np.nan), np.r_[np.zeros(15), np.inf], np.zeros(15), np.zeros((4, 4))])
def test_bad_actions_raise_and_leave_the_state_finite(bad):
    env = gym.make("wl_envs/Drive-v0").unwrapped
    env.reset(seed=0)
    before = env.data.qpos.copy()
    with pytest.raises(ValueError, match="action"):
        env.step(bad)
    np.testing.assert_array_equal(env.data.qpos, before)
    assert np.isfinite(env.step(np.zeros(16))[0]).all()


def test_out_of_range_actions_are_clipped():
    env = WheeledLeggedEnv("Drive")
    env.reset(seed=0)
    env.step(np.full(16, 5.0))
    np.testing.assert_allclose(env.data.ctrl[env.index.actuator], env._ctrl_scale)


def test_divergence_is_flagged_and_never_returns_nan():
    env = WheeledLeggedEnv("Drive")
    env.reset(seed=0)
    env.data.qvel[:] = 1e12  # MuJoCo will reset this state inside mj_step (mjWARN_BADQVEL)
    obs, reward, terminated, _truncated, info = env.step(np.zeros(16))
    assert terminated and info["diverged"] and np.isfinite(obs).all() and np.isfinite(reward)
    assert info["divergence_warnings"]["mjWARN_BADQVEL"] >= 1
    assert np.isfinite(env.data.qpos).all()


def test_episode_is_truncated_at_the_end_of_the_reference():
    env = gym.make("wl_envs/Drive-v0", action_mode="pd")
    env.reset(seed=0)
    steps, truncated = 0, False
    while not truncated:
        _, _, terminated, truncated, info = env.step(np.zeros(16))
        steps += 1
        assert not terminated
    assert steps == 120  # 2.4 s at 50 Hz
    assert info["time"] == pytest.approx(2.4)
    assert not info["is_success"]  # it stood still, 2 m short of the goal


def test_falling_terminates():
    env = gym.make("wl_envs/Drive-v0")  # zero torque: the legs fold
    env.reset(seed=0)
    steps, terminated = 0, False
    while not terminated and steps < 400:
        _, _, terminated, _, info = env.step(np.zeros(16))
        steps += 1
    assert terminated and info["fell"] and not info["diverged"]
    assert steps * 0.0025 < 0.5


def test_stands_five_seconds_under_a_pd_hold():
    env = gym.make("wl_envs/Drive-v0", action_mode="pd", duration=6.0, reference="kinematic").unwrapped
    env.reset(seed=0)
    for _ in range(25):  # 0.5 s to settle on the drives' sag
        env.step(np.zeros(16))
    start = env.data.qpos[:3].copy()
    for _ in range(250):  # 5 s
        _, _, terminated, _, _ = env.step(np.zeros(16))
        assert not terminated
    drift = np.linalg.norm(env.data.qpos[:3] - start)
    assert drift <= 0.01, f"base drifted {drift * 1000:.1f} mm in 5 s"
    forces = env.wheel_contact_forces()
    assert forces[:, 2].sum() == pytest.approx(env.robot.total_mass * STANDARD_GRAVITY, rel=1e-3)


def test_wheel_contact_forces_are_mujocos_contact_forces():
    """The vectorized read of the wheels' contact forces equals MuJoCo's own mj_contactForce,
    contact by contact, rotated to the world and summed per wheel (a pd hold that folds the legs
    a little, so the wheels also meet the ground off their lowest point)."""
    import mujoco

    env = gym.make("wl_envs/Gap-v0", action_mode="pd", reference="kinematic").unwrapped
    env.reset(seed=3)
    action = np.zeros(16)
    action[WHEEL_JOINT_SLOTS] = 0.2
    wrench, checked = np.zeros(6), 0
    for _ in range(60):
        env.step(action)
        d = env.data
        expected = np.zeros((4, 3))
        for c in range(d.ncon):
            wheels = [env._wheel_of_geom[g] for g in d.contact.geom[c]]
            if max(wheels) < 0:
                continue
            mujoco.mj_contactForce(env.model, d, c, wrench)
            f = d.contact.frame[c].reshape(3, 3).T @ wrench[:3]
            if wheels[1] >= 0:
                expected[wheels[1]] += f
            if wheels[0] >= 0:
                expected[wheels[0]] -= f
        checked += int(np.abs(expected).max() > 1.0)
        np.testing.assert_allclose(env.wheel_contact_forces(), expected, rtol=1e-12, atol=1e-9)
    assert checked >= 50  # the wheels carried load on (nearly) every step


def test_drives_forward_when_the_wheels_spin():
    env = gym.make("wl_envs/Drive-v0", action_mode="pd").unwrapped
    env.reset(seed=0)
    action = np.zeros(16)
    action[WHEEL_JOINT_SLOTS] = 0.25  # 10 rad/s: 0.75 m/s at r = 0.075 m
    for _ in range(100):  # 2 s
        _, _, terminated, _, _ = env.step(action)
        assert not terminated
    assert env.data.qpos[0] >= 1.0
    assert abs(env.data.qpos[1]) < 0.01  # non-steerable wheels: straight ahead
    assert env.data.qvel[0] == pytest.approx(0.75, rel=0.05)


def test_rollout_log_and_metric_agree_with_the_info():
    env = gym.make("wl_envs/Drive-v0", action_mode="pd")
    env.reset(seed=0)
    errors = []
    for _ in range(60):
        _, _, _, _, info = env.step(np.zeros(16))
        errors.append(info["tracking_error"])
    log = env.unwrapped.rollout_log()
    ref = env.unwrapped.reference
    assert len(log.t) == 61 and log.t[-1] == pytest.approx(1.2)
    # standing still against a reference that leaves: the metric holds the state over the full duration
    measured = np.linalg.norm(ref.base_pos_at(log.t) - log.base_pos, axis=1)
    np.testing.assert_allclose(measured[1:], errors, atol=1e-12)
    assert env.unwrapped.tracking_errors().coverage == pytest.approx(0.5)


def _gl_available() -> bool:
    try:
        env = WheeledLeggedEnv("Drive", render_mode="rgb_array", width=64, height=48)
        env.reset(seed=0)
        env.render()
        env.close()
        return True
    except Exception:
        return False


@pytest.mark.skipif(os.environ.get("MUJOCO_GL") is None or not _gl_available(), reason="no GL backend (MUJOCO_GL)")
def test_rgb_array_render():
    env = gym.make("wl_envs/Stairs-v0", render_mode="rgb_array", width=160, height=120)
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (120, 160, 3) and frame.dtype == np.uint8
    assert frame.std() > 10  # a scene, not a blank image
    env.close()


def test_unknown_names_are_listed():
    with pytest.raises(wl_envs.UnknownNameError, match="pd, torque"):
        WheeledLeggedEnv("Drive", action_mode="velocity")
    with pytest.raises(wl_envs.UnknownNameError, match="Drive"):
        gym.make("wl_envs/Drive-v0", scenario="Nope")


def test_decode_observation_recovers_the_state():
    env = WheeledLeggedEnv("TrotCurve")
    obs, _ = env.reset(seed=0)
    rng = np.random.default_rng(0)
    for i in range(60):
        obs, *_ = env.step(rng.uniform(-0.3, 0.3, 16))
        k, qpos, qvel = env.decode_observation(obs)
        assert k == i + 1
        wheels = env.index.qpos_joint[WHEEL_JOINT_SLOTS]
        keep = np.setdiff1d(np.arange(env.model.nq), wheels)
        scale = max(1.0, np.abs(env.data.qvel).max())
        assert np.abs(qpos[keep] - env.data.qpos[keep]).max() <= 1e-5
        assert np.abs(qvel - env.data.qvel).max() <= 1e-6 * scale
    with pytest.raises(ValueError, match="shape"):
        env.decode_observation(obs[:10])
