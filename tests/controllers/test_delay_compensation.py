"""Delay compensation (`WbcConfig.delay_compensation_s`): torques computed for the state the
robot will be in when they act; and the delay identified online when it is not configured
(`controllers.delay_estimate`)."""

import gymnasium as gym
import numpy as np
import pytest

import wl_envs
from baselines.wbc_only import WbcOnlyPolicy
from controllers.delay_estimate import DelayEstimate
from controllers.policy import rollout
from controllers.wbc import WbcConfig
from wl_envs.errors import ConfigError
from wl_envs.wrappers.actuator import Actuator


def _gap(delay_s: float, compensation_s: float, estimation: bool = False):
    env = Actuator(gym.make(wl_envs.env_id("Gap")), delay_s=delay_s, lag_s=0.0)
    config = WbcConfig(delay_compensation_s=compensation_s, delay_estimation=estimation)
    policy = WbcOnlyPolicy(env, wbc_config=config)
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
    # not told the delay, the policy finds it: 10 ticks, and the error comes back with it
    found, info, policy = _gap(0.025, 0.0, estimation=True)
    assert info["is_success"] and policy.delay_estimate.estimate == 10 and policy.lookahead == 10
    assert policy.info()["delay_compensated_ms"] == pytest.approx(25.0)
    assert late > 2 * found and found < 1.5 * nominal
    # with no delay there is nothing to find: the episode is the uncompensated one, to the bit
    undelayed, _, policy = _gap(0.0, 0.0, estimation=True)
    assert undelayed == nominal and policy.info()["delay_compensated_ms"] == 0.0


@pytest.mark.parametrize("delay, min_steps", [(0, 4), (3, 4), (4, 4), (11, 4), (0, 3), (3, 3)])
def test_the_delay_estimate_finds_the_lag_of_a_noisy_joint_response(delay, min_steps):
    # 16 joints whose velocities follow the commanded accelerations `delay` ticks late, measured
    # with correlated noise of the benchmark's ``estimation`` size (0.87 rad/s, 20 ms)
    rng = np.random.default_rng(delay)
    dt, n = 0.0025, 400
    # commands that change like a gait's: piecewise constant over 20-60 ms, +-100 rad/s^2
    qdd = np.repeat(rng.uniform(-100, 100, (n // 10, 16)), 10, axis=0)
    v = np.zeros((n + 1, 16))
    for k in range(n):
        v[k + 1] = v[k] + dt * (qdd[k - delay] if k >= delay else 0.0)
    noise = np.zeros(16)
    est = DelayEstimate(dt, min_steps=min_steps)
    steps = []
    for k in range(n):
        noise = noise * np.exp(-dt / 0.02) + 0.87 * np.sqrt(1 - np.exp(-2 * dt / 0.02)) * rng.normal(size=16)
        steps.append(est.update(v[k] + noise))
        est.commanded(qdd[k])
    assert est.estimate == delay
    # compensated where it is at least min_steps ticks, and only once the evidence has held for 0.1 s
    # after the first 0.25 s; never where it is not
    assert steps[-1] == (delay if delay >= est.min_steps else 0)
    assert all(s == 0 for s in steps[: est.settle + est.hold - 1])
    if delay:
        assert est.ratio > 1.05
    est.reset()
    assert est.estimate == 0 and est.update(np.zeros(16)) == 0


def test_the_wheel_aware_expert_compensates_a_75_ms_delay_the_others_leave():
    """`expert_wheels` compensates loop delays from 7.5 ms (3 ticks) on, the other controllers
    from 10 ms (`WbcConfig.delay_min_s`): on the Gap with a 7.5 ms transport delay the one finds
    and compensates it, the WBC alone finds it and leaves it."""
    from baselines.bench.controllers import resolve

    env = Actuator(gym.make(wl_envs.env_id("Gap")), delay_s=0.0075, lag_s=0.0)
    policy = resolve("expert_wheels")(env)
    _, _, info = rollout(env, policy, seed=0)
    assert info["is_success"] and policy.delay_estimate.estimate == 3 and policy.lookahead == 3
    _, info, policy = _gap(0.0075, 0.0, estimation=True)
    assert policy.delay_estimate.estimate == 3 and policy.lookahead == 0
    with pytest.raises(ConfigError, match="delay_min_s"):
        WbcConfig(delay_min_s=0.0)


def test_bad_delay_estimate_settings_are_refused():
    for bad in ({"dt": 0.0}, {"max_steps": 0}, {"window_steps": 0}, {"min_ratio": 0.5}):
        with pytest.raises(ConfigError, match="DelayEstimate needs"):
            DelayEstimate(**({"dt": 0.0025} | bad))


def test_the_prediction_is_the_identity_without_commands_in_flight():
    env = gym.make(wl_envs.env_id("Drive"))
    policy = WbcOnlyPolicy(env, wbc_config=WbcConfig(delay_compensation_s=0.01))
    assert policy.delay_estimate is None  # a configured delay is not estimated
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
