"""The benchmark's perturbation wrappers do what they say, physically."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import wl_envs  # noqa: F401
from wl_envs.errors import ConfigError, UnknownNameError
from wl_envs.wrappers import DEFAULT_NOISE, ObservationNoise, Push, TerrainFriction


def test_push_applies_its_force_in_its_window_only():
    env = Push(gym.make("wl_envs/Drive-v0", action_mode="pd"), start_s=0.1, duration_s=0.06, force=(0, 100, 0))
    base = env.unwrapped
    env.reset(seed=0)
    applied, vy = [], []
    for _ in range(15):  # 50 Hz: 0.3 s
        env.step(np.zeros(16))
        applied.append(base.data.xfrc_applied[base.index.base_body, 1])
        vy.append(base.data.qvel[1])
    # the force acts during the steps that start at t = 0.10, 0.12, 0.14 s, and not before or after
    assert applied[5:8] == [100.0, 100.0, 100.0] and applied[8] == 0.0 and applied[4] == 0.0
    assert max(vy) > 0.05  # the base was shoved sideways
    with pytest.raises(ConfigError):
        Push(gym.make("wl_envs/Drive-v0"), duration_s=0.0)


def test_observation_noise_has_the_stated_spread_and_follows_the_seed():
    clean = gym.make("wl_envs/Drive-v0")
    noisy = ObservationNoise(gym.make("wl_envs/Drive-v0"))
    sl = clean.unwrapped.obs_slices
    o_clean, _ = clean.reset(seed=1)
    noisy.reset(seed=2)  # seeds the noise stream; the resets below continue it (an unseeded draw made this flaky)
    diffs = []
    for _ in range(400):
        o_noisy, _ = noisy.reset(seed=None)
        diffs.append(o_noisy - o_clean)
    diffs = np.array(diffs)
    for part, std in DEFAULT_NOISE.items():
        samples = diffs[:, sl[part]]
        measured = samples.std()
        # a sample std over n draws has a relative standard error of 1/sqrt(2n): allow 4 of them
        assert abs(measured - std) <= 4.0 / np.sqrt(2 * samples.size) * std, part
    assert np.all(diffs[:, sl["phase"]] == 0) and np.all(diffs[:, sl["ref_contact"]] == 0)
    a, _ = noisy.reset(seed=7)
    b, _ = noisy.reset(seed=7)
    assert np.array_equal(a, b)
    with pytest.raises(UnknownNameError):
        ObservationNoise(gym.make("wl_envs/Drive-v0"), {"elbow": 0.1})


def test_terrain_friction_is_what_the_wheels_meet():
    env = TerrainFriction(gym.make("wl_envs/Drive-v0", action_mode="pd"), mu=0.35)
    env.reset(seed=0)
    env.step(np.zeros(16))
    d = env.unwrapped.data
    assert d.ncon >= 4
    assert np.allclose([d.contact[i].friction[0] for i in range(d.ncon)], 0.35)
    assert env.unwrapped.terrain.friction == 0.8  # what the planner and the controllers assume
