"""Record a controller's episodes as a Minari dataset.

Each episode is one benchmark task (`baselines.bench.episode.Task`: scenario, controller,
reference, condition, seed), built by the benchmark's own `make_env`, so a recorded episode is the
episode the table scores: the same reference, the same condition wrappers, the same initial state
(``reset(seed=task.env_seed)``). The actions are what the env applies (the controller's output
clipped to the action space, as float32). Per-step ``infos`` (`INFO_KEYS`) hold fixed-shape arrays,
so every step of every episode has the same structure, as Minari requires:

==================  ======  ==================================================================
key                 shape   meaning
==================  ======  ==================================================================
tracking_error      ()      the base's distance to the reference now [m]
scenario            ()      index into the dataset's ``scenarios`` (its description's JSON)
condition           ()      index into its ``conditions``
seed                ()      the benchmark seed of the episode
mpc_updates         ()      MPC updates so far (expert only; 0 otherwise)
mpc_state_next      (12,)   the MPC's predicted state at its next knot (base position, Euler
                            angles, linear and angular velocity); NaN before the first update
mpc_force           (12,)   its planned contact forces over the current interval [N] (LF, RF,
                            LH, RH, x y z each); NaN before the first update
mpc_contact         (4,)    its contact flags over the current interval
expert_action       (16,)   the controller's own action (the label); the recorded ``actions``
                            are what the env applied: the same, unless the recording added
                            exploration noise (``action_noise``); NaN at the reset
==================  ======  ==================================================================

With ``action_noise`` sigma > 0 the applied action is the controller's plus Gaussian noise of
standard deviation sigma (clipped to [-1, 1]; drawn from a generator seeded by the episode's
seed): the demonstrator is pushed off its own path and its labels show how it comes back (DART,
Laskey et al. 2017), the data that behaviour cloning needs to learn corrections.
"""

from __future__ import annotations

import json
import time
import warnings

import gymnasium as gym
import numpy as np

import wl_envs
from baselines.bench.conditions import CONDITIONS, REFERENCES
from baselines.bench.controllers import CONTROLLERS, resolve
from baselines.bench.episode import RESET_NOISE, Task, make_env
from baselines.bench.runner import parse_names, parse_scenarios
from wl_envs.errors import ConfigError

INFO_KEYS = ("tracking_error", "scenario", "condition", "seed", "mpc_updates", "mpc_state_next", "mpc_force",
             "mpc_contact", "expert_action")  # fmt: skip
"""The per-step ``infos`` of a recorded dataset (see the module docstring)."""


def _step_info(info: dict, policy, scenario: int, condition: int, seed: int, label=None) -> dict:
    """`INFO_KEYS` of one step (or of the reset, with no `label`) as fixed-shape arrays."""
    mpc = getattr(policy, "mpc", None)
    plan = mpc.plan if mpc is not None else None
    return {
        "tracking_error": np.float64(info.get("tracking_error", np.nan)),
        "scenario": np.int64(scenario),
        "condition": np.int64(condition),
        "seed": np.int64(seed),
        "mpc_updates": np.int64(mpc.stats.updates if mpc is not None else 0),
        "mpc_state_next": np.asarray(plan.x[1], float) if plan is not None else np.full(12, np.nan),
        "mpc_force": np.asarray(plan.u[0], float) if plan is not None else np.full(12, np.nan),
        "mpc_contact": np.asarray(plan.contact[0], bool) if plan is not None else np.zeros(4, bool),
        "expert_action": np.full(16, np.nan, np.float32) if label is None else label,
    }


def _column(values: list):
    """One info key over an episode: stacked arrays, or a list of Python scalars (minari 0.5.4's
    arrow storage writes an empty shape for a 1-D array and cannot read it back)."""
    return np.stack(values) if np.ndim(values[0]) else [v.item() for v in values]


def record_episode(task: Task, episode_id: int, scenario: int, condition: int, reset_noise_scale: float = RESET_NOISE,
                   action_noise: float = 0.0):  # fmt: skip
    """One task's episode as a Minari `EpisodeBuffer` (observations and infos: steps + 1 rows,
    the reset's first); `action_noise`: see the module docstring."""
    from minari.data_collector import EpisodeBuffer

    env, _ = make_env(task, reset_noise_scale)
    policy = resolve(task.target or task.controller)(env)
    obs, info = env.reset(seed=task.env_seed)
    policy.reset()
    observations, actions, rewards, terminations, truncations = [obs], [], [], [], []
    infos = [_step_info(info, policy, scenario, condition, task.seed)]
    done, rng = False, np.random.default_rng(task.env_seed)
    while not done:
        action, _ = policy.predict(obs, deterministic=True)
        label = np.clip(np.asarray(action, np.float32), -1.0, 1.0)  # what the env would apply
        applied = label
        if action_noise > 0:
            applied = np.clip(label + action_noise * rng.standard_normal(16), -1.0, 1.0).astype(np.float32)
        obs, reward, terminated, truncated, info = env.step(applied)
        observations.append(obs)
        actions.append(applied)
        rewards.append(float(reward))
        terminations.append(bool(terminated))
        truncations.append(bool(truncated))
        infos.append(_step_info(info, policy, scenario, condition, task.seed, label))
        done = terminated or truncated
    env.close()
    return EpisodeBuffer(
        id=episode_id,
        seed=task.env_seed,
        observations=np.stack(observations),
        actions=np.stack(actions),
        rewards=rewards,
        terminations=terminations,
        truncations=truncations,
        infos={k: _column([i[k] for i in infos]) for k in INFO_KEYS},
    )


