"""The MuJoCo and pinocchio models, generated from one set of parameters, agree."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest

from wl_envs.errors import ConfigError
from wl_envs.robot.agreement import model_agreement, random_state
from wl_envs.robot.builder import robot_mjcf_path
from wl_envs.robot.indices import JOINT_NAMES, MjIndex
from wl_envs.robot.params import LEGS, RobotParams
from wl_envs.robot.pin_model import PinRobot

N_SAMPLES = 25
TOL = 1e-8


@pytest.fixture(scope="module")
def models(params):
    m = mujoco.MjModel.from_xml_path(str(robot_mjcf_path(params)))
    return m, mujoco.MjData(m), MjIndex.from_model(m), PinRobot.from_params(params)


def test_robot_matches_the_brief(params):
    assert 45.0 <= params.total_mass <= 50.0
    assert params.base_mass > params.total_mass / 2  # the base carries most of the mass
    assert 0.07 <= params.wheel_radius <= 0.08
    m = mujoco.MjModel.from_xml_path(str(robot_mjcf_path(params)))
    assert (m.nq, m.nv, m.nu) == (23, 22, 16)
    assert np.isclose(m.body_mass.sum(), params.total_mass)
    # at the nominal posture every wheel axis is the base's lateral axis
    d = mujoco.MjData(m)
    index = MjIndex.from_model(m)
    d.qpos[2] = params.nominal_base_height
    d.qpos[3] = 1.0
    for leg in LEGS:
        for joint, angle in zip(("HAA", "HFE", "KFE"), params.nominal_leg_angles(leg), strict=True):
            d.qpos[m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"{leg}_{joint}")]] = angle
    mujoco.mj_forward(m, d)
    for k, leg in enumerate(LEGS):
        j = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"{leg}_WHEEL")
        np.testing.assert_allclose(d.xaxis[j], [0, 1, 0], atol=1e-12)
        # the analytic nominal wheel centre (used by planners) is where MuJoCo puts it
        centre = d.xpos[index.wheel_body[k]]
        np.testing.assert_allclose(
            centre - [0, 0, params.nominal_base_height], params.nominal_wheel_centre_B(leg), atol=1e-12
        )
        assert abs(centre[2] - params.wheel_radius) < 1e-12  # wheels touch flat ground


def test_models_agree_at_random_states(params):
    worst = model_agreement(params, N_SAMPLES, np.random.default_rng(7))
    assert max(worst.values()) <= TOL, worst


def test_the_conversion_is_the_velocity_map(models):
    m, d, index, robot = models
    random_state(m, d, np.random.default_rng(1))
    q = robot.q_from_mujoco(d.qpos, index.qpos_joint)
    v = robot.v_from_mujoco(d.qpos, d.qvel, index.qvel_joint)
    np.testing.assert_allclose(robot.velocity_map(q) @ v, d.qvel, atol=1e-12)
    # a wrong convention (pinocchio's quaternion taken as MuJoCo's) is caught by the comparison
    assert not np.allclose(robot.velocity_map(np.r_[q[:3], q[[6, 3, 4, 5]], q[7:]]) @ v, d.qvel)


def test_contact_point_velocity_is_rolling(models, params):
    """A wheel spinning at omega on a standing robot moves its contact point at -r omega along x."""
    m, d, index, robot = models
    d.qpos[:] = 0
    d.qpos[3] = 1.0
    d.qvel[:] = 0
    d.qvel[index.qvel_joint[JOINT_NAMES.index("LF_WHEEL")]] = 10.0
    mujoco.mj_forward(m, d)
    q = robot.q_from_mujoco(d.qpos, index.qpos_joint)
    v = robot.v_from_mujoco(d.qpos, d.qvel, index.qvel_joint)
    robot.wheel_centres(q)
    velocity = robot.contact_jacobian(q, 0, np.array([0.0, 0.0, 1.0])) @ v
    np.testing.assert_allclose(velocity, [-params.wheel_radius * 10.0, 0, 0], atol=1e-12)


def test_index_maps_are_by_name(models):
    m, _, index, robot = models
    for k, name in enumerate(JOINT_NAMES):
        j = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)
        assert index.qpos_joint[k] == m.jnt_qposadr[j]
        assert m.actuator_trnid[index.actuator[k], 0] == j
        assert robot.model.names[robot.model.getJointId(name)] == name


def test_bad_parameters_are_rejected():
    with pytest.raises(ConfigError, match="wheel_radius"):
        dataclasses.replace(RobotParams(), wheel_radius=-0.1)
    with pytest.raises(ConfigError, match="kfe_range"):
        RobotParams(kfe_range=(0.5, -0.5))


def test_the_mjcf_file_is_keyed_by_its_inputs_and_holds_the_generated_model(params, tmp_path):
    from wl_envs.robot.builder import robot_mjcf

    path = robot_mjcf_path(params, tmp_path)
    assert path.read_text() == robot_mjcf(params)
    written = path.stat().st_mtime_ns
    assert robot_mjcf_path(params, tmp_path) == path and path.stat().st_mtime_ns == written  # found, not rewritten
    heavier = dataclasses.replace(params, base_mass=params.base_mass + 1.0)
    other = robot_mjcf_path(heavier, tmp_path)
    assert other != path
    assert np.isclose(mujoco.MjModel.from_xml_path(str(other)).body_mass.sum(), params.total_mass + 1.0)


def test_a_planning_process_imports_no_simulator(params):
    """Planning needs the pinocchio model and the terrains, not MuJoCo (`wl_envs.lazy`): a fresh
    process that imports the planner and builds the robot's pinocchio model never loads it."""
    import subprocess
    import sys

    robot_mjcf_path(params)  # the file a planning process finds
    code = (
        "import sys, planners.cli, planners.to.solver, wl_envs\n"
        "from wl_envs.robot.params import default_robot_params\n"
        "from wl_envs.robot.pin_model import PinRobot\n"
        "from wl_envs.scenarios import make_scenario\n"
        "PinRobot.from_params(default_robot_params())\n"
        "make_scenario('Gap').terrain.height_smooth(1.0, 0.0)\n"
        "print('mujoco' in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False", out.stderr
    import wl_envs  # ... and the env is still there, imported on first use

    assert wl_envs.WheeledLeggedEnv.__name__ == "WheeledLeggedEnv"
