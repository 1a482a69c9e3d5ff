"""What the controllers believe about the robot and its world: one frozen `ControlModel`.

Every component that models the robot takes its numbers from one `ControlModel` instead of
reading them from wherever it stood: the IK (the legs' geometry), the MPC (mass, the composite
inertia and CoM at the nominal posture, friction, torque limits), the WBC (the rigid-body model,
friction, torque limits) and the TO (mass, friction). A friction of 0.5 given to `gym.make`
(``friction=0.5``) therefore reaches all of them, and a believed robot that differs from the
simulated one (``ControlModel(params=heavier, ...)`` passed to a policy) reaches all of them alike.

The model is built from `RobotParams` (the same parameters that generate the MuJoCo and the
pinocchio models) and what the controllers are *told* about the world: the terrain's friction
and whether the drives follow the DC-motor torque–speed envelope. It is not told what the
benchmark's perturbations change in the simulation (`wl_envs.wrappers`: a heavier payload, a
lower friction, weaker motors): the controllers meet those as a real robot's would.

Conventions: world z up, gravity ``GRAVITY_W = (0, 0, -9.81) m/s^2`` (pinocchio's model of the
robot is checked to agree); torques and speeds in `JOINT_NAMES` order (legs LF, RF, LH, RH, each
HAA, HFE, KFE, WHEEL).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import pinocchio as pin

from wl_envs.constants import GRAVITY_W
from wl_envs.errors import ConfigError
from wl_envs.robot.actuators import DriveEnvelopes, dc_motor_envelopes
from wl_envs.robot.indices import WHEEL_JOINT_SLOTS
from wl_envs.robot.params import LEGS, RobotParams
from wl_envs.robot.pin_model import PinRobot


def _frozen(array) -> np.ndarray:
    out = np.array(array, dtype=float)
    out.flags.writeable = False
    return out


@dataclass(frozen=True)
class ControlModel:
    """The controllers' model of the robot and its world (see the module docstring).

    Attributes:
        params: the robot the controllers believe they drive (geometry, masses, limits).
        friction: the Coulomb friction coefficient they assume at the wheels' contacts.
        envelope: True: the drives follow the DC-motor torque–speed envelope
            (`wl_envs.robot.actuators.dc_motor_envelopes`), as the env's do by default; False:
            constant torque caps (an env made with ``ideal_actuators=True``).

    Derived (read-only): `mass` [kg], `inertia_B` [kg m^2] and `com_B` [m] (composite rigid body
    at the nominal posture, about the CoM, base axes; CoM offset from the base origin), `gravity_W`
    [m/s^2], `torque_limits` [N m] and `velocity_limits` [rad/s] (16,), `envelopes`,
    `q_nominal` (pinocchio configuration of the nominal posture at the nominal height).
    """

    params: RobotParams
    friction: float
    envelope: bool = True

    def __post_init__(self) -> None:
        if not isinstance(self.params, RobotParams):
            raise ConfigError(f"ControlModel.params must be a RobotParams, got {type(self.params).__name__}")
        if not (isinstance(self.friction, int | float) and math.isfinite(self.friction) and 0 < self.friction < 5):
            raise ConfigError(f"ControlModel.friction must be a finite number in (0, 5), got {self.friction!r}")
        object.__setattr__(self, "friction", float(self.friction))
        object.__setattr__(self, "envelope", bool(self.envelope))

    @classmethod
    def from_env(cls, env, params: RobotParams | None = None, friction: float | None = None) -> ControlModel:
        """The model an env tells its controllers: its robot, its terrain's friction, its drives
        (`env` may be wrapped). `params` or `friction` replace what the env says (a believed robot
        or friction other than the nominal one)."""
        base = getattr(env, "unwrapped", env)
        for name in ("robot", "terrain", "envelopes"):
            if not hasattr(base, name):
                raise ConfigError(
                    f"expected a wl_envs WheeledLeggedEnv (or a wrapper of one), got {type(base).__name__}"
                )
        return cls(
            params=base.robot if params is None else params,
            friction=base.terrain.friction if friction is None else friction,
            envelope=base.envelopes is not None,
        )

    # -- derived quantities ------------------------------------------------------------------
    @property
    def mass(self) -> float:
        """Total mass [kg]."""
        return self.params.total_mass

    @property
    def wheel_radius(self) -> float:
        return self.params.wheel_radius

    @property
    def gravity_W(self) -> np.ndarray:
        """Gravity in the world frame [m/s^2] (z up)."""
        return _frozen(GRAVITY_W)

    @cached_property
    def torque_limits(self) -> np.ndarray:
        """Torque caps per joint [N m], shape (16,)."""
        return _frozen(self.params.joint_torque_limits)

    @cached_property
    def velocity_limits(self) -> np.ndarray:
        """Speed limits per joint [rad/s], shape (16,) (the envelope's no-load speeds)."""
        out = np.full(16, self.params.joint_velocity_limit)
        out[WHEEL_JOINT_SLOTS] = self.params.wheel_velocity_limit
        return _frozen(out)

    @cached_property
    def envelopes(self) -> DriveEnvelopes | None:
        """The drives' torque–speed envelopes, or None with constant caps (``envelope=False``)."""
        return dc_motor_envelopes(self.params) if self.envelope else None

    def pin_robot(self) -> PinRobot:
        """A new pinocchio model of the believed robot (each controller keeps its own data)."""
        robot = PinRobot.from_params(self.params)
        if not np.allclose(robot.model.gravity.linear, GRAVITY_W, atol=1e-12):
            raise RuntimeError(f"pinocchio's gravity {robot.model.gravity.linear} differs from GRAVITY_W {GRAVITY_W}")
        return robot

    @cached_property
    def _robot(self) -> PinRobot:
        """The pinocchio model the derived quantities are computed on (parsed once)."""
        return self.pin_robot()

    @cached_property
    def q_nominal(self) -> np.ndarray:
        """Pinocchio configuration (23,): base at the origin and nominal height, level, legs at
        their nominal angles, wheels at zero."""
        robot = self._robot
        q = pin.neutral(robot.model)
        q[2] = self.params.nominal_base_height
        for k, leg in enumerate(LEGS):
            q[robot.q_joint[4 * k : 4 * k + 3]] = self.params.nominal_leg_angles(leg)
        return _frozen(q)

    @cached_property
    def _composite(self) -> tuple[np.ndarray, np.ndarray]:
        robot = self._robot
        q = np.array(self.q_nominal)
        pin.ccrba(robot.model, robot.data, q, np.zeros(robot.model.nv))
        inertia = np.array(robot.data.Ig.inertia)
        com = pin.centerOfMass(robot.model, robot.data, q) - q[0:3]
        return _frozen(inertia), _frozen(com)

    @property
    def inertia_B(self) -> np.ndarray:
        """Composite rotational inertia at the nominal posture, about the CoM, base axes [kg m^2]."""
        return self._composite[0]

    @property
    def com_B(self) -> np.ndarray:
        """CoM offset from the base origin at the nominal posture, base axes [m]."""
        return self._composite[1]

    def check_reference(self, trajectory) -> None:
        """Refuse a reference planned for other wheels than the model's (its metadata's
        `wheel_radius` [m]): its contact points would sit off the wheels the controllers
        drive. A reference planned with another friction is tracked as it is (a low-friction
        condition is one such case); only the wheels must agree."""
        radius = trajectory.meta.get("wheel_radius")
        if radius is not None and abs(float(radius) - self.wheel_radius) > 1e-9:
            raise ConfigError(
                f"the reference was planned for wheels of radius {radius} m, the controllers' model has "
                f"{self.wheel_radius} m; plan it for this robot (wl-plan) or pass a ControlModel of that robot"
            )

    def describe(self) -> dict:
        """JSON-able summary (for run metadata and `info`)."""
        return {
            "mass_kg": self.mass,
            "friction": self.friction,
            "envelope": self.envelope,
            "inertia_B_diag": np.diag(self.inertia_B).tolist(),
            "com_B": self.com_B.tolist(),
        }
