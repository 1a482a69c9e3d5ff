"""Solve the TO of a scenario with IPOPT and return the result as a `Trajectory` (source "to", or
"relaxed" with `planners.to.formulation.relaxed_config`).

`plan(scenario)` builds the NLP from the gait's smart initialization (or a given Trajectory or
decision vector), solves it, checks the plan on the config's fine grid (`planners.to.feasibility`)
and returns it only if it passes. It raises `PlanningError` (with IPOPT's status, the last iterate
and, once checked, its violations) when IPOPT does not report success or the plan fails the check
-- except that a solve stopped at its iteration or CPU cap on an iterate that meets the
constraints and passes the check is returned, flagged ``accepted_at_cap`` in its stats and
metadata."""

from __future__ import annotations

import dataclasses
import hashlib
import logging
import os
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from planners.to.feasibility import failures, feasibility_report
from planners.to.formulation import NlpFormulation, TOConfig
from planners.to.initialization import TrajectoryGuess, guess_from_trajectory, heuristic_guess
from planners.to.nlp_cache import load_or_build
from wl_envs.errors import ConfigError, PlanningError
from wl_envs.gaits import ContactSchedule
from wl_envs.robot.control_model import ControlModel
from wl_envs.robot.params import RobotParams, default_robot_params
from wl_envs.scenarios import Scenario, make_scenario
from wl_envs.trajectory import DT, FORMAT_VERSION, Trajectory

log = logging.getLogger("planners.to")

MAX_SPEED = 2.5  # [m/s] an average speed above this is out of reach (wheel limit 3 m/s)

# IPOPT's primal-dual warm start: a small initial barrier parameter and little push of the point
# and its multipliers away from the bounds, so a start near the solution stays near it (the
# fewest iterations in a sweep of these settings; `benchmarks/warmstart_limits.py`).
WARM_START_OPTIONS = {
    "ipopt.warm_start_init_point": "yes",
    "ipopt.mu_init": 1e-4,
    "ipopt.warm_start_bound_push": 1e-6,
    "ipopt.warm_start_bound_frac": 1e-6,
    "ipopt.warm_start_slack_bound_push": 1e-6,
    "ipopt.warm_start_slack_bound_frac": 1e-6,
    "ipopt.warm_start_mult_bound_push": 1e-6,
}


@dataclass
class TOResult:
    """A solved TO.

    Attributes:
        trajectory: the solution sampled at 50 Hz (source: the config's, "to" or "relaxed").
        w: the solution's decision vector; `layout` describes it block by block.
        layout: list of {name, start, size, shape}.
        stats: IPOPT status, iterations, wall time [s], final constraint violation, sizes.
        nlp: the formulation (its `evaluate` function samples the solution at any time).
        lam_g, lam_x: the multipliers of the constraints and of the variables' bounds at the
            solution (for a primal-dual warm start of a nearby problem).
    """

    trajectory: Trajectory
    w: np.ndarray
    layout: list[dict]
    stats: dict
    nlp: NlpFormulation
    lam_g: np.ndarray
    lam_x: np.ndarray

    def sample(self, times) -> dict[str, np.ndarray]:
        """The solution at arbitrary times [s] (exact spline values and derivatives)."""
        return sample(self.nlp, self.w, times)


def sample(nlp: NlpFormulation, w: np.ndarray, times) -> dict[str, np.ndarray]:
    times = np.asarray(times, float)
    fn = nlp.evaluate.map(len(times))
    out = fn(w, times[None, :])
    names = nlp.evaluate.name_out()
    result = {}
    for name, value in zip(names, out, strict=True):
        v = np.asarray(value)
        if name in ("wheel_pos", "wheel_vel", "wheel_force"):
            result[name] = v.reshape(4, len(times), 3).transpose(1, 0, 2)  # (4, 3N) -> (N, 4, 3)
        elif name == "contact":
            result[name] = v.T > 0.5
        elif name == "durations":
            result[name] = v[:, 0]
        else:
            result[name] = v.T
    return result


