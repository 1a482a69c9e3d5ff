"""Behaviour cloning and DAgger in torch (issue 20, item 2): the fit lowers the validation loss on
held-out episodes, a checkpoint round-trips, and a DAgger round labels the learner's own states
with the expert's actions. (Measured, not asserted: neither drives yet -- see the module notes in
`baselines.imitation`.)"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from baselines.bench.episode import Task, make_env
from baselines.imitation.bc import BCPolicy, fit, load, save
from baselines.imitation.dagger import dagger, labelled_episode
from controllers.expert import ExpertPolicy
from wl_envs.errors import ConfigError


@pytest.fixture(scope="module")
def expert_episodes():
    """Two short expert episodes on Drive (seeds 0, 1), as (observations, actions)."""
    out = []
    for seed in (0, 1):
        obs, labels, stats = labelled_episode(Task("Drive", "expert", "to", "nominal", seed), None, 1.0,
                                              np.random.default_rng(0))  # fmt: skip
        assert stats["learner_steps"] == 0 and not stats["fell"] and stats["distance_m"] > 1.9
        out.append((obs[:400], labels[:400]))
    return out


def test_behaviour_cloning_lowers_the_held_out_loss_and_round_trips(expert_episodes, tmp_path):
    result = fit(expert_episodes, epochs=15, seed=0)
    assert result.samples == 400 and len(result.val_loss) == 15  # one episode trains, one validates
    # it fits its episode, and does better than its start on the held-out one -- by little: one
    # episode (1 s) of one initial state teaches it little of another (0.062 -> 0.052 measured)
    assert result.train_loss[-1] < 0.2 * result.train_loss[0]
    assert min(result.val_loss) < 0.9 * result.initial_val_loss
    path = save(result.net, tmp_path / "bc.pt", {"epochs": 15})
    net, meta = load(path)
    assert meta == {"epochs": 15}
    x = torch.as_tensor(expert_episodes[1][0][:50])
    with torch.no_grad():
        np.testing.assert_array_equal(net(x).numpy(), result.net(x).numpy())
    env, _ = make_env(Task("Drive", "bc", "to", "nominal", 0))
    action, _ = BCPolicy(env, net).predict(expert_episodes[0][0][0])
    assert action.shape == (16,) and action.dtype == np.float32 and np.abs(action).max() <= 1.0
    with pytest.raises(ValueError, match="non-finite"):
        BCPolicy(env, net).predict(np.full(60, np.nan))
    with pytest.raises(ConfigError, match="cannot read a BC checkpoint"):
        load(tmp_path / "missing.pt")


def test_a_dagger_round_labels_the_learners_states_with_the_experts_actions(expert_episodes):
    """With beta 0 the learner drives every step; the labels are what a fresh expert, fed the
    same observations in order, answers."""
    net = fit(expert_episodes, epochs=5, seed=0).net
    task = Task("Drive", "dagger", "to", "nominal", 7)
    _, rounds, aggregate = dagger(expert_episodes, net, [task], betas=(0.0,), epochs=2)
    (r,) = rounds
    assert r.beta == 0.0 and r.learner_steps == r.steps > 0 and len(aggregate) == 3
    obs, labels = aggregate[-1]
    env, _ = make_env(task)
    expert = ExpertPolicy(env)
    expert.reset()
    again = np.stack([np.clip(expert.predict(o)[0], -1.0, 1.0) for o in obs])
    np.testing.assert_array_equal(again, labels)
