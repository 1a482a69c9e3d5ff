"""Re-planning in the loop: the expert re-solves its TO from the measured state when it is far
from its reference (issue 18 item 4; the thesis's outlook, §4.2). Experimental, off by default:
on the pushes of `benchmarks/replanning.py` it does not help yet (see there).

`Replanner` holds the TO of the reference the policy tracks (solved once, lazily, at the first
re-plan: the NLP of the reference's scenario and configuration, started from the reference
itself) and re-solves it from the measured base state and wheel contact points with
`planners.replan.replan` (the same NLP: only bounds change, so IPOPT's setup is shared).
`splice` joins the new plan from the re-plan time on to the reference before it, so the
controllers' past is untouched and their future starts where the robot is.

**The simulation is paused while the TO solves**: the policy is called synchronously, so
simulated time does not run during a re-plan. A re-plan takes seconds of wall time on this
machine (`results/replanning.md`: 27-41 IPOPT iterations, 3.6-18.6 s, after 51-53 s for the
reference's own TO), against the 50 ms between two MPC updates: a robot could not
make it on board at this speed; it would keep tracking the old plan meanwhile and start the new
one late by the solve time. What the pause measures is what a re-plan buys if it were fast.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field

import numpy as np

from planners.replan import BaseState, replan
from planners.to.feasibility import DEFAULT_TOLERANCES
from planners.to.formulation import RelaxedTOConfig, TOConfig
from planners.to.solver import TOResult, plan
from wl_envs.errors import ConfigError, PlanningError
from wl_envs.robot.control_model import ControlModel
from wl_envs.rotations import angular_velocity_to_euler_rate
from wl_envs.scenarios import Scenario
from wl_envs.trajectory import Trajectory

_MOTION = ("base_pos", "base_vel", "base_euler", "base_euler_rate", "wheel_pos", "wheel_vel")

REPLAN_SOURCES = {"to": TOConfig, "relaxed": RelaxedTOConfig}
"""The reference sources a re-plan can start from, and their TO configurations."""


REPLAN_TOLERANCES = {
    **DEFAULT_TOLERANCES,
    "dynamics_linear": 0.2,
    "dynamics_angular": 0.2,
    "rolling": 0.1,
    "leg_joint_speed": 1.0,
    "wheel_spin": 2.0,
}
"""The fine-grid check of a re-plan (`planners.to.feasibility`): the shipped references'
(`DEFAULT_TOLERANCES`, for plans made offline) with the dynamics, the wheels' sideways speed and
the joint speeds over their limits let go by what a plan from a disturbed state shows in its first
tenths of a second (trot pushes: 0.1 m g, 0.05 m/s, 0.4 rad/s). A re-plan is a reference for the
MPC and the WBC, which track the relaxed references' 0.08-0.41 m g, and the actuator envelope
clips what the joints cannot give."""


@dataclass(frozen=True)
class ReplanConfig:
    """When the expert re-plans (times in s, lengths in m).

    Attributes:
        threshold_m: the horizontal distance between the estimated base position and the
            reference's that triggers a re-plan (checked at each MPC update on a base node).
        min_interval_s: the least time between two re-plans.
        max_replans: re-plans per episode at most.
        end_margin_s: no re-plan this close to the reference's end (nothing is left to plan).
        tolerances: the fine-grid check a re-plan must pass from its time on (default
            `REPLAN_TOLERANCES`).
        primal_dual: start IPOPT primal-dual from the plan (`planners.to.solver.WARM_START_OPTIONS`):
            fewer iterations, but a second IPOPT setup (the options are the solver's), ~40 s
            once per scenario and process.
        max_iter, max_cpu_time: IPOPT's limits for the re-plans and for the reference's own TO
            (one solver: IPOPT's options are fixed at its setup) [iterations, s]; a disturbance
            no motion of this gait absorbs makes the NLP infeasible, and IPOPT would otherwise
            spend the reference TO's 500 iterations on it. The reference's own TO starts from the
            reference (a trot: 3-10 iterations; the Gap needs more than 60).
    """

    threshold_m: float = 0.1
    min_interval_s: float = 0.5
    max_replans: int = 3
    end_margin_s: float = 0.5
    tolerances: dict | None = None
    primal_dual: bool = False
    max_iter: int = 150
    max_cpu_time: float = 30.0

    def __post_init__(self):
        if not (self.threshold_m > 0 and self.min_interval_s >= 0 and self.max_replans >= 0 and self.end_margin_s >= 0):
            raise ConfigError(
                "ReplanConfig needs threshold_m > 0, min_interval_s >= 0, max_replans >= 0 and end_margin_s >= 0; "
                f"got {self}"
            )
        unknown = set(self.tolerances or {}) - set(DEFAULT_TOLERANCES)
        if unknown:
            raise ConfigError(f"unknown check families {sorted(unknown)}; accepted: {sorted(DEFAULT_TOLERANCES)}")


def reference_config(trajectory: Trajectory) -> TOConfig:
    """The TO configuration a reference was planned with (its metadata's ``to_config``)."""
    source = trajectory.source
    if source not in REPLAN_SOURCES or "to_config" not in trajectory.meta:
        raise ConfigError(
            f"re-planning needs a TO reference (source one of {sorted(REPLAN_SOURCES)} with its to_config), "
            f"got source {source!r}"
        )
    fields = {f.name for f in dataclasses.fields(TOConfig)}
    stored = trajectory.meta["to_config"]
    values = {k: (tuple(v) if isinstance(v, list) else v) for k, v in stored.items() if k in fields}
    return REPLAN_SOURCES[source](**values)


def splice(old: Trajectory, new: Trajectory, t: float) -> Trajectory:
    """`old` before `t` [s], `new` from `t` on (both on the same grid)."""
    if old.t.shape != new.t.shape or not np.allclose(old.t, new.t):
        raise ConfigError("splice needs two trajectories on the same time grid")
    later = new.t >= t - 1e-9
    arrays = {}
    for name in (*_MOTION, "wheel_force", "contact"):
        a, b = getattr(old, name), getattr(new, name)
        mask = later.reshape((-1,) + (1,) * (a.ndim - 1))
        arrays[name] = np.where(mask, b, a)
    meta = {**new.meta, "replanned_at": float(t)}
    return Trajectory(old.t.copy(), **arrays, meta=meta)


@dataclass
class ReplanStats:
    """What the re-planning did in an episode (wall times in s)."""

    replans: int = 0
    failures: int = 0
    times: list = field(default_factory=list)  # the re-plan times [s of the episode]
    wall_s: list = field(default_factory=list)  # each re-plan's wall time, solve and check
    iterations: list = field(default_factory=list)
    first_plan_s: float = float("nan")  # solving the reference's own TO, once per policy
    errors: list = field(default_factory=list)  # the failures' messages


class Replanner:
    """Re-plans the TO of `trajectory` (a ``to`` or ``relaxed`` reference of `scenario`) from
    measured states; see the module docstring."""

    def __init__(self, trajectory: Trajectory, scenario: Scenario, model: ControlModel, config: ReplanConfig | None):
        self.config = config or ReplanConfig()
        self.to_config = dataclasses.replace(
            reference_config(trajectory), max_iter=self.config.max_iter, max_cpu_time=self.config.max_cpu_time
        )
        self.scenario, self.model, self.reference = scenario, model, trajectory
        n_base = max(1, round(trajectory.duration / self.to_config.base_poly_duration))
        self.base_dt = trajectory.duration / n_base
        self.result: TOResult | None = None
        self.tolerances = {**REPLAN_TOLERANCES, **(self.config.tolerances or {})}
        self.reset()

    def reset(self) -> None:
        """A new episode: the counters to zero, the reference's own plan kept."""
        self.stats = ReplanStats(first_plan_s=self.stats.first_plan_s if hasattr(self, "stats") else float("nan"))
        self.current = self.result
        self._last = -np.inf

    def due(self, t: float, error_m: float) -> bool:
        """True when a re-plan should start at `t` [s] for a base position error `error_m` [m]."""
        cfg = self.config
        on_node = abs(round(t / self.base_dt) * self.base_dt - t) < 1e-6 and t > 0
        return (
            on_node
            and error_m > cfg.threshold_m
            and self.stats.replans + self.stats.failures < cfg.max_replans
            and t - self._last >= cfg.min_interval_s
            and t <= self.reference.duration - cfg.end_margin_s
        )

    def _plan_reference(self) -> TOResult:
        if self.result is None:
            t0 = time.perf_counter()
            self.result = plan(self.scenario, config=self.to_config, model=self.model, initial_guess=self.reference)
            self.stats.first_plan_s = time.perf_counter() - t0
            self.current = self.result
        return self.current

    def __call__(self, t: float, x: np.ndarray, wheel_points: np.ndarray) -> TOResult | None:
        """Re-plan at `t` [s] from the measured base state `x` = [p, Theta, v_W, omega_W] (12,)
        and the wheels' contact points (4, 3) [m]; the new plan, or None when it failed (the
        failure counted and its message kept)."""
        self._last = t
        try:
            current = self._plan_reference()
        except PlanningError as e:  # the reference's own TO: no re-plan in this policy's life
            self.stats.failures += 1
            self.stats.errors.append(f"reference TO: {e}")
            self.config = dataclasses.replace(self.config, max_replans=0)
            return None
        x = np.asarray(x, float)
        euler = x[3:6].copy()
        planned_yaw = current.sample([t])["base_euler"][0, 2]
        euler[2] = planned_yaw + (euler[2] - planned_yaw + np.pi) % (2 * np.pi) - np.pi  # the plan's branch
        state = BaseState(x[0:3], x[6:9], euler, angular_velocity_to_euler_rate(euler, x[9:12]))
        t0 = time.perf_counter()
        try:
            new = replan(
                current, t, state, wheel_points, primal_dual=self.config.primal_dual, tolerances=self.tolerances
            )
        except PlanningError as e:
            self.stats.failures += 1
            self.stats.errors.append(str(e))
            self.stats.wall_s.append(time.perf_counter() - t0)
            return None
        self.stats.wall_s.append(time.perf_counter() - t0)
        self.stats.replans += 1
        self.stats.times.append(float(t))
        self.stats.iterations.append(int(new.stats["iterations"]))
        self.current = new
        return new

    def info(self) -> dict:
        """Counters for the episode's row (wall times in s)."""
        st = self.stats
        return {
            "replans": st.replans,
            "replan_failures": st.failures,
            "replan_wall_s_max": float(max(st.wall_s)) if st.wall_s else float("nan"),
            "replan_wall_s_total": float(sum(st.wall_s)),
            "replan_iterations_max": int(max(st.iterations)) if st.iterations else 0,
            "reference_plan_s": float(st.first_plan_s),
        }