def check_reachable(scenario: Scenario) -> None:
    """Reject a goal that no motion reaches in the scenario's duration."""
    speed = scenario.distance / scenario.duration
    if speed > MAX_SPEED:
        raise ConfigError(
            f"goal {scenario.goal_xy} is {scenario.distance:.2f} m away: reaching it in {scenario.duration} s needs "
            f"{speed:.2f} m/s on average, above the {MAX_SPEED} m/s this robot can keep; lengthen the duration"
        )


ASSEMBLED = True
"""`plan` builds its NLPs with their derivatives assembled from their points
(`planners.to.assembly`) instead of casadi's differentiation of one scalar graph in IPOPT's setup:
the same NLP (rows, Jacobian and Hessian equal to rounding), set up in a fraction of the time,
its kernels compiled and the built NLP kept on disk (`planners.to.nlp_cache`)."""

CODEGEN_ENV = "WL_ENVS_TO_CODEGEN"


def compile_kernels() -> bool:
    """Whether `plan` compiles the kernels' local derivatives to C (`planners.to.assembly`; on by
    default). ``WL_ENVS_TO_CODEGEN=0`` keeps them in casadi's VM, for work that plans many
    structures once each, where the first build of each would compile for 5-15 s
    (``WL_ENVS_NO_CODEGEN`` turns off every compiled function, the MPC's too)."""
    return os.environ.get(CODEGEN_ENV, "1") not in ("0", "false", "no", "off")


_SOLVERS: dict[str, ca.Function] = {}
_SOLVER_CACHE_SIZE = 4


def _solver(nlp: NlpFormulation, options: dict) -> ca.Function:
    """IPOPT for this NLP, re-used across scenarios with the same structure.

    The start and goal poses enter the NLP only through variable bounds and the initial point, so
    scenarios of one family (gait, terrain, duration) share one expression graph: its serialized
    form keys a small in-process cache, which saves nlpsol's setup on each solve after the first
    (dataset generation, benchmarks): 13-81 s with casadi's derivatives, under 1 s with the
    assembled ones (a recorded NLP, `planners.to.assembly`)."""
    key = hashlib.sha256((nlp.graph_hash + repr(sorted(options.items()))).encode()).hexdigest()
    if key not in _SOLVERS:
        if len(_SOLVERS) >= _SOLVER_CACHE_SIZE:
            _SOLVERS.pop(next(iter(_SOLVERS)))
        if nlp.recorded:  # IPOPT with the derivatives assembled from the points (planners.to.assembly)
            problem, derivatives = nlp.assembled().functions()
            _SOLVERS[key] = ca.nlpsol("to", "ipopt", problem, options | derivatives)
        else:
            _SOLVERS[key] = ca.nlpsol("to", "ipopt", {"x": nlp.w, "f": nlp.f, "g": nlp.g}, options)
    return _SOLVERS[key]


def _options(config: TOConfig, verbose: bool = False) -> dict:
    return {
        "ipopt.print_level": 5 if verbose else 0,
        "print_time": False,
        "ipopt.max_iter": config.max_iter,
        "ipopt.max_cpu_time": config.max_cpu_time,
        "ipopt.tol": config.tol,
        "ipopt.constr_viol_tol": 1e-6,
        # a feasibility problem with small regularizing costs: stop once the cost stalls
        "ipopt.acceptable_tol": 1e-2,
        "ipopt.acceptable_constr_viol_tol": 1e-6,
        "ipopt.acceptable_iter": 5,
        "ipopt.mu_strategy": "adaptive",
        "ipopt.linear_solver": "mumps",
        # MUMPS without its column permutation (MC64) and with the workspace it estimates, not
        # 10x that: on TrotForward IPOPT's own time (MUMPS's mostly) fell from 4.7 to 2.1 s for
        # 28 iterations instead of 29; the 7 scenarios tried all still solved and passed the
        # check, the Gap in 88 iterations instead of 194 and the Stairs in 90 instead of 199
        # (exploratory, scratch runs; `results/wl_plan_timing.md` has all 10 with it)
        "ipopt.mumps_permuting_scaling": 0,
        "ipopt.mumps_mem_percent": 100,
    }


