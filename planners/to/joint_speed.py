"""Joint speeds of a motion planned in Cartesian terms: the leg joints' rates from the wheel
centre's velocity relative to its hip, in closed form (numpy values or casadi symbols alike), and
the wheels' spin.

Leg kinematics (`wl_envs.robot.params`; the LF leg, the others mirrored by `leg_signs`): the HAA
joint turns about the base's x axis at `hip_joints_B`'s first origin; in its frame the HFE joint
sits at (x0, y0, z0) = `hfe_offset`, the thigh (l1) and shank (l2) swing in the plane y = y0, and
the wheel centre is `wheel_offset_y` further out, so it lies at (x0 + xs, d, z0 + zs) with
d = y0 + `wheel_offset_y` and (xs, zs) the planar two-link chain's end.

Let c be the wheel centre relative to the HAA origin and v its velocity, both in the base frame
(the base's own motion taken out: v = R^T (p_dot - r_dot) - omega_B x R^T (p - r)), mirrored to
the LF leg (x times sx, y times sy: the rates change sign, not size). Then, with
rho^2 = cy^2 + cz^2 and zh = -sqrt(rho^2 - d^2) (the wheel hangs below the HAA axis),

- HAA: c = Rx(alpha) (x0 + xs, d, zh), so alpha_dot = -(Rx(-alpha) v)_y / zh
  = -(d (cy vy + cz vz) + zh (cz vy - cy vz)) / (rho^2 zh);
- KFE: L^2 = xs^2 + zs^2 = l1^2 + l2^2 + 2 l1 l2 cos(theta2), so
  theta2_dot = L L_dot / K with L L_dot = xs vx + zs zh_dot (zh_dot = (cy vy + cz vz) / zh) and
  K = l1 l2 |sin theta2| = sqrt((l1 l2)^2 - ((L^2 - l1^2 - l2^2) / 2)^2) (the knee bends one way);
- HFE: the wheel's direction from the HFE joint psi = theta1 + gamma(theta2), so
  theta1_dot = (vx zs - xs zh_dot) / L^2 - (L^2 - l1^2 + l2^2) / (2 L^2) theta2_dot.

These are J_leg^-1 v exactly (the leg's 3x3 Jacobian, as `planners.ik` inverts it), wherever the
leg is not stretched straight (K > 0) and the wheel is below its HAA axis; the tests compare them
with pinocchio's at configurations across the kinematic box.

Why not a Cartesian speed bound: |q_dot_j| <= |row_j(J^-1)| |v| (Cauchy-Schwarz, tight for v
along the row), so |v| <= limit / max over the kinematic box of max_j |row_j(J^-1)| guarantees
every joint speed. But the knee's row grows as the leg stretches (L / K): sampled on a 7 x 7 x 7
grid of the box (`TOConfig.box_low/high`, pinocchio Jacobians at the IK's joint angles) the
largest row is 26 rad/m (KFE, at the low outer corners), so the bound is 7.5 / 26 = 0.28 m/s, and 0.11 m/s
on the box widened by the fine-grid check's 3 cm tolerance. It holds for every direction at the
worst configuration, so it is conservative by the factor |row_j| / (the row's value at the plan's
configuration, along its velocity): about 4 for a vertical swing from the nominal posture, where
the knee needs 6.1 rad/s per m/s. A 5 cm swing lift in 0.1 s needs 0.75 m/s, so it would forbid
the gaits' swings. The closed form bounds the joints at the configuration the plan is in instead
(exact, not conservative; the margin is `TOConfig.joint_speed_fraction`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from wl_envs.robot.params import RobotParams, leg_signs

EPS = 1e-8  # [m^2, m^4] floor under the squares whose roots are taken (a far-off iterate stays finite)


@dataclass(frozen=True)
class LegGeometry:
    """What the closed form needs of one leg (see the module docstring). Lengths in m."""

    haa_B: np.ndarray
    signs: tuple[float, float]
    x0: float
    z0: float
    d: float
    l1: float
    l2: float


def leg_geometry(robot: RobotParams, leg: str) -> LegGeometry:
    haa_B, _ = robot.hip_joints_B(leg)
    x0, y0, z0 = robot.hfe_offset
    return LegGeometry(haa_B, leg_signs(leg), x0, z0, y0 + robot.wheel_offset_y, robot.thigh_length, robot.shank_length)


def leg_joint_rates(c, v, geom: LegGeometry, sqrt=np.sqrt, fmax=np.maximum):
    """(HAA, HFE, KFE) rates [rad/s] of a leg: J_leg^-1 v (the leg's own signs; computed on the
    LF mirror image, whose HAA rate is the leg's times sy and whose HFE and KFE rates are its times sx).

    Args:
        c: the wheel centre minus the HAA origin, base frame [m] (numpy (..., 3) or a casadi 3-vector).
        v: its velocity relative to the base, base frame [m/s] (same shape).
        geom: `leg_geometry(robot, leg)`.
        sqrt, fmax: numpy's (default) or casadi's (``ca.sqrt, ca.fmax``).
    """
    sx, sy = geom.signs
    (cx, cy, cz), (vx, vy, vz) = _components(c), _components(v)
    cx, cy, vx, vy = sx * cx, sy * cy, sx * vx, sy * vy
    l1, l2, d = geom.l1, geom.l2, geom.d
    xs = cx - geom.x0
    rho2 = cy * cy + cz * cz
    zh = -sqrt(fmax(rho2 - d * d, EPS))
    radial = cy * vy + cz * vz  # rho rho_dot
    zh_dot = radial / zh
    zs = zh - geom.z0
    L2 = xs * xs + zs * zs
    K = sqrt(fmax((l1 * l2) ** 2 - (0.5 * (L2 - l1 * l1 - l2 * l2)) ** 2, EPS))
    kfe = (xs * vx + zs * zh_dot) / K
    haa = -(d * radial + zh * (cz * vy - cy * vz)) / (fmax(rho2, EPS) * zh)
    hfe = (vx * zs - xs * zh_dot) / fmax(L2, EPS) - (L2 - l1 * l1 + l2 * l2) / (2 * fmax(L2, EPS)) * kfe
    return sy * haa, sx * hfe, sx * kfe


def _components(a):
    return (a[..., 0], a[..., 1], a[..., 2]) if isinstance(a, np.ndarray) else (a[0], a[1], a[2])
