"""Inverse kinematics: FK(IK(x)) meets every scenario's wheel targets, within the joint limits."""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pinocchio as pin
import pytest

import wl_envs
from planners.ik import IKError, solve_ik, wheel_normals
from wl_envs.robot.indices import LEG_JOINT_SLOTS, WHEEL_JOINT_SLOTS
from wl_envs.robot.params import LEGS
from wl_envs.robot.pin_model import PinRobot
from wl_envs.rotations import euler_to_quat


@pytest.mark.parametrize("name", list(wl_envs.SCENARIOS))
def test_forward_kinematics_of_the_solution_meets_the_targets(name, params):
    env = gym.make(f"wl_envs/{name}-v0").unwrapped
    ref = env.reference
    joints = solve_ik(ref, params, env.terrain)
    robot = PinRobot.from_params(params)
    normals = wheel_normals(ref.t, ref.wheel_pos, ref.contact, env.terrain)
    worst = 0.0
    for i in range(len(ref.t)):
        q = pin.neutral(robot.model)
        q[0:3] = ref.base_pos[i]
        w, x, y, z = euler_to_quat(ref.base_euler[i])
        q[3:7] = (x, y, z, w)
        q[robot.q_joint] = joints.q[i]
        contact_points = robot.wheel_centres(q) - params.wheel_radius * normals[i]  # independent FK
        worst = max(worst, np.linalg.norm(contact_points - ref.wheel_pos[i], axis=1).max())
    assert worst <= 1e-3, f"{name}: FK(IK) misses by {1000 * worst:.2f} mm"
    lo = np.array([params.joint_range(leg, j)[0] for leg in LEGS for j in ("HAA", "HFE", "KFE")])
    hi = np.array([params.joint_range(leg, j)[1] for leg in LEGS for j in ("HAA", "HFE", "KFE")])
    legs = joints.q[:, LEG_JOINT_SLOTS]
    assert (legs >= lo - 1e-12).all() and (legs <= hi + 1e-12).all()


def test_wheels_spin_at_the_rolling_rate(params):
    env = gym.make("wl_envs/Drive-v0").unwrapped
    ref = env.reference
    joints = solve_ik(ref, params, env.terrain)
    k = len(ref.t) // 2
    np.testing.assert_allclose(joints.dq[k, WHEEL_JOINT_SLOTS], ref.wheel_vel[k, :, 0] / params.wheel_radius, rtol=1e-9)
    # the angle is the integral of the rate
    assert joints.q[-1, WHEEL_JOINT_SLOTS[0]] == pytest.approx(
        np.trapezoid(joints.dq[:, WHEEL_JOINT_SLOTS[0]], ref.t), rel=1e-9
    )


def test_out_of_reach_fails_loudly(params):
    env = gym.make("wl_envs/Drive-v0").unwrapped
    ref = env.reference
    far = ref.wheel_pos.copy()
    far[30:, 0, 0] += 0.5  # LF half a metre ahead of its hip from t = 0.6 s
    bad = dataclasses.replace(ref, wheel_pos=far)
    with pytest.raises(IKError, match=r"wheel LF cannot reach its target at t = 0\.60 s"):
        solve_ik(bad, params, env.terrain)


def test_ik_on_any_grid_and_the_joint_speed_report(params):
    """`solve_ik_samples` on a trajectory's own samples is `solve_ik`; `joint_speeds` reports
    the largest |q_dot| per joint class and by how much the limits are exceeded."""
    from planners.ik import joint_speeds, solve_ik_samples

    env = gym.make("wl_envs/TrotForward-v0").unwrapped
    ref = env.reference
    joints = solve_ik(ref, params, env.terrain)
    again = solve_ik_samples(ref.t, vars(ref), params, env.terrain)
    np.testing.assert_array_equal(again.q, joints.q)
    np.testing.assert_array_equal(again.dq, joints.dq)
    top = joint_speeds(joints, params)
    assert top["KFE"] == np.abs(joints.dq[:, [2, 6, 10, 14]]).max()
    assert top["wheel"] == np.abs(joints.dq[:, WHEEL_JOINT_SLOTS]).max()
    assert top["leg"] == np.abs(joints.dq[:, LEG_JOINT_SLOTS]).max()
    rate = np.abs(np.diff(joints.q[:, LEG_JOINT_SLOTS], axis=0)).max() / 0.02
    assert top["leg_angle_rate"] == pytest.approx(rate, rel=1e-6)
    slow = dataclasses.replace(params, joint_velocity_limit=0.5 * top["leg"], wheel_velocity_limit=0.5 * top["wheel"])
    over = joint_speeds(joints, slow)
    assert over["leg_over"] >= 0.5 * top["leg"] and over["wheel_over"] == pytest.approx(0.5 * top["wheel"])


def test_a_swinging_wheel_centre_follows_no_terrain_edge(params):
    """Over the Gap's walls the terrain normal under a swinging wheel turns by ~90 degrees within
    a few cm; the IK's centre targets (lift-off normal turning into the touch-down normal) do
    not, so the joint angles move no faster than their rates say (they moved at 38 rad/s with the
    normal under the wheel, their rates said 12)."""
    from planners.ik import joint_speeds

    env = gym.make("wl_envs/Gap-v0").unwrapped
    ref = env.reference
    normals = wheel_normals(ref.t, ref.wheel_pos, ref.contact, env.terrain)
    under = env.terrain.normal_smooth(ref.wheel_pos[..., 0], ref.wheel_pos[..., 1])
    np.testing.assert_array_equal(normals[ref.contact], under[ref.contact])
    assert np.abs(under[~ref.contact, 2]).min() < 0.5  # the walls' normals, under the swings
    assert np.abs(normals[~ref.contact] - [0.0, 0.0, 1.0]).max() < 1e-5  # lift-off, touch-down on flat ground
    top = joint_speeds(solve_ik(ref, params, env.terrain), params)
    assert top["leg_angle_rate"] <= 1.1 * top["leg"] + 0.5