def plan(
    scenario: Scenario | str,
    robot: RobotParams | None = None,
    config: TOConfig | None = None,
    initial_guess: Trajectory | np.ndarray | None = None,
    verbose: bool = False,
    multipliers: tuple[np.ndarray, np.ndarray] | None = None,
    model: ControlModel | None = None,
    check: bool = True,
    schedule: ContactSchedule | None = None,
) -> TOResult:
    """Solve the TO of `scenario` and check the plan on a fine grid.

    Args:
        scenario: a `Scenario` or a registered name.
        robot: the robot (default parameters when None).
        config: `TOConfig` (defaults when None).
        initial_guess: None for the gait's smart initialization; a `Trajectory` to start from
            (its contact flags give the gait); or a full decision vector laid out as the
            heuristic initialization's (`TOResult.layout`).
        verbose: print IPOPT's iterations.
        multipliers: with a decision vector as `initial_guess`, its constraint and bound
            multipliers `(lam_g, lam_x)` (as `TOResult.lam_g`, `TOResult.lam_x`): IPOPT then starts
            in its primal-dual warm-start mode (`WARM_START_OPTIONS`). A primal guess alone gains
            little: IPOPT pushes a start on or near its bounds back into the interior and restarts its
            barrier parameter, so most of the guess is lost.
        model: what the controllers believe (`wl_envs.robot.control_model.ControlModel`): its
            robot, friction, mass, composite inertia and CoM (default: `robot` with the terrain's
            friction; passing `robot` and a model of another robot is an error).
    """
    if isinstance(scenario, str):
        scenario = make_scenario(scenario)
    if model is not None:
        if robot is not None and robot != model.params:
            raise ConfigError("plan() got a robot and a ControlModel of another robot; pass one of them")
        robot = model.params
    robot = robot or default_robot_params()
    model = model or ControlModel(robot, scenario.terrain.friction)
    config = config or TOConfig()
    check_reachable(scenario)
    mass = config.mass if config.mass is not None else robot.total_mass
    guess, schedule = _guess(scenario, robot, mass, initial_guess, schedule)
    t0 = time.perf_counter()
    if ASSEMBLED:  # from the disk cache of built NLPs, else built (and stored)
        nlp = load_or_build(scenario, robot, schedule, guess, config, model, compiled=compile_kernels())
    else:
        nlp = NlpFormulation(scenario, robot, schedule, guess, config, model=model)
    build_s = time.perf_counter() - t0
    w0 = _initial_point(nlp, initial_guess)
    options = _options(config, verbose)
    duals = _duals(nlp, initial_guess, multipliers)
    if duals:
        options.update(WARM_START_OPTIONS)
    t0 = time.perf_counter()
    solver = _solver(nlp, options)
    setup_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    sol = solver(x0=w0, lbx=nlp.lbw, ubx=nlp.ubw, lbg=nlp.lbg, ubg=nlp.ubg, **duals)
    solve_s = time.perf_counter() - t0
    st = solver.stats()
    w = np.asarray(sol["x"]).ravel()
    stats = _solve_stats(nlp, sol, st, solve_s, build_s + setup_s)
    stats["nlp_build_s"], stats["solver_setup_s"] = build_s, setup_s  # the Python graph; IPOPT's derivatives
    lam_g, lam_x = (np.asarray(sol[k]).ravel() for k in ("lam_g", "lam_x"))
    result = TOResult(
        to_trajectory(nlp, w, scenario, robot, mass, stats), w, nlp.layout.describe(), stats, nlp, lam_g, lam_x
    )
    at_cap = accepted_or_raise(st, stats, w, f"IPOPT did not solve {scenario.name}")
    if check or at_cap:
        t0 = time.perf_counter()
        report = feasibility_report(result, config.check_dt)
        stats["check_time_s"] = time.perf_counter() - t0
        result.trajectory.meta["feasibility"] = {f"dt_{config.check_dt}": report}
        failed = failures(report)
        if failed:
            what = "stopped at its cap" if at_cap else "converged"
            raise PlanningError(
                f"the TO of {scenario.name} {what} ({st['return_status']}, {st['iter_count']} iterations) on a plan "
                f"that fails the {config.check_dt} s feasibility check: "
                + ", ".join(f"{k} {v:.3g} > {tol:g}" for k, (v, tol) in failed.items()),
                status=st["return_status"] if at_cap else CHECK_FAILED,
                last_iterate=w,
                stats=stats,
                violations=report,
                failed=tuple(failed),
                trajectory=result.trajectory,
            )
    if at_cap:
        stats["accepted_at_cap"] = True
    return result


