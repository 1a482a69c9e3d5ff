"""The tracking metric: one function scores every controller in this project.

The thesis's tracking error (Table 3.1) is the mean, over the reference's duration, of the
Euclidean distance between desired and measured base position, sampled on the reference's 50 Hz
grid. A rollout that ends early (a fall) is scored over the whole duration with its last measured
state held, so falling early cannot lower the error; `coverage` tells how much was measured.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from wl_envs.rotations import euler_to_matrix
from wl_envs.terrain import Terrain
from wl_envs.trajectory import Trajectory


@dataclass
class RolloutLog:
    """Measured motion of one episode, one row per control step.

    Attributes:
        t: Shape (N,): time since the episode start [s].
        base_pos: Shape (N, 3): base position, world frame [m].
        base_euler: Shape (N, 3): base roll, pitch, yaw [rad].
        wheel_centre: Shape (N, 4, 3): wheel centres, world frame [m].
        wheel_force: Shape (N, 4, 3): measured contact force on each wheel, world frame [N].
    """

    t: np.ndarray
    base_pos: np.ndarray
    base_euler: np.ndarray
    wheel_centre: np.ndarray
    wheel_force: np.ndarray

    def wheel_contact_points(self, terrain: Terrain, wheel_radius: float) -> np.ndarray:
        """Measured contact points: centre minus r times the terrain normal below it. Shape (N, 4, 3)."""
        c = self.wheel_centre
        n = terrain.normal(c[..., 0], c[..., 1])
        return c - wheel_radius * n


@dataclass(frozen=True)
class TrackingErrors:
    """Mean errors of a rollout against its reference.

    Attributes:
        position_m: mean Euclidean base position error [m] (the thesis's Table 3.1 number).
        orientation_rad: mean geodesic base orientation error [rad].
        wheel_m: mean Euclidean wheel contact-point error over wheels and samples [m].
        max_position_m: largest base position error on the grid [m].
        coverage: fraction of the reference's duration the rollout measured (1.0 = complete).
    """

    position_m: float
    orientation_rad: float
    wheel_m: float
    max_position_m: float
    coverage: float


def _resample(t_src: np.ndarray, values: np.ndarray, t_dst: np.ndarray) -> np.ndarray:
    flat = values.reshape(len(t_src), -1)
    t_clip = np.clip(t_dst, t_src[0], t_src[-1])  # holds the last measured value past the end
    out = np.stack([np.interp(t_clip, t_src, flat[:, k]) for k in range(flat.shape[1])], axis=-1)
    return out.reshape(len(t_dst), *values.shape[1:])


def tracking_errors(reference: Trajectory, log: RolloutLog, terrain: Terrain, wheel_radius: float) -> TrackingErrors:
    """Score a rollout against its reference on the reference's 50 Hz grid."""
    if len(log.t) < 1:
        raise ValueError("the rollout log is empty: step the env at least once before scoring it")
    grid = reference.t
    pos = _resample(log.t, log.base_pos, grid)
    d_pos = np.linalg.norm(pos - reference.base_pos, axis=-1)

    euler = _resample(log.t, np.unwrap(log.base_euler, axis=0), grid)
    R_meas, R_des = euler_to_matrix(euler), euler_to_matrix(reference.base_euler)
    R_err = np.einsum("nji,njk->nik", R_des, R_meas)
    cos = np.clip((np.trace(R_err, axis1=1, axis2=2) - 1) / 2, -1.0, 1.0)
    d_ori = np.arccos(cos)

    wheels = _resample(log.t, log.wheel_contact_points(terrain, wheel_radius), grid)
    d_wheel = np.linalg.norm(wheels - reference.wheel_pos, axis=-1)
    coverage = float(min(1.0, (log.t[-1] - log.t[0]) / reference.duration)) if reference.duration > 0 else 1.0
    return TrackingErrors(
        position_m=float(d_pos.mean()),
        orientation_rad=float(d_ori.mean()),
        wheel_m=float(d_wheel.mean()),
        max_position_m=float(d_pos.max()),
        coverage=coverage,
    )
