"""All hardware-like conditions at once, drawn from one generator.

`hardware(env, rng)` builds, drawing from `rng` in the order of `HARDWARE_ORDER` (each step's
own draws in the order its sampler documents), and wrapping in that order from the inside out:

1. ``terrain``: `sample_terrain_mismatch` (a new env simulating `perturbed_terrain`);
2. ``friction``: `sample_friction`;
3. ``model``: `sample_model_mismatch` (payload and link masses);
4. ``actuator``: `sample_actuator` (delay, lag, strength; the env's torque–speed envelope after);
5. ``state_estimate``: `sample_state_estimate` (draws the estimate's seed);
6. ``latency``: `sample_latency`, outermost: the controller reads the estimate late.

The same generator state gives the same conditions; `condition_params` reads back what was
drawn, for the benchmark's rows.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from wl_envs.robot.actuators import DriveEnvelopes
from wl_envs.wrappers.actuator import Actuator, sample_actuator
from wl_envs.wrappers.mismatch import (
    Friction,
    ModelMismatch,
    sample_friction,
    sample_model_mismatch,
    sample_terrain_mismatch,
    terrain_difference,
)
from wl_envs.wrappers.sensing import Latency, StateEstimate, sample_latency, sample_state_estimate

HARDWARE_ORDER = ("terrain", "friction", "model", "actuator", "state_estimate", "latency")
_CONDITIONS = {
    Friction: "friction",
    ModelMismatch: "model",
    Actuator: "actuator",
    StateEstimate: "state_estimate",
    Latency: "latency",
}


def hardware(env: gym.Env, rng: np.random.Generator, envelope: DriveEnvelopes | str | None = None) -> gym.Env:
    """`env` under every hardware-like condition, drawn from `rng` (see the module docstring).
    Returns a new env (the terrain is compiled into the model); `env` itself is left as it is.
    `envelope` is the `Actuator`'s (None: the env's own envelope, see `Actuator`)."""
    env = sample_terrain_mismatch(env, rng)
    env = sample_friction(env, rng)
    env = sample_model_mismatch(env, rng)
    env = sample_actuator(env, rng, envelope=envelope)
    env = sample_state_estimate(env, rng)
    return sample_latency(env, rng)


def condition_params(env: gym.Env) -> dict:
    """The parameters of every condition in `env`'s wrapper chain, by condition name (those of
    `HARDWARE_ORDER`), with ``terrain`` the simulated-minus-planned terrain (`terrain_difference`)
    when they differ."""
    out = {}
    base = env.unwrapped
    if base.sim_terrain != base.terrain:
        out["terrain"] = terrain_difference(base.terrain, base.sim_terrain)
    layer = env
    while isinstance(layer, gym.Wrapper):
        for cls, name in _CONDITIONS.items():
            if isinstance(layer, cls):
                out[name] = dict(layer.params)
        layer = layer.env
    return out
