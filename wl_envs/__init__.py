"""wl-envs: a Gymnasium benchmark suite for a wheeled-legged quadruped in MuJoCo.

``import wl_envs`` registers ``wl_envs/<Scenario>-v0`` for every scenario in
`wl_envs.scenarios.SCENARIOS`; ``gym.make("wl_envs/Gap-v0", action_mode="pd", gap_width=0.3)``
passes keywords to `WheeledLeggedEnv` (and scenario overrides through it: a custom scenario tracks
its TO plan, planned on first use and cached; see `wl_envs.reference.resolve_reference`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import gymnasium as gym

from wl_envs.errors import ConfigError, PlanningError, TrajectoryFormatError, UnknownNameError, WlEnvsError
from wl_envs.metrics import RolloutLog, TrackingErrors, tracking_errors
from wl_envs.robot.params import RobotParams, default_robot_params
from wl_envs.scenarios import SCENARIOS, Scenario, make_scenario, scenario_names
from wl_envs.terrain import make_terrain
from wl_envs.trajectory import Trajectory

if TYPE_CHECKING:
    from wl_envs.env import WheeledLeggedEnv

__version__ = "0.1.0"

__all__ = [
    "SCENARIOS",
    "ConfigError",
    "PlanningError",
    "RobotParams",
    "RolloutLog",
    "Scenario",
    "TrackingErrors",
    "Trajectory",
    "TrajectoryFormatError",
    "UnknownNameError",
    "WheeledLeggedEnv",
    "WlEnvsError",
    "default_robot_params",
    "env_id",
    "make_env",
    "make_scenario",
    "make_terrain",
    "scenario_names",
    "tracking_errors",
]


def env_id(scenario: str) -> str:
    """The Gymnasium id of a registered scenario."""
    if scenario not in SCENARIOS:
        raise UnknownNameError("scenario", scenario, SCENARIOS)
    return f"wl_envs/{scenario}-v0"


def __getattr__(name: str):
    # the env (and MuJoCo with it) is imported on first use: planning needs neither (`wl_envs.lazy`)
    if name == "WheeledLeggedEnv":
        from wl_envs.env import WheeledLeggedEnv

        return WheeledLeggedEnv
    raise AttributeError(f"module 'wl_envs' has no attribute {name!r}")


def make_env(scenario: str = "Drive", **kwargs) -> gym.Env:
    """A `WheeledLeggedEnv` wrapped in `TimeLimit` at the end of its reference (the entry point
    of every registered id; the step limit depends on the action mode and duration)."""
    from gymnasium.wrappers import TimeLimit

    from wl_envs.env import WheeledLeggedEnv

    env = WheeledLeggedEnv(scenario, **kwargs)
    return TimeLimit(env, max_episode_steps=env.max_episode_steps)


def _register() -> None:
    for name in SCENARIOS:
        id_ = f"wl_envs/{name}-v0"
        if id_ not in gym.registry:
            gym.register(id=id_, entry_point="wl_envs:make_env", kwargs={"scenario": name}, disable_env_checker=False)


_register()
