"""Rotation helpers for the project's one Euler convention.

Euler angles are (roll, pitch, yaw) [rad] with ``R_WB = Rz(yaw) Ry(pitch) Rx(roll)`` (intrinsic
z-y'-x'', the usual roll-pitch-yaw of ground robots). Quaternions are (w, x, y, z) as in MuJoCo.
All functions accept a leading batch dimension.
"""

from __future__ import annotations

import numpy as np


def euler_to_matrix(euler: np.ndarray) -> np.ndarray:
    """R_WB from (roll, pitch, yaw). Shape (..., 3, 3)."""
    e = np.asarray(euler, dtype=float)
    if e.ndim == 1:  # one rotation (every control tick): the same products on Python floats
        (cr, cp, cy), (sr, sp, sy) = np.cos(e).tolist(), np.sin(e).tolist()
        return np.array(
            [
                [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                [-sp, cp * sr, cp * cr],
            ]
        )
    cr, sr = np.cos(e[..., 0]), np.sin(e[..., 0])
    cp, sp = np.cos(e[..., 1]), np.sin(e[..., 1])
    cy, sy = np.cos(e[..., 2]), np.sin(e[..., 2])
    R = np.empty((*e.shape[:-1], 3, 3))
    R[..., 0, 0] = cy * cp
    R[..., 0, 1] = cy * sp * sr - sy * cr
    R[..., 0, 2] = cy * sp * cr + sy * sr
    R[..., 1, 0] = sy * cp
    R[..., 1, 1] = sy * sp * sr + cy * cr
    R[..., 1, 2] = sy * sp * cr - cy * sr
    R[..., 2, 0] = -sp
    R[..., 2, 1] = cp * sr
    R[..., 2, 2] = cp * cr
    return R


def matrix_to_euler(R: np.ndarray) -> np.ndarray:
    """(roll, pitch, yaw) of R_WB, pitch in [-pi/2, pi/2]. Shape (..., 3)."""
    R = np.asarray(R, dtype=float)
    if R.ndim == 2:  # one rotation: one arctan2 call for both angles
        roll, yaw = np.arctan2(R[[2, 1], [1, 0]], R[[2, 0], [2, 0]]).tolist()
        return np.array([roll, float(np.arcsin(min(max(-R[2, 0], -1.0), 1.0))), yaw])
    roll = np.arctan2(R[..., 2, 1], R[..., 2, 2])
    pitch = np.arcsin(np.clip(-R[..., 2, 0], -1.0, 1.0))
    yaw = np.arctan2(R[..., 1, 0], R[..., 0, 0])
    return np.stack([roll, pitch, yaw], axis=-1)


def quat_to_matrix(quat: np.ndarray) -> np.ndarray:
    """Rotation matrix of unit quaternions (w, x, y, z). Shape (..., 3, 3)."""
    q = np.asarray(quat, dtype=float)
    if q.ndim == 1:  # one rotation (every control tick): the same products on Python floats
        w, x, y, z = q.tolist()
        return np.array(
            [
                [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
            ]
        )
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    R = np.empty((*q.shape[:-1], 3, 3))
    R[..., 0, 0] = 1 - 2 * (y * y + z * z)
    R[..., 0, 1] = 2 * (x * y - w * z)
    R[..., 0, 2] = 2 * (x * z + w * y)
    R[..., 1, 0] = 2 * (x * y + w * z)
    R[..., 1, 1] = 1 - 2 * (x * x + z * z)
    R[..., 1, 2] = 2 * (y * z - w * x)
    R[..., 2, 0] = 2 * (x * z - w * y)
    R[..., 2, 1] = 2 * (y * z + w * x)
    R[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return R


def euler_to_quat(euler: np.ndarray) -> np.ndarray:
    """Quaternion (w, x, y, z) of (roll, pitch, yaw). Shape (..., 4)."""
    e = np.asarray(euler, dtype=float) / 2
    cr, sr = np.cos(e[..., 0]), np.sin(e[..., 0])
    cp, sp = np.cos(e[..., 1]), np.sin(e[..., 1])
    cy, sy = np.cos(e[..., 2]), np.sin(e[..., 2])
    return np.stack(
        [
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        ],
        axis=-1,
    )


def quat_to_euler(quat: np.ndarray) -> np.ndarray:
    """(roll, pitch, yaw) of quaternions (w, x, y, z). Shape (..., 3)."""
    return matrix_to_euler(quat_to_matrix(quat))


def euler_rate_to_angular_velocity(euler: np.ndarray, euler_rate: np.ndarray) -> np.ndarray:
    """World-frame angular velocity omega_W [rad/s] from Euler angles and their rates."""
    e = np.asarray(euler, dtype=float)
    d = np.asarray(euler_rate, dtype=float)
    cp, sp = np.cos(e[..., 1]), np.sin(e[..., 1])
    cy, sy = np.cos(e[..., 2]), np.sin(e[..., 2])
    # omega_W = Rz Ry [droll, 0, 0] + Rz [0, dpitch, 0] + [0, 0, dyaw]
    wx = cy * cp * d[..., 0] - sy * d[..., 1]
    wy = sy * cp * d[..., 0] + cy * d[..., 1]
    wz = -sp * d[..., 0] + d[..., 2]
    return np.stack([wx, wy, wz], axis=-1)


def angular_velocity_to_euler_rate(euler: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """The Euler-angle rates [rad/s] of a world-frame angular velocity `omega` [rad/s] (the
    inverse of `euler_rate_to_angular_velocity`; singular at pitch = +-pi/2)."""
    e = np.asarray(euler, dtype=float)
    w = np.asarray(omega, dtype=float)
    cp, sp = np.cos(e[..., 1]), np.sin(e[..., 1])
    cy, sy = np.cos(e[..., 2]), np.sin(e[..., 2])
    droll = (cy * w[..., 0] + sy * w[..., 1]) / cp
    dpitch = -sy * w[..., 0] + cy * w[..., 1]
    dyaw = w[..., 2] + sp * droll
    return np.stack([droll, dpitch, dyaw], axis=-1)


def wrap_angle(a: np.ndarray) -> np.ndarray:
    """Angles wrapped to [-pi, pi)."""
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi
