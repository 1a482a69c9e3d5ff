"""Friction the controllers are not told (`controllers.friction_estimate`): slip is detected on
ground more slippery than planned and the assumed friction falls; ground that grips leaves it."""

import gymnasium as gym
import numpy as np
import pytest

import wl_envs
from baselines.wbc_only import WbcOnlyPolicy
from controllers.friction_estimate import FrictionEstimate
from controllers.policy import rollout
from controllers.wbc import WbcConfig
from wl_envs.errors import ConfigError
from wl_envs.wrappers import TerrainFriction


def _pace(mu_sim: float, **wbc):
    env = TerrainFriction(gym.make(wl_envs.env_id("PaceForward")), mu=mu_sim)
    policy = WbcOnlyPolicy(env, wbc_config=WbcConfig(**wbc))
    steps, _, info = rollout(env, policy, seed=0)
    return env, policy, steps, info


def test_a_friction_drop_is_detected_and_the_assumed_friction_falls_below_it():
    # planned (and told) 0.8, simulated 0.5: told friction, the pace slides along its path
    blind_env, blind, _, info = _pace(0.5, friction_adaptation=False)
    assert "friction_used" not in blind.info()
    env, policy, _, info = _pace(0.5)
    out = policy.info()
    assert out["friction_slips"] >= 1 and out["slip_speed_max_m_s"] > 0.4
    assert out["friction_used"] < 0.5, "the assumed friction stayed above the true one"
    assert not info["fell"] and info["is_success"]
    # measured on the reference planned inside the cone: 0.037 m adapted, 0.084 m told (the
    # reference planned with the 4-sided pyramid: 0.038 m adapted, 0.18 m told and off the goal)
    error = env.unwrapped.tracking_errors().position_m
    assert error < 0.05 and blind_env.unwrapped.tracking_errors().position_m > 2 * error
    # the next episode starts from the told friction again, in every force cone
    policy.reset()
    assert policy.friction_estimate.believed == 0.8 and policy.friction_estimate.slips == 0
    cones = [c for c in policy.wbc.constraints if hasattr(c, "set_friction")]
    assert len(cones) == 4 and all(c.mu == pytest.approx(0.64) for c in cones)


def test_ground_that_grips_leaves_the_friction_at_the_margin():
    _, policy, _, info = _pace(0.8)
    out = policy.info()
    assert info["is_success"] and out["friction_slips"] == 0
    assert out["friction_used"] == pytest.approx(0.8 * 0.8)
    assert out["slip_speed_max_m_s"] < 0.4


@pytest.mark.parametrize(
    "bad", [{"margin": 0.0}, {"margin": 1.5}, {"decrease": 0.0}, {"mu_min": 0.0}, {"slip_speed_m_s": 0.0}]
)
def test_bad_settings_are_refused(bad):
    with pytest.raises(ConfigError, match="FrictionEstimate needs"):
        FrictionEstimate(0.8, 0.0025, None, [], **bad)


def test_a_bouncing_trot_stops_at_its_goal_with_each_guard_against_false_slips():
    # the table's TrotForward hardware episode, seed 5: true friction 0.52, 25 ms of loop delay.
    # By the contact schedule alone, any direction and no delay compensation, the bouncing
    # trot's airborne wheels read as slips: with the belief's floor at 0.3 the forces end within
    # 0.24 of the normal force and the robot, unable to brake, ends off its goal. Counting a
    # wheel's slip only while it carries load (`controllers.contact_force`), or only while it
    # slides against the force commanded of it, one slip is seen (0.64 -> 0.448, below the true
    # 0.52) and the robot stops at its goal; with the delay identified and compensated (the
    # defaults) the trot no longer bounces and no slip is seen at all.
    from baselines.bench.episode import Task, make_env
    from controllers.expert import ExpertPolicy
    from controllers.mpc import MpcConfig

    unguarded = {"slip_min_load_n": 0.0, "slip_opposition": None, "delay_estimation": False, "friction_min": 0.3}
    ends = {}
    for name, change in (
        ("none", {}),
        ("load", {"slip_min_load_n": 40.0}),
        ("direction", {"slip_opposition": 0.5}),
        ("defaults", None),
    ):
        task = Task("TrotForward", "expert_wheels", "to", "hardware", 5)
        env, params = make_env(task)
        assert params["friction"]["mu"] > 0.5
        config = WbcConfig() if change is None else WbcConfig(**(unguarded | change))
        policy = ExpertPolicy(env, mpc_config=MpcConfig(model="wheels"), wbc_config=config)
        _, _, info = rollout(env, policy, seed=task.env_seed)
        ends[name] = info, policy.info()
    info, out = ends["none"]
    assert out["friction_slips"] >= 2 and out["friction_used"] == pytest.approx(0.8 * 0.3)
    assert not info["fell"] and not info["is_success"]
    for name in ("load", "direction"):
        info, out = ends[name]
        assert info["is_success"] and out["friction_slips"] == 1
        assert out["friction_used"] == pytest.approx(0.8 * 0.8 * 0.7)
    info, out = ends["defaults"]
    assert info["is_success"] and out["friction_slips"] == 0 and out["delay_compensated_ms"] == pytest.approx(25.0)


@pytest.mark.parametrize("push, slips", [(-1.0, 1), (+1.0, 0), (None, 1)])
def test_a_wheel_slides_only_against_the_force_it_was_asked_for(push, slips):
    # the standing robot's base (and its four wheels, not spinning) carried forward at 0.6 m/s:
    # every contact point slides over the 0.4 m/s threshold. Against the commanded tangential
    # force (the ground asked to push back, -x) that is a slip; along it, a wheel moved by its
    # leg, not one the ground let go; without the commanded forces, any direction counts.
    env = gym.make(wl_envs.env_id("Drive"))
    policy = WbcOnlyPolicy(env)
    obs, _ = env.reset(seed=0)
    policy.predict(obs)
    state = policy.wbc.last_state
    est = FrictionEstimate(0.8, 0.0025, policy.robot.model, policy.wbc.v_wheel, opposition=0.5)
    force = None if push is None else np.tile([100.0 * push, 0.0, 120.0], (4, 1))
    q = state.q.copy()
    for _ in range(90):  # one window, the 50 ms it must last, and less than the 0.1 s refractory after
        q[0] += 0.6 * 0.0025
        est.update(q, np.zeros(4), np.ones(4, bool), state.contact_J, state.normal, None, force)
    assert est.slips == slips and est.slip_speed_max > 0.55
    assert est.used == pytest.approx(0.8 * (0.7 if slips else 1.0) * 0.8)
