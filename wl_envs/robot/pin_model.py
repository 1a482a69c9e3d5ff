"""The pinocchio model of the robot, loaded from the same generated MJCF as MuJoCo, and the
MuJoCo <-> pinocchio state conversion.

Conventions (the conversion is written here once and tested in tests/wl_envs/test_models.py):

- configuration: pinocchio's free-flyer quaternion is (x, y, z, w), MuJoCo's (w, x, y, z):
  ``q_pin[3:7] = qpos[[4, 5, 6, 3]]``; joint coordinates map one to one by name.
- velocity: MuJoCo's free-joint linear velocity is in the world frame, pinocchio's in the base
  frame; both angular velocities are in the base frame. With ``qvel = T v`` and
  ``T = blockdiag(R_WB, I_3, I_16)``: ``v_pin[:3] = R_WB^T qvel[:3]``.
- mass matrix and forces: ``M_pin = T^T M_mj T``, ``tau_pin = T^T tau_mj``; bias forces pick up
  the derivative of T: ``h_pin = T^T (h_mj + M_mj [R_WB (omega x v_B); 0])``.
- Jacobians (world-aligned): ``J_pin = J_mj T``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from wl_envs.errors import UnknownNameError
from wl_envs.robot.builder import ROOT_JOINT, robot_mjcf_path
from wl_envs.robot.indices import JOINT_NAMES
from wl_envs.robot.params import LEGS, RobotParams
from wl_envs.rotations import quat_to_matrix


def fills_mass_matrix(model: pin.Model) -> bool:
    """Whether this pinocchio's `crba` and `computeAllTerms` fill both triangles of the mass
    matrix (pinocchio 4 does; earlier versions fill the upper one and the caller mirrors it):
    checked once, at a random configuration."""
    data = model.createData()
    q = pin.randomConfiguration(model, -np.ones(model.nq), np.ones(model.nq))
    pin.computeAllTerms(model, data, q, np.zeros(model.nv))
    M = pin.crba(model, model.createData(), q)
    return bool(np.array_equal(data.M, data.M.T) and np.array_equal(M, M.T))


def skew(v: np.ndarray) -> np.ndarray:
    """The matrix [v]x with [v]x u = v x u. Shape (3, 3)."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


@dataclass
class PinRobot:
    """Pinocchio model and data of the robot, with index maps resolved by name.

    Attributes:
        params: the parameters the model was generated from.
        model, data: pinocchio's.
        q_joint, v_joint: Shape (16,): index of each actuated joint (action order) in q / v.
        wheel_frame: Shape (4,): frame id of each wheel body (origin at the wheel centre).
    """

    params: RobotParams
    model: pin.Model
    data: pin.Data
    q_joint: np.ndarray
    v_joint: np.ndarray
    wheel_frame: np.ndarray

    @classmethod
    def from_params(cls, params: RobotParams) -> PinRobot:
        model = pin.buildModelFromMJCF(str(robot_mjcf_path(params)))
        if model.names[1] != ROOT_JOINT or model.joints[1].nv != 6:
            raise RuntimeError(f"expected a free-flyer root joint {ROOT_JOINT!r}, got {model.names[1]!r}")
        q_joint, v_joint = [], []
        for name in JOINT_NAMES:
            if not model.existJointName(name):
                raise UnknownNameError("joint", name, list(model.names))
            joint = model.joints[model.getJointId(name)]
            if joint.nq != 1 or joint.nv != 1:
                raise RuntimeError(f"joint {name} has nq={joint.nq}, nv={joint.nv}; expected a 1-dof hinge")
            q_joint.append(joint.idx_q)
            v_joint.append(joint.idx_v)
        frames = [model.getFrameId(f"{leg}_WHEEL", pin.FrameType.BODY) for leg in LEGS]
        return cls(params, model, model.createData(), np.array(q_joint), np.array(v_joint), np.array(frames))

    # -- state conversion --------------------------------------------------------------------
    def q_from_mujoco(self, qpos: np.ndarray, qpos_joint: np.ndarray, qpos_root: int = 0) -> np.ndarray:
        """Pinocchio configuration from MuJoCo's qpos. Shape (23,)."""
        q = np.empty(self.model.nq)
        q[0:3] = qpos[qpos_root : qpos_root + 3]
        w, x, y, z = qpos[qpos_root + 3 : qpos_root + 7]
        q[3:7] = (x, y, z, w)
        q[self.q_joint] = qpos[qpos_joint]
        return q

    def v_from_mujoco(
        self, qpos: np.ndarray, qvel: np.ndarray, qvel_joint: np.ndarray, qpos_root: int = 0, qvel_root: int = 0
    ) -> np.ndarray:
        """Pinocchio velocity from MuJoCo's qvel (linear base velocity rotated into B). Shape (22,)."""
        R = quat_to_matrix(qpos[qpos_root + 3 : qpos_root + 7])
        v = np.empty(self.model.nv)
        v[0:3] = R.T @ qvel[qvel_root : qvel_root + 3]
        v[3:6] = qvel[qvel_root + 3 : qvel_root + 6]
        v[self.v_joint] = qvel[qvel_joint]
        return v

    def velocity_map(self, q: np.ndarray) -> np.ndarray:
        """T with ``qvel_mj = T v_pin`` (MuJoCo's dof order = pinocchio's here). Shape (22, 22)."""
        T = np.eye(self.model.nv)
        T[0:3, 0:3] = pin.Quaternion(q[6], q[3], q[4], q[5]).toRotationMatrix()
        return T

    # -- kinematics --------------------------------------------------------------------------
    def wheel_centres(self, q: np.ndarray) -> np.ndarray:
        """World positions of the four wheel centres [m]. Shape (4, 3)."""
        pin.framesForwardKinematics(self.model, self.data, q)
        return np.array([self.data.oMf[int(f)].translation for f in self.wheel_frame])

    def contact_jacobian(
        self, q: np.ndarray, leg_index: int, normal: np.ndarray, radius: float | None = None
    ) -> np.ndarray:
        """World-aligned Jacobian of the wheel's contact point, spin included. Shape (3, 22).

        The contact point of a spherical wheel on a surface of unit normal n is the wheel body's
        point at ``r_c = -r n`` from the centre: ``J_c = J_lin(centre) - [r_c]x J_ang``.
        `radius` [m] replaces the wheel radius (a rolling radius under penetration). Call after
        `wheel_centres` (or any frame placement update) at the same `q`.
        """
        pin.computeJointJacobians(self.model, self.data, q)
        J = pin.getFrameJacobian(
            self.model, self.data, int(self.wheel_frame[leg_index]), pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        )
        r_c = -(self.params.wheel_radius if radius is None else radius) * np.asarray(normal, dtype=float)
        return J[0:3] - skew(r_c) @ J[3:6]
