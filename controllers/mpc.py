"""Feedback MPC (thesis §2.3; Grandia et al. 2019) on a single-rigid-body model of the wheeled
robot, re-solved at 20 Hz (configurable), evaluated as the policy

    pi(x, t) = u*(t) + K(t) (x - x*(t))

by the whole-body controller at 400 Hz between updates.

**Model** (`MpcConfig.model`): ``"srb"`` (the default), the single rigid body, the cheapest to
linearize and solve; or ``"wheels"``, the same body with the wheels' contact points as states
(below). The mass is concentrated in the base, and the legs' motion is the TO's and the WBC's
business. State ``x = [p, Theta, v, omega]`` (12): base
position [m], roll-pitch-yaw [rad], base velocity [m/s] and angular velocity [rad/s], both world
frame; input ``u = [f_LF, f_RF, f_LH, f_RH]`` (3 per wheel), the contact forces on the wheels
[N], world frame. The wheels are *moving* contacts: their contact points over the horizon
come from the plan (the TO's rolling wheel trajectories, already consistent with the rolling
constraint), and the WBC enforces rolling at 400 Hz. Dynamics (nonlinear; the lever arms about
the CoM, which sits ``c_B`` from the base origin):

    p' = v,   Theta' = E(Theta)^-1 omega,   v' = sum f / m + g,
    I_W omega' = sum (r_i - c) x f_i - omega x I_W omega,   c = p + R(Theta) c_B,

one RK4 step per knot interval of ``knot_dt`` over ``N`` knots (1 s horizon by default).

**Wheel-aware model** (``model="wheels"``; Bjelonic et al. 2020, arXiv:2010.06322): the state is
``[p, Theta, v, omega, r_LF, r_RF, r_LH, r_RH]`` (24), the contact points starting where the wheels
measurably are, and the input adds each wheel's rolling speed s_i [m/s] (block ``s``). A stance
wheel moves only along its rolling direction, ``r_i' = s_i d_i(Theta)`` with d_i the base's heading
projected onto the terrain plane (the non-holonomic constraint: a non-steerable wheel rolls along
the base's x axis and cannot slide sideways); a swinging wheel follows the plan's contact-point
velocity (one explicit step per interval, the heading held at its start; the body's RK4 step takes
the lever arms at the interval's midpoint: `_wheel_step_linearization`). The lever arms of the
forces are then the predicted contact points, and the cost adds each wheel's horizontal offset from
the base against the plan's (``w_offset``: the legs' reach; the WBC's posture task holds the plan's
leg posture), its contact point against the plan's (``w_contact``) and its rolling speed against the
plan's (``w_rolling``). The WBC tracks the planned rolling speeds (with their feedback) as
wheel-spin targets.

**Real-time iteration**: at each update the model's steps are linearized about the previous plan
shifted in time (the reference before the first plan) with casadi-generated derivatives, mapped
over the horizon and compiled to C (`wl_envs.codegen`), and one QP is solved.

**Cost**: tracking of the reference base pose and twist (quadratic, `MpcConfig` weights), of the
reference forces (this penalizes force changes the plan did not ask for), and of the reference
base acceleration (the "wild motions" term: ``v'`` is linear in u). **Constraints**: an octagonal
friction pyramid inscribed in the cone about the vertical, unilateral and bounded normal forces,
zero force on wheels the plan has in the air, and (``torque_limits``, off by default) joint torque
limits of every leg (its contact Jacobian at the reference's IK posture maps its force to its four
joint torques). The wheels' swing paths (and so the swing height) come from the TO through the IK:
this model does not re-plan them; the WBC tracks them and enforces rolling at 400 Hz.

**Solver**: one sparse QP per update, assembled from one object per cost and constraint
(`controllers.mpc_terms`); OSQP with a fixed sparsity pattern (only values change), forces
scaled by `F_SCALE` (100 N), warm-started from the previous solution *shifted in time*. The
feedback gains K come from the Riccati recursion of the QP's own model and cost, with the forces of wheels in
the air eliminated (K never commands force on a lifted wheel); it covers the whole horizon every 4th
update and its first 4 stages in between (`MpcConfig.gain_refresh`). A failed solve keeps the previous
policy (it is indexed by absolute time, so it stays time-shifted) and is counted. A's pattern holds
only the linearization's structural nonzeros, P only its upper triangle's nonzeros: OSQP factorizes
every stored entry, zero or not.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np
import osqp
import pinocchio as pin

from controllers.mpc_terms import (
    F_SCALE,
    BaseAcceleration,
    ForceCones,
    ForceTracking,
    LegTorqueLimits,
    MpcStep,
    RollingTracking,
    SparseQpAssembler,
    SrbDynamics,
    StateTracking,
)
from controllers.qp_terms import FRICTION_FACETS, VariableLayout
from controllers.reference import ControlReference
from wl_envs.codegen import compiled_numpy
from wl_envs.errors import ConfigError
from wl_envs.robot.control_model import ControlModel
from wl_envs.robot.params import LEGS
from wl_envs.robot.pin_model import PinRobot
from wl_envs.rotations import matrix_to_euler

NX = 12  # the state [p, Theta, v, omega]
NU = 3 * len(LEGS)  # a force per wheel
NXW = NX + 3 * len(LEGS)  # the wheel-aware model's state: and the contact points
NS = len(LEGS)  # ... and its rolling speeds
MODELS = ("srb", "wheels")


@dataclass(frozen=True)
class MpcConfig:
    """Horizon, rate, weights and limits of the MPC.

    Attributes:
        horizon_s: prediction horizon [s].  knot_dt: knot spacing [s].
        update_rate_hz: how often the QP is re-solved.
        w_pos, w_rot, w_vel, w_omega: state tracking weights per axis [1/m^2, 1/rad^2, ...].
        w_terminal: factor on the last knot's state weights.
        w_force: force tracking weight per (100 N)^2.  w_acc: base acceleration weight [(m/s^2)^-2].
        f_max: largest normal force [N] (the friction coefficient and the torque limits are the
            `ControlModel`'s).
        torque_limits: bound each leg's joint torques, ``|g_leg - J_c,leg^T f| <= torque_margin
            tau_max``, with the contact Jacobian at the IK's posture of the reference. Off by
            default: the bounds hold at the reference's IK posture, not the measured one, and
            leave the MPC less room than the WBC's soft torque limits, so tracking gets worse
            with them (most on the Gap).
            With the model's torque–speed envelope (``ControlModel.envelope``) the limits are
            the drives' envelope at the reference's joint speeds (the IK's, the speeds the plan
            predicts; the MPC's state holds no joint speeds), times ``torque_margin``; with
            constant caps ``torque_margin tau_max``.
        eps: OSQP's absolute and relative tolerance.  max_iter: OSQP's iteration cap.
        polish: OSQP's solution polishing (an exact solve on the detected active set).
        model: ``"srb"`` (contact points from the plan) or ``"wheels"`` (contact points as
            states, rolling speeds as inputs; the module docstring).
        w_offset: (wheels) weight on each wheel's horizontal offset from the base position
            against the plan's [1/m^2].  w_contact: (wheels) on each contact point against the
            plan's [1/m^2].  w_rolling: (wheels) on each rolling speed against the plan's
            [(m/s)^-2].
        track_rolling: (wheels) the WBC tracks the planned rolling speeds, with their feedback, as
            the stance wheels' spin targets (the default); False keeps the IK's spin (the MPC's
            rolling speeds then only predict). Measured (`benchmarks/robustness_ablation.py`,
            35 episodes each, tracking against not): survival under `hardware` 86 against 71 %,
            `actuator` 91 against 94 %; error on `nominal` and `push` 1.1 and 0.9 mm lower.
        gain_refresh: the Riccati recursion over the whole horizon runs every `gain_refresh`-th
            update (1: every update); the updates in between recompute only the first
            `gain_stages` stages, from the last whole recursion's cost-to-go at the knot they end
            on (shifted by the knots elapsed; the later gains are that recursion's, shifted, its
            last held). The whole recursion was a fifth of a wheel-aware update. Measured on
            TrotForward and Gap (seed 0, wheel-aware): the first gain then differs from the whole
            recursion's by 0.2 % median, 1.4 % at most (relative, max-norm). Updates off the knot
            grid (a rate other than one knot per update) always run the whole recursion.
        gain_stages: the stages recomputed between whole recursions (>= 1).
        air_rows: how the QP holds a lifted wheel's force at zero (`ForceCones`): rows whose
            coefficients change with the contact (True) or whose bounds do (False). None (the
            default): True for the wheel-aware model, False for the rigid body. Both are the same
            feasible set; the coefficients spare OSQP a second factorization per update
            (`benchmarks/mpc_speedup.py`). The rigid body keeps the bounds because its table rows
            (2,150 episodes: expert, expert_pd, learned_reference) were measured with them.
        prepare_at_reset: OSQP is set up at `reset` (on the QP at the reference's state at t = 0)
            rather than in the first update, which then only updates the values: the setup
            (3 ms: scaling, the factorization's ordering) is work a robot does before it starts.
            The first solve still starts from zero: started from the reference instead (its
            states, forces, rolling speeds) it took 30 OSQP iterations instead of 80 on the Gap,
            but the episodes' tracking error rose by 0.25 mm mean (16 wheel-aware nominal
            episodes, paired; exploratory). None (the default): True for the wheel-aware model,
            False for the rigid body (as ``air_rows``: set up on other values, OSQP's first
            solve differs in the tenth digit).
    """

    horizon_s: float = 1.0
    knot_dt: float = 0.05
    update_rate_hz: float = 20.0
    w_pos: tuple = (2e4, 2e4, 4e4)
    w_rot: tuple = (1e4, 1e4, 5e3)
    w_vel: tuple = (200.0, 200.0, 200.0)
    w_omega: tuple = (50.0, 50.0, 50.0)
    w_terminal: float = 2.0
    w_force: float = 1.0
    w_acc: float = 1.0
    f_max: float = 1500.0
    torque_limits: bool = False
    torque_margin: float = 0.95
    eps: float = 1e-4
    max_iter: int = 400
    polish: bool = False
    model: str = "srb"
    w_offset: float = 2e3
    w_contact: float = 1e2
    w_rolling: float = 10.0
    track_rolling: bool = True
    gain_refresh: int = 4
    gain_stages: int = 4
    air_rows: bool | None = None
    prepare_at_reset: bool | None = None

    def __post_init__(self):
        if self.model not in MODELS:
            raise ConfigError(f"unknown MPC model {self.model!r}; valid: {list(MODELS)}")
        if self.knot_dt <= 0 or self.horizon_s < 2 * self.knot_dt:
            raise ConfigError(f"need knot_dt > 0 and horizon_s >= 2 knot_dt; got {self.knot_dt}, {self.horizon_s}")
        if self.update_rate_hz <= 0:
            raise ConfigError(f"update_rate_hz must be > 0, got {self.update_rate_hz}")
        if not isinstance(self.gain_refresh, int) or self.gain_refresh < 1:
            raise ConfigError(f"gain_refresh must be an integer >= 1, got {self.gain_refresh!r}")
        if not isinstance(self.gain_stages, int) or self.gain_stages < 1:
            raise ConfigError(f"gain_stages must be an integer >= 1, got {self.gain_stages!r}")
        for name in ("air_rows", "prepare_at_reset"):
            if getattr(self, name) not in (None, True, False):
                raise ConfigError(f"{name} must be None, True or False, got {getattr(self, name)!r}")

    @property
    def n_knots(self) -> int:
        return round(self.horizon_s / self.knot_dt)


@dataclass
class MpcPlan:
    """One MPC solution, indexed by absolute time.

    Attributes:
        t0: time of the update [s]; knot j is at ``t0 + j knot_dt``.
        x: Shape (N+1, nx) predicted states (x[0] the measured one; nx 12, or 24 with the
            contact points in the wheel-aware model).
        u: Shape (N, 12) forces [N], held over each interval.
        K: Shape (N, 12, nx) feedback gains [N per state unit]; (N, 16, nx) in the wheel-aware
            model, its last 4 rows the rolling speeds' [m/s per state unit].
        contact: Shape (N, 4) bool, the contact state of each interval.
        s: Shape (N, 4) rolling speeds [m/s] (wheel-aware model), else None.
    """

    t0: float
    knot_dt: float
    x: np.ndarray
    u: np.ndarray
    K: np.ndarray
    contact: np.ndarray
    s: np.ndarray | None = None

    def interval(self, t: float) -> tuple[int, float]:
        s = (t - self.t0) / self.knot_dt
        j = min(max(math.floor(s + 1e-9), 0), len(self.u) - 1)
        return j, min(max(s - j, 0.0), 1.0)

    def intervals(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """`interval` at each of `times` (n,): (indices (n,), fractions (n,))."""
        s = (np.asarray(times, float) - self.t0) / self.knot_dt
        j = np.clip(np.floor(s + 1e-9).astype(int), 0, len(self.u) - 1)
        return j, np.clip(s - j, 0.0, 1.0)

    def state(self, t: float) -> np.ndarray:
        """x*(t), linear between knots (held past the horizon)."""
        j, a = self.interval(t)
        return (1 - a) * self.x[j] + a * self.x[j + 1]

    def policy(self, t: float, x: np.ndarray) -> np.ndarray:
        """u*(t) + K(t) (x - x*(t)), forces [N], zero on wheels in the air."""
        j, _ = self.interval(t)
        dx = state_difference(x, self.state(t))
        return self.u[j] + self.K[j][:NU] @ dx

    def rolling(self, t: float, x: np.ndarray) -> np.ndarray:
        """s*(t) + K_s(t) (x - x*(t)), the wheels' rolling speeds [m/s] (wheel-aware model)."""
        if self.s is None:
            raise ValueError("rolling speeds exist in the wheel-aware model only (MpcConfig(model='wheels'))")
        j, _ = self.interval(t)
        dx = state_difference(x, self.state(t))
        return self.s[j] + self.K[j][NU:] @ dx


@dataclass
class MpcStats:
    """Counters and times of the MPC over an episode."""

    updates: int = 0
    failures: int = 0
    late: int = 0
    solve_times_s: list = field(default_factory=list)
    iterations: list = field(default_factory=list)
    last_status: str = ""


@dataclass
class _Recursion:
    """The last whole Riccati recursion (`MpcConfig.gain_refresh`): its update time [s], the
    updates since that reused it, the cost-to-go at each knot (N+1), and its gains (N, nu, nx)."""

    t: float
    since: int
    to_go: list
    K: np.ndarray


def state_difference(x: np.ndarray, x_ref: np.ndarray) -> np.ndarray:
    """x - x_ref with the angle differences wrapped to [-pi, pi)."""
    d = x - x_ref
    d[3:6] = (d[3:6] + np.pi) % (2 * np.pi) - np.pi
    return d


def _leg_torque_maps(robot: PinRobot, reference: ControlReference) -> tuple[np.ndarray, np.ndarray]:
    """Per reference sample: the map from each leg's contact force [N] to its four joint torques,
    ``-J_c,leg^T`` (the contact-point Jacobian, spin included, at the IK's posture), Shape
    (n, 4, 4, 3); and the joint torques that hold the legs' own weight there, Shape (n, 4, 4)."""
    model, data = robot.model, robot.data
    n = reference.n
    maps = np.zeros((n, 4, 4, 3))
    offsets = np.zeros((n, 4, 4))
    q = pin.neutral(model)
    for k in range(n):
        q[0:3] = reference.base_pos[k]
        w, x, y, z = pin.Quaternion(reference.base_R[k]).coeffs()[[3, 0, 1, 2]]
        q[3:7] = (x, y, z, w)
        q[robot.q_joint] = reference.joint_pos[k]
        robot.wheel_centres(q)
        g = pin.computeGeneralizedGravity(model, data, q)
        for leg in range(4):
            cols = robot.v_joint[4 * leg : 4 * leg + 4]
            J = robot.contact_jacobian(q, leg, reference.normal[k, leg])
            maps[k, leg] = -J[:, cols].T
            offsets[k, leg] = g[cols]
    return maps, offsets


def _srb_step_linearization(
    mass: float, inertia_B: np.ndarray, com_B: np.ndarray, gravity_W: np.ndarray, h: float
) -> ca.Function:
    """casadi: (x, u, r) -> (F, dF/dx, dF/du) of one RK4 step of length h of the single rigid body,
    u the forces in units of F_SCALE held over the step, r the four contact points (12,) [m].

    p' = v;  Theta' = E(Theta)^-1 omega;  v' = sum f / m + g;
    omega' = R I_B^-1 R^T (sum (r_i - c) x f_i - omega x R I_B R^T omega),  c = p + R c_B.
    """
    x = ca.SX.sym("x", NX)
    u = ca.SX.sym("u", NU)
    r = ca.SX.sym("r", NU)
    rhs_of = _srb_rhs(mass, inertia_B, com_B, gravity_W)

    def rhs(xx):
        return rhs_of(xx, u, r)[0]

    k1 = rhs(x)
    k2 = rhs(x + 0.5 * h * k1)
    k3 = rhs(x + 0.5 * h * k2)
    k4 = rhs(x + h * k3)
    F = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return ca.Function("srb_step", [x, u, r], [F, ca.jacobian(F, x), ca.jacobian(F, u)])


def _srb_rhs(mass: float, inertia_B: np.ndarray, com_B: np.ndarray, gravity_W: np.ndarray):
    """(x, u, r) -> (x', R_WB) of the single rigid body (symbolic; `_srb_step_linearization`'s
    equations), u the forces in units of F_SCALE, r the contact points (12,) [m]."""
    I_B = ca.DM(inertia_B)
    I_B_inv = ca.DM(np.linalg.inv(inertia_B))
    c_B = ca.DM(com_B)

    def rhs(xx, u, r):
        roll, pitch, yaw = xx[3], xx[4], xx[5]
        cr, sr, cp, sp, cy, sy = ca.cos(roll), ca.sin(roll), ca.cos(pitch), ca.sin(pitch), ca.cos(yaw), ca.sin(yaw)
        R = ca.vertcat(
            ca.horzcat(cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr),
            ca.horzcat(sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr),
            ca.horzcat(-sp, cp * sr, cp * cr),
        )
        w = xx[9:12]
        roll_rate = (cy * w[0] + sy * w[1]) / cp
        euler_rate = ca.vertcat(roll_rate, -sy * w[0] + cy * w[1], w[2] + sp * roll_rate)
        f = [u[3 * i : 3 * i + 3] * F_SCALE for i in range(4)]
        com = xx[0:3] + R @ c_B
        moment = sum(ca.cross(r[3 * i : 3 * i + 3] - com, f[i]) for i in range(4))
        moment -= ca.cross(w, R @ (I_B @ (R.T @ w)))
        acc = (f[0] + f[1] + f[2] + f[3]) / mass + ca.DM(gravity_W)
        return ca.vertcat(xx[6:9], euler_rate, acc, R @ (I_B_inv @ (R.T @ moment))), R

    return rhs


def _wheel_step_linearization(
    mass: float, inertia_B: np.ndarray, com_B: np.ndarray, gravity_W: np.ndarray, h: float
) -> ca.Function:
    """casadi: (x, u, s, c, w, n) -> (F, dF/dx, dF/d[u; s]) of one step of length h of the
    wheel-aware model (the module docstring): x (24,) the state with the contact points, u the
    forces in units of F_SCALE and s the rolling speeds [m/s], held over the step; c (4,) 1 for a
    wheel in contact over the step, 0 in the air; w (12,) the plan's contact-point velocities (a
    swinging wheel's); n (12,) the terrain normals at the contact points.

    Contact points: ``r_i+ = r_i + h r_i'`` with, for a stance wheel, ``r_i' = s_i d_i``, ``d_i``
    the base's x axis at the step's start projected onto the plane of normal n_i and normalized,
    and for a swinging wheel ``r_i' = w_i`` (exact for a constant heading; within a 50 ms step
    the heading turns by at most a few hundredths of a radian). Base: RK4 of the single rigid body
    of `_srb_step_linearization`, its lever arms the contact points at the step's midpoint,
    ``r_i + h/2 r_i'``. Each point's next value then depends only on itself, the attitude and its
    rolling speed: a sparser Jacobian than RK4 through the points (189 instead of 441 entries of
    dF/dx), and so a smaller factorization of the MPC's QP.
    """
    x = ca.SX.sym("x", NXW)
    u = ca.SX.sym("u", NU)
    s = ca.SX.sym("s", NS)
    c = ca.SX.sym("c", NS)
    w = ca.SX.sym("w", NU)
    n = ca.SX.sym("n", NU)
    rhs_base = _srb_rhs(mass, inertia_B, com_B, gravity_W)
    heading = rhs_base(x[:NX], u, x[NX:])[1][:, 0]
    rates = []
    for i in range(NS):
        ni = n[3 * i : 3 * i + 3]
        d = heading - ca.dot(heading, ni) * ni
        d = d / ca.norm_2(d)
        rates.append(c[i] * s[i] * d + (1 - c[i]) * w[3 * i : 3 * i + 3])
    rates = ca.vertcat(*rates)
    lever_points = x[NX:] + 0.5 * h * rates

    def rhs(xx):
        return rhs_base(xx, u, lever_points)[0]

    base = x[:NX]
    k1 = rhs(base)
    k2 = rhs(base + 0.5 * h * k1)
    k3 = rhs(base + 0.5 * h * k2)
    k4 = rhs(base + h * k3)
    F = ca.vertcat(base + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4), x[NX:] + h * rates)
    us = ca.vertcat(u, s)
    return ca.Function("wheel_step", [x, u, s, c, w, n], [F, ca.jacobian(F, x), ca.jacobian(F, us)])


class FeedbackMpc:
    """The MPC for one robot and reference (`ControlReference` at any rate: it is sampled by time).

    `qp` assembles the update's QP from its terms (`controllers.mpc_terms`): costs
    `StateTracking`, `ForceTracking`, `BaseAcceleration`; constraints `SrbDynamics`,
    `ForceCones` and, with ``torque_limits``, `LegTorqueLimits`.
    """

    def __init__(self, model: ControlModel, reference: ControlReference, config: MpcConfig | None = None):
        if not isinstance(model, ControlModel):
            raise ConfigError(
                f"FeedbackMpc needs a ControlModel (wl_envs.robot.control_model), got {type(model).__name__}; "
                "build one with ControlModel(params, friction) or ControlModel.from_env(env)"
            )
        self.config = cfg = config or MpcConfig()
        self.control_model = model
        self.reference = reference
        self.mass = model.mass
        self.inertia_B = np.array(model.inertia_B)  # about the CoM, base axes [kg m^2]
        self.com_B = np.array(model.com_B)  # CoM offset from the base origin [m]
        self.wheel_radius = model.wheel_radius
        robot = model.pin_robot()
        self.N = cfg.n_knots
        self.wheels = cfg.model == "wheels"
        self.nx = NXW if self.wheels else NX  # the state's size
        self.n_inputs = NU + NS if self.wheels else NU  # forces (and rolling speeds) per knot
        make = _wheel_step_linearization if self.wheels else _srb_step_linearization
        step = make(self.mass, self.inertia_B, self.com_B, model.gravity_W, cfg.knot_dt)
        self._linearize = compiled_numpy(step.map(self.N))
        # the linearization's structural zeros stay out of the QP's pattern (and so out of
        # OSQP's factorization)
        self._structure = tuple(np.array(ca.DM(step.sparsity_out(i), 1)) != 0 for i in (1, 2))
        self.qp = self._build_qp(robot)
        self._euler = (None, None)
        self._prepare_at_reset = self.wheels if cfg.prepare_at_reset is None else cfg.prepare_at_reset
        self.reset()

    def _build_qp(self, robot: PinRobot) -> SparseQpAssembler:
        """The QP's terms and their assembler (fixed sparsity: OSQP keeps its pattern)."""
        cfg, N, nx = self.config, self.N, self.nx
        blocks = {"x": N * nx, "u": N * NU} | ({"s": N * NS} if self.wheels else {})
        self.layout = VariableLayout(**blocks)
        q_diag = np.concatenate([cfg.w_pos, cfg.w_rot, cfg.w_vel, cfg.w_omega]).astype(float)
        S = np.tile(np.eye(3), len(LEGS)) * (F_SCALE / self.mass)  # base acceleration per scaled force
        weights = self._wheel_state_weights(q_diag) if self.wheels else q_diag
        costs = [
            StateTracking(weights, cfg.w_terminal, N),
            ForceTracking(cfg.w_force, NU),
            BaseAcceleration(cfg.w_acc, S),
        ]
        inputs = (("u", NU),)
        if self.wheels:
            costs.append(RollingTracking(cfg.w_rolling, NS))
            inputs = (("u", NU), ("s", NS))
        air_rows = self.wheels if cfg.air_rows is None else cfg.air_rows
        cones = self.cones = ForceCones(
            N, len(LEGS), self.control_model.friction, cfg.f_max / F_SCALE, FRICTION_FACETS, air_rows
        )
        constraints = [SrbDynamics(N, nx, self.n_inputs, inputs, self._structure), cones]
        if cfg.torque_limits:
            torque_map, torque_offset = _leg_torque_maps(robot, self.reference)
            envelopes = self.control_model.envelopes
            if envelopes is not None:
                low, high = envelopes.limits(self.reference.joint_vel)
            else:
                low, high = -self.control_model.torque_limits, self.control_model.torque_limits
            limits = (cfg.torque_margin * low, cfg.torque_margin * high)
            constraints.append(LegTorqueLimits(N, torque_map, torque_offset, *limits))
        qp = SparseQpAssembler(self.layout, N, costs, constraints)
        self.nz, self.n_rows = self.layout.size, qp.n_rows  # the QP's variables and rows
        self._Q = costs[0].Q  # the Riccati recursion's weights are the QP's
        self._R = qp.knot_hessians["u"][0]
        self._R_s = qp.knot_hessians["s"][0] if self.wheels else None
        # the Riccati recursion's input weights in physical units, and its selections of the
        # inputs that act per contact pattern (filled as patterns appear)
        self._R_phys = self._R / F_SCALE**2
        self._scale = np.full(self.n_inputs, F_SCALE)
        if self.wheels:  # the rolling speeds are in m/s, and act only in contact
            self._R_phys = np.block([[self._R_phys, np.zeros((NU, NS))], [np.zeros((NS, NU)), self._R_s]])
            self._scale[NU:] = 1.0
        self._selections: dict = {}
        return qp

    def _wheel_state_weights(self, q_diag: np.ndarray) -> np.ndarray:
        """Q of the wheel-aware model (24 x 24): the base's diagonal weights; each contact point
        against the plan's (`w_contact`); each wheel's horizontal offset from the base position,
        ``(r_i - p)_xy``, against the plan's (`w_offset`), which couples r_i with p."""
        cfg = self.config
        Q = np.zeros((NXW, NXW))
        Q[:NX, :NX] = np.diag(q_diag)
        Q[NX:, NX:] += cfg.w_contact * np.eye(3 * NS)
        for i in range(NS):
            D = np.zeros((2, NXW))
            D[:, 0:2] = -np.eye(2)
            D[:, NX + 3 * i : NX + 3 * i + 2] = np.eye(2)
            Q += cfg.w_offset * D.T @ D
        return Q

    def set_friction(self, mu: float) -> None:
        """The friction coefficient of the force pyramids from the next update on (the
        `ControlModel`'s at construction)."""
        self.cones.set_friction(mu)

    def reset(self) -> None:
        """Forget the plan and the warm start; zero the counters (call at episode start)."""
        self.plan: MpcPlan | None = None
        self._model = None
        self._z = None
        self.stats = MpcStats()
        self._solver = None
        self._riccati: _Recursion | None = None
        if self._prepare_at_reset:  # on the QP of the reference's own state at t = 0, not timed
            x_ref = self._reference_at(np.zeros(1))[1][0]
            self._setup_solver(*self.qp.assemble(self._step(0.0, x_ref, False)))
            self._model = None

    # -- one update ----------------------------------------------------------------------------
    def _reference_at(self, times: np.ndarray):
        ref = self.reference
        idx = ref.indices(times)
        if self._euler[0] is not ref:  # the reference's attitudes as Euler angles, once per reference
            self._euler = (ref, matrix_to_euler(ref.base_R))
        euler = self._euler[1][idx]
        euler[:, 2] = np.unwrap(euler[:, 2])
        x = np.concatenate([ref.base_pos[idx], euler, ref.base_vel[idx], ref.base_omega[idx]], axis=1)
        contact_pt = ref.wheel_centre[idx] - self.wheel_radius * ref.normal[idx]
        if self.wheels:
            x = np.concatenate([x, contact_pt.reshape(len(idx), -1)], axis=1)
        return idx, x, contact_pt

    def rolling_directions(self, base_R: np.ndarray, normal: np.ndarray) -> np.ndarray:
        """Each wheel's rolling direction: the base's x axis projected onto the terrain plane of
        normal `normal` (…, 4, 3), normalized (the wheel-aware model's d_i). `base_R` (…, 3, 3)."""
        heading = base_R[..., :, 0][..., None, :]
        d = heading - np.sum(heading * normal, axis=-1, keepdims=True) * normal
        return d / np.linalg.norm(d, axis=-1, keepdims=True)

    def update(self, t: float, x: np.ndarray, keep_model: bool = False) -> bool:
        """Re-solve from the measured state `x` at time `t` [s]; True when a new plan was made.
        `x`: Shape (12,), or (24,) with the wheels' measured contact points in the wheel-aware model.

        `keep_model` re-uses the local model (linearization) of the last update at the same `t`
        instead of linearizing again: the QP then differs only in x0 (its sensitivity to x0 is K).
        """
        t_start = time.perf_counter()
        self.stats.updates += 1
        step = self._step(t, x, keep_model)
        res = self._solve(t, step)
        self.stats.iterations.append(int(res.info.iter))
        self.stats.last_status = res.info.status
        ok = res.info.status_val in (osqp.SolverStatus.OSQP_SOLVED, osqp.SolverStatus.OSQP_SOLVED_INACCURATE)
        if not ok or res.x is None or not np.all(np.isfinite(res.x)):
            self.stats.failures += 1
            self._timed(t_start)
            return False
        N, z = self.N, res.x
        self._z = z
        X = np.vstack([step.x0, z[self.layout["x"]].reshape(N, self.nx)])
        U = z[self.layout["u"]].reshape(N, NU) * F_SCALE
        U[np.repeat(~step.contact, 3, axis=1)] = 0.0
        K = self._gains(step.models, step.contact, t)
        rolling = z[self.layout["s"]].reshape(N, NS) if self.wheels else None
        self.plan = MpcPlan(t, self.config.knot_dt, X, U, K, step.contact, rolling)
        self._timed(t_start)
        return True

    def _timed(self, t_start: float) -> None:
        """Record the update's wall time, from its start (`perf_counter`) to now: the reference,
        the linearization, the QP's update and solve, and the gains."""
        elapsed = time.perf_counter() - t_start
        self.stats.solve_times_s.append(elapsed)
        if elapsed > 1.0 / self.config.update_rate_hz:
            self.stats.late += 1

    def _step(self, t: float, x: np.ndarray, keep_model: bool) -> MpcStep:
        """The reference over the horizon from `t` and the local model about the real-time
        iteration's linearization point: the previous plan shifted in time (the reference
        before the first plan), with the measured state at the first knot."""
        cfg, N = self.config, self.N
        times = t + cfg.knot_dt * np.arange(N + 1)
        idx, x_ref, contact_pts = self._reference_at(times)
        x0 = np.array(x, dtype=float)
        if x0.shape != (self.nx,):
            raise ValueError(f"the {self.config.model!r} MPC's state has {self.nx} entries, got shape {x0.shape}")
        x0[5] = x_ref[0, 5] + ((x0[5] - x_ref[0, 5] + np.pi) % (2 * np.pi) - np.pi)  # yaw next to the plan's
        mid = self.reference.indices(times[:-1] + 0.5 * cfg.knot_dt)
        contact = self.reference.contact[mid]
        f_ref = self.reference.wheel_force[idx[:-1]] * contact[..., None]
        step = MpcStep(x0, x_ref, contact, mid, f_ref, self.reference.base_acc[idx[:-1]], [])
        nx, nu = self.nx, self.n_inputs
        if self.wheels:
            ref = self.reference
            normal = ref.normal[mid]
            directions = self.rolling_directions(ref.base_R[mid], normal)
            step.s_ref = np.sum(ref.wheel_centre_vel[mid] * directions, axis=-1)
        if keep_model and self._model is not None and self._model[0] == t:
            _, x_lin, u_lin, F, A_all, B_all = self._model
        else:
            if self.plan is not None:
                guess = step.guess = self._shifted_guess(t)
                x_lin = np.vstack([x0, guess[: (N - 1) * nx].reshape(N - 1, nx)])
                rest = guess[N * nx :]
                u_lin = (
                    rest.reshape(N, NU)
                    if not self.wheels
                    else np.hstack([rest[: N * NU].reshape(N, NU), rest[N * NU :].reshape(N, NS)])
                )
            else:
                x_lin = np.vstack([x0, x_ref[1:N]])
                u_lin = np.hstack([step.u_ref, step.s_ref]) if self.wheels else step.u_ref
            if self.wheels:
                args = (
                    x_lin.T,
                    u_lin[:, :NU].T,
                    u_lin[:, NU:].T,
                    contact.astype(float).T,
                    self.reference.wheel_centre_vel[mid].reshape(N, NU).T,
                    normal.reshape(N, NU).T,
                )
            else:
                args = (x_lin.T, u_lin.T, contact_pts[:N].reshape(N, NU).T)
            F, A_all, B_all = self._linearize(*args)
            self._model = (t, x_lin, u_lin, F, A_all, B_all)
        Phi = A_all.reshape(nx, N, nx).transpose(1, 0, 2)  # (N, nx, nx): interval k's
        G = B_all.reshape(nx, N, nu).transpose(1, 0, 2)
        c = F.T - (Phi @ x_lin[:, :, None])[..., 0] - (G @ u_lin[:, :, None])[..., 0]
        step.models = list(zip(Phi, G, c, strict=True))
        return step

    def _solve(self, t: float, step: MpcStep):
        """One OSQP solve of the update's QP (set up on the first update unless at `reset`,
        values updated in place after), warm-started from the previous plan shifted in time."""
        q, Ax, lower, upper = self.qp.assemble(step)
        if self._solver is None:
            self._setup_solver(q, Ax, lower, upper)
        else:
            self._solver.update(q=q, l=lower, u=upper, Ax=Ax)
        if self._z is not None and self.plan is not None:
            guess = step.guess if step.guess is not None else self._shifted_guess(t)
            self._solver.warm_start(x=guess, y=None)
        return self._solver.solve(raise_error=False)

    def _setup_solver(self, q: np.ndarray, Ax: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> None:
        """OSQP set up on the QP's fixed pattern with these values (its scaling and its
        factorization's ordering are computed here)."""
        cfg = self.config
        self._solver = osqp.OSQP()
        self._solver.setup(
            self.qp.P,
            q,
            self.qp.matrix(Ax),
            lower,
            upper,
            verbose=False,
            eps_abs=cfg.eps,
            eps_rel=cfg.eps,
            polishing=cfg.polish,
            max_iter=cfg.max_iter,
            warm_starting=True,
            check_termination=10,
        )

    def _shifted_guess(self, t: float) -> np.ndarray:
        """The previous plan, shifted to the new knot times (held past its end)."""
        plan, N = self.plan, self.N
        times = t + self.config.knot_dt * np.arange(N + 1)
        j, a = plan.intervals(times)
        xs = (1 - a[1:, None]) * plan.x[j[1:]] + a[1:, None] * plan.x[j[1:] + 1]
        us = plan.u[j[:-1]] / F_SCALE
        parts = [xs.reshape(-1), us.reshape(-1)]
        if plan.s is not None:
            parts.append(plan.s[j[:-1]].reshape(-1))
        return np.concatenate(parts)

    def _gains(self, models, contact, t: float) -> np.ndarray:
        """Riccati recursion of the QP's local model and cost, lifted wheels' forces eliminated:
        over the whole horizon, or (`MpcConfig.gain_refresh`) over its first stages from the last
        whole recursion's cost-to-go."""
        cfg, N = self.config, self.N
        K = np.zeros((N, self.n_inputs, self.nx))
        stages, last = N, self._riccati
        if last is not None and last.since + 1 < cfg.gain_refresh:
            shift = (t - last.t) / cfg.knot_dt
            j = round(shift)
            if j >= 1 and abs(shift - j) < 1e-6 and cfg.gain_stages + j <= N:
                stages = cfg.gain_stages
                S = last.to_go[stages + j]
                held = np.minimum(np.arange(stages, N) + j, N - 1)
                K[stages:] = last.K[held]
        if stages == N:
            S = cfg.w_terminal * self._Q
            to_go = [None] * N + [S]
        selections = self._selections  # per contact pattern: the inputs that act, their scale and R
        for k in range(stages - 1, -1, -1):
            Phi, G, _ = models[k]
            key = contact[k].tobytes()
            if key not in selections:
                cols = np.repeat(contact[k], 3)
                if self.wheels:
                    cols = np.concatenate([cols, contact[k]])
                cols = np.flatnonzero(cols)
                selections[key] = (cols, self._scale[cols], self._R_phys[np.ix_(cols, cols)])
            cols, scale_k, R = selections[key]
            B = G[:, cols] / scale_k
            if B.shape[1]:
                BS = B.T @ S
                Kk = -np.linalg.solve(R + BS @ B, BS @ Phi)
                K[k][cols] = Kk
                S = self._Q + Phi.T @ S @ (Phi + B @ Kk)
            else:
                S = self._Q + Phi.T @ S @ Phi
            S = 0.5 * (S + S.T)
            if stages == N:
                to_go[k] = S
        if stages == N:
            self._riccati = _Recursion(t, 0, to_go, K)
        else:
            last.since += 1
        return K

    # -- measured state ------------------------------------------------------------------------
    @staticmethod
    def state_from_pinocchio(robot: PinRobot, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """x = [p, Theta, v_W, omega_W] of the base from pinocchio's (q, v)."""
        R = pin.Quaternion(q[6], q[3], q[4], q[5]).toRotationMatrix()
        return np.concatenate([q[0:3], matrix_to_euler(R), R @ v[0:3], R @ v[3:6]])


def simulate_srb(
    mpc: FeedbackMpc, x0: np.ndarray, duration: float, dt: float = 0.0025, t0: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """Closed loop of the MPC on its own nonlinear single-rigid-body model (the module
    docstring's): updates at the MPC's rate, the policy u* + K dx held over each RK4 step of `dt`
    [s], contact points from the plan. Returns (times (n,), states (n, 12))."""
    ref = mpc.reference
    every = max(1, round(1.0 / (mpc.config.update_rate_hz * dt)))
    step = _srb_step_linearization(mpc.mass, mpc.inertia_B, mpc.com_B, mpc.control_model.gravity_W, dt)

    n = round(duration / dt) + 1
    xs = np.zeros((n, NX))
    xs[0] = x0
    x = np.array(x0, float)
    for i in range(n - 1):
        t = t0 + i * dt
        if i % every == 0:
            mpc.update(t, x)
        k = ref.index(t)
        f = mpc.plan.policy(t, x).reshape(4, 3)
        f[~ref.contact[k]] = 0.0
        points = ref.wheel_centre[k] - mpc.wheel_radius * ref.normal[k]
        x = np.asarray(step(x, f.reshape(-1) / F_SCALE, points.reshape(-1))[0]).reshape(-1)
        xs[i + 1] = x
    return t0 + dt * np.arange(n), xs
