"""Inverse kinematics (thesis §3.1.1): a Trajectory's base pose and wheel contact points -> joint
positions and velocities on its 50 Hz grid (`solve_ik`), or on any grid of samples
(`solve_ik_samples`: a TO solution on the 0.01 s grid).

Per sample and leg, from the previous sample's solution (the default posture at the first):
Gauss-Newton on the wheel-centre position with the leg's 3x3 Jacobian (pinocchio), a
backtracking line search on the step size, and the step projected onto the joint limits, until
the centre is within `tol`. The desired centre is the contact point plus r times the planner's
terrain normal in contact, and in a swing r along the lift-off normal turning into the
touch-down normal (`wheel_normals`). Joint velocities solve J_leg dq = v_centre - J_base v_base; the wheels' spin rate
is the rolling speed over the radius (v_centre . t / r, t the rolling direction; in swing the
base's speed along it), its angle the integral of that rate. A wheel out of reach raises
`IKError` naming the leg and the time. `joint_speeds` reports the largest |q_dot| per joint class
against the robot's limits (`RobotParams.joint_velocity_limit`, `wheel_velocity_limit`).
"""

from __future__ import annotations

from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np
import pinocchio as pin

from wl_envs.errors import WlEnvsError
from wl_envs.robot.indices import JOINT_NAMES, WHEEL_JOINT_SLOTS, leg_joint_slots
from wl_envs.robot.params import LEGS, RobotParams
from wl_envs.robot.pin_model import PinRobot
from wl_envs.rotations import euler_rate_to_angular_velocity, euler_to_matrix, euler_to_quat
from wl_envs.terrain import Terrain
from wl_envs.trajectory import Trajectory


class IKError(WlEnvsError, ValueError):
    """A wheel position the leg cannot reach (the message names the leg, the time and the miss)."""


@dataclass
class JointTrajectory:
    """Joint-space reference on the Trajectory's grid.

    Attributes:
        t: Shape (T,) [s].
        q: Shape (T, 16): joint positions in `JOINT_NAMES` order [rad].
        dq: Shape (T, 16): joint velocities [rad/s].
        residual: Shape (T, 4): distance of each wheel centre from its target [m].
    """

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    residual: np.ndarray
    joint_names: tuple[str, ...] = JOINT_NAMES


_SAMPLE_KEYS = ("base_pos", "base_vel", "base_euler", "base_euler_rate", "wheel_pos", "wheel_vel", "contact")


JOINT_CLASSES = ("HAA", "HFE", "KFE", "WHEEL")


def wheel_normals(t: np.ndarray, wheel_pos: np.ndarray, contact: np.ndarray, terrain: Terrain) -> np.ndarray:
    """The direction from each contact point to its wheel centre: the terrain normal under a
    wheel in contact; in a swing, the lift-off sample's normal turning into the touch-down
    sample's, normalized linear in time (the terrain under a swinging wheel does not touch it:
    over the Gap's walls and the stair's edge its normal turns by up to 90 degrees within a few
    cm, which moved the centre targets by up to r and the joint angles at up to 47 rad/s).
    Shapes: t (N,), wheel_pos (N, 4, 3), contact (N, 4); returns (N, 4, 3)."""
    normals = np.array(terrain.normal_smooth(wheel_pos[..., 0], wheel_pos[..., 1]), dtype=float)
    n = len(t)
    for k in range(wheel_pos.shape[1]):
        swing = ~np.asarray(contact[:, k], bool)
        starts = np.flatnonzero(swing & ~np.r_[False, swing[:-1]])
        ends = np.flatnonzero(swing & ~np.r_[swing[1:], False]) + 1  # first sample after the swing
        for a, b in zip(starts, ends, strict=True):
            lift = normals[a - 1, k] if a > 0 else None
            touch = normals[b, k] if b < n else None
            if lift is None and touch is None:
                normals[a:b, k] = (0.0, 0.0, 1.0)
                continue
            lift = touch if lift is None else lift
            touch = lift if touch is None else touch
            t0, t1 = t[a - 1] if a > 0 else t[a], t[b] if b < n else t[b - 1]
            s = np.clip((t[a:b] - t0) / max(t1 - t0, 1e-12), 0.0, 1.0)[:, None]
            blend = (1 - s) * lift + s * touch
            normals[a:b, k] = blend / np.linalg.norm(blend, axis=-1, keepdims=True)
    return normals


