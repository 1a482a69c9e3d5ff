"""PPO (Stable-Baselines3) on a scenario's env in the ``pd`` action mode (50 Hz joint targets and
wheel speeds), on the env's own reward, and the policy that runs a trained model behind the
benchmark's controller contract.

Training runs `n_envs` copies of the env in worker processes (SB3's `SubprocVecEnv`, spawned, with
the module-qualified id ``wl_envs:wl_envs/<Scenario>-v0``) under SB3's `Monitor`, whose CSV holds
every episode's return and length; `train` writes the model (``model.zip``) and that CSV.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from wl_envs.errors import ConfigError


def train(
    scenario: str = "Drive",
    total_steps: int = 100_000,
    seed: int = 0,
    n_envs: int = 2,
    out: str | Path = "runs/ppo",
    subprocess: bool = True,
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
        ppo_kwargs: passed to `stable_baselines3.PPO` (defaults: its own, ``n_steps=1024``).
    """
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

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
        env_kwargs={"action_mode": "pd"},
        monitor_dir=str(out / "monitor"),
        vec_env_cls=SubprocVecEnv if subprocess else DummyVecEnv,
        vec_env_kwargs={"start_method": "spawn"} if subprocess else None,
    )
    kwargs = {"n_steps": 1024, "verbose": 0} | ppo_kwargs
    model = PPO("MlpPolicy", vec, seed=seed, **kwargs)
    t0 = time.perf_counter()
    model.learn(total_timesteps=total_steps)
    wall = time.perf_counter() - t0
    model.save(out / "model")
    vec.close()
    return {"model": out / "model.zip", "monitor": out / "monitor", "wall_s": wall, "steps_per_s": total_steps / wall}


class PpoPolicy:
    """A trained SB3 model behind the benchmark's controller contract (``predict``, ``reset``);
    the env must be in the ``pd`` action mode it was trained in."""

    def __init__(self, env, model):
        from stable_baselines3 import PPO

        self.model = PPO.load(model, device="cpu") if isinstance(model, (str, Path)) else model
        mode = getattr(env.unwrapped, "action_mode", None)
        if mode != "pd":
            raise ConfigError(f"PpoPolicy needs an env in the 'pd' action mode it was trained in, got {mode!r}")
        self.env = env

    def reset(self) -> None:
        """Stateless (an MLP policy): nothing to reset."""

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        obs = np.asarray(observation, np.float32)
        if not np.isfinite(obs).all():
            raise ValueError("PpoPolicy got a non-finite observation")
        action, state = self.model.predict(obs, state=state, episode_start=episode_start, deterministic=deterministic)
        return np.asarray(action, np.float32), state

    def info(self) -> dict:
        return {}
