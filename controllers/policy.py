"""The policy interface every controller of the benchmark offers, SB3's:

    action, state = policy.predict(obs, state=None, episode_start=None, deterministic=True)
    policy.reset()

A model-based policy is built for one env (it needs the env's robot, terrain, reference and
control period) and reads the robot's state from the observation alone
(`WheeledLeggedEnv.decode_observation`), so that observation noise applied by a wrapper reaches
it as it would reach a learned policy. `info()` returns its counters and timings for the
episode so far (solver failures, solve times), which the benchmark writes next to the score.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from controllers.contact_force import ContactForceObserver
from controllers.delay_estimate import DelayEstimate
from controllers.friction_estimate import FrictionEstimate
from controllers.reference import ControlReference
from controllers.wbc import WbcConfig, WbcTarget, WholeBodyController
from planners.ik import solve_ik
from wl_envs.errors import ConfigError
from wl_envs.robot.control_model import ControlModel
from wl_envs.robot.params import JOINTS_PER_LEG, LEGS
from wl_envs.trajectory import Trajectory


def unwrap_env(env):
    """The `WheeledLeggedEnv` under any Gymnasium wrappers."""
    base = getattr(env, "unwrapped", env)
    if not hasattr(base, "decode_observation"):
        raise ConfigError(f"expected a wl_envs WheeledLeggedEnv (or a wrapper of one), got {type(base).__name__}")
    return base


class WbcPolicy:
    """Base of the model-based policies: observation -> state -> target -> WBC -> action.

    Subclasses provide `target(k, q, v)`, the WBC target at control step k for the measured
    pinocchio state (q, v). Actions are torques over the limits (the env's torque mode).
    `reference` replaces the env's reference as what the controller tracks (e.g. a learned
    trajectory); the env still scores against its own. `model` replaces what the controller
    believes about the robot and its world (`wl_envs.robot.control_model.ControlModel`; default:
    ``ControlModel.from_env(env)``).
    """

    name = "wbc"

    def __init__(
        self,
        env,
        wbc_config: WbcConfig | None = None,
        reference: Trajectory | None = None,
        model: ControlModel | None = None,
    ):
        base = unwrap_env(env)
        if base.action_mode != "torque":
            raise ConfigError(
                f"{type(self).__name__} needs action_mode='torque' (400 Hz torques), got {base.action_mode!r}"
            )
        self.env = base
        # what the controller tracks: the env's reference unless told otherwise (the episode is
        # scored against the env's reference either way)
        self.trajectory = reference if reference is not None else base.reference
        # what every component believes (IK, WBC and, in the expert, the MPC): by default the
        # env's robot, its terrain's friction and its drives (`ControlModel.from_env`)
        self.control_model = model if model is not None else ControlModel.from_env(base)
        if not isinstance(self.control_model, ControlModel):
            raise ConfigError(f"model must be a ControlModel, got {type(self.control_model).__name__}")
        self.control_model.check_reference(self.trajectory)
        params = self.control_model.params
        self.joints = solve_ik(self.trajectory, params, base.terrain)
        self.reference = ControlReference.from_trajectory(
            self.trajectory, self.joints, base.terrain, params, base.control_dt
        )
        self.wbc = WholeBodyController(self.control_model, base.terrain, wbc_config, dt=base.control_dt)
        self.robot = self.wbc.robot
        cfg = self.wbc.config
        # the loop delay compensated [ticks]: the configured one, else the one identified online
        self.fixed_lookahead = round(cfg.delay_compensation_s / base.control_dt)
        self.lookahead = self.fixed_lookahead
        self.delay_estimate = (
            DelayEstimate(base.control_dt, min_steps=max(1, round(cfg.delay_min_s / base.control_dt)))
            if cfg.delay_estimation and not self.fixed_lookahead
            else None
        )
        # the friction the controllers assume: what they are told, less a margin, lowered on slip
        self.friction_estimate = (
            FrictionEstimate(
                self.control_model.friction,
                base.control_dt,
                self.robot.model,
                self.wbc.v_wheel,
                margin=cfg.friction_margin,
                mu_min=cfg.friction_min,
                min_load_n=cfg.slip_min_load_n,
                opposition=cfg.slip_opposition,
            )
            if cfg.friction_adaptation
            else None
        )
        # which wheels carry load, for the slip detector: from the torques this policy commands
        # (a policy whose torques are not the ones applied, e.g. the pd teacher's expert, sets it
        # to None and the detector goes by the schedule alone)
        v_joint, per_leg = self.wbc.v_joint, len(JOINTS_PER_LEG)
        self.contact_force = (
            ContactForceObserver(
                self.robot.model,
                base.control_dt,
                v_joint,
                [v_joint[per_leg * i : per_leg * (i + 1)] for i in range(len(LEGS))],
                cfg.load_observer_s,
            )
            if cfg.friction_adaptation and cfg.slip_min_load_n > 0
            else None
        )
        self.reset()

    def reset(self) -> None:
        """Clear controller state and counters (call at every episode start)."""
        self.wbc.reset()
        if self.friction_estimate is not None:
            self.friction_estimate.reset()
            self.set_friction(self.friction_estimate.used)
        if self.contact_force is not None:
            self.contact_force.reset()
        if self.delay_estimate is not None:
            self.delay_estimate.reset()
            self.lookahead = 0
        self._commanded = np.zeros(len(self.wbc.v_joint))  # the last tick's torques [N m]
        self._in_flight: list[np.ndarray] = []  # qdd the WBC expected of its last commands
        self._solve_times: list[float] = []
        self._tick_times: list[float] = []
        self._saturated = 0

    def target(self, k: int, q: np.ndarray, v: np.ndarray) -> WbcTarget:
        raise NotImplementedError

    def set_friction(self, mu: float) -> None:
        """The friction coefficient every force cone of the controller uses from now on."""
        self.wbc.set_friction(mu)

    def _act(self, obs: np.ndarray) -> np.ndarray:
        env = self.env
        k, qpos, qvel = env.decode_observation(obs)
        idx = env.index
        q = self.robot.q_from_mujoco(qpos, idx.qpos_joint, idx.qpos_root)
        v = self.robot.v_from_mujoco(qpos, qvel, idx.qvel_joint, idx.qpos_root, idx.qvel_root)
        measured_q, measured_v = q, v
        delay = self.delay_estimate
        if delay is not None:
            self.lookahead = delay.update(measured_v[self.wbc.v_joint])
        if self.lookahead:
            k, q, v = self._predict(k, q, v)
        out = self.wbc.compute(q, v, self.target(k, q, v))
        if delay is not None:
            delay.commanded(None if out.qdd is None else out.qdd[self.wbc.v_joint])
        est, state = self.friction_estimate, self.wbc.last_state
        if est is not None and state is not None:
            load = None
            if self.contact_force is not None:
                load = self.contact_force.update(measured_q, measured_v, self._commanded, state.contact_J, state.normal)
            wheel_spin = measured_v[self.wbc.v_wheel]
            if est.update(measured_q, wheel_spin, out.contact, state.contact_J, state.normal, load, out.force):
                self.set_friction(est.used)
        self._commanded = out.tau
        if self.lookahead or delay is not None:  # the last commands' accelerations, newest last
            self._in_flight.append(out.qdd if out.qdd is not None else np.zeros(self.robot.model.nv))
            del self._in_flight[: -(self.fixed_lookahead or delay.max_steps)]
        self._solve_times.append(out.solve_time_s)
        self._tick_times.append(out.tick_time_s)
        self._saturated += out.saturated
        self.last_output = out
        return (out.tau / self.wbc.tau_max).astype(np.float32)

    def _predict(self, k: int, q: np.ndarray, v: np.ndarray) -> tuple[int, np.ndarray, np.ndarray]:
        """The state when this tick's torques will act (`lookahead` ticks ahead: the configured
        `WbcConfig.delay_compensation_s`, else the online estimate, `controllers.delay_estimate`):
        (q, v) carried forward with the accelerations the WBC expected of the commands still in
        flight, oldest first (semi-implicit Euler on the configuration manifold), and the step
        index that far ahead."""
        dt = self.env.control_dt
        in_flight = self._in_flight[max(0, len(self._in_flight) - self.lookahead) :] if self.lookahead else []
        for qdd in in_flight:
            v = v + dt * qdd
            q = pin.integrate(self.robot.model, q, dt * v)
        return k + len(in_flight), q, v

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        """SB3's signature; one observation (60,) or a batch of one (1, 60)."""
        obs = np.asarray(observation)
        if episode_start is not None and bool(np.any(episode_start)):
            self.reset()
        if obs.ndim == 2:
            if obs.shape[0] != 1:
                raise ValueError(f"{type(self).__name__} drives one env; got a batch of {obs.shape[0]} observations")
            return self._act(obs[0])[None], state
        return self._act(obs), state

    def info(self) -> dict:
        """Counters and timings of the episode so far (times in ms)."""
        solve = np.asarray(self._solve_times) * 1e3
        tick = np.asarray(self._tick_times) * 1e3
        return {
            "wbc_failures": int(self.wbc.failures),
            "wbc_ticks": int(self.wbc.ticks),
            "wbc_solve_ms_median": float(np.median(solve)) if len(solve) else float("nan"),
            "wbc_solve_ms_p99": float(np.percentile(solve, 99)) if len(solve) else float("nan"),
            "wbc_tick_ms_median": float(np.median(tick)) if len(tick) else float("nan"),
            # torques the WBC clipped to its limits (the envelope), per joint and tick
            "wbc_saturated_fraction": self._saturated / (16 * len(tick)) if len(tick) else 0.0,
            **self._friction_info(),
            **self._delay_info(),
        }

    def _delay_info(self) -> dict:
        est = self.delay_estimate
        if est is None:
            return {}
        # the delay compensated at the end, and the estimate with its residual ratio
        return {
            "delay_compensated_ms": 1e3 * self.lookahead * self.env.control_dt,
            "delay_estimate_ms": 1e3 * est.estimate * self.env.control_dt,
            "delay_estimate_ratio": est.ratio,
        }

    def _friction_info(self) -> dict:
        est = self.friction_estimate
        if est is None:
            return {}
        return {"friction_used": est.used, "friction_slips": est.slips, "slip_speed_max_m_s": est.slip_speed_max}


def rollout(env, policy, seed: int | None = 0) -> tuple[int, bool, dict]:
    """Run one episode of `policy` in `env` from ``reset(seed=seed)`` to termination or truncation
    (or the reference's end on an env without a time limit).

    Returns (steps, terminated, last info). The episode is scored afterwards from the env:
    ``env.unwrapped.tracking_errors()``.
    """
    obs, info = env.reset(seed=seed)
    policy.reset()
    limit = unwrap_env(env).max_episode_steps
    steps, terminated, truncated = 0, False, False
    while not (terminated or truncated) and steps < limit:
        action, _ = policy.predict(obs, deterministic=True)
        obs, _, terminated, truncated, info = env.step(action)
        steps += 1
    return steps, bool(terminated), info
