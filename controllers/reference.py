"""A Trajectory (and its IK joint trajectory) resampled at the control rate, with the
derivatives a whole-body controller needs.

Between two 50 Hz samples, positions with their stored velocities are joined by cubic Hermite
pieces (so accelerations are defined and velocities match the samples); Euler angles likewise
with their rates; forces are interpolated linearly; contact flags are held (zero-order hold,
as the env's observation does).
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from controllers.wbc import WbcTarget
from planners.ik import JointTrajectory, wheel_normals
from planners.to.splines import hermite
from wl_envs.robot.params import RobotParams
from wl_envs.rotations import euler_rate_to_angular_velocity, euler_to_matrix
from wl_envs.terrain import Terrain
from wl_envs.trajectory import Trajectory

_TARGET_FIELDS = tuple(f.name for f in fields(WbcTarget))  # `ControlReference.target`'s rows, in order


def _hermite_resample(t_src, x, v, t_dst):
    """Cubic Hermite through (x, v) at `t_src`, evaluated at `t_dst` (clipped to the span).
    Returns (pos, vel, acc) with the shapes of x/v but len(t_dst) rows."""
    h = t_src[1] - t_src[0]
    t = np.clip(t_dst, t_src[0], t_src[-1])
    i = np.clip(np.floor((t - t_src[0]) / h + 1e-9).astype(int), 0, len(t_src) - 2)
    s = (t - t_src[i]).reshape(-1, *([1] * (x.ndim - 1)))
    pos, vel, acc = hermite(x[i], v[i], x[i + 1], v[i + 1], h, s)
    past_end = (t_dst >= t_src[-1]).reshape(s.shape)
    acc = np.where(past_end, 0.0, acc)
    vel = np.where(past_end, v[-1], vel)
    return pos, vel, acc


@dataclass
class ControlReference:
    """The reference on the control grid ``t = k dt``, k = 0 .. N-1 (held after the end).

    Attributes (world frame W; legs LF, RF, LH, RH; joints in `JOINT_NAMES` order):
        dt: control period [s].
        base_pos, base_vel, base_acc: Shape (N, 3) [m, m/s, m/s^2].
        base_R: Shape (N, 3, 3): R_WB.
        base_omega, base_alpha: Shape (N, 3): angular velocity and acceleration in W.
        wheel_centre, wheel_centre_vel, wheel_centre_acc: Shape (N, 4, 3).
        normal: Shape (N, 4, 3): the direction from each contact point to its wheel centre
            (`planners.ik.wheel_normals`: the planner's terrain normal in contact, the lift-off
            normal turning into the touch-down normal in a swing).
        wheel_force: Shape (N, 4, 3): contact forces on the robot [N].
        contact: Shape (N, 4) bool.
        joint_pos, joint_vel, joint_acc: Shape (N, 16): the IK's joint trajectory.
    """

    dt: float
    base_pos: np.ndarray
    base_vel: np.ndarray
    base_acc: np.ndarray
    base_R: np.ndarray
    base_omega: np.ndarray
    base_alpha: np.ndarray
    wheel_centre: np.ndarray
    wheel_centre_vel: np.ndarray
    wheel_centre_acc: np.ndarray
    normal: np.ndarray
    wheel_force: np.ndarray
    contact: np.ndarray
    joint_pos: np.ndarray
    joint_vel: np.ndarray
    joint_acc: np.ndarray

    @property
    def n(self) -> int:
        return len(self.base_pos)

    @classmethod
    def from_trajectory(
        cls,
        trajectory: Trajectory,
        joints: JointTrajectory,
        terrain: Terrain,
        params: RobotParams,
        dt: float,
        extra_s: float = 1.0,
    ) -> ControlReference:
        """Resample `trajectory` and `joints` at period `dt` [s], `extra_s` past the end (held)."""
        tr = trajectory
        n = round(tr.duration / dt) + round(extra_s / dt) + 1
        t = np.arange(n) * dt
        base_pos, base_vel, base_acc = _hermite_resample(tr.t, tr.base_pos, tr.base_vel, t)
        euler, euler_rate, _ = _hermite_resample(tr.t, np.unwrap(tr.base_euler, axis=0), tr.base_euler_rate, t)
        omega = euler_rate_to_angular_velocity(euler, euler_rate)
        alpha = np.gradient(omega, dt, axis=0)
        contact_pos, contact_vel, contact_acc = _hermite_resample(tr.t, tr.wheel_pos, tr.wheel_vel, t)
        force = np.stack([np.interp(t, tr.t, tr.wheel_force[:, k // 3, k % 3]) for k in range(12)], axis=-1).reshape(
            n, 4, 3
        )
        idx = np.clip(np.floor(t / (tr.t[1] - tr.t[0]) + 1e-9).astype(int), 0, len(tr.t) - 1)
        contact = tr.contact[idx].astype(bool)
        # the IK's convention: the terrain normal in contact, a blend of the lift-off and the
        # touch-down normals in a swing (the terrain under a swinging wheel does not touch it)
        normal = wheel_normals(t, contact_pos, contact, terrain)
        centre = contact_pos + params.wheel_radius * normal
        q, dq, ddq = _hermite_resample(joints.t, joints.q, joints.dq, t)
        return cls(
            dt=float(dt),
            base_pos=base_pos,
            base_vel=base_vel,
            base_acc=base_acc,
            base_R=euler_to_matrix(euler),
            base_omega=omega,
            base_alpha=alpha,
            wheel_centre=centre,
            wheel_centre_vel=contact_vel,
            wheel_centre_acc=contact_acc,
            normal=normal,
            wheel_force=force,
            contact=contact,
            joint_pos=q,
            joint_vel=dq,
            joint_acc=ddq,
        )

    def index(self, time_s: float) -> int:
        """The grid index of time `time_s` [s] (held at the last sample)."""
        return min(max(round(time_s / self.dt), 0), self.n - 1)

    def indices(self, times_s: np.ndarray) -> np.ndarray:
        """`index` of each of `times_s` (n,) [s], at once (the same rounding: half to even)."""
        return np.clip(np.rint(np.asarray(times_s, float) / self.dt).astype(int), 0, self.n - 1)

    def target(self, k: int) -> WbcTarget:
        """The WBC target at grid index `k` (clipped to the grid); arrays are views. Every
        `WbcTarget` field is the row k of the attribute of the same name."""
        k = min(max(int(k), 0), self.n - 1)
        return WbcTarget(*[getattr(self, name)[k] for name in _TARGET_FIELDS])
