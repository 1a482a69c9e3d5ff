"""The learned reference without a solve (thesis §4.2, "trajectory relaxation"): the shipped
network's trajectory for a registered scenario its family holds, close to the TO's plan, and
tracked in MuJoCo by the expert's MPC + WBC."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import wl_envs  # noqa: F401  (registers the envs)
from baselines.learned_reference import LearnedReferencePolicy, learned_trajectory, supports
from controllers.policy import rollout
from wl_envs.errors import ConfigError
from wl_envs.reference import resolve_reference
from wl_envs.robot.params import default_robot_params
from wl_envs.scenarios import make_scenario

# largest base-position gap [m] between the shipped network's trajectory and the TO reference:
# measured 0.035 (Drive) and 0.021 (TrotForward) with the checkpoints in the package (the drive
# family's goals span 1.4 m by 1 m and 1.2 rad), 0.054 (Gap) and 0.0014 (Stairs: the pinned
# families, whose members solve on the registered scenario's schedule)
PLAN_GAP = {"Drive": 0.06, "TrotForward": 0.04, "Gap": 0.08, "Stairs": 0.01}


@pytest.mark.parametrize("name", sorted(PLAN_GAP))
def test_the_network_plans_what_the_to_plans(name):
    robot = default_robot_params()
    scenario = make_scenario(name)
    assert supports(scenario)
    learned, to = learned_trajectory(scenario, robot), resolve_reference(scenario, robot)
    assert learned.meta["source"] == "learned"
    assert learned.t.shape == to.t.shape  # one 50 Hz grid over the scenario's duration
    gap = np.linalg.norm(learned.base_pos - to.base_pos, axis=1).max()
    assert gap <= PLAN_GAP[name], f"{name}: {gap:.3f} m from the TO's plan"


def test_tracked_in_mujoco_without_a_solve():
    env = gym.make("wl_envs/Drive-v0")
    _, terminated, info = rollout(env, LearnedReferencePolicy(env))
    assert not terminated and info["is_success"]
    # scored against the TO reference; wl-bench measured 0.017 m (results/tracking_table.md)
    assert env.unwrapped.tracking_errors().position_m <= 0.03


def test_a_scenario_no_family_holds_is_refused():
    with pytest.raises(ConfigError, match="no warm-start family"):
        learned_trajectory(make_scenario("Gap", gap_width=0.2), default_robot_params())
