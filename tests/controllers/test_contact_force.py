"""Wheel loads from commanded torques and measured motion (`controllers.contact_force`), and the
slip detector that counts only loaded wheels (`controllers.friction_estimate`)."""

import gymnasium as gym
import numpy as np
import pinocchio as pin
import pytest

import wl_envs
from baselines.wbc_only import WbcOnlyPolicy
from controllers.contact_force import ContactForceObserver
from controllers.friction_estimate import FrictionEstimate
from controllers.wbc import WbcConfig
from wl_envs.errors import ConfigError
from wl_envs.robot.control_model import ControlModel
from wl_envs.robot.params import default_robot_params


def test_the_observer_reads_the_loads_mujoco_applies():
    # a nominal trot, 1 s: the observer's loads against MuJoCo's contact forces along the normal
    env = gym.make(wl_envs.env_id("TrotForward"))
    policy = WbcOnlyPolicy(env)
    obs, _ = env.reset(seed=0)
    policy.reset()
    base = env.unwrapped
    est, true, scheduled = [], [], []
    for _ in range(400):
        action, _ = policy.predict(obs)
        est.append(policy.contact_force.loads.copy())
        state = policy.wbc.last_state
        true.append(np.sum(base.wheel_contact_forces() * state.normal, axis=1))
        scheduled.append(state.contact.copy())
        obs, _, terminated, _, _ = env.step(action)
        assert not terminated
    est, true, scheduled = np.array(est)[40:], np.array(true)[40:], np.array(scheduled)[40:]  # after 0.1 s
    assert np.median(np.abs(est - true)) < 30.0  # [N] (measured 19 N); the robot weighs about 490 N
    loaded, swinging = true > 80.0, ~scheduled & (true < 1.0)
    assert loaded.sum() > 500 and swinging.sum() > 200
    assert np.mean(est[loaded] >= 40.0) > 0.95  # the detector's default `slip_min_load_n`
    assert np.mean(est[swinging] < 40.0) > 0.9
    # the loads carry the robot: their sum is its weight, on average over a gait cycle
    weight = default_robot_params().total_mass * 9.81
    assert np.mean(est.sum(axis=1)) == pytest.approx(weight, rel=0.1)


def _spinning_wheel(load):
    """A wheel the schedule has down, spinning at 10 rad/s with the base still: its contact
    point's apparent speed is 10 r (about 1 m/s), far over the slip threshold."""
    robot = ControlModel(default_robot_params(), 0.8).pin_robot()
    model, n = robot.model, 4
    spin_idx = robot.v_joint[[3, 7, 11, 15]]
    est = FrictionEstimate(0.8, 0.0025, model, spin_idx, min_load_n=40.0)
    J = np.zeros((3 * n, model.nv))
    J[0, spin_idx[0]] = 0.1  # the first wheel's spin moves its contact point along x
    normal = np.tile([0.0, 0.0, 1.0], (n, 1))
    q, spin = pin.neutral(model), np.array([10.0, 0.0, 0.0, 0.0])
    lowered = [est.update(q, spin, np.ones(n, bool), J, normal, load) for _ in range(200)]
    return est, lowered


def test_a_wheel_that_carries_no_load_is_not_taken_for_a_slip():
    est, lowered = _spinning_wheel(load=np.zeros(4))
    assert not any(lowered) and est.believed == 0.8
    assert est.slip_speed_max == pytest.approx(1.0)  # measured, and reported, all the same
    # loaded, the same wheel slips: the belief falls once the window and the persistence are full
    est, lowered = _spinning_wheel(load=np.full(4, 200.0))
    first = lowered.index(True)
    assert est.window + est.persistence <= first + 1 <= est.window + est.persistence + 2
    assert est.believed < 0.8
    # no loads at all: the schedule alone decides, as before the observer
    est, lowered = _spinning_wheel(load=None)
    assert lowered.index(True) == first


def test_the_pd_teacher_does_not_read_loads_from_torques_it_does_not_apply():
    from baselines.imitation.teacher import PdTeacher

    teacher = PdTeacher(gym.make(wl_envs.env_id("Drive"), action_mode="pd"))
    assert teacher.expert.contact_force is None


def test_bad_settings_are_refused():
    model = ControlModel(default_robot_params(), 0.8).pin_robot().model
    with pytest.raises(ConfigError, match="time_constant_s >= dt"):
        ContactForceObserver(model, 0.0025, [], [], time_constant_s=0.001)
    for bad in ({"slip_min_load_n": -1.0}, {"load_observer_s": 0.0}, {"slip_min_load_n": float("nan")}):
        with pytest.raises(ConfigError, match="slip_min_load_n >= 0"):
            WbcConfig(**bad)
