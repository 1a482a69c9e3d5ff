"""The env's observation: its layout, its encoding from the simulation state and the reference,
and its decoding back into the state a model-based controller needs.

Layout (`OBSERVATION_PARTS`, float32, 60 entries): ``height`` (1) base height over the terrain
[m]; ``quat`` (4) base orientation (w, x, y, z); ``lin_vel`` (3) and ``ang_vel`` (3) base
velocity in the base frame [m/s, rad/s]; ``q_legs`` (12) and ``dq_legs`` (12) leg joint
positions and velocities [rad, rad/s]; ``wheel_speed`` (4) [rad/s]; ``preview`` (16): for each
of `PREVIEW_S` ahead, the desired base position relative to the measured one in the
yaw-aligned frame (3) [m] and the yaw error (1) [rad]; ``ref_contact`` (4) the reference's
contact flags now; ``phase`` (1) time / duration.

`WheeledLeggedEnv` encodes with `ObservationMap.encode` at every step; controllers decode with
`ObservationMap.decode` (through ``env.decode_observation``), so observation noise applied by a
wrapper reaches a model-based controller as it reaches a learned policy.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from wl_envs.robot.indices import LEG_JOINT_SLOTS, WHEEL_JOINT_SLOTS, MjIndex
from wl_envs.rotations import quat_to_matrix
from wl_envs.terrain import Terrain

PREVIEW_S = (0.0, 0.1, 0.2, 0.3)
"""How far ahead the reference is previewed [s]."""
OBSERVATION_PARTS = {
    "height": 1,
    "quat": 4,
    "lin_vel": 3,
    "ang_vel": 3,
    "q_legs": len(LEG_JOINT_SLOTS),
    "dq_legs": len(LEG_JOINT_SLOTS),
    "wheel_speed": len(WHEEL_JOINT_SLOTS),
    "preview": 4 * len(PREVIEW_S),
    "ref_contact": len(WHEEL_JOINT_SLOTS),
    "phase": 1,
}
"""The observation's parts and their sizes, in order."""
_TAU = 2 * math.pi


def observation_slices() -> dict[str, slice]:
    """Where each part of `OBSERVATION_PARTS` sits in the observation."""
    out, start = {}, 0
    for name, size in OBSERVATION_PARTS.items():
        out[name] = slice(start, start + size)
        start += size
    return out