def joint_speeds(joints: JointTrajectory, robot_params: RobotParams) -> dict[str, float]:
    """The largest |q_dot| of each joint class over the four legs [rad/s] (`JOINT_CLASSES`), the
    leg joints' and the wheels' largest (``leg``, ``wheel``), the leg angles' largest rate between
    samples (``leg_angle_rate``, |dq / dt|), the limits, and by how much they are exceeded
    (``leg_over``: by the larger of ``leg`` and ``leg_angle_rate``; ``wheel_over``; 0 within
    them)."""
    dq = np.abs(joints.dq)
    out = {name: float(dq[:, k::4].max()) for k, name in enumerate(JOINT_CLASSES)}
    out["leg"] = max(out[name] for name in JOINT_CLASSES[:3])
    # the joint angles' own rate between samples: J^-1 v neglects the normal's turning, and the
    # angles can jump where the targets do
    legs = np.flatnonzero(np.array([j.split("_")[1] != "WHEEL" for j in joints.joint_names]))
    steps = np.diff(joints.t)[:, None]
    out["leg_angle_rate"] = float(np.abs(np.diff(joints.q[:, legs], axis=0) / steps).max(initial=0.0))
    out["wheel"] = out["WHEEL"]
    out["leg_limit"] = robot_params.joint_velocity_limit
    out["wheel_limit"] = robot_params.wheel_velocity_limit
    out["leg_over"] = max(0.0, out["leg"] - out["leg_limit"], out["leg_angle_rate"] - out["leg_limit"])
    out["wheel_over"] = max(0.0, out["wheel"] - out["wheel_limit"])
    return out


def _leg_columns(robot: PinRobot, leg: str) -> np.ndarray:
    return robot.v_joint[leg_joint_slots(leg)]


