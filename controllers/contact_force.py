"""How hard each wheel presses on the ground, from the torques the controller sends and the
motion it measures: a generalized-momentum observer.

The slip detector (`controllers.friction_estimate`) needs to know which wheels are on the
ground. The contact schedule says which *should* be. Under the benchmark's ``hardware``
condition a trot bounces and the ground is not where it was planned: a wheel the schedule has
down is in the air for tens of milliseconds, its leg swings and the wheel spins freely, and the
kinematic slip measure reads metres per second on a wheel that is not touching anything
(in the table before this observer, 38 of the wheel-aware expert's 40 failed ``hardware``
episodes had lowered the friction they assume to the floor, 29 of them on ground with a friction
of 0.65-1.19; *exploratory*, against MuJoCo's contacts: at the decreases, the wheels over the
slip threshold were unloaded for up to all of the ticks that counted).

The observer is the one of De Luca and Mattone (ICRA 2003), used for contact detection on
legged robots (Bledt et al., "Contact model fusion for event-based locomotion in unstructured
terrains", ICRA 2018). With the generalized momentum ``p = M(q) v`` the dynamics
``M v' + C v + g + D v = S tau + tau_ext`` give ``p' = S tau + C^T v - g - D v + tau_ext``. The
residual

    r(t) = K (p(t) - p(0) - integral_0^t (S tau + C^T v - g - D v + r) ds)

follows the external generalized force through a first-order lag of time constant ``1/K``,
without differentiating the noisy velocities. The rows of a leg's four joints (three leg
joints and the wheel) hold only that wheel's contact force, ``J_c,i^T f_i``: each wheel's force
is their least-squares solution, and its **load** the component along the terrain normal.

Inputs are what the robot has: the estimated state, and the torques the controller commanded
(not the ones the drives delivered, which lag and differ in strength under the ``actuator``
condition; the observer sees that as noise). Units: N, N m, s.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from wl_envs.errors import ConfigError
from wl_envs.robot.pin_model import fills_mass_matrix


class ContactForceObserver:
    """Each wheel's contact force from commanded torques and measured motion (module docstring).

    Args:
        model: the controller's pinocchio model (its armature and joint damping included).
        dt: control period [s].
        v_joint: the velocity index of each actuated joint, in the order of the torques given to
            `update` (the benchmark's JOINT_NAMES).
        leg_v: per wheel, the velocity indices of its leg's joints (the wheel's own included).
        time_constant_s: the residual's lag ``1/K`` [s].
    """

    def __init__(self, model: pin.Model, dt: float, v_joint, leg_v, time_constant_s: float = 0.02):
        if not (dt > 0 and time_constant_s >= dt):
            raise ConfigError(
                f"ContactForceObserver needs dt > 0 and time_constant_s >= dt, got dt={dt!r}, "
                f"time_constant_s={time_constant_s!r}"
            )
        self.model, self.data = model, model.createData()
        self.dt, self.gain = float(dt), 1.0 / float(time_constant_s)
        self.v_joint = np.asarray(v_joint)
        self.leg_v = np.asarray(leg_v)  # (n, joints of a leg)
        rows = 3 * np.arange(len(self.leg_v))[:, None] + np.arange(3)  # each wheel's rows of J_c
        # each wheel's block of J_c (rows x its leg's columns) as positions in J_c's flat array
        self._block = rows[:, :, None] * model.nv + self.leg_v[:, None, :]
        self._full_mass_matrix = fills_mass_matrix(model)
        self.damping = np.asarray(model.damping).copy()
        self._lower = np.tril_indices(model.nv, -1)
        self.reset()

    def reset(self) -> None:
        """Forget the momentum's history (call at episode start)."""
        self.residual = np.zeros(self.model.nv)  # r: the external generalized force's estimate
        self.forces = np.zeros((len(self.leg_v), 3))  # [N], world frame, on each wheel
        self.loads = np.zeros(len(self.leg_v))  # [N], along the terrain normal
        self._p0: np.ndarray | None = None
        self._integral = np.zeros(self.model.nv)
        self._rate = np.zeros(self.model.nv)  # p' without the external force, at the last tick

    def update(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray, contact_J: np.ndarray, normal: np.ndarray):
        """One tick: the measured state, the joint torques commanded over the last period [N m]
        (`v_joint` order), the contact Jacobian (3n, nv) and the terrain normals (n, 3).
        Returns the loads (n,) [N]."""
        m, d = self.model, self.data
        M = pin.crba(m, d, q)
        if not self._full_mass_matrix:  # this pinocchio fills the upper triangle only (`fills_mass_matrix`)
            M[self._lower] = M.T[self._lower]
        p = M @ v
        if self._p0 is None:
            self._p0 = p
        else:
            self._integral += self.dt * (self._rate + self.residual)
            self._integral[self.v_joint] += self.dt * np.asarray(tau, dtype=float)
        self.residual = self.gain * (p - self._p0 - self._integral)
        C = pin.computeCoriolisMatrix(m, d, q, v)
        g = pin.computeGeneralizedGravity(m, d, q)
        self._rate = C.T @ v - g - self.damping * v
        # per leg, the least-squares force of J^T f = r (normal equations, 3 x 3 each)
        J = np.take(contact_J, self._block)  # (n, 3, joints)
        r = self.residual[self.leg_v][..., None]  # (n, joints, 1)
        self.forces = np.linalg.solve(J @ J.transpose(0, 2, 1), J @ r)[..., 0]
        self.loads = (self.forces * normal).sum(axis=1)
        return self.loads
