"""An independent feasibility check of a TO solution on a fine time grid.

The NLP enforces its constraints at collocation points only; between them the splines can
violate the dynamics, the terrain or the friction pyramid (the thesis, §3.4 and Fig. A.6, shows a
0.04 s check step accepting a trajectory that a finer one rejects). This module re-evaluates every
constraint family on the sampled solution, written anew in numpy (not through the NLP's casadi
expressions), and reports the largest violation of each:

=================  ========  =================================================================
family             unit      violation
=================  ========  =================================================================
dynamics_linear    m g       |m a - sum f - m g| / (m g)
dynamics_angular   m g 0.3m  |I dw + w x I w - sum (p - c) x f| / (0.3 m g), c = r + R c_B the CoM
terrain            m         |z - h(x, y)| of wheels in contact (the planner's surface)
rolling            m/s       |v . l| of wheels in contact (l: lateral axis of the contact frame)
unilateral         N         max(0, -f . n)
friction           N         max(0, |f_tangential| - mu f . n): the cone itself (the NLP's pyramid
                             is inscribed in it)
traction           N         max(0, |f . t| - tau_max / r)
swing_force        N         |f| of wheels in the air
wheel_clearance    m         depth of a swinging wheel's disc (radius r, in the heading's plane,
                             centre r above the contact point) in the simulated (sharp) terrain
kinematic_range    m         distance outside the box around the nominal contact point
hip_torque         N m       max(0, |moment of f about the HAA / HFE axis| - fraction tau_max)
leg_joint_speed    rad/s     max(0, |q_dot| - limit, |dq / dt| - limit) of the leg joints after IK
wheel_spin         rad/s     max(0, |spin rate| - limit) of the wheels after IK
start, goal        m, rad    base position / Euler-angle error at t = 0 and t = T
=================  ========  =================================================================

The joint speeds are those of `planners.ik.solve_ik_samples` on the checked grid (its rates, from
pinocchio's leg Jacobians at its joint angles, not the NLP's closed form, and its angles' rate
between samples, `planners.ik.joint_speeds`), against the robot's limits themselves (the NLP plans
within `TOConfig.joint_speed_fraction` of them); a sample out of reach reports them as infinite.
"""

from __future__ import annotations

import numpy as np

from planners.ik import IKError, joint_speeds, solve_ik_samples
from wl_envs.constants import GRAVITY_W, STANDARD_GRAVITY
from wl_envs.robot.params import LEGS
from wl_envs.rotations import euler_rate_to_angular_velocity, euler_to_matrix

DEFAULT_TOLERANCES = {
    "dynamics_linear": 0.08,
    "dynamics_angular": 0.1,
    "terrain": 0.003,
    "rolling": 0.05,
    "unilateral": 1.0,
    "friction": 2.0,
    "traction": 2.0,
    "swing_force": 1e-9,
    "wheel_clearance": 0.002,
    "kinematic_range": 0.03,
    "hip_torque": 8.0,  # N m over the planned bound (0.9 tau_max): still within the real limit
    "leg_joint_speed": 0.0,  # rad/s over the real limit (the plan keeps 10 % off it at its points)
    "wheel_spin": 0.0,
    "start_pos": 1e-3,
    "start_euler": 1e-3,
    "goal_pos": 1e-3,
    "goal_euler": 1e-3,
}
"""Tolerances the tests hold the solutions to on the 0.01 s grid (see `feasibility_report`)."""


def angular_acceleration(euler, rate, acc):
    """World angular acceleration d/dt (E(theta) theta_dot) [rad/s^2]. Shape (N, 3)."""
    p, y = euler[:, 1], euler[:, 2]
    dr, dp, dy = rate[:, 0], rate[:, 1], rate[:, 2]
    cp, sp, cy, sy = np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    e_acc = euler_rate_to_angular_velocity(euler, acc)
    dcol0 = np.stack([-sy * dy * cp - cy * sp * dp, cy * dy * cp - sy * sp * dp, -cp * dp], -1)
    dcol1 = np.stack([-cy * dy, -sy * dy, np.zeros_like(dy)], -1)
    return e_acc + dcol0 * dr[:, None] + dcol1 * dp[:, None]