def fallback_starts(scenario: Scenario, config: TOConfig, mass_factor: float = 1.0) -> list[tuple[str, Trajectory]]:
    """The starts `plan_with_fallback` tries after the heuristic, in order: the nearest shipped
    reference of the config's own kind (``"to"`` or ``"relaxed"``), then, for a ``"to"`` plan, the
    nearest relaxed one (`wl_envs.reference.nearest_shipped_reference`). Each (label
    ``"shipped:<set>"``, the Trajectory)."""
    from wl_envs.reference import nearest_shipped_reference

    out = []
    for source in dict.fromkeys((config.source, "relaxed")):
        nearest = nearest_shipped_reference(scenario, source, mass_factor)
        if nearest is not None:
            out.append((f"shipped:{nearest[0]}", nearest[1]))
    return out


def plan_with_fallback(
    scenario: Scenario | str,
    robot: RobotParams | None = None,
    config: TOConfig | None = None,
    model: ControlModel | None = None,
    verbose: bool = False,
    learned: bool = True,
) -> TOResult:
    """`plan` from the learned warm start where a shipped checkpoint's family contains the
    scenario (`baselines.warmstart.inference.learned_start`, with `learned`; its decision vector
    and multipliers, on the family's schedule), else or when that fails from the gait's heuristic guess, and when that
    fails, from the nearest shipped references in turn (`fallback_starts`): the on-demand path's
    planner (``gym.make`` with overrides, ``wl-plan``).

    Why: of the 56 variants of ``results/variant_sweep.md`` the heuristic start failed 7 (gaps and
    stairs: capped, or converged on plans that fail the fine-grid check). The shipped nominal plan
    of the scenario starts three stairs and one gap on the right side of those local minima; the
    other gaps converge from it on plans 3-6 % over the dynamics check, and the relaxed plan (the
    thesis's coarse TO, a smoother motion) starts them well (``benchmarks/variant_sweep.py``
    measures every start). The result's ``stats["initial_guess"]`` says which start it came from
    (``"learned:<family>"``, ``"heuristic"`` or ``"shipped:<set>"``) and ``stats["attempts"]`` what each
    attempt ended with.
    Raises the last attempt's `PlanningError`, its message naming every attempt."""
    if isinstance(scenario, str):
        scenario = make_scenario(scenario)
    config = config or TOConfig()
    mass_factor = 1.0
    if config.mass is not None:
        mass_factor = config.mass / (model.params if model is not None else robot or default_robot_params()).total_mass
    attempts: list[dict] = []
    error: PlanningError | None = None
    starts: list[tuple[str, object]] = [("heuristic", None), *fallback_starts(scenario, config, mass_factor)]
    if learned:
        from baselines.warmstart.inference import learned_start  # numpy only: no torch on this path

        found = learned_start(scenario, robot or default_robot_params(), config, model)
        if found is not None:
            starts.insert(0, (f"learned:{found[0]}", found[1:]))
    for k, (label, guess) in enumerate(starts):
        try:
            if label.startswith("learned"):
                (w, lam_g, lam_x), schedule = guess
                try:
                    result = plan(scenario, robot, config, initial_guess=w, multipliers=(lam_g, lam_x),
                                  verbose=verbose, model=model, schedule=schedule)  # fmt: skip
                except ConfigError as e:  # a checkpoint of another NLP (stale): not a start
                    log.warning("the learned start of %s does not fit its NLP (%s): retrain it", scenario.name, e)
                    continue
            else:
                result = plan(scenario, robot, config, initial_guess=guess, verbose=verbose, model=model)
        except PlanningError as e:
            attempts.append({"initial_guess": label, "status": e.status, "failed": list(e.failed or ())})
            error = e
            if k + 1 < len(starts):
                log.warning("the TO of %s from %s failed (%s); trying from %s", scenario.name, label, e.status,
                            starts[k + 1][0])  # fmt: skip
            continue
        attempts.append({"initial_guess": label, "status": result.stats["status"], "failed": []})
        result.stats["initial_guess"], result.stats["attempts"] = label, attempts
        result.trajectory.meta["initial_guess"] = label
        return result
    tried = "; ".join(f"from {a['initial_guess']}: {a['status']} {','.join(a['failed'])}".strip() for a in attempts)
    raise PlanningError(
        f"{error} (tried {tried})",
        status=error.status,
        last_iterate=error.last_iterate,
        stats={**(error.stats or {}), "attempts": attempts},
        violations=error.violations,
        failed=error.failed,
        trajectory=error.trajectory,
    ) from error


