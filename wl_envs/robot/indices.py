"""Joint, body, geom and actuator ids of the robot, resolved by name in one place.

Everything else indexes MuJoCo and pinocchio arrays through these maps; no module hard-codes
`qpos[7:]`. The actuated joints are ordered leg-major, LF, RF, LH, RH, and within a leg
HAA, HFE, KFE, WHEEL: that is the order of the 16 actions and of every joint-space array.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from wl_envs.errors import UnknownNameError
from wl_envs.lazy import mujoco  # imported on first use: planning needs no simulator
from wl_envs.robot.builder import BASE_BODY, ROOT_JOINT
from wl_envs.robot.params import JOINTS_PER_LEG, LEG_JOINTS, LEGS, WHEEL_JOINT

JOINT_NAMES: tuple[str, ...] = tuple(f"{leg}_{j}" for leg in LEGS for j in JOINTS_PER_LEG)
"""The 16 actuated joints in action order."""
LEG_JOINT_MASK = np.array([j != WHEEL_JOINT for _ in LEGS for j in JOINTS_PER_LEG])
"""True for the 12 leg joints among the 16 actuated joints."""
WHEEL_JOINT_SLOTS = np.flatnonzero(~LEG_JOINT_MASK)
"""Positions of the 4 wheel joints among the 16 actuated joints."""
LEG_JOINT_SLOTS = np.flatnonzero(LEG_JOINT_MASK)


def _id(model: mujoco.MjModel, obj: mujoco.mjtObj, name: str, kind: str) -> int:
    i = mujoco.mj_name2id(model, obj, name)
    if i < 0:
        names = [mujoco.mj_id2name(model, obj, k) or "" for k in range(_count(model, obj))]
        raise UnknownNameError(kind, name, [n for n in names if n])
    return i


def _count(model: mujoco.MjModel, obj: mujoco.mjtObj) -> int:
    return {
        mujoco.mjtObj.mjOBJ_JOINT: model.njnt,
        mujoco.mjtObj.mjOBJ_BODY: model.nbody,
        mujoco.mjtObj.mjOBJ_GEOM: model.ngeom,
        mujoco.mjtObj.mjOBJ_ACTUATOR: model.nu,
    }[obj]


@dataclass(frozen=True)
class MjIndex:
    """Addresses of the robot in a compiled MuJoCo model (the robot alone or a whole scene).

    Attributes (all integer arrays):
        qpos_joint, qvel_joint: Shape (16,): qpos / qvel address of each actuated joint.
        actuator: Shape (16,): actuator id driving each actuated joint.
        qpos_root, qvel_root: first address of the free joint (7 qpos, 6 qvel).
        base_body: body id of the base.
        wheel_body: Shape (4,): body id of each wheel (its origin is the wheel centre).
        wheel_geom: Shape (4,): the collision geom of each wheel.
        base_geom: the collision geom of the base.
    """

    qpos_joint: np.ndarray
    qvel_joint: np.ndarray
    actuator: np.ndarray
    qpos_root: int
    qvel_root: int
    base_body: int
    wheel_body: np.ndarray
    wheel_geom: np.ndarray
    base_geom: int

    @classmethod
    def from_model(cls, model: mujoco.MjModel) -> MjIndex:
        J, B, G, A = (
            mujoco.mjtObj.mjOBJ_JOINT,
            mujoco.mjtObj.mjOBJ_BODY,
            mujoco.mjtObj.mjOBJ_GEOM,
            mujoco.mjtObj.mjOBJ_ACTUATOR,
        )
        joints = [_id(model, J, n, "joint") for n in JOINT_NAMES]
        root = _id(model, J, ROOT_JOINT, "joint")
        return cls(
            qpos_joint=np.array([model.jnt_qposadr[j] for j in joints]),
            qvel_joint=np.array([model.jnt_dofadr[j] for j in joints]),
            actuator=np.array([_id(model, A, n, "actuator") for n in JOINT_NAMES]),
            qpos_root=int(model.jnt_qposadr[root]),
            qvel_root=int(model.jnt_dofadr[root]),
            base_body=_id(model, B, BASE_BODY, "body"),
            wheel_body=np.array([_id(model, B, f"{leg}_WHEEL", "body") for leg in LEGS]),
            wheel_geom=np.array([_id(model, G, f"{leg}_wheel_collision", "geom") for leg in LEGS]),
            base_geom=_id(model, G, "base_collision", "geom"),
        )


def leg_joint_slots(leg: str) -> np.ndarray:
    """Positions of the (HAA, HFE, KFE) joints of `leg` among the 16 actuated joints."""
    if leg not in LEGS:
        raise UnknownNameError("leg", leg, LEGS)
    k = LEGS.index(leg)
    return np.arange(4 * k, 4 * k + len(LEG_JOINTS))