class ObservationMap:
    """Encoder and decoder of the observation of one env.

    Args:
        model: the env's MuJoCo model.  index: its `MjIndex`.
        terrain: what the base height is measured over (the controllers' terrain).
        control_dt: the control period [s].  duration: the reference's [s].
        max_episode_steps: control steps of the reference; the phase saturates there.
        ref_pos: Shape (n, 3): the reference base position at every control step [m], n at
            least ``max_episode_steps + 1 +`` the last preview step.
        ref_yaw: Shape (n,): the reference yaw (unwrapped) [rad].
        ref_contact: Shape (n, 4): the reference's contact flags (0.0 / 1.0).
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        index: MjIndex,
        terrain: Terrain,
        control_dt: float,
        duration: float,
        max_episode_steps: int,
        ref_pos: np.ndarray,
        ref_yaw: np.ndarray,
        ref_contact: np.ndarray,
    ):
        self.slices = observation_slices()
        self.size = sum(OBSERVATION_PARTS.values())
        self.index, self.terrain = index, terrain
        self.nq, self.nv = model.nq, model.nv
        self.control_dt, self.duration, self.max_episode_steps = control_dt, duration, max_episode_steps
        self._ref_pos = ref_pos
        self._ref_contact_list = np.asarray(ref_contact, dtype=float).tolist()
        steps = np.array([round(s / control_dt) for s in PREVIEW_S])
        k = np.minimum(np.arange(max_episode_steps + 1)[:, None] + steps[None, :], len(ref_pos) - 1)
        self._ref_preview = np.concatenate([ref_pos[k], ref_yaw[k][..., None]], axis=-1).tolist()
        self.preview_steps = steps
        self._qpos_legs = index.qpos_joint[LEG_JOINT_SLOTS]
        self._qvel_legs = index.qvel_joint[LEG_JOINT_SLOTS]
        self._qvel_wheels = index.qvel_joint[WHEEL_JOINT_SLOTS]
        self._joint_gather = np.concatenate([self._qpos_legs, self.nq + self._qvel_legs, self.nq + self._qvel_wheels])
        sl = self.slices
        self._obs = np.zeros(self.size, dtype=np.float32)
        self._head = self._obs[: sl["q_legs"].start]
        self._joints = self._obs[sl["q_legs"].start : sl["wheel_speed"].stop]
        self._tail = self._obs[sl["preview"].start :]

    def encode(self, data: mujoco.MjData, k: int) -> np.ndarray:
        """The observation of `data` at control step k (k <= max_episode_steps). Written with
        Python floats where numpy's per-call overhead on 3- and 4-vectors would dominate: this
        runs at up to 400 Hz."""
        qpos, qvel = data.qpos, data.qvel
        r, rv = self.index.qpos_root, self.index.qvel_root
        x, y, z, qw, qx, qy, qz = qpos[r : r + 7].tolist()
        vx, vy, vz, wx, wy, wz = qvel[rv : rv + 6].tolist()
        # v_B = R_WB^T v_W with R_WB from the unit quaternion (w, x, y, z)
        xx, yy, zz, xy, xz, yz, wx_, wy_, wz_ = (
            qx * qx,
            qy * qy,
            qz * qz,
            qx * qy,
            qx * qz,
            qy * qz,
            qw * qx,
            qw * qy,
            qw * qz,
        )
        bx = (1 - 2 * (yy + zz)) * vx + 2 * (xy + wz_) * vy + 2 * (xz - wy_) * vz
        by = 2 * (xy - wz_) * vx + (1 - 2 * (xx + zz)) * vy + 2 * (yz + wx_) * vz
        bz = 2 * (xz + wy_) * vx + 2 * (yz - wx_) * vy + (1 - 2 * (xx + yy)) * vz
        self._head[:] = (z - self.terrain.height_at(x, y), qw, qx, qy, qz, bx, by, bz, wx, wy, wz)
        self._joints[:] = np.concatenate((qpos, qvel))[self._joint_gather]
        yaw = math.atan2(2 * (wz_ + xy), 1 - 2 * (yy + zz))
        c, s = math.cos(yaw), math.sin(yaw)
        tail = []
        for rx, ry, rz, ryaw in self._ref_preview[k]:
            dx, dy = rx - x, ry - y
            tail += (c * dx + s * dy, c * dy - s * dx, rz - z, (ryaw - yaw + math.pi) % _TAU - math.pi)
        tail += self._ref_contact_list[k]
        tail.append(k * self.control_dt / self.duration)
        self._tail[:] = tail
        return self._obs.copy()

    def decode(self, obs: np.ndarray) -> tuple[int, np.ndarray, np.ndarray]:
        """The control step and MuJoCo state an observation encodes: ``(k, qpos, qvel)``.

        The inverse of `encode` for everything a model-based controller needs: the base pose
        (position from the preview's first entry and the reference, orientation from ``quat``),
        the base velocity (``lin_vel`` rotated to the world frame, ``ang_vel`` as is), leg joint
        positions and velocities, and the wheel spin rates. Wheel *angles* are not observed and
        come back as zero (the wheels are axisymmetric: no dynamics depend on them). Exact up to
        the observation's float32 rounding.
        """
        o = np.asarray(obs, dtype=np.float64)
        if o.shape != (self.size,):
            raise ValueError(f"observation must have shape {(self.size,)}, got {o.shape}")
        sl = self.slices
        k = min(max(round(float(o[sl["phase"]][0]) * self.duration / self.control_dt), 0), self.max_episode_steps)
        quat = o[sl["quat"]]
        quat = quat / math.sqrt(quat @ quat)  # np.linalg.norm's own arithmetic, without its checks
        w, x, y, z = quat
        yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
        c, s = math.cos(yaw), math.sin(yaw)
        p0, p1, p2, _ = o[sl["preview"]][:4]
        rx, ry, rz = self._ref_pos[k]
        qpos = np.zeros(self.nq)
        qvel = np.zeros(self.nv)
        r, rv = self.index.qpos_root, self.index.qvel_root
        qpos[r : r + 3] = (rx - (c * p0 - s * p1), ry - (s * p0 + c * p1), rz - p2)
        qpos[r + 3 : r + 7] = quat
        qpos[self._qpos_legs] = o[sl["q_legs"]]
        qvel[rv : rv + 3] = quat_to_matrix(quat) @ o[sl["lin_vel"]]
        qvel[rv + 3 : rv + 6] = o[sl["ang_vel"]]
        qvel[self._qvel_legs] = o[sl["dq_legs"]]
        qvel[self._qvel_wheels] = o[sl["wheel_speed"]]
        return k, qpos, qvel