def check(
    sample: dict,
    terrain,
    robot,
    mass: float,
    inertia: np.ndarray,
    mu: float,
    start,
    goal,
    box,
    hip_torque_limit: float | None = None,
    speeds: bool = False,
    com_B=(0.0, 0.0, 0.0),
) -> dict[str, float]:
    """Largest violation of each family (see the module table) over the sampled times.

    Args:
        sample: arrays at the check times: base_pos, base_vel, base_acc, base_euler,
            base_euler_rate, base_euler_acc (N, 3); wheel_pos, wheel_vel, wheel_force (N, 4, 3);
            contact (N, 4) bool.
        start, goal: ((x, y, z), (roll, pitch, yaw)) of the base at t = 0 and t = T.
        box: (low, high) corners of the kinematic box around the nominal contact point, base frame [m].
        hip_torque_limit: the bound of the hip_torque family [N m] (None: not checked).
        speeds: check the joint speeds after IK (leg_joint_speed, wheel_spin); `sample` may then
            hold its times under "t" (they only integrate the wheel angles).
        com_B: the CoM's offset from the base origin, base axes [m] (the moments are about it).
    """
    R = euler_to_matrix(sample["base_euler"])
    out = _dynamics(sample, R, mass, inertia, np.asarray(com_B, dtype=float))
    out |= _contact(sample, terrain, robot, mu)
    out["wheel_clearance"] = _wheel_clearance(sample, terrain, robot)
    out["kinematic_range"] = _kinematic_range(sample, R, robot, box)
    if hip_torque_limit is not None:
        out["hip_torque"] = _hip_torque(sample, R, robot, hip_torque_limit)
    r, eul = sample["base_pos"], sample["base_euler"]
    if speeds:
        t = sample.get("t", np.arange(len(r), dtype=float))
        try:
            top = joint_speeds(solve_ik_samples(t, sample, robot, terrain), robot)
            out["leg_joint_speed"], out["wheel_spin"] = top["leg_over"], top["wheel_over"]
        except IKError:
            out["leg_joint_speed"] = out["wheel_spin"] = float("inf")
    out["start_pos"] = float(np.linalg.norm(r[0] - start[0]))
    out["start_euler"] = float(np.abs(eul[0] - start[1]).max())
    out["goal_pos"] = float(np.linalg.norm(r[-1] - goal[0]))
    out["goal_euler"] = float(np.abs(eul[-1] - goal[1]).max())
    return out


def _worst(values: np.ndarray, mask: np.ndarray) -> float:
    return float(np.max(np.where(mask, values, 0.0), initial=0.0))


def _dynamics(sample: dict, R: np.ndarray, mass: float, inertia: np.ndarray, com_B: np.ndarray) -> dict[str, float]:
    """Single-rigid-body residuals: linear over m g, angular (about the CoM r + R c_B) over 0.3 m g [m]."""
    r, acc = sample["base_pos"], sample["base_acc"]
    eul, rate, eacc = sample["base_euler"], sample["base_euler_rate"], sample["base_euler_acc"]
    p, f = sample["wheel_pos"], sample["wheel_force"]
    omega = euler_rate_to_angular_velocity(eul, rate)
    domega = angular_acceleration(eul, rate, eacc)
    I_W = R @ inertia @ np.swapaxes(R, 1, 2)
    linear = mass * acc - f.sum(axis=1) - mass * GRAVITY_W
    com = r + np.einsum("nij,j->ni", R, com_B)
    torque = np.cross(p - com[:, None, :], f).sum(axis=1)
    Iw = np.einsum("nij,nj->ni", I_W, omega)
    angular = np.einsum("nij,nj->ni", I_W, domega) + np.cross(omega, Iw) - torque
    mg = mass * STANDARD_GRAVITY
    return {
        "dynamics_linear": float(np.abs(linear).max() / mg),
        "dynamics_angular": float(np.abs(angular).max() / (0.3 * mg)),
    }


def _contact(sample: dict, terrain, robot, mu: float) -> dict[str, float]:
    """Terrain, rolling, unilateral, friction and traction in contact [m, m/s, N]; force in swing [N]."""
    p, v, f, contact = sample["wheel_pos"], sample["wheel_vel"], sample["wheel_force"], sample["contact"]
    n = terrain.normal_smooth(p[..., 0], p[..., 1])
    yaw = sample["base_euler"][:, 2]
    heading = np.stack([np.cos(yaw), np.sin(yaw), np.zeros_like(yaw)], -1)[:, None, :]
    lateral = np.cross(n, heading)
    lateral /= np.linalg.norm(lateral, axis=-1, keepdims=True)
    rolling_dir = np.cross(lateral, n)
    fn = np.einsum("nkj,nkj->nk", f, n)
    ft = np.einsum("nkj,nkj->nk", f, rolling_dir)
    fl = np.einsum("nkj,nkj->nk", f, lateral)
    h = np.asarray(terrain.height_smooth(p[..., 0], p[..., 1]))
    return {
        "terrain": _worst(np.abs(p[..., 2] - h), contact),
        "rolling": _worst(np.abs(np.einsum("nkj,nkj->nk", v, lateral)), contact),
        "unilateral": _worst(np.maximum(-fn, 0.0), contact),
        "friction": _worst(np.maximum(np.hypot(ft, fl) - mu * fn, 0.0), contact),
        "traction": _worst(np.maximum(np.abs(ft) - robot.max_traction_force, 0.0), contact),
        "swing_force": _worst(np.linalg.norm(f, axis=-1), ~contact),
    }


