"""The drives between the controller's torque command and the joint: delay, lag, strength,
torque–speed saturation.

Defaults and per-episode ranges (`sample_actuator`), with their sources (public robot
descriptions and sim-to-real configurations):

==============  =======================  ====================================================
quantity        default / range          source
==============  =======================  ====================================================
delay           2.5 ms / U{0..10} steps  range: PACE's identification bounds for ANYmal D,
                of 2.5 ms (0–25 ms)      0–10 steps of 2.5 ms (leggedrobotics/pace-sim2real);
                                         default: one 400 Hz tick (derived: a command
                                         computed from the state at tick k can act at k + 1)
lag (1st order) 2.27 ms / U(0, 2.27 ms)  torque bandwidth > 70 Hz (Hutter et al., IROS 2016):
                                         time constant <= 1 / (2 pi 70 Hz) = 2.27 ms (derived)
strength        1.0 / U(0.9, 1.1) per    walk-these-ways' motor strength x U(0.9, 1.1)
                joint
envelope        DC motor (the env's)     IsaacLab's ANYdrive DCMotor, `wl_envs.robot.actuators`
==============  =======================  ====================================================
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np

from wl_envs.errors import ConfigError
from wl_envs.robot.actuators import DriveEnvelopes, dc_motor_envelopes

ACTUATOR_DELAY_STEPS = (0, 10)
"""Inclusive range of the transport delay drawn by `sample_actuator` [control steps of 2.5 ms]."""
ACTUATOR_LAG_S = (0.0, 1.0 / (2 * math.pi * 70.0))
"""Range of the first-order lag's time constant [s]: up to the > 70 Hz bandwidth's 2.27 ms."""
MOTOR_STRENGTH = (0.9, 1.1)
"""Range of the per-joint motor-strength factor (walk-these-ways)."""


def whole_steps(delay_s: float, dt: float, what: str) -> int:
    """`delay_s` [s] as a whole number of steps of `dt` [s]; ConfigError if it is not one."""
    if not (np.isfinite(delay_s) and delay_s >= 0):
        raise ConfigError(f"{what} must be a finite number of seconds >= 0, got {delay_s!r}")
    n = round(delay_s / dt)
    if abs(n * dt - delay_s) > 1e-9 + 1e-6 * dt:
        raise ConfigError(f"{what} must be a whole number of control steps of {dt} s, got {delay_s!r} s")
    return n


class Actuator(gym.Wrapper):
    """The commanded torques reach the joints late, lagged, scaled and saturated.

    Per control step (one 2.5 ms physics step in torque mode) and joint, in this order:

    1. the command ``tau_cmd = clip(action, -1, 1) * cap`` [N m] enters a transport delay of
       `delay_s` (whole control steps; zero torque until the first command arrives);
    2. a first-order lag of time constant `lag_s`, discretized exactly for a command held over
       the step: ``y += (1 - exp(-dt / lag_s)) (tau_delayed - y)``; the torque applied over a
       step is the lag's value at the step's end (``lag_s = 0``: no lag);
    3. the motor strength: ``strength * y`` (one factor, or one per joint in action order);
    4. saturation at the constant caps (±80 N m legs, ±40 N m wheels: a strength above 1
       cannot exceed them), or with `envelope` at a torque–speed envelope at the joint's
       current speed (``"dc"``: `dc_motor_envelopes` of the env's robot; a `DriveEnvelopes`).

    The env itself saturates every torque at its drives' DC-motor envelope (`WheeledLeggedEnv`,
    Actuators; on unless it was made with ``ideal_actuators=True``), so the default
    ``envelope=None`` leaves the envelope to it; ``envelope="dc"`` on an env made with
    ``ideal_actuators=True`` applies the same envelope here instead (on both it cuts the same
    torques twice, at the same speeds, to the same values).

    The result goes to the env as a fraction of the caps. ``info["actuator_saturated"]`` is the
    fraction of the 16 joints whose torque this wrapper's saturation cut on this step (by more than 1e-9 N m),
    ``info["actuator_saturated_total"]`` the joint-steps cut since the reset (also
    `saturated_total`, and `saturated_per_joint` per joint). `params` holds the settings.
    Only for ``action_mode="torque"``.
    """

    def __init__(
        self,
        env: gym.Env,
        lag_s: float = ACTUATOR_LAG_S[1],
        delay_s: float = 0.0025,
        strength=1.0,
        envelope: DriveEnvelopes | str | None = None,
    ):
        super().__init__(env)
        base = env.unwrapped
        if base.action_mode != "torque":
            raise ConfigError(
                f"Actuator models torque-controlled drives: it needs action_mode='torque', got {base.action_mode!r}"
            )
        dt = base.control_dt
        if not (np.isfinite(lag_s) and lag_s >= 0):
            raise ConfigError(f"actuator lag_s must be a finite time constant >= 0 [s], got {lag_s!r}")
        self.delay_steps = whole_steps(delay_s, dt, "actuator delay_s")
        self.strength = np.asarray(strength, dtype=float)
        if self.strength.ndim == 0:
            self.strength = np.full(16, float(self.strength))
        if self.strength.shape != (16,) or not np.all((self.strength > 0) & np.isfinite(self.strength)):
            raise ConfigError(f"actuator strength must be a positive factor or 16 of them, got {strength!r}")
        robot = base.robot
        self.cap = robot.joint_torque_limits
        if isinstance(envelope, str):
            if envelope != "dc":
                raise ConfigError(f"actuator envelope must be 'dc', a DriveEnvelopes or None, got {envelope!r}")
            envelope = dc_motor_envelopes(robot)
        elif envelope is not None and not isinstance(envelope, DriveEnvelopes):
            raise ConfigError(f"actuator envelope must be 'dc', a DriveEnvelopes or None, got {envelope!r}")
        self.envelope = envelope
        self.lag_s = float(lag_s)
        self.delay_s = self.delay_steps * dt
        self._alpha = 1.0 if self.lag_s == 0 else -math.expm1(-dt / self.lag_s)
        self._qvel = base.index.qvel_joint
        self.params = {
            "lag_s": self.lag_s,
            "delay_s": self.delay_s,
            "delay_steps": self.delay_steps,
            "strength": self.strength.tolist(),
            # the envelope the torques meet, here or in the env
            "envelope": "dc" if envelope is not None or base.envelopes is not None else "none",
        }
        self._clear()

    def _clear(self) -> None:
        self._pending = np.zeros((max(self.delay_steps, 1), 16))
        self._head = 0
        self._lagged = np.zeros(16)
        self.saturated_total = 0
        self.saturated_per_joint = np.zeros(16, dtype=int)

    def reset(self, **kwargs):
        self._clear()
        return self.env.reset(**kwargs)

    def torque(self, action) -> tuple[np.ndarray, np.ndarray]:
        """Advance the drives by one step: (torque applied over it [N m], saturated mask).
        Reads the joint speeds of the env's current state."""
        a = np.asarray(action, dtype=float)
        if a.shape != (16,) or not np.all(np.isfinite(a)):
            raise ValueError(f"action must be 16 finite numbers in [-1, 1], got shape {a.shape}")
        command = np.clip(a, -1.0, 1.0) * self.cap
        if self.delay_steps:
            delayed = self._pending[self._head].copy()
            self._pending[self._head] = command
            self._head = (self._head + 1) % self.delay_steps
        else:
            delayed = command
        self._lagged += self._alpha * (delayed - self._lagged)
        wanted = self.strength * self._lagged
        if self.envelope is None:
            low, high = -self.cap, self.cap
        else:
            low, high = self.envelope.limits(self.env.unwrapped.data.qvel[self._qvel])
        applied = np.clip(wanted, low, high)
        return applied, np.abs(applied - wanted) > 1e-9

    def step(self, action):
        applied, saturated = self.torque(action)
        self.saturated_per_joint += saturated
        self.saturated_total += int(saturated.sum())
        obs, reward, terminated, truncated, info = self.env.step(applied / self.cap)
        info["actuator_saturated"] = float(saturated.mean())
        info["actuator_saturated_total"] = self.saturated_total
        return obs, reward, terminated, truncated, info


def sample_actuator(env: gym.Env, rng: np.random.Generator, envelope: DriveEnvelopes | str | None = None) -> Actuator:
    """`Actuator` with drawn settings, in this order: delay ``U{0..10}`` control steps, lag
    ``U(0, 2.27 ms)``, 16 strengths ``U(0.9, 1.1)`` (see the module docstring)."""
    dt = env.unwrapped.control_dt
    delay_steps = int(rng.integers(ACTUATOR_DELAY_STEPS[0], ACTUATOR_DELAY_STEPS[1] + 1))
    lag_s = float(rng.uniform(*ACTUATOR_LAG_S))
    strength = rng.uniform(*MOTOR_STRENGTH, 16)
    return Actuator(env, lag_s=lag_s, delay_s=delay_steps * dt, strength=strength, envelope=envelope)
