"""Generate the robot's MJCF from `RobotParams`: the one file both MuJoCo and pinocchio load.

The robot file holds the kinematic tree, inertias, joint limits, armature, damping, collision and
visual geoms and 16 torque motors (`<motor>`, ctrl in N m). The scene (terrain, light, the
physics options of the env) is added on top of a spec loaded from this same file
(`wl_envs.scene`), so the simulated robot and the controllers' pinocchio model cannot drift apart.

Collision model: each wheel collides as a *sphere* of the wheel radius: a cylinder gives two
contacts while upright but collapses to one edge contact that jumps ~2 cm sideways when the
wheel tilts (a leg lifting, HAA motion), which breaks the controllers' contact model. Only
wheels and the base collide, and only with the terrain (contype 1 / conaffinity 2 for the robot,
contype 2 / conaffinity 1 for terrain geoms); legs are visual only.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import os
import tempfile
from importlib import metadata
from pathlib import Path

import numpy as np

from wl_envs.files import atomic_write
from wl_envs.lazy import mujoco  # imported on first use: planning needs no simulator
from wl_envs.robot.params import LEGS, RobotParams, disc_inertia, leg_signs, rod_inertia

ROBOT_CONTYPE, ROBOT_CONAFFINITY = 1, 2
TERRAIN_CONTYPE, TERRAIN_CONAFFINITY = 2, 1
ROOT_JOINT = "root"
BASE_BODY = "base"

_Y_AXIS_QUAT = (np.sqrt(0.5), np.sqrt(0.5), 0.0, 0.0)  # rotates a cylinder's z axis onto y


def _visual(body, **kwargs):
    return body.add_geom(contype=0, conaffinity=0, group=2, density=0, **kwargs)


def _limb(body, length: float, radius: float, rgba) -> None:
    _visual(body, type=mujoco.mjtGeom.mjGEOM_CAPSULE, fromto=[0, 0, 0, 0, 0, -length], size=[radius, 0, 0], rgba=rgba)


def _link(parent, name, pos, mass, com, inertia, joint, axis, joint_range, params: RobotParams):
    """A leg link: a body with explicit inertia and a limited hinge with the drive's armature
    and damping."""
    body = parent.add_body(name=name, pos=list(pos))
    body.mass = mass
    body.ipos = list(com)
    body.inertia = list(inertia)
    body.explicitinertial = True
    body.add_joint(
        name=joint,
        type=mujoco.mjtJoint.mjJNT_HINGE,
        axis=axis,
        range=list(joint_range),
        limited=mujoco.mjtLimited.mjLIMITED_TRUE,
        armature=params.leg_armature,
        damping=params.leg_damping,
    )
    return body


def build_robot_spec(params: RobotParams) -> mujoco.MjSpec:
    """The robot alone as an `MjSpec` (no terrain, no options beyond the compiler's)."""
    spec = mujoco.MjSpec()
    spec.modelname = "wheeled_quadruped"
    spec.compiler.degree = False
    grey, dark, accent = [0.55, 0.57, 0.6, 1], [0.1, 0.1, 0.12, 1], [0.85, 0.35, 0.1, 1]

    base = spec.worldbody.add_body(name=BASE_BODY, pos=[0, 0, params.nominal_base_height])
    base.add_freejoint(name=ROOT_JOINT)
    base.mass = params.base_mass
    base.ipos = [0, 0, 0]
    base.inertia = list(params.base_inertia)
    base.explicitinertial = True
    half = [s / 2 for s in params.base_size]
    base.add_geom(
        name="base_collision",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=half,
        rgba=accent,
        contype=ROBOT_CONTYPE,
        conaffinity=ROBOT_CONAFFINITY,
        density=0,
        group=2,
    )
    base.add_site(name="imu", pos=[0, 0, 0], size=[0.01, 0, 0])

    r = params.link_radius
    for leg in LEGS:
        sx, sy = leg_signs(leg)
        hip_pos = [sx * params.hip_pos[0], sy * params.hip_pos[1], params.hip_pos[2]]
        hfe_pos = [sx * params.hfe_offset[0], sy * params.hfe_offset[1], params.hfe_offset[2]]

        hip = _link(
            base,
            f"{leg}_HIP",
            hip_pos,
            params.hip_mass,
            [p / 2 for p in hfe_pos],
            rod_inertia(params.hip_mass, float(np.linalg.norm(hfe_pos)), r),
            f"{leg}_HAA",
            [1, 0, 0],
            params.joint_range(leg, "HAA"),
            params,
        )
        _visual(hip, type=mujoco.mjtGeom.mjGEOM_CAPSULE, fromto=[0, 0, 0, *hfe_pos], size=[r, 0, 0], rgba=dark)
        thigh = _link(
            hip,
            f"{leg}_THIGH",
            hfe_pos,
            params.thigh_mass,
            [0, 0, -params.thigh_length / 2],
            rod_inertia(params.thigh_mass, params.thigh_length, r),
            f"{leg}_HFE",
            [0, 1, 0],
            params.joint_range(leg, "HFE"),
            params,
        )
        _limb(thigh, params.thigh_length, r, grey)
        shank = _link(
            thigh,
            f"{leg}_SHANK",
            [0, 0, -params.thigh_length],
            params.shank_mass,
            [0, 0, -params.shank_length / 2],
            rod_inertia(params.shank_mass, params.shank_length, 0.6 * r),
            f"{leg}_KFE",
            [0, 1, 0],
            params.joint_range(leg, "KFE"),
            params,
        )
        _limb(shank, params.shank_length, 0.6 * r, grey)
        _visual(
            shank,
            type=mujoco.mjtGeom.mjGEOM_CAPSULE,
            fromto=[0, 0, -params.shank_length, 0, sy * params.wheel_offset_y, -params.shank_length],
            size=[0.5 * r, 0, 0],
            rgba=dark,
        )

        wheel = shank.add_body(name=f"{leg}_WHEEL", pos=[0, sy * params.wheel_offset_y, -params.shank_length])
        wheel.mass = params.wheel_mass
        wheel.ipos = [0, 0, 0]
        wheel.inertia = list(disc_inertia(params.wheel_mass, params.wheel_radius, params.wheel_width))
        wheel.explicitinertial = True
        wheel.add_joint(
            name=f"{leg}_WHEEL",
            type=mujoco.mjtJoint.mjJNT_HINGE,
            axis=[0, 1, 0],
            limited=mujoco.mjtLimited.mjLIMITED_FALSE,
            armature=params.wheel_armature,
            damping=params.wheel_damping,
        )
        wheel.add_geom(
            name=f"{leg}_wheel_collision",
            type=mujoco.mjtGeom.mjGEOM_SPHERE,
            size=[params.wheel_radius, 0, 0],
            contype=ROBOT_CONTYPE,
            conaffinity=ROBOT_CONAFFINITY,
            condim=3,
            density=0,
            group=3,
            solref=[0.005, 1.0],
        )
        _visual(
            wheel,
            type=mujoco.mjtGeom.mjGEOM_CYLINDER,
            quat=list(_Y_AXIS_QUAT),
            size=[params.wheel_radius, params.wheel_width / 2, 0],
            rgba=dark,
        )
        _visual(
            wheel,
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[0.8 * params.wheel_radius, params.wheel_width / 2 + 0.002, 0.01],
            rgba=accent,
        )  # a spoke, so that spin is visible

    for leg in LEGS:
        for joint in ("HAA", "HFE", "KFE"):
            limit = params.leg_torque_limit
            spec.add_actuator(
                name=f"{leg}_{joint}",
                target=f"{leg}_{joint}",
                trntype=mujoco.mjtTrn.mjTRN_JOINT,
                ctrlrange=[-limit, limit],
                ctrllimited=mujoco.mjtLimited.mjLIMITED_TRUE,
            )
        limit = params.wheel_torque_limit
        spec.add_actuator(
            name=f"{leg}_WHEEL",
            target=f"{leg}_WHEEL",
            trntype=mujoco.mjtTrn.mjTRN_JOINT,
            ctrlrange=[-limit, limit],
            ctrllimited=mujoco.mjtLimited.mjLIMITED_TRUE,
        )
    return spec


def robot_mjcf(params: RobotParams) -> str:
    """The robot's MJCF as text."""
    return build_robot_spec(params).to_xml()


@functools.cache
def _generator_version() -> str:
    """A hash of what generates the MJCF besides the parameters: this module's and
    `wl_envs.robot.params`'s source and MuJoCo's version (read from its metadata: no import)."""
    from wl_envs.robot import params as params_module

    digest = hashlib.sha256(metadata.version("mujoco").encode())
    for source in (__file__, params_module.__file__):
        digest.update(Path(source).read_bytes())
    return digest.hexdigest()


def robot_mjcf_path(params: RobotParams, cache_dir: str | os.PathLike | None = None) -> Path:
    """Write the robot's MJCF to a file keyed by what it is generated from and return the path.

    Pinocchio's MJCF parser takes a path only, so the file is the handover point between the
    two models. The key hashes the parameters, the source of this module and of
    `wl_envs.robot.params` and MuJoCo's version, so a process that finds the file (a planner,
    whose pinocchio model is all it needs of the robot) neither builds the spec nor imports
    MuJoCo (`wl_envs.lazy`). Written atomically; reused when it exists.
    """
    digest = hashlib.sha256(_generator_version().encode())
    digest.update(json.dumps(dataclasses.asdict(params), sort_keys=True, default=repr).encode())
    folder = Path(cache_dir) if cache_dir is not None else Path(tempfile.gettempdir()) / "wl_envs_models"
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"robot_{digest.hexdigest()[:16]}.xml"
    if not path.exists():
        atomic_write(path, robot_mjcf(params))
    return path