def wheel_disc_depth(wheel_pos: np.ndarray, yaw: np.ndarray, terrain, radius: float, points: int = 41) -> np.ndarray:
    """How deep each wheel's disc reaches into the terrain's simulated surface `terrain.height` [m]
    (<= 0: clear). The disc has radius `radius`, lies in the vertical plane of the heading
    (cos yaw, sin yaw, 0) and touches `wheel_pos` (N, 4, 3) with its lowest point; its lower rim is
    sampled at `points` points (a heightfield meets the lower rim first). Shape (N, 4)."""
    d = np.linspace(-radius, radius, points)
    rim = radius - np.sqrt(radius**2 - d**2)  # rim height over the bottom point
    heading = np.stack([np.cos(yaw), np.sin(yaw)], -1)[:, None, None, :]  # (N, 1, 1, 2)
    at = wheel_pos[..., None, :2] + d[None, None, :, None] * heading  # (N, 4, P, 2)
    ground = np.asarray(terrain.height(at[..., 0], at[..., 1]), dtype=float)
    return (ground - (wheel_pos[..., 2:3] + rim)).max(axis=-1)


def _wheel_clearance(sample: dict, terrain, robot) -> float:
    """Depth of the swinging wheels' discs in the simulated terrain (`wheel_disc_depth`) [m]."""
    depth = wheel_disc_depth(sample["wheel_pos"], sample["base_euler"][:, 2], terrain, robot.wheel_radius)
    return _worst(np.maximum(depth, 0.0), ~sample["contact"])


def _kinematic_range(sample: dict, R: np.ndarray, robot, box) -> float:
    """How far the contact points leave their boxes around the nominal ones, base frame [m]."""
    r, p = sample["base_pos"], sample["wheel_pos"]
    nominal = np.array([robot.nominal_wheel_centre_B(leg) - [0, 0, robot.wheel_radius] for leg in LEGS])
    rel_B = np.einsum("nji,nkj->nki", R, p - r[:, None, :]) - nominal[None]
    low, high = np.asarray(box[0]), np.asarray(box[1])
    return float(np.maximum(np.maximum(low - rel_B, rel_B - high), 0.0).max())


def _hip_torque(sample: dict, R: np.ndarray, robot, limit: float) -> float:
    """The HAA / HFE torques' excess over `limit` in contact (massless legs) [N m]."""
    r, p, f, contact = sample["base_pos"], sample["wheel_pos"], sample["wheel_force"], sample["contact"]
    worst_tau = 0.0
    for k, leg in enumerate(LEGS):
        for axis, origin in zip((0, 1), robot.hip_joints_B(leg), strict=True):
            joint = r + np.einsum("nij,j->ni", R, origin)
            moment = np.einsum("ni,ni->n", R[:, :, axis], np.cross(p[:, k] - joint, f[:, k]))
            worst_tau = max(worst_tau, _worst(np.abs(moment) - limit, contact[:, k]))
    return worst_tau


def feasibility_report(
    result, dt: float = 0.01, t0: float = 0.0, start=None, speeds: bool | None = None
) -> dict[str, float]:
    """`check` of a `TOResult` on a grid of step `dt` [s] (0.01 s by default) from `t0` [s] to
    its end; `start` ((x, y, z), (roll, pitch, yaw)): the base pose expected at `t0` (default: the
    scenario's start pose); `speeds`: check the joint speeds after IK (default: where the TO
    bounds them; the IK is most of the check's time, 0.3 s of a cold trot plan)."""
    nlp = result.nlp
    n = max(1, round((nlp.T - t0) / dt))
    times = np.linspace(t0, nlp.T, n + 1)
    sample = result.sample(times)
    sample["t"] = times
    scenario = nlp.scenario
    return check(
        sample,
        nlp.terrain,
        nlp.robot,
        nlp.mass,
        nlp.inertia,
        nlp.mu,
        scenario.start_pose(nlp.robot) if start is None else start,
        scenario.goal_pose(nlp.robot),
        (nlp.config.box_low, nlp.config.box_high),
        nlp.config.hip_torque_fraction * nlp.robot.leg_torque_limit if "hip_torque" in nlp.config.constraints else None,
        speeds=("joint_speed" in nlp.config.constraints) if speeds is None else speeds,
        com_B=nlp.com_B,
    )


def failures(report: dict[str, float], tolerances: dict[str, float] | None = None) -> dict[str, tuple[float, float]]:
    """The families over their tolerance: {family: (violation, tolerance)} (NaN counts as over)."""
    tol = DEFAULT_TOLERANCES if tolerances is None else tolerances
    return {k: (report[k], tol[k]) for k in tol if k in report and not report[k] <= tol[k]}


def passes(report: dict[str, float], tolerances: dict[str, float] | None = None) -> bool:
    """True when every family's violation is within its tolerance."""
    return not failures(report, tolerances)
