"""The WBC's tasks and constraints, one object each (`controllers.qp_terms`' contracts).

Variables: block ``qdd`` (nv joint accelerations, pinocchio's velocity convention) and block
``f`` (3 per wheel: the contact forces on the robot, world frame [N], wheels in `LEGS` order).
Every term reads the tick's `WbcState` (and the `WbcTarget`) and returns an `Objective`, a
`Constraint` or `Bounds`; `WholeBodyController` lists them and `controllers.qp_terms.assemble`
stacks them.

Tasks are weighted least squares on accelerations, ``w/2 |J qdd - b|^2`` with
``b = a_desired - J_dot v``: H = w J'J, c = -w J'b. Desired accelerations are PD on the target
plus its feed-forward. Weights are relative and dimensionless (`WbcConfig`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from controllers.qp import INF
from controllers.qp_terms import Bounds, Constraint, Objective, friction_polygon


@dataclass
class WbcState:
    """The robot at one tick, as the terms read it (world-aligned frames, qdd = 0 drifts).

    Attributes:
        q, v: Shape (nq,), (nv,): pinocchio's configuration and velocity.
        M: Shape (nv, nv) mass matrix.  h: Shape (nv,): bias forces plus joint damping [N, N m].
        base_J: Shape (6, nv): base frame Jacobian (linear rows first).
        base_drift, base_vel: the base's classical acceleration at qdd = 0 and its velocity
            (`pin.Motion`).  base_pose: `pin.SE3`, R_WB and the base position [m].
        wheel_centre, normal: Shape (n_wheels, 3): wheel centres [m], terrain normals there.
        clearance: Shape (n_wheels,): wheel height over the terrain along the normal [m].
        contact: Shape (n_wheels,) bool: the contact state used (`effective_contact`).
        wheel_J: Shape (n_wheels, 6, nv): each wheel body's frame Jacobian.
        wheel_drift: per wheel, its classical acceleration at qdd = 0 (`pin.Motion`).
        wheel_vel: per wheel, its velocity (`pin.Motion`), None for wheels in contact.
        contact_J: Shape (3 n_wheels, nv): Jacobian of each wheel's contact point (the wheel
            body's point ``r_c = -r_eff n`` from its centre, spin included).
        contact_drift: Shape (3 n_wheels,): that point's acceleration at qdd = 0 with r_c held
            fixed in the world, ``a_centre + alpha x r_c``.
    """

    q: np.ndarray
    v: np.ndarray
    M: np.ndarray
    h: np.ndarray
    base_J: np.ndarray
    base_drift: pin.Motion
    base_vel: pin.Motion
    base_pose: pin.SE3
    wheel_centre: np.ndarray
    normal: np.ndarray
    clearance: np.ndarray
    contact: np.ndarray
    wheel_J: np.ndarray
    wheel_drift: list
    wheel_vel: list
    contact_J: np.ndarray
    contact_drift: np.ndarray


def _least_squares(J: np.ndarray, b: np.ndarray, w: float) -> Objective:
    return Objective("qdd", w * (J.T @ J), -(w * (J.T @ b)))


# -- tasks -------------------------------------------------------------------------------------
class BasePositionTask:
    """Base linear acceleration: PD on the target position [1/s^2, 1/s] plus its acceleration."""

    def __init__(self, kp: float, kd: float, weight: float):
        self.kp, self.kd, self.weight = kp, kd, weight

    def compute(self, s: WbcState, target) -> Objective:
        a = (
            target.base_acc
            + self.kp * (target.base_pos - s.base_pose.translation)
            + self.kd * (target.base_vel - s.base_vel.linear)
        )
        return _least_squares(s.base_J[:3], a - s.base_drift.linear, self.weight)


class BaseOrientationTask:
    """Base angular acceleration: PD on the orientation error log(R_target R^T) [rad] plus the
    target's angular acceleration."""

    def __init__(self, kp: float, kd: float, weight: float):
        self.kp, self.kd, self.weight = kp, kd, weight

    def compute(self, s: WbcState, target) -> Objective:
        rot_err = pin.log3(target.base_R @ s.base_pose.rotation.T)
        a = target.base_alpha + self.kp * rot_err + self.kd * (target.base_omega - s.base_vel.angular)
        return _least_squares(s.base_J[3:], a - s.base_drift.angular, self.weight)


