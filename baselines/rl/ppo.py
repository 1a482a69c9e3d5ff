"""PPO (Stable-Baselines3) on a scenario's env in the ``pd`` action mode (50 Hz joint targets and
wheel speeds), on the env's own reward, and the policy that runs a trained model behind the
benchmark's controller contract.

Training runs `n_envs` copies of the env in worker processes (SB3's `SubprocVecEnv`, spawned, with
the module-qualified id ``wl_envs:wl_envs/<Scenario>-v0``) under SB3's `Monitor`, whose CSV holds
every episode's return and length. The observations are standardized by SB3's `VecNormalize`
(running mean and variance; rewards left as they are, so returns read as the env's own);
`train` writes the model (``model.zip``), the normalization (``vecnormalize.pkl``) and that CSV.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from wl_envs.errors import ConfigError

LOG_STD_INIT = -1.0
"""Initial log standard deviation of PPO's Gaussian actions: 0.37 of the action range, i.e. 0.18 rad
of leg target and 0.37 of the wheel speed limit (SB3's default, 1.0, has most actions clipped)."""


def train(
    scenario: str = "Drive",
    total_steps: int = 100_000,
    seed: int = 0,
    n_envs: int = 2,
    out: str | Path = "runs/ppo",
    subprocess: bool = True,
    progress: bool = False,
    env_kwargs: dict | None = None,
    **ppo_kwargs,
) -> dict:
    """Train PPO on `scenario` and save it under `out`; returns the model's path, the Monitor's
    CSV, the wall time [s] and the steps per second.

    Args:
        scenario: a registered scenario name.
        total_steps: environment steps (50 Hz, summed over the envs).
        seed: PPO's and the envs' seed.
        n_envs: parallel envs.
        out: output folder.
        subprocess: one worker process per env (False: all in this process, for small runs).
        progress: SB3's progress bar.
        env_kwargs: more keyword arguments of the env (``action_mode`` is ``"pd"``), e.g. the
            reward's ``tracking_position_scale``.
        ppo_kwargs: passed to `stable_baselines3.PPO` (defaults: its own, ``n_steps=1024`` and the
            policy's initial log standard deviation `LOG_STD_INIT`).
    """
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecNormalize

    import wl_envs

    wl_envs.env_id(scenario)  # an unknown name lists the valid ones
    if total_steps < 1 or n_envs < 1:
        raise ConfigError(f"total_steps and n_envs must be >= 1, got {total_steps}, {n_envs}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    vec = make_vec_env(
        f"wl_envs:wl_envs/{scenario}-v0",
        n_envs=n_envs,
        seed=seed,
        env_kwargs=(env_kwargs or {}) | {"action_mode": "pd"},
        monitor_dir=str(out / "monitor"),
        vec_env_cls=SubprocVecEnv if subprocess else DummyVecEnv,
        vec_env_kwargs={"start_method": "spawn"} if subprocess else None,
    )
    vec = VecNormalize(vec, norm_obs=True, norm_reward=False)
    kwargs = {"n_steps": 1024, "verbose": 0, "policy_kwargs": {"log_std_init": LOG_STD_INIT}} | ppo_kwargs
    model = PPO("MlpPolicy", vec, seed=seed, **kwargs)
    t0 = time.perf_counter()
    model.learn(total_timesteps=total_steps, progress_bar=progress)
    wall = time.perf_counter() - t0
    model.save(out / "model")
    vec.save(out / "vecnormalize.pkl")
    vec.close()
    return {
        "model": out / "model.zip",
        "normalization": out / "vecnormalize.pkl",
        "monitor": out / "monitor",
        "wall_s": wall,
        "steps_per_s": total_steps / wall,
    }


class PpoPolicy:
    """A trained SB3 model behind the benchmark's controller contract (``predict``, ``reset``);
    the env must be in the ``pd`` action mode it was trained in."""

    def __init__(self, env, model, normalization=None):
        """`model`: a trained `PPO` or the path of its ``model.zip``; `normalization`: the
        ``vecnormalize.pkl`` it was trained with (default: the one beside a model path, if any)."""
        import pickle

        from stable_baselines3 import PPO

        mode = getattr(env.unwrapped, "action_mode", None)
        if mode != "pd":
            raise ConfigError(f"PpoPolicy needs an env in the 'pd' action mode it was trained in, got {mode!r}")
        if isinstance(model, (str, Path)):
            path = Path(model)
            if normalization is None and (path.parent / "vecnormalize.pkl").exists():
                normalization = path.parent / "vecnormalize.pkl"
            model = PPO.load(path, device="cpu")
        self.model, self.env = model, env
        self.normalization = None
        if normalization is not None:
            with open(normalization, "rb") as f:  # SB3's own pickle of its VecNormalize (written by `train`)
                self.normalization = pickle.load(f)

    def reset(self) -> None:
        """Stateless (an MLP policy): nothing to reset."""

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        obs = np.asarray(observation, np.float32)
        if not np.isfinite(obs).all():
            raise ValueError("PpoPolicy got a non-finite observation")
        if self.normalization is not None:
            obs = self.normalization.normalize_obs(obs).astype(np.float32)
        action, state = self.model.predict(obs, state=state, episode_start=episode_start, deterministic=deterministic)
        return np.asarray(action, np.float32), state

    def info(self) -> dict:
        return {}


CHECKPOINTS = Path(__file__).resolve().parent / "checkpoints"
"""The shipped models, one folder a scenario (``model.zip``, ``vecnormalize.pkl``, ``run.json``),
written by ``benchmarks/ppo_training.py --ship``."""


def shipped_scenarios() -> list[str]:
    """The scenarios a shipped PPO checkpoint covers."""
    return sorted(p.parent.name for p in CHECKPOINTS.glob("*/model.zip"))


def shipped_policy(env) -> PpoPolicy:
    """The shipped checkpoint of the env's scenario behind the controller contract (the
    benchmark's ``ppo`` controller)."""
    from wl_envs.errors import UnknownNameError

    name = env.unwrapped.scenario.name
    if name not in shipped_scenarios():
        raise UnknownNameError("PPO checkpoint scenario", name, shipped_scenarios())
    return PpoPolicy(env, CHECKPOINTS / name / "model.zip")
