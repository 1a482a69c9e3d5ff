"""The controllers' model (`wl_envs.robot.control_model`): built from the robot's parameters,
frozen, and equal to what MuJoCo simulates."""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import mujoco
import numpy as np
import pytest

import wl_envs  # noqa: F401
from wl_envs.constants import GRAVITY_W
from wl_envs.errors import ConfigError
from wl_envs.robot.builder import robot_mjcf_path
from wl_envs.robot.control_model import ControlModel
from wl_envs.robot.indices import WHEEL_JOINT_SLOTS, MjIndex
from wl_envs.wrappers import TerrainFriction


def _mujoco_composite(params, q_nominal):
    """Composite inertia about the CoM and the CoM's offset, summed body by body from MuJoCo's
    own inertial frames at the nominal posture (independent of pinocchio)."""
    m = mujoco.MjModel.from_xml_path(str(robot_mjcf_path(params)))
    d, idx = mujoco.MjData(m), MjIndex.from_model(m)
    robot = ControlModel(params, 0.8).pin_robot()
    d.qpos[idx.qpos_root : idx.qpos_root + 3] = q_nominal[0:3]
    d.qpos[idx.qpos_root + 3 : idx.qpos_root + 7] = (1.0, 0.0, 0.0, 0.0)
    d.qpos[idx.qpos_joint] = q_nominal[robot.q_joint]
    mujoco.mj_kinematics(m, d)
    mass = m.body_mass[1:]
    com = (mass[:, None] * d.xipos[1:]).sum(axis=0) / mass.sum()
    inertia = np.zeros((3, 3))
    for b in range(1, m.nbody):
        R = d.ximat[b].reshape(3, 3)
        r = d.xipos[b] - com
        inertia += R @ np.diag(m.body_inertia[b]) @ R.T + m.body_mass[b] * (r @ r * np.eye(3) - np.outer(r, r))
    return inertia, com - q_nominal[0:3], mass.sum()


def test_the_composite_body_equals_mujocos(params):
    model = ControlModel(params, 0.8)
    inertia, com, mass = _mujoco_composite(params, model.q_nominal)
    assert model.mass == pytest.approx(mass, rel=1e-12)
    np.testing.assert_allclose(model.inertia_B, inertia, atol=1e-9)
    np.testing.assert_allclose(model.com_B, com, atol=1e-12)
    np.testing.assert_array_equal(model.gravity_W, GRAVITY_W)


def test_it_is_frozen_and_says_what_it_refuses(params):
    model = ControlModel(params, 0.6, envelope=False)
    with pytest.raises(dataclasses.FrozenInstanceError):
        model.friction = 0.9
    with pytest.raises(ValueError, match="read-only"):
        model.inertia_B[0, 0] = 1.0
    assert model.envelopes is None and ControlModel(params, 0.6).envelopes is not None
    assert (model.velocity_limits[WHEEL_JOINT_SLOTS] == params.wheel_velocity_limit).all()
    for bad in (0.0, -1.0, float("nan"), "0.5", 7.0):
        with pytest.raises(ConfigError, match="friction"):
            ControlModel(params, bad)
    with pytest.raises(ConfigError, match="RobotParams"):
        ControlModel({"base_mass": 28.0}, 0.8)
    with pytest.raises(ConfigError, match="WheeledLeggedEnv"):
        ControlModel.from_env(object())


def test_from_env_is_what_the_env_says_not_what_a_wrapper_simulates():
    env = TerrainFriction(gym.make("wl_envs/Gap-v0", friction=0.6, ideal_actuators=True, reference="kinematic"), mu=0.3)
    model = ControlModel.from_env(env)
    assert (model.friction, model.envelope) == (0.6, False)  # the scenario's, not the simulated 0.3
    assert model.params == env.unwrapped.robot
    assert ControlModel.from_env(env, friction=0.4).friction == 0.4


def test_a_reference_for_other_wheels_is_refused(params):
    from baselines.wbc_only import WbcOnlyPolicy

    env = gym.make("wl_envs/Drive-v0")
    model = ControlModel.from_env(env)
    model.check_reference(env.unwrapped.reference)  # the shipped plan: the same wheels
    bigger = ControlModel(dataclasses.replace(params, wheel_radius=0.09), 0.8)
    with pytest.raises(ConfigError, match=r"radius 0\.075 m, .* has 0\.09 m"):
        bigger.check_reference(env.unwrapped.reference)
    with pytest.raises(ConfigError, match="planned for wheels of radius"):
        WbcOnlyPolicy(env, model=bigger)
