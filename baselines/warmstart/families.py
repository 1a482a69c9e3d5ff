"""Scenario families: a registered scenario (terrain, gait, duration) with randomized goal pose.

The NLP of every member of a family has one structure (the start and goal enter through bounds),
so one decision-vector layout serves the whole family and IPOPT's setup is shared: the periodic
gaits (drive, trot, pace, walk), on flat ground, the ramps and the rough ground.

The gap and the stair are *pinned-schedule* families. A scenario's own contact schedule there
follows its goal (each wheel swings where its planned path crosses the terrain feature,
`wl_envs.gaits.terrain_schedule`), and the schedule sets the NLP's layout: Gap members with goals
1.90-2.19 m ahead had 1,580, 1,604 or 1,628 variables, and no one decision vector serves them.
A pinned family lays every member's NLP out on its base scenario's schedule instead
(`Family.schedule`, `planners.to.solver.plan(..., schedule=)`): the wheels leave and touch down at
the base's times, and the TO moves the motion so that they clear the feature then. Over the
narrow goal ranges below that holds: three Gap members 0.03-0.08 m and 0.03-0.08 rad from the
registered goal solved from the registered plan's primal-dual pair in 10-20 IPOPT iterations;
from the heuristic start on its own schedule, the farthest (2.08, 0.06, 0.08) converged on a plan
failing the dynamics check (exploratory). Their dataset is solved that way (`baselines.warmstart.dataset`).
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass

import numpy as np

from wl_envs.errors import UnknownNameError
from wl_envs.scenarios import SCENARIOS, Scenario, make_scenario

PARAMS = ("goal_x", "goal_y", "goal_yaw")


@dataclass(frozen=True)
class Family:
    """Attributes: name; base: the registered scenario it varies; ranges: (low, high) of each of
    `PARAMS` [m, m, rad], sampled uniformly; pinned_schedule: every member's NLP on the base's
    contact schedule (see the module docstring)."""

    name: str
    base: str
    ranges: tuple[tuple[float, float], ...]
    pinned_schedule: bool = False

    def schedule(self, robot=None):
        """The `ContactSchedule` the members' NLPs are laid out on: the base scenario's, placed on
        its path for `robot` (default parameters when None), for a pinned family; None otherwise
        (each member's own)."""
        if not self.pinned_schedule:
            return None
        from wl_envs.reference import contact_schedule
        from wl_envs.robot.params import default_robot_params

        return contact_schedule(SCENARIOS[self.base], robot or default_robot_params())

    def sample(self, index: int) -> np.ndarray:
        """The parameters of sample `index`, from a seed derived from (family, index)."""
        rng = np.random.default_rng(zlib.crc32(f"{self.name}/{index}".encode()))
        lo, hi = np.array(self.ranges).T
        return lo + (hi - lo) * rng.random(len(PARAMS))

    def scenario(self, params: np.ndarray) -> Scenario:
        x, y, yaw = (float(v) for v in params)
        return make_scenario(self.base, goal_xy=(x, y), goal_yaw=yaw)

    def params_of(self, scenario: Scenario) -> np.ndarray:
        return np.array([scenario.goal_xy[0], scenario.goal_xy[1], scenario.goal_yaw])

    def contains(self, scenario: Scenario, margin: float = 0.0) -> bool:
        """Same terrain, gait, start and duration as the base, and the goal within the ranges
        widened by `margin` times their span."""
        base = SCENARIOS[self.base]
        same = (
            scenario.terrain == base.terrain
            and scenario.gait == base.gait
            and scenario.duration == base.duration
            and scenario.start_xy == base.start_xy
            and scenario.start_yaw == base.start_yaw
        )
        return same and self.in_range(self.params_of(scenario), margin)

    def in_range(self, params: np.ndarray, margin: float = 0.0) -> bool:
        lo, hi = np.array(self.ranges).T
        span = hi - lo
        return bool(np.all(params >= lo - margin * span) and np.all(params <= hi + margin * span))


def split_of(index: int) -> str:
    """train / val / test by sample index (the seed): 10% test, 10% validation."""
    r = index % 10
    return "test" if r == 0 else "val" if r == 1 else "train"


FAMILIES: dict[str, Family] = {
    f.name: f
    for f in (
        Family("drive", "Drive", ((1.2, 2.6), (-0.5, 0.5), (-0.6, 0.6))),
        Family("trot", "TrotForward", ((0.8, 1.5), (-0.6, 0.6), (-0.9, 0.9))),
        Family("pace", "PaceForward", ((0.8, 1.5), (-0.3, 0.3), (-0.5, 0.5))),
        Family("walk", "OverlapWalkCurve", ((0.8, 1.2), (0.2, 0.6), (0.4, 0.8))),
        Family("slope", "Slope", ((2.1, 2.5), (-0.1, 0.1), (-0.15, 0.15))),
        Family("slope_trot", "SlopeTrot", ((1.5, 1.7), (-0.1, 0.1), (-0.15, 0.15))),
        Family("rough", "Rough", ((0.9, 1.5), (-0.2, 0.2), (-0.3, 0.3))),
        Family("gap", "Gap", ((1.9, 2.1), (-0.1, 0.1), (-0.1, 0.1)), pinned_schedule=True),
        Family("stairs", "Stairs", ((2.1, 2.3), (-0.1, 0.1), (-0.1, 0.1)), pinned_schedule=True),
    )
}


def family(name: str) -> Family:
    if name not in FAMILIES:
        raise UnknownNameError("family", name, FAMILIES)
    return FAMILIES[name]


def family_of(scenario: Scenario) -> Family | None:
    """The family that holds `scenario`, or None."""
    for f in FAMILIES.values():
        if f.contains(scenario):
            return f
    return None
