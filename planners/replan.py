"""Re-plan a solved TO from a measured state, on the same NLP (thesis §4.2: online trajectory
optimization; OCS2's MPC re-solves its whole problem from the measured state, here the TO does).

`replan(result, t, state)` re-solves `result`'s NLP with the motion before `t` frozen and the base
at `t` fixed to the measured state. Nothing of the NLP's expression graph changes -- only bounds:

- the base node at `t` (which must be a base node's time, a multiple of
  `NlpFormulation.base_dt`) takes the measured position, velocity, Euler angles and their rates;
  the base nodes before it, and every wheel's switch times and force nodes before `t` are fixed
  to the plan's values, and so are its motion nodes before `t` and the position of the next one
  (the polynomial through `t`), shifted horizontally by where the wheel is measured against where
  the plan has it at `t` and vertically by the planner's terrain between the old and the new
  place: each wheel's plan passes within millimetres of the measured wheel at `t` (the next
  node's velocity stays free, so the wheel can follow a base that has slowed or turned, and a
  polynomial's timing follows its phase's switch times, which may still move after `t`);
- switch times after `t` keep their bounds but may not move before `t`;
- the constraint rows about the motion before `t` (`NlpFormulation.row_times`) are released, and
  the base's acceleration continuity at `t` (the measured state starts the motion anew there).

So IPOPT's setup, the longest part of a cold TO (`results/to_profile.json`), is shared with the
plan it starts from (`planners.to.solver._solver`, the same options), and IPOPT starts from that
plan (primal-dual with ``primal_dual``, `WARM_START_OPTIONS`, which is a solver of its own). The
result is checked on the fine grid from `t` on, started at the measured state
(`planners.to.feasibility.feasibility_report`); `PlanningError` when IPOPT fails or the check does.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from planners.to.feasibility import failures, feasibility_report
from planners.to.solver import (
    WARM_START_OPTIONS,
    TOResult,
    _options,
    _solve_stats,
    _solver,
    accepted_or_raise,
    to_trajectory,
)
from wl_envs.errors import ConfigError, PlanningError
from wl_envs.robot.params import LEGS

NODE_TOLERANCE = 1e-6
"""How far [s] a re-plan time may be from a base node's time."""


@dataclass(frozen=True)
class BaseState:
    """The measured base state a re-plan starts from (world frame): position [m], velocity [m/s],
    Euler angles (roll, pitch, yaw, R = Rz Ry Rx) [rad] and their rates [rad/s]."""

    pos: np.ndarray
    vel: np.ndarray
    euler: np.ndarray
    euler_rate: np.ndarray

    def vector(self) -> np.ndarray:
        parts = (self.pos, self.vel, self.euler, self.euler_rate)
        out = np.concatenate([np.asarray(p, float).ravel() for p in parts])
        if out.shape != (12,) or not np.isfinite(out).all():
            raise ConfigError(f"BaseState needs four finite 3-vectors (pos, vel, euler, euler_rate), got {out}")
        return out


