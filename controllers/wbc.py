"""The whole-body controller: one weighted QP per 400 Hz tick.

Variables ``x = [qdd (nv), f (3 per wheel)]`` in pinocchio's velocity convention (base linear
part in the base frame), f the contact forces on the robot at the wheels in the world frame [N];
the joint torques are eliminated and recovered from the dynamics' joint rows. The QP is
assembled from one object per task and constraint (`controllers.wbc_terms`, stacked by
`controllers.qp_terms.assemble`). Constraints:

- floating-base rows of the dynamics ``M_b qdd + h_b = J_c,b^T f`` (h: bias forces + joint damping);
- rolling for wheels in contact: the contact point of the wheel body (spin included) does not
  accelerate, ``J_c qdd = -(a_centre + alpha x r_c)`` (thesis eq. 2.12 at acceleration level;
  the wheel material point's own acceleration would add omega^2 r and mispredict the normal
  force). ``r_c = -r_eff n`` with the rolling radius ``r_eff = (r + h_centre) / 2`` [m]
  (MuJoCo puts the contact at mid-penetration);
- ``f = 0`` for wheels in the air; friction: a regular octagonal pyramid inscribed in the cone
  ``|f_t| <= mu f . n`` (MuJoCo's elliptic cone), ``0 <= f . n <= f_max``;
- torque limits ``low <= M_j qdd + h_j - J_c,j^T f <= high`` [N m], *soft*: when the static
  need exceeds the limit the QP gives slack instead of failing, and the torques are clipped;
  (low, high) is the drives' torque–speed envelope at the measured joint speeds
  (the `ControlModel`'s, as the env's DC-motor model) or ``+-tau_max`` (``envelope=False``).

Tasks (weighted least squares): base linear and angular acceleration (PD on the reference +
feed-forward), swing-wheel centre acceleration (PD + feed-forward), contact forces (the
reference's, later the MPC's), leg posture (the IK's joint trajectory, PD + feed-forward), wheel
spin (feed-forward acceleration + damping on the spin rate), and a small regularization of qdd.

Contact state comes from the reference, with early and late touchdown handled
(`effective_contact`) on the clearance over the ground the wheels have felt, and a wheel that
has touched kept down (`controllers.contact_estimate`); a swinging wheel aims at that ground.
A failed QP or a non-finite result hands back the last good torques, decayed, and counts the
failure (`WholeBodyController.failures`); NaN never leaves this module.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from controllers.contact_estimate import ContactEstimate
from controllers.qp import solve_qp
from controllers.qp_terms import FRICTION_FACETS, VariableLayout, assemble, cross3
from controllers.wbc_terms import (
    AccelerationRegularization,
    AirborneWheels,
    BaseOrientationTask,
    BasePositionTask,
    ContactForceTask,
    FloatingBaseDynamics,
    FrictionCone,
    PostureTask,
    RollingContact,
    SwingWheelTask,
    TorqueLimits,
    WbcState,
    WheelSpinTask,
)
from wl_envs.errors import ConfigError
from wl_envs.robot.builder import BASE_BODY
from wl_envs.robot.control_model import ControlModel
from wl_envs.robot.indices import LEG_JOINT_SLOTS, WHEEL_JOINT_SLOTS
from wl_envs.robot.pin_model import fills_mass_matrix
from wl_envs.terrain import Terrain

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


@dataclass(frozen=True)
class WbcConfig:
    """Gains [1/s^2, 1/s], task weights (dimensionless, relative), limits.

    Attributes:
        base_kp, base_kd: base position PD.  base_rot_kp, base_rot_kd: base orientation PD.
        swing_kp, swing_kd: swing-wheel centre PD.  posture_kp, posture_kd: leg joint PD.
        wheel_kd: wheel spin-rate gain.
        w_base, w_base_rot, w_swing, w_posture, w_wheel: task weights (on accelerations).
        w_force: contact-force task weight [1/N^2 relative to (m/s^2)^-2].
        w_reg: qdd regularization.
        f_max: largest normal force [N] (the friction coefficient and the torque limits are the
            `ControlModel`'s).
        late_touchdown_m: a wheel the reference puts in contact is treated as in the air while
            its measured clearance exceeds this [m] (late touchdown).
        early_touchdown_m: a wheel the reference has descending in the air is treated as in
            contact once its clearance is below this [m] (early touchdown).
        ground_filter_s, ground_offset_max_m, ground_release_m: the contact estimate's filter
            time constant [s], bound on the felt ground offset [m] (0 trusts the planned terrain
            and turns the estimate off) and the clearance [m] that releases a latched wheel
            (`controllers.contact_estimate.ContactEstimate`).
        delay_compensation_s: the loop delay [s] the policy compensates: it computes each tick's
            torques for the state predicted that far ahead (`WbcPolicy`), from the accelerations
            the WBC expected of the commands still in flight. 0: none, or the estimate's.
        delay_estimation: with no `delay_compensation_s`, the policy identifies the loop delay
            online from its commands and the measured joint velocities and compensates it once
            the estimate is clear (`controllers.delay_estimate`); False: no compensation.
        delay_min_s: the smallest estimated delay that is compensated [s] (rounded to ticks:
            `DelayEstimate`'s ``min_steps``). 10 ms (4 ticks) by default; the wheel-aware expert
            (``expert_wheels``) uses 7.5 ms, measured on held-out seeds (`baselines.bench.controllers`).
        friction_adaptation, friction_margin: the policy keeps its forces within
            ``friction_margin`` times the friction it believes, which starts at the told one
            (`ControlModel.friction`) and falls when a stance wheel slips
            (`controllers.friction_estimate`); False: the told friction, no margin.
        friction_min: the lowest friction the policy comes to believe (before the margin).
        slip_min_load_n: a wheel the schedule has down counts as on the ground for the slip
            detector only while its load, estimated from the commanded torques and the measured
            motion (`controllers.contact_force`), is at least this [N]; 0: the schedule alone.
        load_observer_s: that estimate's time constant [s].
        slip_opposition: a wheel's slip counts only while it slides against the tangential force
            the WBC commanded of it (the cosine between its velocity and that force at most
            ``-slip_opposition``, `controllers.friction_estimate`); None: any direction.
        torque_decay: factor applied to the last good torques on each failed tick.
        solver: one of `controllers.qp.QP_SOLVERS`.
    """

    base_kp: float = 150.0
    base_kd: float = 25.0
    base_rot_kp: float = 200.0
    base_rot_kd: float = 30.0
    swing_kp: float = 400.0
    swing_kd: float = 40.0
    posture_kp: float = 50.0
    posture_kd: float = 10.0
    wheel_kd: float = 10.0
    w_base: float = 1.0
    w_base_rot: float = 1.0
    w_swing: float = 1.0
    w_posture: float = 1e-2
    w_wheel: float = 1e-3
    w_force: float = 1e-4
    w_reg: float = 1e-5
    f_max: float = 1500.0
    late_touchdown_m: float = 0.02
    early_touchdown_m: float = 0.003
    ground_filter_s: float = 0.05
    ground_offset_max_m: float = 0.05
    ground_release_m: float = 0.05
    delay_compensation_s: float = 0.0
    delay_estimation: bool = True
    delay_min_s: float = 0.01
    friction_adaptation: bool = True
    friction_margin: float = 0.8
    friction_min: float = 0.5
    slip_min_load_n: float = 40.0
    load_observer_s: float = 0.02
    slip_opposition: float | None = 0.5
    torque_decay: float = 0.9
    solver: str = "daqp"

    def __post_init__(self):
        for name in ("f_max", "w_base", "w_reg", "delay_min_s"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"WbcConfig.{name} must be > 0, got {getattr(self, name)!r}")
        if not (self.slip_min_load_n >= 0 and self.load_observer_s > 0):
            raise ConfigError(
                "WbcConfig needs slip_min_load_n >= 0 (0: the contact schedule alone) and load_observer_s > 0, "
                f"got {self.slip_min_load_n!r} and {self.load_observer_s!r}"
            )


@dataclass
class WbcTarget:
    """What the WBC tracks at one tick (world frame; legs LF, RF, LH, RH; `JOINT_NAMES` order).

    Shapes: base_pos/base_vel/base_acc (3,), base_R (3, 3), base_omega/base_alpha (3,),
    wheel_centre/wheel_centre_vel/wheel_centre_acc (4, 3), wheel_force (4, 3) [N], contact (4,)
    bool, joint_pos/joint_vel/joint_acc (16,).
    """

    base_pos: np.ndarray
    base_vel: np.ndarray
    base_acc: np.ndarray
    base_R: np.ndarray
    base_omega: np.ndarray
    base_alpha: np.ndarray
    wheel_centre: np.ndarray
    wheel_centre_vel: np.ndarray
    wheel_centre_acc: np.ndarray
    wheel_force: np.ndarray
    contact: np.ndarray
    joint_pos: np.ndarray
    joint_vel: np.ndarray
    joint_acc: np.ndarray


@dataclass
class WbcOutput:
    """tau: Shape (16,) joint torques [N m] (`JOINT_NAMES` order), within the limits.
    qdd: Shape (22,) or None; force: Shape (4, 3) [N] or None (None on a failed tick);
    contact: the contact state used; ok; status: the solver's word; torque_slack: by how much the
    QP's torques exceeded the limits before clipping [N m] (0 when the soft rows held);
    solve_time_s, tick_time_s; saturated: how many of the 16 torques were clipped to the limits
    (by more than 1e-9 N m)."""

    tau: np.ndarray
    qdd: np.ndarray | None
    force: np.ndarray | None
    contact: np.ndarray
    ok: bool
    status: str
    torque_slack: float
    solve_time_s: float
    tick_time_s: float
    saturated: int = 0


def effective_contact(
    ref_contact: np.ndarray,
    clearance: np.ndarray,
    ref_descending: np.ndarray,
    late_touchdown_m: float,
    early_touchdown_m: float,
) -> np.ndarray:
    """Contact state from the reference schedule and the measured wheel clearance [m].

    A wheel the reference puts down but that is still higher than `late_touchdown_m` stays in
    the air (its swing task pulls it onto the planned contact point); a wheel the reference is
    lowering that already touches (clearance below `early_touchdown_m`) is in contact.
    """
    late = ref_contact & (clearance > late_touchdown_m)
    early = ~ref_contact & ref_descending & (clearance < early_touchdown_m)
    return (ref_contact & ~late) | early


class WholeBodyController:
    """The QP above, for the robot the `ControlModel` describes (its rigid bodies, friction and
    torque limits) on `terrain` (its normals orient the pyramids).

    `tasks`, `constraints` and `bounds` are the terms (`controllers.wbc_terms`) in the order the
    assembler sums and stacks them; `layout` the decision vector, ``qdd`` (nv) then ``f``
    (3 per wheel). `dt` is the tick period [s] (the contact estimate's filter);
    `contact_estimate` the felt ground and latched contacts.
    """

    def __init__(self, model: ControlModel, terrain: Terrain, config: WbcConfig | None = None, dt: float = 0.0025):
        if not isinstance(model, ControlModel):
            raise ConfigError(
                f"WholeBodyController needs a ControlModel (wl_envs.robot.control_model), got {type(model).__name__}; "
                "build one with ControlModel(params, friction) or ControlModel.from_env(env)"
            )
        self.control_model = model
        self.params = model.params
        self.terrain = terrain
        self.config = cfg = config or WbcConfig()
        self.robot = model.pin_robot()
        m = self.robot.model
        self.model, self.data = m, self.robot.data
        self.base_frame = m.getFrameId(BASE_BODY, pin.FrameType.BODY)
        self.wheel_frame = [int(f) for f in self.robot.wheel_frame]
        self.v_joint = self.robot.v_joint  # v index of each joint, JOINT_NAMES order
        self.v_leg = self.v_joint[LEG_JOINT_SLOTS]
        self.v_wheel = self.v_joint[WHEEL_JOINT_SLOTS]
        self.q_leg = self.robot.q_joint[LEG_JOINT_SLOTS]
        self.damping = np.asarray(m.damping).copy()
        self.tau_max = np.array(model.torque_limits)
        self._zero_v = np.zeros(m.nv)
        self._lower = np.tril_indices(m.nv, -1)
        self._full_mass_matrix = fills_mass_matrix(m)
        n_wheels = len(self.wheel_frame)
        self.layout = VariableLayout(qdd=m.nv, f=3 * n_wheels)
        wheels = range(n_wheels)
        self.tasks = (
            BasePositionTask(cfg.base_kp, cfg.base_kd, cfg.w_base),
            BaseOrientationTask(cfg.base_rot_kp, cfg.base_rot_kd, cfg.w_base_rot),
            *(SwingWheelTask(k, cfg.swing_kp, cfg.swing_kd, cfg.w_swing) for k in wheels),
            PostureTask(LEG_JOINT_SLOTS, self.q_leg, self.v_leg, cfg.posture_kp, cfg.posture_kd, cfg.w_posture),
            WheelSpinTask(WHEEL_JOINT_SLOTS, self.v_wheel, cfg.wheel_kd, cfg.w_wheel),
            AccelerationRegularization(m.nv, cfg.w_reg),
            ContactForceTask(3 * n_wheels, cfg.w_force),
        )
        self.envelopes = model.envelopes
        self.torque_limits = TorqueLimits(self.v_joint, self.tau_max, self.envelopes)
        self.constraints = (
            FloatingBaseDynamics(m.joints[1].nv),  # the free flyer's velocities come first in v
            RollingContact(),
            *(FrictionCone(k, model.friction, cfg.f_max, FRICTION_FACETS) for k in wheels),
            self.torque_limits,
        )
        self.bounds = (AirborneWheels(),)
        self.last_state: WbcState | None = None
        self.contact_estimate = ContactEstimate(
            n_wheels, dt, cfg.ground_filter_s, cfg.ground_offset_max_m, cfg.ground_release_m
        )
        self.reset()

    def reset(self) -> None:
        """Forget the last good torques and the failure count (call at episode start)."""
        self.last_tau = np.zeros(len(self.v_joint))
        self.last_timing = (0.0, 0.0)
        self.failures = 0
        self.ticks = 0
        if hasattr(self, "contact_estimate"):
            self.contact_estimate.reset()

    def set_friction(self, mu: float) -> None:
        """The friction coefficient of every wheel's force cone from the next tick on."""
        for c in self.constraints:
            if isinstance(c, FrictionCone):
                c.set_friction(mu)

    # -- one tick ----------------------------------------------------------------------------
    def compute(self, q: np.ndarray, v: np.ndarray, target: WbcTarget) -> WbcOutput:
        """Torques for the pinocchio state (q (nq,), v (nv,)) tracking `target`."""
        t0 = time.perf_counter()
        self.ticks += 1
        if not math.isfinite(q.sum() + v.sum()):  # a NaN or an infinity anywhere (or an overflow)
            return self._fail(t0, "non-finite state", target.contact, 0.0)
        state = self.last_state = self.measure(q, v, target)
        if self.contact_estimate.known.any():  # a swinging wheel aims at the ground it has felt
            shifted = object.__new__(WbcTarget)  # a shallow copy (copy.copy and dataclasses.replace cost 10-30 us)
            shifted.__dict__.update(target.__dict__, wheel_centre=target.wheel_centre + self.contact_estimate.shift())
            target = shifted
        t_kin = time.perf_counter()
        self.last_problem = assemble(  # kept for benchmarks and tests
            self.layout,
            [task.compute(state, target) for task in self.tasks],
            [c.compute(state, target) for c in self.constraints],
            [b.compute(state, target) for b in self.bounds],
        )
        t_build = time.perf_counter()
        result = solve_qp(self.last_problem, self.config.solver)
        self.last_timing = (t_kin - t0, t_build - t_kin)  # [s]: dynamics + kinematics, tasks + QP build
        contact = state.contact
        low, high = self.torque_limits.limits(state)
        if not result.ok:
            return self._fail(t0, result.status, contact, result.solve_time_s, (low, high))
        qdd, f = result.x[self.layout["qdd"]], result.x[self.layout["f"]]
        tau = self.torque_limits.torques(state, qdd, f)
        if not math.isfinite(tau.sum()):
            return self._fail(t0, "non-finite torques", contact, result.solve_time_s, (low, high))
        excess = np.maximum(low - tau, tau - high)
        slack = float(max(0.0, excess.max()))
        tau = np.minimum(np.maximum(tau, low), high)  # np.clip's values, at a third of its cost
        self.last_tau = tau
        return WbcOutput(
            tau,
            qdd,
            f.reshape(-1, 3),
            contact,
            True,
            result.status,
            slack,
            result.solve_time_s,
            time.perf_counter() - t0,
            int(np.count_nonzero(excess > 1e-9)),
        )

    def measure(self, q: np.ndarray, v: np.ndarray, target: WbcTarget) -> WbcState:
        """The `WbcState` at (q, v): dynamics, frames and the contact state `target` implies
        (the four wheels' Jacobians and drifts stacked, their contact points' rows formed at once)."""
        cfg, model, data = self.config, self.model, self.data
        pin.computeAllTerms(model, data, q, v)
        M = data.M.copy()
        if not self._full_mass_matrix:  # this pinocchio fills the upper triangle only (`fills_mass_matrix`)
            M[self._lower] = M.T[self._lower]
        h = data.nle + self.damping * v
        pin.forwardKinematics(model, data, q, v, self._zero_v)  # frame accelerations at qdd = 0
        pin.updateFramePlacements(model, data)
        bf = self.base_frame
        frames = self.wheel_frame
        centres = np.array([data.oMf[f].translation for f in frames])
        normals = self.terrain.normal(centres[:, 0], centres[:, 1])
        heights = self.terrain.height(centres[:, 0], centres[:, 1])
        r = self.params.wheel_radius
        measured = (centres[:, 2] - heights) * normals[:, 2] - r  # over the planned terrain
        estimate = self.contact_estimate
        clearance = estimate.corrected(measured)
        descending = np.asarray(target.wheel_centre_vel)[:, 2] < 0
        ref_contact = np.asarray(target.contact, bool)
        contact = effective_contact(ref_contact, clearance, descending, cfg.late_touchdown_m, cfg.early_touchdown_m)
        contact = estimate.update(ref_contact, contact, measured)
        wheel_J = np.array([pin.getFrameJacobian(model, data, f, _LWA) for f in frames])  # (n, 6, nv)
        wheel_drift = [pin.getFrameClassicalAcceleration(model, data, f, _LWA) for f in frames]
        # the rolling radius: MuJoCo puts the contact at mid-penetration, (r + h_centre) / 2
        r_eff = np.minimum(r, np.maximum(r - 0.01, 0.5 * (r + measured + r)))
        r_c = -r_eff[:, None] * normals  # (n, 3): the contact point from the wheel centre
        # J_c = J_lin - [r_c]x J_ang and a_c = a_lin + alpha x r_c, for the four wheels at once
        Jc = wheel_J[:, :3] - cross3(r_c[:, :, None], wheel_J[:, 3:], axis=1)
        lin = np.array([a.linear for a in wheel_drift])
        drift = lin + cross3(np.array([a.angular for a in wheel_drift]), r_c)
        wheel_vel = [
            None if c else pin.getFrameVelocity(model, data, f, _LWA) for f, c in zip(frames, contact, strict=True)
        ]
        return WbcState(
            q=q,
            v=v,
            M=M,
            h=h,
            base_J=pin.getFrameJacobian(model, data, bf, _LWA),
            base_drift=pin.getFrameClassicalAcceleration(model, data, bf, _LWA),
            base_vel=pin.getFrameVelocity(model, data, bf, _LWA),
            base_pose=data.oMf[bf],
            wheel_centre=centres,
            normal=normals,
            clearance=clearance,
            contact=contact,
            wheel_J=wheel_J,
            wheel_drift=wheel_drift,
            wheel_vel=wheel_vel,
            contact_J=Jc.reshape(-1, model.nv),
            contact_drift=drift.reshape(-1),
        )

    def _fail(self, t0: float, status: str, contact: np.ndarray, solve_time: float, limits=None) -> WbcOutput:
        """The last good torques, decayed (and within `limits`, (low, high) [N m], when known)."""
        self.failures += 1
        self.last_tau = self.config.torque_decay * self.last_tau
        if limits is not None:
            self.last_tau = np.clip(self.last_tau, *limits)
        return WbcOutput(
            self.last_tau.copy(), None, None, contact, False, status, 0.0, solve_time, time.perf_counter() - t0
        )
