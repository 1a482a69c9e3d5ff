"""The MuJoCo and pinocchio models compared at random states, after the documented conversion
(`wl_envs.robot.pin_model`). Used by the test that proves the models agree and by
``benchmarks/foundation_checks.py``, which prints the figures."""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin

from wl_envs.robot.builder import robot_mjcf_path
from wl_envs.robot.indices import MjIndex
from wl_envs.robot.params import RobotParams
from wl_envs.robot.pin_model import PinRobot


def random_state(m: mujoco.MjModel, d: mujoco.MjData, rng: np.random.Generator) -> None:
    """A random base pose, joint positions within range (wheels in [-pi, pi]) and velocities."""
    d.qpos[:3] = rng.normal(size=3)
    quat = rng.normal(size=4)
    d.qpos[3:7] = quat / np.linalg.norm(quat)
    for j in range(1, m.njnt):
        lo, hi = m.jnt_range[j] if m.jnt_limited[j] else (-np.pi, np.pi)
        d.qpos[m.jnt_qposadr[j]] = rng.uniform(lo, hi)
    d.qvel[:] = rng.normal(scale=2.0, size=m.nv)
    mujoco.mj_forward(m, d)


def model_agreement(params: RobotParams, samples: int, rng: np.random.Generator) -> dict[str, float]:
    """Largest absolute difference over `samples` random states of the mass matrix, the bias
    forces, the wheel centres and the wheel contact-point Jacobians (random contact normals)."""
    m = mujoco.MjModel.from_xml_path(str(robot_mjcf_path(params)))
    d, index, robot = mujoco.MjData(m), MjIndex.from_model(m), PinRobot.from_params(params)
    worst = dict.fromkeys(("mass_matrix", "bias_forces", "wheel_centres", "contact_jacobians"), 0.0)
    M = np.zeros((m.nv, m.nv))
    for _ in range(samples):
        random_state(m, d, rng)
        q = robot.q_from_mujoco(d.qpos, index.qpos_joint)
        v = robot.v_from_mujoco(d.qpos, d.qvel, index.qvel_joint)
        T = robot.velocity_map(q)
        mujoco.mj_fullM(m, d, M)
        M_pin = pin.crba(robot.model, robot.data, q)
        M_pin = np.triu(M_pin) + np.triu(M_pin, 1).T
        worst["mass_matrix"] = max(worst["mass_matrix"], np.abs(M_pin - T.T @ M @ T).max())
        # h_pin = T^T (h_mj + M_mj Tdot v), Tdot v = [R (omega x v_B); 0]
        Tdot_v = np.zeros(m.nv)
        Tdot_v[:3] = T[:3, :3] @ np.cross(v[3:6], v[:3])
        h = pin.nle(robot.model, robot.data, q, v)
        worst["bias_forces"] = max(worst["bias_forces"], np.abs(h - T.T @ (d.qfrc_bias + M @ Tdot_v)).max())
        centres = robot.wheel_centres(q)
        worst["wheel_centres"] = max(worst["wheel_centres"], np.abs(centres - d.xpos[index.wheel_body]).max())
        normal = rng.normal(size=3)
        normal /= np.linalg.norm(normal)
        for k in range(4):
            point = d.xpos[index.wheel_body[k]] - params.wheel_radius * normal
            jacp = np.zeros((3, m.nv))
            mujoco.mj_jac(m, d, jacp, None, point, index.wheel_body[k])
            J = robot.contact_jacobian(q, k, normal)
            worst["contact_jacobians"] = max(worst["contact_jacobians"], np.abs(J - jacp @ T).max())
    return {k: float(v) for k, v in worst.items()}
