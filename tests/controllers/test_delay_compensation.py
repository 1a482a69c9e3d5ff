"""Delay compensation (`WbcConfig.delay_compensation_s`): torques computed for the state the
robot will be in when they act."""

import gymnasium as gym
import numpy as np

import wl_envs
from baselines.wbc_only import WbcOnlyPolicy
from controllers.policy import rollout
from controllers.wbc import WbcConfig
from wl_envs.wrappers.actuator import Actuator


def _gap(delay_s: float, compensation_s: float):
    env = Actuator(gym.make(wl_envs.env_id("Gap")), delay_s=delay_s, lag_s=0.0)
    policy = WbcOnlyPolicy(env, wbc_config=WbcConfig(delay_compensation_s=compensation_s))
    _, _, info = rollout(env, policy, seed=0)
    return env.unwrapped.tracking_errors().position_m, info, policy


def test_compensating_a_25_ms_transport_delay_restores_the_nominal_error_on_the_gap():
    nominal, _, _ = _gap(0.0, 0.0)
    late, _, _ = _gap(0.025, 0.0)
    compensated, info, policy = _gap(0.025, 0.025)
    assert info["is_success"] and policy.lookahead == 10
    # measured: 0.013 m nominal, 0.048 m with the delay, 0.017 m compensated
    assert late > 2.5 * compensated
    assert compensated < 1.5 * nominal


def test_the_prediction_is_the_identity_without_commands_in_flight():
    env = gym.make(wl_envs.env_id("Drive"))
    policy = WbcOnlyPolicy(env, wbc_config=WbcConfig(delay_compensation_s=0.01))
    obs, _ = env.reset(seed=0)
    policy.reset()
    k, qpos, qvel = env.unwrapped.decode_observation(obs)
    idx = env.unwrapped.index
    q = policy.robot.q_from_mujoco(qpos, idx.qpos_joint, idx.qpos_root)
    v = policy.robot.v_from_mujoco(qpos, qvel, idx.qvel_joint, idx.qpos_root, idx.qvel_root)
    k2, q2, v2 = policy._predict(k, q, v)
    assert k2 == k and np.array_equal(q2, q) and np.array_equal(v2, v)
    policy.predict(obs)
    assert len(policy._in_flight) == 1
