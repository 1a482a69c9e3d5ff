"""The benchmark's two world axes: what reference the controller is given, and how the simulated
world differs from what the controllers believe.

**Reference quality** (`REFERENCES`): ``to`` (the TO's plans, feasible on the 0.01 s grid),
``relaxed`` (the same TO with the thesis's / TOWR's coarse settings: C1 base cubics every 0.1 s,
dynamics collocated every 0.04 s, feasible only at its collocation points) and ``kinematic`` (the
provisional kinematic reference, not dynamically consistent). Every controller is scored against
the reference it was given.

**Conditions** (`CONDITIONS`): what a real robot meets and the controllers are not told. Each
draws its parameters per seed from the ranges documented in `wl_envs.wrappers` (`rng` is seeded
by the task's key less the controller, so every controller meets the same draw).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from wl_envs.errors import ConfigError
from wl_envs.robot.params import RobotParams
from wl_envs.scenarios import parse_scenario
from wl_envs.trajectory import Trajectory

REFERENCES: dict[str, str] = {
    "to": "the TO's plan, feasible on the 0.01 s grid",
    "relaxed": "the TO with the thesis's coarse settings (C1 base cubics every 0.1 s, dynamics every 0.04 s): "
    "dynamics break between its collocation points",
    "kinematic": "the provisional kinematic reference: base and wheel paths without dynamics",
}


@dataclass(frozen=True)
class Condition:
    """How an episode's world differs from what the controllers believe.

    Attributes:
        name: the condition's name in the tables.
        description: one line for the tables' legend.
        reference_variant: the shipped TO reference set tracked on ``to`` references
            (`wl_envs.reference.REFERENCE_VARIANTS`; ``half_mass`` for the thesis's hardware plans).
        wrap: ``wrap(env, rng) -> (env, params)``, the perturbation as Gymnasium wrappers (it
            may return a new env: a terrain mismatch rebuilds the MuJoCo model), and what it drew.
        references: the reference qualities the condition is defined for.
        action_modes: the env action modes it is defined for (`Actuator` models torque-driven
            joints, so ``actuator`` and ``hardware`` exist in the torque mode only; pd-mode
            controllers show "—" there).
    """

    name: str
    description: str
    reference_variant: str = "nominal"
    wrap: Callable | None = None
    references: tuple[str, ...] = tuple(REFERENCES)
    action_modes: tuple[str, ...] = ("torque", "pd")


# -- the perturbations (each returns what it drew, for the episode's row) -------------------------
def _push(env, rng):
    from wl_envs.wrappers import Push

    side = 1.0 if rng.random() < 0.5 else -1.0
    start = float(rng.uniform(0.8, 1.4))
    return Push(env, start_s=start, duration_s=0.1, force=(0.0, side * 150.0, 0.0)), {
        "push_start_s": start,
        "push_force_y_n": side * 150.0,
    }


def _noise(env, rng):
    from wl_envs.wrappers import ObservationNoise

    return ObservationNoise(env), {}


def _low_friction(env, rng):
    from wl_envs.wrappers import TerrainFriction

    return TerrainFriction(env, mu=0.5), {"mu": 0.5}


def _sampled(name: str) -> Callable:
    """The per-seed sampler ``wl_envs.wrappers.<name>`` as a condition's ``wrap``; what it drew is
    read back by `wl_envs.wrappers.condition_params`."""

    def wrap(env, rng):
        from wl_envs import wrappers

        env = getattr(wrappers, name)(env, rng)
        return env, wrappers.condition_params(env)

    wrap.__name__ = f"_{name}"
    return wrap


CONDITIONS: dict[str, Condition] = {
    c.name: c
    for c in (
        Condition("nominal", "the plan's robot and terrain, exact state, no disturbance"),
        Condition(
            "mass_mismatch", "the TO planned with half the true mass (thesis §3.4)", "half_mass", references=("to",)
        ),
        Condition("push", "150 N lateral for 0.1 s (15 N s) at a random time in 0.8-1.4 s, random side", wrap=_push),
        Condition("noise", "Gaussian noise on the state estimate (wl_envs.wrappers.DEFAULT_NOISE)", wrap=_noise),
        Condition("low_friction", "terrain friction 0.5 in simulation, 0.8 in the plan", wrap=_low_friction),
        Condition(
            "actuator",
            "transport delay 0-25 ms, torque lag 0-2.3 ms, strength x0.9-1.1 "
            "(on the env's DC-motor torque-speed envelope)",
            wrap=_sampled("sample_actuator"),
            action_modes=("torque",),
        ),
        Condition(
            "latency",
            "the controller reads the state 0-5 ms late",
            wrap=_sampled("sample_latency"),
            action_modes=("torque",),
        ),
        Condition(
            "estimation",
            "state estimate with velocity bias, colored noise, gravity tilt and odometry drift",
            wrap=_sampled("sample_state_estimate"),
        ),
        Condition(
            "model_mismatch",
            "unmodelled 0-5 kg payload off the CoM, link masses x0.9-1.1",
            wrap=_sampled("sample_model_mismatch"),
        ),
        Condition(
            "terrain_mismatch",
            "ground +-2 cm, step height +-2 cm, edges +-3 cm off the plan",
            wrap=_sampled("sample_terrain_mismatch"),
        ),
        Condition("friction", "friction U(0.5, 1.25), planned 0.8", wrap=_sampled("sample_friction")),
        Condition(
            "hardware",
            "terrain, friction, model, actuator, estimation and latency together (wl_envs.wrappers.hardware)",
            wrap=_sampled("hardware"),
            action_modes=("torque",),
        ),
    )
}


def task_reference(scenario: str, reference: str, condition: Condition, robot: RobotParams) -> Trajectory:
    """The reference an episode's controllers are given (and scored against): `scenario` is a
    scenario spec (`wl_envs.scenarios.parse_scenario`), its TO plans shipped, cached or planned
    on demand by the one path every env takes (`wl_envs.reference.resolve_reference`)."""
    from wl_envs.reference import REFERENCE_VARIANTS, resolve_reference

    if reference not in condition.references:
        raise ConfigError(
            f"condition {condition.name!r} is defined for references {', '.join(condition.references)}, "
            f"not {reference!r}"
        )
    variant = "relaxed" if reference == "relaxed" else condition.reference_variant
    factor = REFERENCE_VARIANTS[variant].mass_factor if reference != "kinematic" else 1.0
    return resolve_reference(parse_scenario(scenario), robot, reference, mass_factor=factor)