class SwingWheelTask:
    """Wheel `wheel`'s centre acceleration while it is in the air (PD + feed-forward); nothing
    while it is in contact."""

    def __init__(self, wheel: int, kp: float, kd: float, weight: float):
        self.wheel, self.kp, self.kd, self.weight = wheel, kp, kd, weight

    def compute(self, s: WbcState, target) -> Objective | None:
        k = self.wheel
        if s.contact[k]:
            return None
        a = (
            target.wheel_centre_acc[k]
            + self.kp * (target.wheel_centre[k] - s.wheel_centre[k])
            + self.kd * (target.wheel_centre_vel[k] - s.wheel_vel[k].linear)
        )
        return _least_squares(s.wheel_J[k][:3], a - s.wheel_drift[k].linear, self.weight)


class PostureTask:
    """Leg joint accelerations: PD on the target joint angles (the IK's) plus their acceleration.

    `slots`: the leg joints' positions among the actuated joints; `q_idx`, `v_idx`: their
    indices in q and v (= their columns in ``qdd``).
    """

    def __init__(self, slots: np.ndarray, q_idx: np.ndarray, v_idx: np.ndarray, kp: float, kd: float, weight: float):
        self.slots, self.q_idx, self.v_idx = slots, q_idx, v_idx
        self.kp, self.kd, self.weight = kp, kd, weight

    def compute(self, s: WbcState, target) -> Objective:
        sl = self.slots
        a = (
            target.joint_acc[sl]
            + self.kp * (target.joint_pos[sl] - s.q[self.q_idx])
            + self.kd * (target.joint_vel[sl] - s.v[self.v_idx])
        )
        return Objective("qdd", self.weight, -(self.weight * a), self.v_idx)


class WheelSpinTask:
    """Wheel spin accelerations: the target's plus damping of the spin-rate error [1/s]."""

    def __init__(self, slots: np.ndarray, v_idx: np.ndarray, kd: float, weight: float):
        self.slots, self.v_idx, self.kd, self.weight = slots, v_idx, kd, weight

    def compute(self, s: WbcState, target) -> Objective:
        sl = self.slots
        a = target.joint_acc[sl] + self.kd * (target.joint_vel[sl] - s.v[self.v_idx])
        return Objective("qdd", self.weight, -(self.weight * a), self.v_idx)


class AccelerationRegularization:
    """``w/2 |qdd|^2``: keeps the Hessian positive definite where no task acts."""

    def __init__(self, nv: int, weight: float):
        self.cols, self.weight = np.arange(nv), weight

    def compute(self, s: WbcState, target) -> Objective:
        return Objective("qdd", self.weight, None, self.cols)


class ContactForceTask:
    """Contact forces towards the target's (the reference's or the MPC's) [N]."""

    def __init__(self, n_forces: int, weight: float):
        self.cols, self.weight = np.arange(n_forces), weight

    def compute(self, s: WbcState, target) -> Objective:
        f = np.asarray(target.wheel_force, float).reshape(len(self.cols))
        return Objective("f", self.weight, -(self.weight * f), self.cols)


# -- constraints -------------------------------------------------------------------------------
class FloatingBaseDynamics:
    """The unactuated rows of the dynamics, ``M_b qdd + h_b = J_c,b^T f`` (equalities)."""

    def __init__(self, base_dofs: int):
        self.rows = slice(0, base_dofs)

    def compute(self, s: WbcState, target) -> Constraint:
        b = self.rows
        rhs = -s.h[b]
        return Constraint((("qdd", None, s.M[b]), ("f", None, -s.contact_J[:, b].T)), rhs, rhs, True)


class RollingContact:
    """Wheels in contact roll without slipping: each one's contact point does not accelerate,
    ``J_c qdd = -(a_centre + alpha x r_c)`` (thesis eq. 2.12 at acceleration level), 3 rows
    per wheel. The point is the wheel body's at r_c = -r_eff n, r_c held fixed in the world:
    the material point's own acceleration would add omega^2 r and mispredict the normal force.
    The rows of wheels in the air are free (infinite bounds), so the QP's shape does not depend
    on the contact state."""

    def compute(self, s: WbcState, target) -> Constraint:
        rows = np.repeat(s.contact, 3)
        rhs = -s.contact_drift
        return Constraint((("qdd", None, s.contact_J),), np.where(rows, rhs, -INF), np.where(rows, rhs, INF), rows)