CHECK_FAILED = "Check_Failed"
"""`PlanningError.status` of a converged solve whose plan fails the feasibility check."""

CAP_STATUSES = ("Maximum_Iterations_Exceeded", "Maximum_CpuTime_Exceeded")
"""IPOPT's words for a solve stopped by `TOConfig.max_iter` or `max_cpu_time`. Such a solve's last
iterate is a plan when it meets the NLP's constraints to IPOPT's tolerance and passes the check:
IPOPT can wander at a feasible point whose multipliers do not settle (the nominal Gap with the
composite body: feasible to 1e-8 from iteration ~50, its dual infeasibility rising to 1e2 under a
backtracking line search). It is returned flagged ``accepted_at_cap``, not thrown away."""


ACCEPT_VIOLATION = 1e-6
"""Largest constraint violation of an iterate accepted at the cap (IPOPT's ``constr_viol_tol``)."""


def accepted_or_raise(st: dict, stats: dict, w: np.ndarray, what: str) -> bool:
    """Whether IPOPT's result (its `st` stats, our `stats`) stopped at a cap on an iterate within
    `ACCEPT_VIOLATION` (to be checked before use); raises `PlanningError` ("`what`: status after
    N iterations ...", carrying the iterate `w`) when it neither solved nor stopped so."""
    at_cap = stats["status"] in CAP_STATUSES and stats["constraint_violation"] <= ACCEPT_VIOLATION
    if not (st["success"] or at_cap):
        raise PlanningError(
            f"{what}: {st['return_status']} after {st['iter_count']} iterations "
            f"(constraint violation {stats['constraint_violation']:.2e})",
            status=st["return_status"],
            last_iterate=w,
            stats=stats,
        )
    return at_cap


def _guess(scenario: Scenario, robot: RobotParams, mass: float, initial_guess, schedule=None):
    """The NLP's initial guess and contact schedule: from a given Trajectory, else the gait's
    smart initialization (a decision vector replaces the guess's values later, not its schedule);
    a given `schedule` replaces the one either would use."""
    if isinstance(initial_guess, Trajectory):
        if schedule is not None:
            return TrajectoryGuess(initial_guess, schedule, mass), schedule
        return guess_from_trajectory(initial_guess, mass)
    return heuristic_guess(scenario, robot, mass, schedule)


def _initial_point(nlp: NlpFormulation, initial_guess) -> np.ndarray:
    """IPOPT's starting point: the NLP's own (from its guess), or a given decision vector
    (checked), clipped to the variables' bounds."""
    w0 = nlp.w0
    if isinstance(initial_guess, np.ndarray):
        w0 = np.asarray(initial_guess, float).ravel()
        if w0.shape != nlp.w0.shape or not np.isfinite(w0).all():
            raise ConfigError(
                f"initial decision vector must be finite with {nlp.w0.size} entries (the layout of "
                f"TOResult.layout), got shape {np.shape(initial_guess)}"
            )
    return np.clip(w0, nlp.lbw, nlp.ubw)