def _gauss_newton(robot: PinRobot, q, q_joint, centres, leg_slots, lo, hi, tol, max_iter) -> np.ndarray:
    """Projected Gauss-Newton with a backtracking line search from `q_joint`; leaves the result in q."""
    model, data = robot.model, robot.data
    q[robot.q_joint] = q_joint
    for _ in range(max_iter):
        error = centres - robot.wheel_centres(q)
        if np.linalg.norm(error, axis=1).max() <= tol:
            break
        pin.computeJointJacobians(model, data, q)
        step = np.zeros(16)
        for k, leg in enumerate(LEGS):
            J = pin.getFrameJacobian(model, data, int(robot.wheel_frame[k]), pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[
                :3, _leg_columns(robot, leg)
            ]
            step[leg_joint_slots(leg)] = np.linalg.solve(J.T @ J + 1e-8 * np.eye(3), J.T @ error[k])
        cost = np.square(error).sum()
        alpha = 1.0
        while alpha > 1e-3:
            trial = q_joint.copy()
            trial[leg_slots] = np.clip(q_joint[leg_slots] + alpha * step[leg_slots], lo, hi)
            q[robot.q_joint] = trial
            if np.square(centres - robot.wheel_centres(q)).sum() < cost:
                q_joint = trial
                break
            alpha *= 0.5
        else:
            q[robot.q_joint] = q_joint
            break
    return q_joint


def _joint_rates(
    robot: PinRobot, q: np.ndarray, trajectory: Trajectory, i: int, v_B: np.ndarray, omega_B: np.ndarray, normals
) -> np.ndarray:
    """Joint rates [rad/s] at sample i (configuration q) of `trajectory`: leg joints from
    ``J_leg dq = v_centre - (base-induced velocity of the centre)``; wheel spin from rolling,
    the contact's (or, in the air, the base's) velocity along the rolling direction over r.
    v_B, omega_B: the base's linear and angular velocity in its own frame. Shape (16,)."""
    model, data = robot.model, robot.data
    r = robot.params.wheel_radius
    dq = np.zeros(16)
    v_pin = np.zeros(model.nv)
    v_pin[0:3] = v_B
    v_pin[3:6] = omega_B
    pin.computeJointJacobians(model, data, q)
    pin.framesForwardKinematics(model, data, q)
    for k, leg in enumerate(LEGS):
        J = pin.getFrameJacobian(model, data, int(robot.wheel_frame[k]), pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[:3]
        cols = _leg_columns(robot, leg)
        base_part = J[:, :6] @ v_pin[:6]
        v_centre = trajectory.wheel_vel[i, k]  # flat-enough terrain: the normal's rate is neglected
        dq[leg_joint_slots(leg)] = np.linalg.solve(J[:, cols], v_centre - base_part)
        yaw = trajectory.base_euler[i, 2]
        heading = np.array([np.cos(yaw), np.sin(yaw), 0.0])
        rolling = heading - (heading @ normals[k]) * normals[k]
        rolling /= np.linalg.norm(rolling)
        speed = v_centre if trajectory.contact[i, k] else trajectory.base_vel[i]
        dq[WHEEL_JOINT_SLOTS[k]] = float(speed @ rolling) / r
    return dq


def solve_ik(
    trajectory: Trajectory, robot_params: RobotParams, terrain: Terrain, tol: float = 1e-4, max_iter: int = 50
) -> JointTrajectory:
    """Joint positions and velocities that put the wheels on `trajectory`'s contact points."""
    return solve_ik_samples(trajectory.t, vars(trajectory), robot_params, terrain, tol, max_iter)


def solve_ik_samples(
    t: np.ndarray, sample, robot_params: RobotParams, terrain: Terrain, tol: float = 1e-4, max_iter: int = 50
) -> JointTrajectory:
    """`solve_ik` on any increasing time grid `t` [s]: `sample` maps base_pos, base_vel,
    base_euler, base_euler_rate (N, 3), wheel_pos, wheel_vel (N, 4, 3) and contact (N, 4) to
    their values at `t` (a `TOResult.sample`, for one, on the 0.01 s grid)."""
    trajectory = SimpleNamespace(t=np.asarray(t, float), **{k: np.asarray(sample[k]) for k in _SAMPLE_KEYS})
    robot = PinRobot.from_params(robot_params)
    model = robot.model
    n = len(trajectory.t)
    r = robot_params.wheel_radius
    normals = wheel_normals(trajectory.t, trajectory.wheel_pos, trajectory.contact, terrain)
    centres = trajectory.wheel_pos + r * normals
    R = euler_to_matrix(trajectory.base_euler)
    omega_W = euler_rate_to_angular_velocity(trajectory.base_euler, trajectory.base_euler_rate)

    q_joint = np.zeros(16)
    for k, leg in enumerate(LEGS):
        q_joint[4 * k : 4 * k + 3] = robot_params.nominal_leg_angles(leg)
    lo = np.array([robot_params.joint_range(leg, j)[0] for leg in LEGS for j in ("HAA", "HFE", "KFE")])
    hi = np.array([robot_params.joint_range(leg, j)[1] for leg in LEGS for j in ("HAA", "HFE", "KFE")])
    leg_slots = np.array([s for leg in LEGS for s in leg_joint_slots(leg)])

    default = q_joint.copy()
    Q, DQ, residual = np.zeros((n, 16)), np.zeros((n, 16)), np.zeros((n, 4))
    q = pin.neutral(model)
    for i in range(n):
        q[0:3] = trajectory.base_pos[i]
        w, x, y, z = euler_to_quat(trajectory.base_euler[i])
        q[3:7] = (x, y, z, w)
        q[robot.q_joint] = q_joint
        q_joint = _gauss_newton(robot, q, q_joint, centres[i], leg_slots, lo, hi, tol, max_iter)
        if np.linalg.norm(centres[i] - robot.wheel_centres(q), axis=1).max() > 1e-3:
            q_joint = _gauss_newton(robot, q, default.copy(), centres[i], leg_slots, lo, hi, tol, max_iter)
        error = np.linalg.norm(centres[i] - robot.wheel_centres(q), axis=1)
        residual[i] = error
        worst = int(np.argmax(error))
        if error[worst] > 1e-3:
            raise IKError(
                f"wheel {LEGS[worst]} cannot reach its target at t = {trajectory.t[i]:.2f} s: it stays "
                f"{1000 * error[worst]:.1f} mm away (joint limits or leg length); the trajectory is out of reach"
            )
        Q[i] = q_joint
        DQ[i] = _joint_rates(robot, q, trajectory, i, R[i].T @ trajectory.base_vel[i], R[i].T @ omega_W[i], normals[i])
    # wheel angles: the integral of their spin rates (trapezoid)
    dt = np.diff(trajectory.t)
    Q[1:, WHEEL_JOINT_SLOTS] = np.cumsum(
        0.5 * (DQ[1:, WHEEL_JOINT_SLOTS] + DQ[:-1, WHEEL_JOINT_SLOTS]) * dt[:, None], axis=0
    )
    return JointTrajectory(trajectory.t.copy(), Q, DQ, residual)
