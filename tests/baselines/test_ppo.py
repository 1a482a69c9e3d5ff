"""PPO smoke run (issue 20, item 3): SB3's PPO trains on the env's own reward in pd mode without
NaN, its episodes are logged, and the saved model drives an env behind the controller contract."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pandas as pd
import pytest
import torch

import wl_envs  # noqa: F401
from baselines.rl.ppo import PpoPolicy, train
from wl_envs.errors import ConfigError


def test_a_short_ppo_run_trains_without_nan_and_its_policy_acts(tmp_path):
    from stable_baselines3 import PPO

    run = train("Drive", total_steps=2048, n_envs=2, out=tmp_path, subprocess=False, n_steps=512, batch_size=256)
    model = PPO.load(run["model"], device="cpu")
    params = torch.cat([p.detach().ravel() for p in model.policy.parameters()])
    assert torch.isfinite(params).all()
    assert model.num_timesteps == 2048 and run["steps_per_s"] > 0
    assert not torch.allclose(model.policy.log_std, torch.zeros_like(model.policy.log_std))  # it was updated
    episodes = pd.concat(pd.read_csv(f, skiprows=1) for f in run["monitor"].glob("*.monitor.csv"))
    assert len(episodes) >= 1 and np.isfinite(episodes["r"]).all() and (episodes["l"] > 0).all()
    env = gym.make("wl_envs/Drive-v0", action_mode="pd")
    policy = PpoPolicy(env, run["model"])
    obs, _ = env.reset(seed=0)
    action, _ = policy.predict(obs)
    assert action.shape == (16,) and np.isfinite(action).all()
    # the policy standardizes the observation as training did (SB3's VecNormalize statistics)
    norm = policy.normalization
    assert run["normalization"].exists() and norm.obs_rms.count > 2048
    scaled = np.clip((obs - norm.obs_rms.mean) / np.sqrt(norm.obs_rms.var + norm.epsilon), -10.0, 10.0)
    np.testing.assert_allclose(action, model.predict(scaled.astype(np.float32), deterministic=True)[0], atol=1e-6)
    with pytest.raises(ConfigError, match="'pd' action mode"):
        PpoPolicy(gym.make("wl_envs/Drive-v0"), model)
    with pytest.raises(ValueError, match="non-finite"):
        policy.predict(np.full(60, np.nan, np.float32))
