"""The simulated scene: the robot's generated MJCF (the file pinocchio loads too) + a terrain +
physics options, compiled into one MuJoCo model.

Two actuations share the robot file:

- ``"torque"``: the file's 16 motors, ``ctrl`` in N m (model-based controllers);
- ``"pd"``: the same 16 actuators turned into joint-space PD drives inside MuJoCo (legs: position
  servos with stiffness `kp` and damping `kd`; wheels: velocity servos with gain `wheel_kd`),
  force-limited to the same torque limits. MuJoCo integrates the drive's damping implicitly,
  which lets a 50 Hz policy run with several physics steps per action at no Python cost.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco

from wl_envs.errors import ConfigError, UnknownNameError
from wl_envs.robot.builder import robot_mjcf_path
from wl_envs.robot.params import LEGS, RobotParams
from wl_envs.terrain import Terrain

ACTUATIONS = ("torque", "pd")


@dataclass(frozen=True)
class PdGains:
    """Joint PD gains of the ``"pd"`` actuation.

    Attributes:
        kp: leg joint stiffness [N m/rad].
        kd: leg joint damping [N m s/rad].
        wheel_kp: wheel position gain [N m/rad] of the integrated-velocity drive.
        wheel_kd: wheel velocity gain [N m s/rad].
    """

    kp: float = 400.0
    kd: float = 10.0
    wheel_kp: float = 50.0
    wheel_kd: float = 5.0


@dataclass(frozen=True)
class SimOptions:
    """MuJoCo physics options of the scene.

    Attributes:
        timestep: physics step [s]; at most 2.5 ms.
        integrator: MuJoCo integrator name ("implicitfast", "implicit", "Euler", "RK4").
        iterations: constraint solver iterations.
    """

    timestep: float = 0.0025
    integrator: str = "implicitfast"
    iterations: int = 30

    def __post_init__(self):
        if not (0 < self.timestep <= 0.0025):
            raise ConfigError(f"timestep must be in (0, 0.0025] s, got {self.timestep!r}")
        if self.integrator not in _INTEGRATORS:
            raise UnknownNameError("integrator", self.integrator, _INTEGRATORS)


_INTEGRATORS = {
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
    "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
    "Euler": mujoco.mjtIntegrator.mjINT_EULER,
    "RK4": mujoco.mjtIntegrator.mjINT_RK4,
}


def build_scene_spec(
    params: RobotParams,
    terrain: Terrain,
    actuation: str = "torque",
    gains: PdGains | None = None,
    options: SimOptions | None = None,
) -> mujoco.MjSpec:
    """An `MjSpec` of the robot on `terrain`, loaded from the robot's generated MJCF file."""
    if actuation not in ACTUATIONS:
        raise UnknownNameError("actuation", actuation, ACTUATIONS)
    options = options or SimOptions()
    spec = mujoco.MjSpec.from_file(str(robot_mjcf_path(params)))
    spec.option.timestep = options.timestep
    spec.option.integrator = _INTEGRATORS[options.integrator]
    spec.option.iterations = options.iterations
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.impratio = 10.0

    spec.visual.global_.offwidth = 1280
    spec.visual.global_.offheight = 720
    spec.visual.quality.shadowsize = 0
    spec.add_texture(
        name="sky",
        type=mujoco.mjtTexture.mjTEXTURE_SKYBOX,
        builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT,
        width=64,
        height=64,
        rgb1=[0.6, 0.75, 0.9],
        rgb2=[0.95, 0.97, 1.0],
    )
    spec.worldbody.add_light(
        name="sun",
        pos=[0, 0, 4],
        dir=[0.2, 0.3, -1],
        type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
        diffuse=[0.8, 0.8, 0.8],
        castshadow=False,
    )
    base = spec.body("base")
    base.add_camera(
        name="track", pos=[0.3, -2.6, 0.6], xyaxes=[1, 0, 0, 0, 0.25, 1], mode=mujoco.mjtCamLight.mjCAMLIGHT_TRACKCOM
    )
    terrain.add_to_spec(spec)

    if actuation == "pd":
        gains = gains or PdGains()
        for leg in LEGS:
            for joint in ("HAA", "HFE", "KFE"):
                act = spec.actuator(f"{leg}_{joint}")
                act.set_to_position(kp=gains.kp, kv=gains.kd)
                act.ctrlrange = list(params.joint_range(leg, joint))
                act.forcerange = [-params.leg_torque_limit, params.leg_torque_limit]
                act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
            act = spec.actuator(f"{leg}_WHEEL")
            act.set_to_intvelocity(kp=gains.wheel_kp, kv=gains.wheel_kd)
            act.ctrlrange = [-params.wheel_velocity_limit, params.wheel_velocity_limit]
            act.forcerange = [-params.wheel_torque_limit, params.wheel_torque_limit]
            act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
    return spec


def build_scene(
    params: RobotParams,
    terrain: Terrain,
    actuation: str = "torque",
    gains: PdGains | None = None,
    options: SimOptions | None = None,
) -> mujoco.MjModel:
    """The compiled scene model (see `build_scene_spec`)."""
    return build_scene_spec(params, terrain, actuation, gains, options).compile()