def replan_bounds(
    result: TOResult, t: float, state: BaseState, wheel_points: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(x0, lbw, ubw, lbg, ubg, released) of the re-plan at `t` (see the module docstring);
    `released` marks the constraint rows let go. `wheel_points` (4, 3): the wheels' measured
    contact points [m] (None: where the plan has them)."""
    nlp, w = result.nlp, np.asarray(result.w, float)
    k = round(t / nlp.base_dt)
    if abs(k * nlp.base_dt - t) > NODE_TOLERANCE or not 0 < k < nlp.n_base:
        raise ConfigError(
            f"a re-plan starts at an interior base node, a multiple of {nlp.base_dt:g} s in (0, {nlp.T:g}) s; "
            f"got t={t!r}"
        )
    x = state.vector()
    L = nlp.layout
    x0, lbw, ubw = w.copy(), nlp.lbw.copy(), nlp.ubw.copy()

    def fix(idx, values):
        x0[idx] = lbw[idx] = ubw[idx] = values

    for b, name in enumerate(("base_pos", "base_vel", "base_euler", "base_erate")):
        block = L.blocks[name]
        rows = np.arange(block.start, block.start + block.size).reshape(block.shape)
        fix(rows[:k].ravel(), w[rows[:k].ravel()])
        fix(rows[k], x[3 * b : 3 * b + 3])
    planned = result.sample([t])["wheel_pos"][0]  # (4, 3) the plan's contact points at t
    shift = np.zeros((4, 3)) if wheel_points is None else np.asarray(wheel_points, float) - planned
    if shift.shape != (4, 3) or not np.isfinite(shift).all():
        raise ConfigError(f"wheel_points must be a finite (4, 3) array of contact points [m], got {wheel_points!r}")
    for i, leg in enumerate(LEGS):
        sw = L.blocks[f"{leg}_switch"]
        switches = w[sw.slice]
        phases = np.diff(np.r_[0.0, switches, nlp.T])
        for j, s in enumerate(switches):
            idx = sw.start + j
            if s < t:
                fix(idx, s)
            else:
                lbw[idx] = max(lbw[idx], t)
        node_t = nlp._node_times_numeric(i, phases)
        past = np.flatnonzero(node_t < t - NODE_TOLERANCE)
        # the positions of the nodes before t and of the next one (the polynomial through t)
        fixed = np.r_[past, past[-1] + 1] if len(past) and past[-1] + 1 < len(node_t) else past
        pos = L.blocks[f"{leg}_pos"]
        rows = np.arange(pos.start, pos.start + pos.size).reshape(pos.shape)[fixed]
        old = w[rows]
        new = old + np.r_[shift[i, :2], 0.0]
        # moved over the planner's terrain: a node on it stays on it, a swing keeps its height over it
        h = nlp.terrain.height_smooth
        new[:, 2] += np.asarray(h(new[:, 0], new[:, 1]), float) - np.asarray(h(old[:, 0], old[:, 1]), float)
        fix(rows.ravel(), new.ravel())
        vel = L.blocks[f"{leg}_vel"]
        rows = np.arange(vel.start, vel.start + vel.size).reshape(vel.shape)[past].ravel()
        fix(rows, w[rows])
        force_t = nlp._force_times_numeric(i, phases)
        past = np.flatnonzero(force_t < t - NODE_TOLERANCE)
        for name in (f"{leg}_force", f"{leg}_dforce"):
            block = L.blocks[name]
            rows = np.arange(block.start, block.start + block.size).reshape(block.shape)[past].ravel()
            fix(rows, w[rows])
    times = nlp.row_times(w)
    released = times < t - NODE_TOLERANCE
    # the cut: the base's acceleration may jump at t, where the measured state starts anew
    families = np.asarray(nlp.g_families)
    released |= (families == "base_continuity") & (np.abs(times - t) <= NODE_TOLERANCE)
    lbg, ubg = nlp.lbg.copy(), nlp.ubg.copy()
    lbg[released], ubg[released] = -np.inf, np.inf
    return x0, lbw, ubw, lbg, ubg, released


def replan(
    result: TOResult,
    t: float,
    state: BaseState,
    wheel_points: np.ndarray | None = None,
    check_dt: float | None = None,
    primal_dual: bool = False,
    tolerances: dict[str, float] | None = None,
) -> TOResult:
    """The plan re-solved from the measured `state` at time `t` [s] (see the module docstring).

    Args:
        result: the plan to start from (its NLP, solution and multipliers).
        t: the re-plan time, a base node's (a multiple of ``result.nlp.base_dt``) inside the motion.
        state: the measured base state at `t`.
        wheel_points: (4, 3) the wheels' measured contact points at `t` [m] (None: the plan's).
        check_dt: the fine grid's step [s] (default: the plan's config's ``check_dt``).
        primal_dual: start IPOPT primal-dual from the plan (`WARM_START_OPTIONS`; a solver of
            its own, so a second IPOPT setup the first time), else primal from it.
        tolerances: the check's (default `planners.to.feasibility.DEFAULT_TOLERANCES`).

    Returns a `TOResult` over the whole motion (before `t` the old plan, the wheels shifted); its
    stats hold IPOPT's, ``replan_time`` and the check's violations from `t` on
    (``feasibility_from_t``). Raises `PlanningError` (with the last iterate) when IPOPT fails or
    the motion from `t` on fails the check.
    """
    nlp = result.nlp
    t0 = time.perf_counter()
    x0, lbw, ubw, lbg, ubg, released = replan_bounds(result, t, state, wheel_points)
    lam_g = np.where(released, 0.0, result.lam_g)
    options = _options(nlp.config) | (WARM_START_OPTIONS if primal_dual else {})
    solver = _solver(nlp, options)
    duals = {"lam_g0": lam_g, "lam_x0": result.lam_x} if primal_dual else {}
    sol = solver(x0=x0, lbx=lbw, ubx=ubw, lbg=lbg, ubg=ubg, **duals)
    solve_s = time.perf_counter() - t0
    st = solver.stats()
    w = np.asarray(sol["x"]).ravel()
    kept = ~released  # the violation counts the kept rows only
    g = np.asarray(sol["g"]).ravel()
    violation = float(max(np.max(nlp.lbg[kept] - g[kept], initial=0.0), np.max(g[kept] - nlp.ubg[kept], initial=0.0)))
    stats = _solve_stats(nlp, sol, st, solve_s, 0.0)
    stats.update(
        {
            "constraint_violation": max(violation, float(np.max(np.r_[lbw - w, w - ubw], initial=0.0))),
            "replan_time": float(t),
            "released_rows": int(released.sum()),
        }
    )
    scenario, robot = nlp.scenario, nlp.robot
    trajectory = to_trajectory(nlp, w, scenario, robot, nlp.mass, stats)
    trajectory.meta["replanned_at"] = float(t)
    lam_g, lam_x = (np.asarray(sol[k]).ravel() for k in ("lam_g", "lam_x"))
    out = TOResult(trajectory, w, result.layout, stats, nlp, lam_g, lam_x)
    accepted_or_raise(st, stats, w, f"the re-plan of {scenario.name} at t={t:g} s did not solve")
    check_dt = check_dt or nlp.config.check_dt
    report = feasibility_report(
        out, check_dt, t0=t, start=(np.asarray(state.pos, float), np.asarray(state.euler, float))
    )
    stats["feasibility_from_t"] = report
    failed = failures(report, tolerances)
    if failed:
        raise PlanningError(
            f"the re-plan of {scenario.name} at t={t:g} s fails the {check_dt} s check from t on: "
            + ", ".join(f"{k} {v:.3g} > {tol:g}" for k, (v, tol) in failed.items()),
            status="Check_Failed",
            last_iterate=w,
            stats=stats,
            violations=report,
            failed=tuple(failed),
            trajectory=trajectory,
        )
    return out