class FrictionCone:
    """Wheel `wheel`'s force: normal component in [0, f_max] [N] and within the friction
    pyramid (`friction_polygon`) about the terrain normal there, friction coefficient mu."""

    def __init__(self, wheel: int, mu: float, f_max: float, facets: int):
        self.wheel, self.mu, self.facets = wheel, mu, facets
        self.cols = slice(3 * wheel, 3 * wheel + 3)
        self.lower = np.r_[0.0, np.full(facets, -INF)]
        self.upper = np.r_[f_max, np.zeros(facets)]
        self._rows: dict[bytes, np.ndarray] = {}  # by normal: on most terrains a handful recur

    def set_friction(self, mu: float) -> None:
        """A new friction coefficient (the cached rows are dropped)."""
        self.mu = float(mu)
        self._rows.clear()

    def rows(self, normal: np.ndarray) -> np.ndarray:
        """The cone's rows for a unit `normal`: the normal, then the pyramid's facets. Shape
        (1 + facets, 3)."""
        key = normal.tobytes()
        G = self._rows.get(key)
        if G is None:
            G = np.empty((1 + self.facets, 3))
            G[0] = normal
            G[1:] = friction_polygon(normal, self.mu, self.facets)
            if len(self._rows) >= 1024:
                self._rows.clear()
            self._rows[key] = G
        return G

    def compute(self, s: WbcState, target) -> Constraint:
        return Constraint((("f", self.cols, self.rows(s.normal[self.wheel])),), self.lower, self.upper)


class AirborneWheels:
    """Wheels in the air carry no force: their force variables are bounded to 0."""

    def __init__(self):
        self._bounds: dict[bytes, Bounds] = {}  # by contact state

    def compute(self, s: WbcState, target) -> Bounds:
        key = s.contact.tobytes()
        b = self._bounds.get(key)
        if b is None:
            air = np.repeat(~s.contact, 3)
            b = self._bounds[key] = Bounds("f", None, np.where(air, 0.0, -INF), np.where(air, 0.0, INF))
        return b


class TorqueLimits:
    """Joint torques ``tau = M_j qdd + h_j - J_c,j^T f`` within their limits [N m], as *soft*
    rows: when the static need exceeds a limit the QP gives slack instead of failing (the
    controller clips the torques). `v_idx`: the actuated joints' indices in v (`JOINT_NAMES`
    order). The limits are ``+-tau_max``, or with `envelopes` (a
    `wl_envs.robot.actuators.DriveEnvelopes`) the drives' torque–speed envelope at the measured
    joint speeds ``v[v_idx]``: less driving torque the faster a joint turns, none at its no-load
    speed, the full cap when braking."""

    def __init__(self, v_idx: np.ndarray, tau_max: np.ndarray, envelopes=None):
        self.v_idx, self.tau_max, self.envelopes = v_idx, tau_max, envelopes
        self._last: tuple = (None, None, None)  # (state, limits, the rows' blocks) of the last state seen

    def _of(self, s: WbcState) -> tuple:
        """The limits and (M_j, -J_c,j^T, h_j) at `s`, computed once per state (the WBC asks for
        both at every tick)."""
        if self._last[0] is not s:
            j = self.v_idx
            limits = (-self.tau_max, self.tau_max) if self.envelopes is None else self.envelopes.limits(s.v[j])
            self._last = (s, limits, (s.M[j], -s.contact_J[:, j].T, s.h[j]))
        return self._last

    def limits(self, s: WbcState) -> tuple[np.ndarray, np.ndarray]:
        """(lowest, highest) joint torque [N m] at the state `s`."""
        return self._of(s)[1]

    def compute(self, s: WbcState, target) -> Constraint:
        _, (low, high), (Mj, JcT, hj) = self._of(s)
        return Constraint((("qdd", None, Mj), ("f", None, JcT)), low - hj, high - hj, soft=True)

    def torques(self, s: WbcState, qdd: np.ndarray, f: np.ndarray) -> np.ndarray:
        """The joint torques [N m] the rows bound, at a solution (qdd, f)."""
        _, _, (Mj, JcT, hj) = self._of(s)
        return Mj @ qdd + hj + JcT @ f