def record_dataset(
    dataset_id: str,
    scenarios="Drive",
    conditions="nominal",
    seeds: int = 1,
    controller: str = "expert",
    reference: str = "to",
    reset_noise_scale: float = RESET_NOISE,
    description: str = "",
    progress=None,
    first_seed: int = 0,
    action_noise: float = 0.0,
):
    """Record `controller` on every (scenario, condition, seed) and return the Minari dataset.

    Args:
        dataset_id: Minari's ``(namespace/)name-v(version)``, e.g. ``"wl_envs/expert-v0"``; it
            must not exist yet (`minari.delete_dataset` removes one).
        scenarios, conditions: comma lists or lists (specs as in ``wl-bench``).
        seeds: how many benchmark seeds of each pair: `first_seed` .. `first_seed` + seeds - 1
            (the table scores seeds 0, 1, ...: training data starts elsewhere, e.g. 1000).
        controller: a built-in controller of the benchmark (`baselines.bench.controllers`).
        reference: the reference quality tracked (`baselines.bench.conditions.REFERENCES`).
        reset_noise_scale: as ``wl-bench``'s ``--reset-noise``.
        description: the dataset's description (default: what was recorded).
        progress: called with (episode index, number of episodes) after each episode.
        action_noise: standard deviation of the exploration noise added to the applied actions
            (in action units; the labels stay in ``infos["expert_action"]``).

    The recording itself -- scenarios, conditions, seeds, controller and its cost (``wall_s``,
    ``steps``, ``steps_per_s``) -- is in the dataset's metadata (`recording_summary`).
    """
    import minari

    scenario_list = parse_scenarios(scenarios)
    condition_list = parse_names(conditions, CONDITIONS, "condition")
    if controller not in CONTROLLERS:
        raise ConfigError(f"unknown controller {controller!r}; recordable: {', '.join(CONTROLLERS)}")
    if reference not in REFERENCES:
        raise ConfigError(f"unknown reference {reference!r}; valid: {', '.join(REFERENCES)}")
    if not (isinstance(seeds, int) and seeds >= 1):
        raise ConfigError(f"seeds must be an integer >= 1, got {seeds!r}")
    if not (isinstance(first_seed, int) and first_seed >= 0):
        raise ConfigError(f"first_seed must be an integer >= 0, got {first_seed!r}")
    if not (np.isfinite(action_noise) and 0.0 <= action_noise <= 1.0):
        raise ConfigError(f"action_noise must be in [0, 1] (action units), got {action_noise!r}")
    if dataset_id in minari.list_local_datasets():
        raise ConfigError(f"dataset {dataset_id!r} exists; delete it first (minari.delete_dataset) or pick another id")
    for c in condition_list:
        if reference not in CONDITIONS[c].references:
            raise ConfigError(f"condition {c!r} is defined for references {', '.join(CONDITIONS[c].references)}")
    tasks = [
        (i, j, Task(s, controller, reference, c, seed))
        for i, s in enumerate(scenario_list)
        for j, c in enumerate(condition_list)
        for seed in range(first_seed, first_seed + seeds)
    ]
    buffers, t0 = [], time.perf_counter()
    for n, (i, j, task) in enumerate(tasks):
        buffers.append(record_episode(task, n, i, j, reset_noise_scale, action_noise))
        if progress is not None:
            progress(n + 1, len(tasks))
    wall = time.perf_counter() - t0
    steps = sum(len(b.actions) for b in buffers)
    probe = gym.make(wl_envs.env_id("Drive"), reference="kinematic")  # the spaces, alike in every scenario
    with warnings.catch_warnings():  # no env spec, by design: the episodes' envs differ
        warnings.filterwarnings("ignore", message=r"`(eval_env|code_permalink|author_email)` is set to None")
        warnings.filterwarnings("ignore", message=r"env_spec is None")
        dataset = minari.create_dataset_from_buffers(
            dataset_id,
            buffers,
            observation_space=probe.observation_space,
            action_space=probe.action_space,
            algorithm_name=controller,
            author="wl-envs",
            description=description
            or f"{controller} on wl_envs: {', '.join(scenario_list)} x {', '.join(condition_list)}",
            data_format="arrow",
            requirements=[f"wl-envs=={wl_envs.__version__}"],
        )
    summary = {
        "scenarios": scenario_list,
        "conditions": condition_list,
        "seeds": seeds,
        "first_seed": first_seed,
        "action_noise": action_noise,
        "controller": controller,
        "reference": reference,
        "reset_noise_scale": reset_noise_scale,
        "info_keys": list(INFO_KEYS),
        "wall_s": round(wall, 3),
        "steps": steps,
        "steps_per_s": round(steps / wall, 1),
    }
    dataset.storage.update_metadata({"recording": json.dumps(summary)})
    return dataset


def recording_summary(dataset) -> dict:
    """What `record_dataset` stored of its recording (``dataset.storage.metadata["recording"]``):
    scenarios, conditions, seeds (and the first), action noise, controller, reference,
    `INFO_KEYS`, wall time, steps, steps/s."""
    text = dataset.storage.metadata.get("recording")
    return json.loads(text) if text else {}
