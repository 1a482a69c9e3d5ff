"""The WBC-only baseline (thesis §3.6) completes every scenario in MuJoCo and keeps SB3's policy
interface."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import wl_envs
from baselines.wbc_only import WbcOnlyPolicy
from controllers.policy import rollout
from wl_envs.errors import ConfigError

# mean base error bounds [m]: measured 0.0004 (Drive) ... 0.027 (Gap) on this WBC, see results/
BOUND = {"Drive": 0.005, "TrotForward": 0.02, "TrotCurve": 0.02}


@pytest.mark.parametrize("name", list(wl_envs.SCENARIOS))
def test_completes_the_scenario(name):
    env = gym.make(f"wl_envs/{name}-v0")
    policy = WbcOnlyPolicy(env)
    _, terminated, info = rollout(env, policy)
    assert not terminated, f"{name}: fell at t = {info['time']:.2f} s"
    errors = env.unwrapped.tracking_errors()
    assert errors.coverage == 1.0
    assert errors.position_m <= BOUND.get(name, 0.05)
    assert info["is_success"]
    assert policy.info()["wbc_failures"] == 0


def test_predict_follows_sb3_conventions():
    env = gym.make("wl_envs/Drive-v0")
    policy = WbcOnlyPolicy(env)
    obs, _ = env.reset(seed=0)
    action, state = policy.predict(obs, state=None, episode_start=np.array([True]), deterministic=True)
    assert action.shape == (16,) and action.dtype == np.float32 and state is None
    assert np.all(np.abs(action) <= 1.0)
    batched, _ = policy.predict(obs[None])
    assert batched.shape == (1, 16)
    with pytest.raises(ValueError, match="batch"):
        policy.predict(np.stack([obs, obs]))


def test_needs_the_torque_action_mode():
    with pytest.raises(ConfigError, match="torque"):
        WbcOnlyPolicy(gym.make("wl_envs/Drive-v0", action_mode="pd"))
