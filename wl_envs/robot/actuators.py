"""The drives' torque–speed envelopes: what torque a DC motor can give at a given joint speed.

IsaacLab's DC-motor model (``isaaclab.actuators.DCMotor``, used for ANYmal's ANYdrives in
``isaaclab_assets/robots/anymal.py``): at joint speed q̇ the torque lies in

    [clip(stall (-1 - q̇/ω0), -cap, 0),  clip(stall (1 - q̇/ω0), 0, cap)]

with `stall` the stall torque, `cap` the current (torque) limit and ω0 the no-load speed. The
full `cap` is available when braking (torque against the motion) and, when driving, only below
``ω0 (1 - cap / stall)``; at and beyond ω0 the motor cannot drive at all.

Magnitudes (legs: IsaacLab's ANYdrive model in ``isaaclab_assets/robots/anymal.py`` and ANYmal
C's URDF, ``ANYbotics/anymal_c_simple_description``):

=========  ===========================  =======================  ==============================
drive      stall [N m]                  cap [N m]                no-load speed [rad/s]
=========  ===========================  =======================  ==============================
leg        120 = 1.5 x cap              80 (`leg_torque_limit`)  7.5 (`joint_velocity_limit`)
wheel      60 = 1.5 x cap (derived)     40 (`wheel_torque_limit`) 40 (`wheel_velocity_limit`)
=========  ===========================  =======================  ==============================

The leg numbers are IsaacLab's ANYdrive (stall 120, clipped at 80, 7.5 rad/s; ANYmal C's URDF
gives 80 N m, 7.5 rad/s). No source gives a DC model of the wheel drive: its stall torque is
*derived* with the legs' stall-to-cap ratio 120 / 80 = 1.5 (`STALL_OVER_CAP`), so full wheel
torque is available up to 40 (1 - 1/1.5) = 13.3 rad/s (1.0 m/s at the 0.075 m radius).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from wl_envs.errors import ConfigError
from wl_envs.robot.indices import WHEEL_JOINT_SLOTS
from wl_envs.robot.params import RobotParams

STALL_OVER_CAP = 120.0 / 80.0
"""Stall torque over torque cap of IsaacLab's ANYdrive DC model (120 N m / 80 N m)."""


@dataclass(frozen=True)
class TorqueSpeedEnvelope:
    """A DC motor's torque–speed limits (IsaacLab's ``DCMotor``; see the module docstring).

    Attributes:
        stall: stall torque [N m] (the torque line's value at zero speed).
        cap: torque limit [N m] (the current limit); ``cap <= stall``.
        no_load_speed: speed at which the driving torque falls to zero [rad/s].
    """

    stall: float
    cap: float
    no_load_speed: float

    def __post_init__(self) -> None:
        for name in ("stall", "cap", "no_load_speed"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ConfigError(f"TorqueSpeedEnvelope.{name} must be a finite positive number, got {value!r}")
        if self.cap > self.stall:
            raise ConfigError(f"TorqueSpeedEnvelope needs cap <= stall, got cap {self.cap} > stall {self.stall}")

    def limits(self, speed) -> tuple[np.ndarray, np.ndarray]:
        """(lowest, highest) torque [N m] the motor can give at joint `speed` [rad/s]."""
        u = np.asarray(speed, dtype=float) / self.no_load_speed
        low = np.clip(self.stall * (-1.0 - u), -self.cap, 0.0)
        high = np.clip(self.stall * (1.0 - u), 0.0, self.cap)
        return low, high

    def clip(self, torque, speed) -> np.ndarray:
        """`torque` [N m] saturated to the envelope at `speed` [rad/s]."""
        low, high = self.limits(speed)
        return np.clip(torque, low, high)

    @property
    def full_torque_speed(self) -> float:
        """Highest speed at which the full `cap` can still drive [rad/s]."""
        return self.no_load_speed * (1.0 - self.cap / self.stall)


@dataclass(frozen=True)
class DriveEnvelopes:
    """The envelopes of the robot's two drive classes.

    Attributes:
        leg: the HAA, HFE and KFE drives.
        wheel: the wheel drives.
    """

    leg: TorqueSpeedEnvelope
    wheel: TorqueSpeedEnvelope

    def per_joint(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(stall, cap, no_load_speed), each shape (16,), in action order
        (`wl_envs.robot.indices.JOINT_NAMES`)."""
        return tuple(a.copy() for a in self._per_joint)

    @cached_property
    def _per_joint(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        wheel = np.isin(np.arange(16), WHEEL_JOINT_SLOTS)
        return tuple(
            np.where(wheel, getattr(self.wheel, f), getattr(self.leg, f)) for f in ("stall", "cap", "no_load_speed")
        )

    def limits(self, speed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(lowest, highest) torque [N m] of the 16 joints at their `speed` [rad/s] (action order).
        On every physics step of the env and every WBC tick: the per-joint arrays are cached and
        the clips written as minimum/maximum (cheaper than np.clip with array bounds)."""
        stall, cap, w0 = self._per_joint
        u = np.asarray(speed, dtype=float) / w0
        low = np.maximum(np.minimum(stall * (-1.0 - u), 0.0), -cap)
        high = np.minimum(np.maximum(stall * (1.0 - u), 0.0), cap)
        return low, high


def dc_motor_envelopes(robot: RobotParams, stall_over_cap: float = STALL_OVER_CAP) -> DriveEnvelopes:
    """The DC-motor envelopes of `robot`'s drives: caps and no-load speeds are its torque and
    speed limits, stall torques `stall_over_cap` times the caps (120 N m for the 80 N m legs)."""
    if not stall_over_cap >= 1.0:
        raise ConfigError(f"stall_over_cap must be >= 1 (the stall torque is at least the cap), got {stall_over_cap!r}")
    return DriveEnvelopes(
        leg=TorqueSpeedEnvelope(
            stall=stall_over_cap * robot.leg_torque_limit,
            cap=robot.leg_torque_limit,
            no_load_speed=robot.joint_velocity_limit,
        ),
        wheel=TorqueSpeedEnvelope(
            stall=stall_over_cap * robot.wheel_torque_limit,
            cap=robot.wheel_torque_limit,
            no_load_speed=robot.wheel_velocity_limit,
        ),
    )