def _duals(nlp: NlpFormulation, initial_guess, multipliers) -> dict:
    """IPOPT's starting multipliers ``{lam_g0, lam_x0}`` for a primal-dual warm start (checked);
    empty without `multipliers`."""
    if multipliers is None:
        return {}
    if not isinstance(initial_guess, np.ndarray):
        raise ConfigError("multipliers need a decision vector as initial_guess (the layout of TOResult.layout)")
    lam_g, lam_x = (np.asarray(m, float).ravel() for m in multipliers)
    if lam_g.shape != nlp.lbg.shape or lam_x.shape != nlp.lbw.shape:
        raise ConfigError(
            f"multipliers must have {nlp.lbg.size} (constraints) and {nlp.lbw.size} (variables) entries, "
            f"got {lam_g.size} and {lam_x.size}"
        )
    if not (np.isfinite(lam_g).all() and np.isfinite(lam_x).all()):
        raise ConfigError("multipliers must be finite")
    return {"lam_g0": lam_g, "lam_x0": lam_x}


def _solve_stats(nlp: NlpFormulation, sol: dict, st: dict, solve_s: float, build_s: float) -> dict:
    """What `TOResult.stats` and the trajectory's metadata record of one IPOPT solve (times [s])."""
    w = np.asarray(sol["x"]).ravel()
    g = np.asarray(sol["g"]).ravel()
    violation = float(
        max(
            np.max(nlp.lbg - g, initial=0.0),
            np.max(g - nlp.ubg, initial=0.0),
            np.max(nlp.lbw - w, initial=0.0),
            np.max(w - nlp.ubw, initial=0.0),
        )
    )
    return {
        "solver": "ipopt",
        "status": st["return_status"],
        "success": bool(st["success"]),
        "iterations": int(st["iter_count"]),
        "solve_time_s": solve_s,
        "build_time_s": build_s,
        "constraint_violation": violation,
        "cost": float(sol["f"]),
        # where IPOPT's time went: evaluating casadi's functions, and the rest (IPOPT + MUMPS)
        "function_time_s": float(sum(v for k, v in st.items() if k.startswith("t_wall_nlp_"))),
        "hessian_time_s": float(st.get("t_wall_nlp_hess_l", 0.0)),
        "n_variables": int(nlp.lbw.size),
        "n_constraints": int(nlp.lbg.size),
    }


def to_trajectory(
    nlp: NlpFormulation, w: np.ndarray, scenario: Scenario, robot: RobotParams, mass: float, stats: dict
) -> Trajectory:
    """The solution sampled on the 50 Hz grid."""
    n = round(scenario.duration / DT) + 1
    t = np.arange(n) * DT
    s = sample(nlp, w, t)
    start_pos, start_euler = scenario.start_pose(robot)
    goal_pos, goal_euler = scenario.goal_pose(robot)
    durations = s["durations"][0] if s["durations"].ndim > 1 else s["durations"]
    schedule, k = [], 0
    for ws in nlp.wheels:
        schedule.append([float(d) for d in durations[k : k + len(ws.contact)]])
        k += len(ws.contact)
    meta = {
        "scenario": scenario.name,
        "terrain": scenario.terrain.describe(),
        "gait": scenario.gait,
        "contact_schedule": schedule,
        "mass": mass,
        "inertia": nlp.inertia.tolist(),
        "com_B": nlp.com_B.tolist(),
        "mu": nlp.mu,
        "wheel_radius": robot.wheel_radius,
        "start_pos": start_pos.tolist(),
        "start_euler": start_euler.tolist(),
        "goal_pos": goal_pos.tolist(),
        "goal_euler": goal_euler.tolist(),
        "duration": scenario.duration,
        "source": nlp.config.source,
        "format_version": FORMAT_VERSION,
        "solver": stats,
        "to_config": {k: (list(v) if isinstance(v, tuple) else v) for k, v in dataclasses.asdict(nlp.config).items()},
    }
    force = np.where(s["contact"][..., None], s["wheel_force"], 0.0)
    return Trajectory(
        t,
        s["base_pos"],
        s["base_vel"],
        s["base_euler"],
        s["base_euler_rate"],
        s["wheel_pos"],
        s["wheel_vel"],
        force,
        s["contact"],
        meta,
    )


