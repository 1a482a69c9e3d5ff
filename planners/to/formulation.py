"""The TO problem (thesis §2.2.2) assembled from variables, constraints and costs (TOWR's
`NlpFormulation`): which constraints and costs are active is data in `TOConfig`.

Parameterization:

- base position r(t) and Euler angles theta(t): Hermite cubic splines with nodes every
  `base_poly_duration` (fixed durations), their accelerations made continuous at the nodes by
  the `base_continuity` constraint (with C1 splines the base acceleration jumps at every node
  while the forces are continuous, so the dynamics break beside every node however densely
  they are collocated);
- per wheel, phase durations (variables, alternating contact/swing, starting in contact): the
  wheel's contact point p_i(t) is one Hermite spline over all phases, with
  ceil(duration / `contact_poly_duration`) polynomials per contact phase (the wheel rolls, so it
  moves in contact, unlike TOWR's fixed feet) and `swing_polys` per swing; the contact force
  f_i(t) is a spline over contact phases only, so it is zero in swing by construction. Every
  polynomial's duration is its phase's duration over its count, so the durations are
  optimized with the motion (TOWR's phase-based end-effector parameterization).

Forces are scaled by m g / 4 inside the decision vector.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, field
from typing import ClassVar, NamedTuple

import casadi as ca
import numpy as np

from planners.to.constraints import CONSTRAINTS
from planners.to.costs import COSTS
from planners.to.kernels import Kernels
from planners.to.splines import NEVER, active, euler_rates_matrix, hermite, piecewise, select_spline
from planners.to.variables import VariableLayout
from wl_envs.constants import STANDARD_GRAVITY
from wl_envs.errors import ConfigError
from wl_envs.gaits import ContactSchedule
from wl_envs.robot.control_model import ControlModel
from wl_envs.robot.params import LEGS, RobotParams
from wl_envs.scenarios import Scenario

ALL_CONSTRAINTS = tuple(CONSTRAINTS)
"""The constraint families, in the order their rows enter the NLP (`planners.to.constraints`'
registry)."""


@dataclass(frozen=True)
class TOConfig:
    """Settings of the trajectory optimization. Times in s, lengths in m.

    Attributes:
        base_poly_duration: duration of each base polynomial.
        dynamics_dt: spacing of the uniform dynamic collocation points; equal to
            `base_poly_duration` the points sit on the base nodes, where the (continuous,
            piecewise-linear) base acceleration has its kinks, so the largest violations between
            points are smallest. Much denser collocation, or extra points around the contact
            switches, overconstrains the cubics: IPOPT then stops converging on the gaits with
            swings.
        contact_poly_duration: largest duration of a wheel polynomial in contact (a contact
            phase is split into equal polynomials no longer than this).
        swing_polys: polynomials per swing phase.
        box_low, box_high: corners of the box, in the base frame, in which each wheel's contact
            point may move around its nominal position (x forward, y left, z up) [m]. Little room
            downward: the nominal leg is already 83 % extended, so a box reaching further forward
            or down plans wheel positions the legs cannot reach (the IK fails).
        swing_clearance: least height of a swing's middle node over its lift-off and touch-down
            heights and over the terrain below it.
        wheel_clearance_angles, wheel_clearance_margin: the `wheel_clearance` family's angles
            on the wheel's lower rim from its bottom point [deg] and its horizontal and vertical
            margins (dx, dz) [m] (see `planners.to.constraints.wheel_clearance`).
        max_switch_shift: how far each switch between phases may move from its initial time
            (0.02 s: the gaits keep 0.04 s or more between the swings of different wheels, so
            no shift turns an all-wheel rolling phase into a flight phase).
        switch_fraction: ... and at most this fraction of the shorter adjacent phase, so every
            phase keeps at least 1 - 2 x fraction of its initial duration.
        optimize_durations: when False, phase durations are fixed at their initial values.
        force_zero_at_switch: contact forces start and end at zero in every contact phase that
            begins with a touch-down or ends with a lift-off (a continuous force; see below).
        constraints: the active constraint families (a subset of `ALL_CONSTRAINTS`).
        hip_torque_fraction: the share of the leg torque limit the planned contact forces may
            ask of the HAA and HFE joints (massless-leg estimate; the rest is left to the
            controllers' feedback and the legs' own dynamics).
        joint_speed_fraction: the share of the leg joints' and of the wheels' speed limits
            (`RobotParams.joint_velocity_limit`, `wheel_velocity_limit`) the plan may ask for at
            the `joint_speed` family's points; the rest covers the cubics between them, so that
            the 0.01 s grid after IK stays within the limits. Measured on the shipped references:
            the leg joints overshoot their planned bound (6.75 rad/s) by up to 10 % between the
            points (Stairs' knee, 7.43 rad/s), the wheels (36 rad/s) by 0.3 %.
        joint_speed_points_swing, joint_speed_points_contact: where in every swing / contact
            polynomial of a wheel (fractions of it) the `joint_speed` family holds, besides the
            spline's first node. The joint rates peak in the swings; with only the middle and
            the end of each swing polynomial, OverlapWalkCurve's knee reached 10.3 rad/s between
            them (planned <= 6.75), with quarters 7.4 at most over the shipped references (the
            contact polynomials' middle and end suffice there). Each point is a few hundred
            expression nodes: IPOPT's setup takes the longer (TrotForward: 2614 -> 3542 rows).
        costs: weights of the regularizing costs (see `planners.to.costs.COSTS`).
        mass, inertia: override the `ControlModel`'s total mass [kg] and composite inertia
            (principal moments, [kg m^2]) in the plan (the half-mass references); None: the
            model's.
        lift_base_states: the base state (position, Euler angles and their rates) at every time
            that moves with the switch times (a wheel's points) as 12 auxiliary variables, tied to
            the base splines by equality rows (family ``base_lift``): the same NLP, its optimum
            unchanged, but the rows that use the state (kinematic range, joint speeds, hip
            torques, contact frames) no longer carry the spline selection by symbolic time into
            their second derivatives. Off by default (the shipped references were planned without
            it); on TrotForward it cut IPOPT's setup from 39-43 s to 26 s and the Lagrangian's
            Hessian evaluations 4x at the same optimum (`benchmarks/to_profile.py`).
        max_iter, max_cpu_time, tol: IPOPT limits.
        check_dt: step of the feasibility check a plan must pass to be returned
            (`planners.to.feasibility`; 0.01 s, finer than the knots; the relaxed config checks at
            its own 0.04 s collocation step).
    """

    base_poly_duration: float = 0.05
    dynamics_dt: float = 0.05
    contact_poly_duration: float = 0.12
    swing_polys: int = 2
    box_low: tuple[float, float, float] = (-0.15, -0.08, -0.05)
    box_high: tuple[float, float, float] = (0.15, 0.08, 0.15)
    swing_clearance: float = 0.05
    wheel_clearance_angles: tuple[float, ...] = (-80.0, -60.0, -35.0, 0.0, 35.0, 60.0, 80.0)
    wheel_clearance_margin: tuple[float, float] = (0.06, 0.02)
    hip_torque_fraction: float = 0.9
    joint_speed_fraction: float = 0.9
    joint_speed_points_swing: tuple[float, ...] = (0.25, 0.5, 0.75, 1.0)
    joint_speed_points_contact: tuple[float, ...] = (0.5, 1.0)
    max_switch_shift: float = 0.02
    switch_fraction: float = 0.3
    optimize_durations: bool = True
    force_zero_at_switch: bool = True
    constraints: tuple[str, ...] = ALL_CONSTRAINTS
    costs: dict = field(
        default_factory=lambda: {
            "base_acc": 1e-3,
            "euler_acc": 1e-3,
            "force_rate": 1e-6,
            "wheel_speed": 1e-1,
            "wheel_offset": 1e-1,
            "force_norm": 1e-3,
            "swing_acc": 1e-7,
        }
    )
    mass: float | None = None
    inertia: tuple[float, float, float] | None = None
    lift_base_states: bool = False
    max_iter: int = 500
    max_cpu_time: float = 60.0
    tol: float = 1e-6
    check_dt: float = 0.01

    source: ClassVar[str] = "to"
    """The `source` its plans' metadata records (a class attribute, not a setting)."""


RELAXED_CONSTRAINTS = tuple(c for c in ALL_CONSTRAINTS if c not in ("base_continuity", "hip_torque"))
"""The thesis's constraint families (§2.2.2): all but the C2 base joints and the hip torques."""


@dataclass(frozen=True)
class RelaxedTOConfig(TOConfig):
    """`TOConfig` with the defaults of `relaxed_config`; its plans record ``source: "relaxed"``."""

    base_poly_duration: float = 0.1
    dynamics_dt: float = 0.04
    constraints: tuple[str, ...] = RELAXED_CONSTRAINTS
    check_dt: float = 0.04

    source: ClassVar[str] = "relaxed"


def relaxed_config(**overrides) -> RelaxedTOConfig:
    """The TO with the thesis's / TOWR's coarse settings: the ``relaxed`` reference quality.

    - C1 base splines: Hermite cubics of 0.1 s (`base_poly_duration`, TOWR's
      `duration_base_polynomial_`), without the `base_continuity` constraint, as in TOWR;
    - dynamics collocated every 0.04 s (`dynamics_dt`): the thesis's check step, under which its
      TOWR plans were feasible (§3.4, Fig. A.6; TOWR's own default is 0.1 s).

    The base acceleration then jumps at every base node while the forces stay continuous, so the
    dynamics hold at the collocation points only and break between them: a plan of this config
    converges and meets its constraints at its points, and fails the 0.01 s check
    (`planners.to.feasibility`) by design where the base accelerates much (every registered
    scenario but the drive, whose base acceleration is small and smooth).

    `hip_torque` is dropped too: it is this project's addition (the thesis's TO bounds no joint
    torque; see `planners.to.constraints.hip_torque`), and the relaxed references mirror the
    thesis's. `joint_speed` and `wheel_clearance`, also additions, are kept: a relaxed reference is
    a motion the robot's joints can make with wheels that clear the terrain, whatever its
    dynamics. Everything else -- the contact splines, the box, the swing clearance, the switch
    bounds, the costs, IPOPT's limits -- is the default config's. Plans are marked
    ``source: "relaxed"``.

    Measured on the seven registered scenarios (the shipped ``relaxed`` references): all converge
    with these settings unchanged; their largest linear dynamics violation on the 0.01 s grid is
    0.41 m g on the trots, 0.080-0.13 m g on the pace, the overlap walk, the gap and the stairs,
    and 0.0065 m g on the drive (its base acceleration is small and smooth, so it still passes
    the 0.01 s check); at the 0.04 s points, linear and angular, below 1e-6 m g; the joint speeds
    after IK within the limits (legs 7.3 rad/s at most, wheels 36). Without `hip_torque` the
    contact forces ask the HAA / HFE joints (massless-leg estimate, 50 Hz samples) up to 61 N m
    more than 0.9 tau_max (72 N m) on Stairs, 54 on PaceForward, 46 on OverlapWalkCurve, 14 on Gap.

    Args:
        overrides: `TOConfig` fields to change on top of these settings (e.g. ``mass``,
            ``max_cpu_time``).
    """
    return RelaxedTOConfig(**overrides)


WINDOW_MARGIN = 1e-6  # [s]
class Poly(NamedTuple):
    """One polynomial of a wheel spline: phase, index within the phase and the phase's count,
    start time and duration (expressions of the phase durations), first node index."""

    phase: int
    index: int
    count: int
    start: object
    duration: object
    node: int
    end: object
    f0: float
    f1: float


def bounds_for_goal(lbw, ubw, goal_indices, goal_pos, goal_euler) -> tuple[np.ndarray, np.ndarray]:
    """(lbw, ubw) with the goal pose's entries (`NlpFormulation.goal_indices`) fixed at it."""
    lbw, ubw = np.array(lbw, float), np.array(ubw, float)
    lbw[goal_indices] = ubw[goal_indices] = np.r_[goal_pos, goal_euler]
    return lbw, ubw


@dataclass
class WheelStructure:
    """The phase layout of one wheel: per phase, contact or swing, and the cumulative fractions
    of the phase at which its polynomials join (0, ..., 1)."""

    contact: list[bool]
    fractions: list[list[float]]

    @property
    def n_polys(self) -> list[int]:
        return [len(f) - 1 for f in self.fractions]


class NlpFormulation:
    """Builds the NLP for one scenario from its initial guess (a Trajectory and a schedule).

    After construction: `layout` (the decision vector), `w0`, `lbw`, `ubw`, `g`, `lbg`, `ubg`,
    `g_families` (a name per constraint row), `f` (cost), and `evaluate` (a casadi Function
    (w, t) -> sampled motion, used for the output and the feasibility check). `model` is what the
    plan believes of the robot (`wl_envs.robot.control_model.ControlModel`: its mass, composite
    inertia and CoM, and friction, as the MPC's); default: the robot with the terrain's friction.

    `symbols` is the symbols' type: ``casadi.SX`` (default: every point's arithmetic inlined into
    one scalar graph, which IPOPT's setup differentiates) or ``casadi.MX`` (the same rows, with
    the per-point kernels of `kernels` kept as calls: TrotForward lifted, 35 k graph nodes instead
    of 253 k; not used by `plan` yet: casadi's MX derivatives of per-point calls are slower to set
    up and to evaluate than the SX ones, see `benchmarks/to_profile.py`). `record_kernels` (SX
    only) records the batched kernel calls instead of inlining them: `g` and `f` then hold symbols
    for their outputs, and `assembled` gives IPOPT's functions (`planners.to.assembly`; what `plan`
    builds).
    """

    def __init__(
        self,
        scenario: Scenario,
        robot: RobotParams,
        schedule: ContactSchedule,
        guess,
        config: TOConfig,
        model: ControlModel | None = None,
        symbols: type = ca.SX,
        record_kernels: bool = False,
    ):
        self._setup(scenario, robot, schedule, config, model, symbols)
        self._build_variables(guess)
        if record_kernels and symbols is not ca.SX:
            raise ConfigError("record_kernels needs SX symbols")
        self.kernels.recording = record_kernels  # the batched kernel calls (`planners.to.assembly`)
        for name in config.constraints:
            CONSTRAINTS[name](self)
        for name, weight in config.costs.items():
            if weight:
                self._cost = self._cost + weight * COSTS[name](self)
        self.kernels.recording = False
        self._set_lift_starts()
        self.w = self.layout.symbol
        self.g = ca.vertcat(*(r[0] for r in self._rows)) if self._rows else symbols(0, 1)
        self.lbg = np.concatenate([r[1] for r in self._rows]) if self._rows else np.zeros(0)
        self.ubg = np.concatenate([r[2] for r in self._rows]) if self._rows else np.zeros(0)
        self.g_families = [r[3] for r in self._rows for _ in range(r[0].numel())]
        self.f = self._cost
        self.w0, self.lbw, self.ubw = (self.layout.vector(a) for a in ("x0", "lb", "ub"))
        self.row_kernels = list(self.kernels.items())  # those of the rows and the cost (not the sampler's)
        self.evaluate = self._sampler()

    @classmethod
    def initial_point(cls, scenario, robot, schedule, guess, config: TOConfig, model=None) -> tuple[np.ndarray, ...]:
        """(w0, lbw, ubw) of the NLP these arguments build, without building its rows and costs
        (a few milliseconds): the start, goal and guess enter the NLP only there
        (`planners.to.nlp_cache` keeps the rest per structure). Not for lifted base states, whose
        starts follow from the rows."""
        if config.lift_base_states:
            raise ConfigError("initial_point: lifted base states take their starts from the rows; build the NLP")
        self = cls.__new__(cls)
        self._setup(scenario, robot, schedule, config, model, ca.SX)
        self._build_variables(guess)
        return tuple(self.layout.vector(a) for a in ("x0", "lb", "ub"))

    def _setup(self, scenario, robot, schedule, config: TOConfig, model, symbols) -> None:
        """The NLP's parameters (robot, model, scales) and empty containers, before its variables."""
        unknown = set(config.constraints) - set(ALL_CONSTRAINTS)
        if unknown:
            raise ValueError(f"unknown constraint(s) {sorted(unknown)}; valid: {list(ALL_CONSTRAINTS)}")
        self.scenario, self.robot, self.config, self.schedule = scenario, robot, config, schedule
        self.terrain = scenario.terrain
        self.T = scenario.duration
        if model is None:
            model = ControlModel(robot, self.terrain.friction)
        elif model.params != robot:
            raise ConfigError("NlpFormulation got a robot and a ControlModel of another robot")
        self.model = model
        self.mass = config.mass if config.mass is not None else model.mass
        self.inertia = np.diag(config.inertia) if config.inertia is not None else np.array(model.inertia_B)
        self.com_B = np.array(model.com_B)  # the CoM's offset from the base origin [m]
        self.mu = model.friction
        self.f_scale = self.mass * STANDARD_GRAVITY / 4
        self.f_max = robot.max_traction_force
        self.nominal_contact_B = [
            robot.nominal_wheel_centre_B(leg) - np.array([0, 0, robot.wheel_radius]) for leg in LEGS
        ]
        if symbols not in (ca.SX, ca.MX):
            raise ConfigError(f"symbols must be casadi.SX or casadi.MX, got {symbols!r}")
        self.layout = VariableLayout(symbols=symbols)
        self.kernels = Kernels()
        self._grad_h = None
        self.cache: dict = {}  # expressions shared by constraint families (the joint-speed terms)
        self._lifted_states: dict = {}  # by time expression: the lifted base states (`base_state_at`)
        self._lift_starts: list[tuple[str, object]] = []  # (block, expression) whose x0 is set at the end
        self._omega_fn = None
        self._rows: list[tuple[ca.SX, np.ndarray, np.ndarray, str]] = []
        self._row_times: list[tuple[object, int]] = []
        self._row_time_fn: ca.Function | None = None
        self._graph_hash: str | None = None
        self._assembled = None
        self._cost = 0

    # -- variables -----------------------------------------------------------------------------
    def _build_variables(self, guess) -> None:
        """The decision vector: base nodes, then per wheel its switch times, motion nodes and
        force nodes, initialized from `guess` (in that order: the layout of `TOResult.layout`)."""
        self._build_base_variables(guess)
        self.wheels: list[WheelStructure] = []
        self.durations: list[ca.SX] = []
        self.phase_starts: list[list] = []
        self.phase_ends: list[list] = []
        self.motion: list[tuple[list, list]] = []
        self.force: list[tuple[list, list]] = []
        self._switch_bounds: list[tuple[np.ndarray, np.ndarray]] = []
        for i, leg in enumerate(LEGS):
            self._build_wheel_variables(i, leg, guess)

    def _build_base_variables(self, guess) -> None:
        """Base position and Euler-angle nodes with their rates every `base_poly_duration`, the
        first and last fixed at the start and goal pose, at rest."""
        cfg, T, L = self.config, self.T, self.layout
        n_base = max(1, round(T / cfg.base_poly_duration))
        self.base_dt = T / n_base
        times = np.arange(n_base + 1) * self.base_dt
        start_pos, start_euler = self.scenario.start_pose(self.robot)
        goal_pos, goal_euler = self.scenario.goal_pose(self.robot)
        guess_base = guess.base_samples(times)
        bounds = {}
        for name, start, goal in (("base_pos", start_pos, goal_pos), ("base_euler", start_euler, goal_euler)):
            lb, ub = np.full((n_base + 1, 3), -np.inf), np.full((n_base + 1, 3), np.inf)
            lb[0] = ub[0] = start
            lb[-1] = ub[-1] = goal
            bounds[name] = (lb, ub)
        vel_lb, vel_ub = np.full((n_base + 1, 3), -np.inf), np.full((n_base + 1, 3), np.inf)
        vel_lb[[0, -1]] = vel_ub[[0, -1]] = 0.0  # at rest at start and goal
        x0_pos, x0_vel, x0_eul, x0_erate = guess_base
        x0_pos[0], x0_pos[-1], x0_eul[0], x0_eul[-1] = start_pos, goal_pos, start_euler, goal_euler
        x0_vel[[0, -1]] = x0_erate[[0, -1]] = 0.0
        L.add("base_pos", (n_base + 1, 3), x0_pos, *bounds["base_pos"])
        L.add("base_vel", (n_base + 1, 3), x0_vel, vel_lb, vel_ub)
        L.add("base_euler", (n_base + 1, 3), x0_eul, *bounds["base_euler"])
        L.add("base_erate", (n_base + 1, 3), x0_erate, vel_lb, vel_ub)
        self.base_nodes = [L.rows(n) for n in ("base_pos", "base_vel", "base_euler", "base_erate")]
        self.n_base = n_base

    def _build_wheel_variables(self, i: int, leg: str, guess) -> None:
        """Wheel i's switch times (bounded around the schedule's), contact-point motion nodes
        (the first fixed at the starting stance, at rest) and contact-force nodes."""
        cfg, T, L = self.config, self.T, self.layout
        phases = list(self.schedule.phases[i])
        contact = [k % 2 == 0 for k in range(len(phases))]
        ws = WheelStructure(contact, [self._fractions(d, c) for d, c in zip(phases, contact, strict=True)])
        self.wheels.append(ws)
        # the phase durations are optimized through the switch times between phases (a linear
        # change of variables: durations are their differences, summing to T by construction);
        # bounding each switch time keeps every polynomial's time window exact (see time_window)
        switch0 = np.cumsum(phases)[:-1]
        shift = (
            np.array(
                [
                    min(cfg.max_switch_shift, cfg.switch_fraction * min(phases[k], phases[k + 1]))
                    for k in range(len(phases) - 1)
                ]
            )
            if cfg.optimize_durations
            else np.zeros(len(switch0))
        )
        tau = L.add(f"{leg}_switch", (len(switch0),), switch0, switch0 - shift, switch0 + shift)
        bounds = [0.0, *[tau[k] for k in range(len(switch0))], T]
        self._switch_bounds.append((np.r_[0.0, switch0 - shift, T], np.r_[0.0, switch0 + shift, T]))
        self.phase_starts.append(bounds[:-1])
        self.phase_ends.append(bounds[1:])
        self.durations.append([bounds[j + 1] - bounds[j] for j in range(len(phases))])

        # motion nodes: times of the initial guess
        node_t = self._node_times_numeric(i, phases)
        pos0, vel0 = guess.wheel_samples(i, node_t)
        lb, ub = np.full((len(node_t), 3), -np.inf), np.full((len(node_t), 3), np.inf)
        lb[0] = ub[0] = pos0[0]  # the stance the robot starts in
        vlb, vub = np.full((len(node_t), 3), -np.inf), np.full((len(node_t), 3), np.inf)
        vlb[0] = vub[0] = 0.0
        L.add(f"{leg}_pos", (len(node_t), 3), pos0, lb, ub)
        L.add(f"{leg}_vel", (len(node_t), 3), vel0, vlb, vub)
        self.motion.append((L.rows(f"{leg}_pos"), L.rows(f"{leg}_vel")))

        force_t = self._force_times_numeric(i, phases)
        f0, df0 = guess.force_samples(i, force_t)
        f_lb, f_ub = np.full(f0.shape, -np.inf), np.full(f0.shape, np.inf)
        if cfg.force_zero_at_switch:
            # forces fade to zero at lift-off and touch-down: the force is then continuous in
            # time, so the dynamics stay continuous when a switch time crosses a collocation point
            at_switch = (
                (force_t > 1e-9) & (force_t < T - 1e-9) & np.isin(np.round(force_t, 9), np.round(np.r_[switch0], 9))
            )
            f_lb[at_switch] = f_ub[at_switch] = 0.0
            f0[at_switch] = 0.0
        L.add(f"{leg}_force", (len(force_t), 3), f0 / self.f_scale, f_lb, f_ub)
        L.add(f"{leg}_dforce", (len(force_t), 3), df0 / self.f_scale)
        self.force.append(
            (
                [self.f_scale * r for r in L.rows(f"{leg}_force")],
                [self.f_scale * r for r in L.rows(f"{leg}_dforce")],
            )
        )

    @property
    def graph_hash(self) -> str:
        """SHA-256 of the serialized expression graph of (f, g) (with recorded kernel calls, of
        their arguments and outputs, and of the kernels themselves: a kernel may close over the
        terrain, so two terrains' NLPs of one layout differ only there): equal for the NLPs of one
        structure, whatever their bounds (computed once)."""
        if self._graph_hash is None:
            if self.recorded:
                assembled = self.assembled()
                digest = hashlib.sha256(assembled.graph.serialize().encode())
                for group in assembled.groups:
                    digest.update(group.function.serialize().encode())
            else:
                digest = hashlib.sha256(ca.Function("nlp", [self.w], [self.f, self.g]).serialize().encode())
            self._graph_hash = digest.hexdigest()
        return self._graph_hash

    @property
    def recorded(self) -> bool:
        """Whether the rows' batched kernel calls were recorded (``record_kernels``): `g` then
        holds symbols standing for their outputs, and `assembled` gives the NLP's functions."""
        return bool(self.kernels.records)

    def assembled(self):
        """The NLP with its derivatives assembled from its points (`planners.to.assembly`; built
        once, for an NLP built with ``record_kernels=True``)."""
        if self._assembled is None:
            from planners.to.assembly import AssembledNlp  # assembly imports this module

            self._assembled = AssembledNlp(self)
        return self._assembled

    def constraint_function(self) -> ca.Function:
        """The rows g as a casadi Function of the decision vector (recorded or not)."""
        if self.recorded:
            problem, _ = self.assembled().functions()
            return ca.Function("g", [problem["x"]], [problem["g"]])
        return ca.Function("g", [self.w], [self.g])

    @property
    def goal_indices(self) -> np.ndarray:
        """Indices in the decision vector of the goal pose: the last base node's position (3) and
        Euler angles (3), fixed by equal bounds (the goal enters the NLP nowhere else)."""
        pos, eul = self.layout.blocks["base_pos"], self.layout.blocks["base_euler"]
        return np.r_[pos.start + pos.size - 3 : pos.start + pos.size, eul.start + eul.size - 3 : eul.start + eul.size]

    def bounds_for_goal(self, goal_pos, goal_euler) -> tuple[np.ndarray, np.ndarray]:
        """(lbw, ubw) of this NLP with the goal pose replaced: a member of the same family (a
        scenario that differs only in its goal) without rebuilding the expression graph."""
        return bounds_for_goal(self.lbw, self.ubw, self.goal_indices, goal_pos, goal_euler)

    def _fractions(self, d: float, contact: bool) -> list[float]:
        """Where the polynomials of a phase of initial duration d join, as fractions of it.

        Swings: `swing_polys` equal parts; contact: equal parts of at most
        `contact_poly_duration`."""
        cfg = self.config
        n = cfg.swing_polys if not contact else max(1, math.ceil(d / cfg.contact_poly_duration - 1e-9))
        return list(np.linspace(0.0, 1.0, n + 1))

    def _node_times_numeric(self, i: int, phases) -> np.ndarray:
        t, out = 0.0, [0.0]
        for d, fr in zip(phases, self.wheels[i].fractions, strict=True):
            out += [t + d * f for f in fr[1:]]
            t += d
        return np.array(out)

    def _force_times_numeric(self, i: int, phases) -> np.ndarray:
        t, out = 0.0, []
        for d, fr, c in zip(phases, self.wheels[i].fractions, self.wheels[i].contact, strict=True):
            if c:
                out += [t + d * f for f in fr]
            t += d
        return np.array(out)

    # -- polynomial bookkeeping ------------------------------------------------------------------
    def motion_polys(self, i: int) -> list[Poly]:
        """The motion polynomials of wheel i (all phases)."""
        ws, out, node = self.wheels[i], [], 0
        for j, n in enumerate(ws.n_polys):
            for m in range(n):
                out.append(self._poly(i, j, m, n, node))
                node += 1
        return out

    def _poly(self, i: int, j: int, m: int, n: int, node: int) -> Poly:
        """Polynomial m of n in phase j; its end is bit for bit the next one's start."""
        s, e = self.phase_starts[i][j], self.phase_ends[i][j]
        f0, f1 = self.wheels[i].fractions[j][m], self.wheels[i].fractions[j][m + 1]
        start = s if m == 0 else s + f0 * (e - s)
        end = e if m == n - 1 else s + f1 * (e - s)
        return Poly(j, m, n, start, end - start, node, end, f0, f1)

    def force_polys(self, i: int) -> list[Poly]:
        """The force polynomials of wheel i (contact phases only)."""
        ws, out, node = self.wheels[i], [], 0
        for j, (n, c) in enumerate(zip(ws.n_polys, ws.contact, strict=True)):
            if not c:
                continue
            for m in range(n):
                out.append(self._poly(i, j, m, n, node))
                node += 1
            node += 1  # the phase's last node closes it; the next contact phase starts anew
        return out

    def time_window(self, i: int, j: int, a: float = 0.0, b: float = 1.0) -> tuple[float, float]:
        """Bounds on the times (1 - f) s_j + f e_j, f in [a, b], within phase j of wheel i
        (s_j, e_j its switch times). Exact: IPOPT keeps every iterate within the variables' bounds,
        and the expression is linear in f and in the switch times."""
        lo, hi = self._switch_bounds[i]
        t_min = min((1 - f) * lo[j] + f * lo[j + 1] for f in (a, b))
        t_max = max((1 - f) * hi[j] + f * hi[j + 1] for f in (a, b))
        return t_min - WINDOW_MARGIN, t_max + WINDOW_MARGIN

    def _candidates(self, i: int, polys: list[Poly], t_lo: float, t_hi: float) -> list[Poly]:
        """The polynomials of wheel i that can be active somewhere in [t_lo, t_hi]."""
        out = []
        for poly in polys:
            s, e = self.time_window(i, poly.phase, poly.f0, poly.f1)
            if s <= t_hi and e >= t_lo:
                out.append(poly)
        return out

    # -- evaluation ------------------------------------------------------------------------------
    def grid(self, dt: float) -> list[float]:
        """Times 0, dt, 2 dt, ... up to T inclusive (the last one exactly T)."""
        n = max(1, round(self.T / dt))
        return [self.T * k / n for k in range(n + 1)]

    def base_at(self, t: float):
        """Base (pos, vel, acc, euler, erate, eacc) at a numeric time."""
        k = min(int(t / self.base_dt), self.n_base - 1)
        s = t - k * self.base_dt
        P, V, E, R = self.base_nodes
        pos, vel, acc = hermite(P[k], V[k], P[k + 1], V[k + 1], self.base_dt, s)
        eul, erate, eacc = hermite(E[k], R[k], E[k + 1], R[k + 1], self.base_dt, s)
        return pos, vel, acc, eul, erate, eacc

    def base_pose_at(self, t, window: tuple[float, float], with_velocity: bool = False):
        """Base (position, Euler angles[, velocity]) at a symbolic time known to lie in `window`."""
        pos, eul, vel, _ = self.base_state_at(t, window)
        return (pos, eul, vel) if with_velocity else (pos, eul)

    def _lifted(self, t) -> bool:
        """Whether the base state at `t` is an auxiliary variable (`TOConfig.lift_base_states`)."""
        return self.config.lift_base_states and isinstance(t, (ca.SX, ca.MX)) and not t.is_constant()

    def base_state_at(self, t, window: tuple[float, float]):
        """Base (position, Euler angles, velocity, Euler-angle rates) at a symbolic time known to
        lie in `window`; with `TOConfig.lift_base_states`, auxiliary variables (one set per
        distinct time expression) tied to the splines there by ``base_lift`` rows."""
        if not self._lifted(t):
            return self._base_state_expr(t, window)
        key = str(t)
        if key not in self._lifted_states:
            name = f"base_state_{len(self._lifted_states)}"
            expr = ca.vertcat(*self._base_state_expr(t, window, batch=True))
            z = self.layout.add(name, (12,), np.zeros(12))
            inline = ca.vertcat(*self._base_state_expr(t, window)) if self.kernels.recording else expr
            self._lift_starts.append((name, inline))
            self.add("base_lift", z - expr, 0.0, 0.0, t)
            self._lifted_states[key] = (z[0:3], z[3:6], z[6:9], z[9:12])
        return self._lifted_states[key]

    def _set_lift_starts(self) -> None:
        """The lifted base states' initial values: the base splines' at the initial point (their
        expressions involve the base and switch blocks only)."""
        if not self._lift_starts:
            return
        values = ca.Function("lift_start", [self.layout.symbol], [ca.vertcat(*(e for _, e in self._lift_starts))])
        x0 = np.asarray(values(self.layout.vector("x0"))).ravel()
        for k, (name, _) in enumerate(self._lift_starts):
            self.layout.blocks[name].x0 = x0[12 * k : 12 * (k + 1)].copy()

    def _base_state_expr(self, t, window: tuple[float, float], batch: bool = False):
        """`base_state_at` as an expression of the base nodes: the spline's candidate polynomials
        in `window`, the active one selected by 0/1 factors (one kernel per candidate count)."""
        name, state, args = self._base_spline(t, window)
        return self.kernels(f"base_state_{name}", state, args, batch=batch)

    def _base_spline(self, t, window: tuple[float, float]) -> tuple[str, object, list]:
        """(name, function, arguments): the base state at `t` in `window` as `function(*arguments)`,
        its arguments the candidate polynomials' nodes (columns), `t` and their bounds; the name
        tells the candidate count and whether the last one is open-ended."""
        P, V, E, R = self.base_nodes
        lo, hi = window
        ks = [k for k in range(self.n_base) if (k + 1) * self.base_dt >= lo and k * self.base_dt <= hi]
        nodes = [ca.horzcat(*X[ks[0] : ks[-1] + 2]) for X in (P, V, E, R)]
        bounds = np.array([k * self.base_dt for k in ks] + [(ks[-1] + 1) * self.base_dt])
        n, open_end, dt = len(ks), ks[-1] == self.n_base - 1, self.base_dt

        def state(P, V, E, R, t, bounds):
            pos = eul = vel = erate = 0
            for j in range(n):
                start, end = bounds[j], bounds[j + 1]
                on = 1 if n == 1 else active(t, start, end, open_end=open_end and j == n - 1)
                p, v, _ = hermite(P[:, j], V[:, j], P[:, j + 1], V[:, j + 1], dt, t - start)
                e, de, _ = hermite(E[:, j], R[:, j], E[:, j + 1], R[:, j + 1], dt, t - start)
                pos, eul, vel, erate = pos + on * p, eul + on * e, vel + on * v, erate + on * de
            return pos, eul, vel, erate

        return f"{n}_{int(open_end)}", state, [*nodes, t, bounds]

    def base_state_source(self, t, window: tuple[float, float]) -> tuple[str, object, list]:
        """The base state at `t` in `window` for a kernel that takes it in: (name, function,
        arguments) with ``function(*arguments)`` = `base_state_at`. Lifted: the state's variables
        (identity); else the base spline's candidates (`_base_spline`), evaluated inside the
        calling kernel, so its arguments stay affine in the decision vector
        (`planners.to.assembly`)."""
        if self._lifted(t):
            return "lifted", lambda *state: state, list(self.base_state_at(t, window))
        name, state, args = self._base_spline(t, window)
        return f"spline_{name}", state, args

    def wheel_motion_at(self, i: int, t, window=None):
        """(pos, vel, acc) of wheel i's contact point at time t."""
        polys = self.motion_polys(i)
        if window is not None:
            polys = self._candidates(i, polys, *window)
        P, V = self.motion[i]
        return self._piecewise_subset(t, polys, P, V)

    def wheel_force_at(self, i: int, t, window=None):
        """Contact force of wheel i at time t (zero in swing)."""
        polys = self.force_polys(i)
        if window is not None:
            polys = self._candidates(i, polys, *window)
        F, dF = self.force[i]
        return self._piecewise_subset(t, polys, F, dF)[0]

    def _piecewise_subset(self, t, polys, nodes, derivs):
        """The spline at t among the candidate polynomials (`select_spline`: zero where none is
        active; the spline's final polynomial has no upper end, see `piecewise`). One kernel per
        candidate count."""
        if not polys:  # certainly outside the spline here (a force in a swing)
            zero = type(nodes[0]).zeros(nodes[0].shape)
            return zero, zero, zero
        args = self.selection_args(t, polys, nodes, derivs, len(polys))
        return self.kernels(f"spline_{len(polys)}", select_spline, args)

    def selection_args(self, t, polys, nodes, derivs, pad: int) -> list:
        """The arguments of `select_spline` for the spline (`nodes`, `derivs`) at `t` among the
        candidate polynomials `polys`, padded to `pad` candidates with ones never active."""
        if len(polys) > pad:
            raise ValueError(f"{len(polys)} candidate polynomials, more than the {pad} padded")
        zero = type(nodes[0]).zeros(nodes[0].shape)
        columns = [
            ca.horzcat(*(X[poly.node + d] for poly in polys), *([zero] * (pad - len(polys))))
            for X, d in ((nodes, 0), (derivs, 0), (nodes, 1), (derivs, 1))
        ]
        never = [NEVER] * (pad - len(polys))
        times = [ca.horzcat(*(getattr(poly, a) for poly in polys), *never) for a in ("start", "end")]
        durations = ca.horzcat(*(poly.duration for poly in polys), *([1.0] * (pad - len(polys))))
        opens = np.array([[float(poly.node + 2 == len(nodes)) for poly in polys] + [0.0] * (pad - len(polys))])
        return [*columns, *times, durations, opens, t]

    def in_contact_at(self, i: int, t):
        """1 where wheel i is in a contact phase at time t, else 0."""
        out = 0
        ws = self.wheels[i]
        for j, c in enumerate(ws.contact):
            if c:
                last = j == len(ws.contact) - 1  # the last phase runs to T
                out = out + active(t, self.phase_starts[i][j], self.phase_ends[i][j], open_end=last)
        return out

    def normal_at(self, x, y):
        """Unit normal of the planner's (smoothed) terrain at symbolic (x, y), and (dh/dx, dh/dy)."""
        if self._grad_h is None:
            xs, ys = ca.SX.sym("x"), ca.SX.sym("y")
            h = self.terrain.height_smooth(xs, ys)
            self._grad_h = ca.Function("grad_h", [xs, ys], [ca.jacobian(h, xs), ca.jacobian(h, ys)])
        gx, gy = self._grad_h(x, y)
        n = ca.vertcat(-gx, -gy, 1)
        return n / ca.norm_2(n), (gx, gy)

    def angular_velocity(self, eul, erate, eacc):
        """World-frame angular velocity and acceleration from Euler angles and their derivatives."""
        if self._omega_fn is None:
            th, dth, ddth = ca.SX.sym("th", 3), ca.SX.sym("dth", 3), ca.SX.sym("ddth", 3)
            E = euler_rates_matrix(th)
            omega = E @ dth
            self._omega_fn = ca.Function("omega", [th, dth, ddth], [omega, ca.jtimes(omega, th, dth) + E @ ddth])
        return self._omega_fn(eul, erate, eacc)

    def add(self, family: str, expr, lb, ub, time=None) -> None:
        """Register constraint rows lb <= expr <= ub of one family; `time` [s] is when the
        motion they constrain is (a number or an expression of the switch times: the point's
        time, or the end of the interval a row stands for; None: the whole motion), for
        `row_times`."""
        expr = ca.vec(expr) if isinstance(expr, (ca.SX, ca.MX)) else ca.vec(self.layout.symbols(expr))
        n = expr.numel()
        self._rows.append(
            (
                expr,
                np.broadcast_to(np.asarray(lb, float), (n,)).copy(),
                np.broadcast_to(np.asarray(ub, float), (n,)).copy(),
                family,
            )
        )
        self._row_times.append((np.nan if time is None else time, n))

    def row_times(self, w: np.ndarray) -> np.ndarray:
        """Shape (n_constraints,): when the motion each constraint row constrains is [s] (see
        `add`), at the decision vector `w` (the switch times move the rows of the wheels'
        phases); NaN for rows about the whole motion. A re-plan from time t releases the rows
        before t (`planners.replan`). Kept beside the NLP: its expression graph is unchanged."""
        if self._row_time_fn is None:
            symbols = self.layout.symbols
            expanded = [ca.repmat(t if isinstance(t, symbols) else symbols(t), n, 1) for t, n in self._row_times]
            times = ca.vertcat(*expanded) if expanded else symbols(0, 1)
            self._row_time_fn = ca.Function("row_times", [self.w], [times])
        return np.asarray(self._row_time_fn(np.asarray(w, float))).ravel()

    # -- sampling ----------------------------------------------------------------------------------
    def _sampler(self) -> ca.Function:
        t = self.layout.symbols.sym("t")
        P, V, E, R = self.base_nodes
        bounds = [k * self.base_dt for k in range(self.n_base + 1)]
        pos, vel, acc = piecewise(t, bounds, P, V)
        eul, erate, eacc = piecewise(t, bounds, E, R)
        wheel_pos, wheel_vel, wheel_force, contact = [], [], [], []
        for i in range(len(LEGS)):
            p, v, _ = self.wheel_motion_at(i, t)
            wheel_pos.append(p.T)
            wheel_vel.append(v.T)
            wheel_force.append(self.wheel_force_at(i, t).T)
            contact.append(self.in_contact_at(i, t))
        durations = ca.vertcat(*[d for wheel in self.durations for d in wheel])
        return ca.Function(
            "sample",
            [self.w, t],
            [
                pos,
                vel,
                acc,
                eul,
                erate,
                eacc,
                ca.vertcat(*wheel_pos),
                ca.vertcat(*wheel_vel),
                ca.vertcat(*wheel_force),
                ca.vertcat(*contact),
                durations,
            ],
            ["w", "t"],
            [
                "base_pos",
                "base_vel",
                "base_acc",
                "base_euler",
                "base_euler_rate",
                "base_euler_acc",
                "wheel_pos",
                "wheel_vel",
                "wheel_force",
                "contact",
                "durations",
            ],
        )