GOAL_PARAMS = ("goal_x", "goal_y", "goal_yaw")


def goal_sensitivity(result: TOResult, step: float = 1e-3, tol: float = 1e-9) -> dict[str, np.ndarray]:
    """The derivatives of the solution and its multipliers with respect to the goal
    (`GOAL_PARAMS`: x [m], y [m], yaw [rad]), for a first-order (tangential) prediction of the
    solution of a nearby goal.

    By central differences (`step` in m and rad) of IPOPT re-solves warm-started from the
    solution at tolerance `tol`, with the goal moved through the NLP's bounds
    (`NlpFormulation.bounds_for_goal`; the graph and IPOPT's setup are shared). Not the KKT
    system's sensitivity: IPOPT's multipliers of inactive inequalities are small but never zero, so
    the active set is a threshold guess; casadi's nlpsol derivatives count every constraint with a
    nonzero multiplier as active (on a two-variable example with an inactive constraint they give
    (0.5, -0.5) instead of (1, 0)). A re-solve at the goal itself, then six around it of 4-6
    iterations each: ~2 s for a drive member. The scenario and robot are the plan's own
    (`result.nlp`).

    Returns {"w": (nw, 3), "lam_g": (ng, 3), "lam_x": (nw, 3), "iterations": (6,)}. Raises
    `PlanningError` when a re-solve fails.
    """
    nlp = result.nlp
    scenario, robot = nlp.scenario, nlp.robot
    options = {
        **_options(nlp.config),
        **WARM_START_OPTIONS,
        "ipopt.tol": tol,
        "ipopt.constr_viol_tol": tol,
        "ipopt.acceptable_iter": 0,  # no early stop on the acceptable level
    }
    solver = _solver(nlp, options)

    def solve(x0, lam_g0, lam_x0, goal_xy, goal_yaw):
        member = dataclasses.replace(scenario, goal_xy=tuple(goal_xy), goal_yaw=float(goal_yaw))
        lbw, ubw = nlp.bounds_for_goal(*member.goal_pose(robot))
        sol = solver(x0=x0, lam_g0=lam_g0, lam_x0=lam_x0, lbx=lbw, ubx=ubw, lbg=nlp.lbg, ubg=nlp.ubg)
        st = solver.stats()
        if not st["success"]:
            raise PlanningError(
                f"goal sensitivity of {scenario.name}: a re-solve at goal {goal_xy}, yaw {goal_yaw:.4f} ended "
                f"{st['return_status']}",
                status=st["return_status"],
                last_iterate=np.asarray(sol["x"]).ravel(),
                stats={"iterations": int(st["iter_count"])},
            )
        return [np.asarray(sol[k]).ravel() for k in ("x", "lam_g", "lam_x")], int(st["iter_count"])

    p0 = np.array([*scenario.goal_xy, scenario.goal_yaw], float)
    centre, _ = solve(result.w, result.lam_g, result.lam_x, p0[:2], p0[2])
    columns, iterations = [], []
    for k in range(len(GOAL_PARAMS)):
        ends = []
        for sign in (1.0, -1.0):
            p = p0.copy()
            p[k] += sign * step
            z, it = solve(*centre, p[:2], p[2])
            ends.append(z)
            iterations.append(it)
        columns.append([(a - b) / (2 * step) for a, b in zip(*ends, strict=True)])
    out = {name: np.stack([c[m] for c in columns], axis=1) for m, name in enumerate(("w", "lam_g", "lam_x"))}
    out["iterations"] = np.array(iterations)
    return out
