"""References for the envs: which trajectory an env tracks (`resolve_reference`: a shipped TO
plan, one cached on disk, one planned on demand, or the kinematic reference when asked for), and
the *provisional kinematic reference* (``source: "kinematic"``).

The kinematic reference is not dynamically consistent: the base follows a cubic Hermite curve
from start to goal pose under a minimum-jerk timing, wheels keep their nominal offsets under the
base, swings are 10 cm sine bumps placed by the gait's contact schedule, and the contact forces
split m (a + g) evenly over the wheels in contact. It is the benchmark's ``kinematic`` reference
quality and the TO's heuristic initialization; an env tracks it only when asked for
(``reference="kinematic"``)."""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import logging
import os
import time
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from wl_envs.constants import GRAVITY_W
from wl_envs.errors import ConfigError, PlanningError, UnknownNameError, WlEnvsError
from wl_envs.gaits import ContactSchedule, periodic_schedule, terrain_schedule
from wl_envs.robot.params import LEGS, RobotParams
from wl_envs.scenarios import SCENARIOS, Scenario
from wl_envs.terrain import GapTerrain, StepTerrain
from wl_envs.trajectory import DT, FORMAT_VERSION, Trajectory

SWING_HEIGHT = 0.10  # [m], as the thesis's MPC sets it


def _min_jerk(u: np.ndarray) -> np.ndarray:
    return u**3 * (10 - 15 * u + 6 * u * u)


def _planar_path(scenario: Scenario, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Base (x, y) and yaw along a Hermite curve timed by a minimum-jerk profile."""
    p0, p1 = np.array(scenario.start_xy), np.array(scenario.goal_xy)
    scale = max(scenario.distance, 1e-6)
    m0 = scale * np.array([np.cos(scenario.start_yaw), np.sin(scenario.start_yaw)])
    m1 = scale * np.array([np.cos(scenario.goal_yaw), np.sin(scenario.goal_yaw)])
    u = _min_jerk(np.clip(t / scenario.duration, 0.0, 1.0))[:, None]
    h00, h10, h01, h11 = 2 * u**3 - 3 * u**2 + 1, u**3 - 2 * u**2 + u, -2 * u**3 + 3 * u**2, u**3 - u**2
    xy = h00 * p0 + h10 * m0 + h01 * p1 + h11 * m1
    d00, d10, d01, d11 = 6 * u**2 - 6 * u, 3 * u**2 - 4 * u + 1, -6 * u**2 + 6 * u, 3 * u**2 - 2 * u
    tangent = d00 * p0 + d10 * m0 + d01 * p1 + d11 * m1
    if scenario.distance < 1e-6:
        yaw = scenario.start_yaw + (scenario.goal_yaw - scenario.start_yaw) * u[:, 0]
    else:
        yaw = np.unwrap(np.arctan2(tangent[:, 1], tangent[:, 0]))
    return xy, yaw


def _wheel_xy(xy: np.ndarray, yaw: np.ndarray, params: RobotParams) -> np.ndarray:
    """Wheel (x, y) at the nominal offsets under the base. Shape (T, 4, 2)."""
    offsets = np.array([params.nominal_wheel_centre_B(leg)[:2] for leg in LEGS])  # (4, 2)
    c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
    wx = xy[:, None, 0] + c * offsets[None, :, 0] - s * offsets[None, :, 1]
    wy = xy[:, None, 1] + s * offsets[None, :, 0] + c * offsets[None, :, 1]
    return np.stack([wx, wy], axis=-1)


def contact_schedule(scenario: Scenario, params: RobotParams) -> ContactSchedule:
    """The scenario's gait as a contact schedule, placed on its kinematic base path."""
    if scenario.gait in ("gap_jump", "stair_step"):
        terrain = scenario.terrain
        if isinstance(terrain, GapTerrain):
            feature = (terrain.gap_start, terrain.gap_end)
        elif isinstance(terrain, StepTerrain):
            feature = (terrain.step_x, terrain.step_x)
        else:
            raise ConfigError(
                f"gait {scenario.gait!r} needs a gap or step terrain, got {terrain.kind!r}; "
                "periodic gaits (drive, trot, pace, overlap_walk) run on any terrain"
            )

        def wheel_x(times):
            xy, yaw = _planar_path(scenario, times)
            return _wheel_xy(xy, yaw, params)[..., 0]

        return terrain_schedule(scenario.gait, scenario.duration, wheel_x, feature)
    return periodic_schedule(scenario.gait, scenario.duration)


def kinematic_reference(scenario: Scenario, params: RobotParams) -> Trajectory:
    """The provisional kinematic reference of `scenario` (see the module docstring)."""
    n = round(scenario.duration / DT) + 1
    t = np.arange(n) * DT
    terrain = scenario.terrain
    schedule = contact_schedule(scenario, params)
    contact = schedule.contact(t)
    xy, yaw = _planar_path(scenario, t)
    wxy = _wheel_xy(xy, yaw, params)

    ground = np.asarray(terrain.height_smooth(wxy[..., 0], wxy[..., 1]))  # (T, 4)
    wz = ground.copy()
    for i in range(len(LEGS)):
        for t0, t1 in schedule.swings(i):
            k0, k1 = round(t0 / DT), round(t1 / DT)
            if k1 <= k0:
                continue
            s = (t[k0 : k1 + 1] - t[k0]) / max(t[k1] - t[k0], 1e-9)
            blend = 3 * s**2 - 2 * s**3
            h0, h1 = ground[k0, i], ground[k1, i]
            wz[k0 : k1 + 1, i] = h0 + (h1 - h0) * blend + SWING_HEIGHT * np.sin(np.pi * s)
            ground[k0 : k1 + 1, i] = h0 + (h1 - h0) * blend  # the base follows the support, not the bump
    wheel_pos = np.concatenate([wxy, wz[..., None]], axis=-1)

    start_pos, start_euler = scenario.start_pose(params)
    goal_pos, goal_euler = scenario.goal_pose(params)
    base_z = ground.mean(axis=1) + params.nominal_base_height
    wheelbase = 2 * params.nominal_wheel_centre_B("LF")[0]
    pitch = -np.arctan2(ground[:, :2].mean(axis=1) - ground[:, 2:].mean(axis=1), wheelbase)
    # where the ground under the wheels is not level at the start or the goal (a rough surface,
    # a ramp's end), the height and pitch blend from the scenario's start pose to its goal pose
    # (zero offsets on level ground: nothing changes there)
    s = 3 * (t / t[-1]) ** 2 - 2 * (t / t[-1]) ** 3
    for series, start, goal in ((base_z, start_pos[2], goal_pos[2]), (pitch, start_euler[1], goal_euler[1])):
        d0, d1 = start - series[0], goal - series[-1]
        series += d0 + (d1 - d0) * s
    base_pos = np.column_stack([xy, base_z])
    base_euler = np.column_stack([np.zeros(n), pitch, yaw])

    def rate(x):
        return np.gradient(x, DT, axis=0, edge_order=2)

    base_vel, base_euler_rate, wheel_vel = rate(base_pos), rate(base_euler), rate(wheel_pos)
    base_vel[0] = base_vel[-1] = 0.0
    acc = rate(base_vel)
    total = params.total_mass * (acc - GRAVITY_W)
    n_contact = np.maximum(contact.sum(axis=1, keepdims=True), 1)
    wheel_force = np.where(contact[..., None], total[:, None, :] / n_contact[..., None], 0.0)

    meta = {
        "scenario": scenario.name,
        "terrain": terrain.describe(),
        "gait": scenario.gait,
        "contact_schedule": schedule.describe(),
        "mass": params.total_mass,
        "inertia": np.diag(params.base_inertia).tolist(),
        "mu": terrain.friction,
        "wheel_radius": params.wheel_radius,
        "start_pos": start_pos.tolist(),
        "start_euler": start_euler.tolist(),
        "goal_pos": goal_pos.tolist(),
        "goal_euler": goal_euler.tolist(),
        "duration": scenario.duration,
        "source": "kinematic",
        "format_version": FORMAT_VERSION,
        "solver": {},
    }
    return Trajectory(
        t, base_pos, base_vel, base_euler, base_euler_rate, wheel_pos, wheel_vel, wheel_force, contact, meta
    )


@dataclass(frozen=True)
class ReferenceVariant:
    """A shipped set of TO references, one per registered scenario.

    Attributes:
        folder: its subfolder of ``wl_envs/data/references`` ("" for the package's own).
        mass_factor: the planner's mass over the robot's (checked on load).
        source: the ``source`` its trajectories record (checked on load).
        plan_flags: the `wl-plan` options that make one.
        description: what the set is.
    """

    folder: str
    mass_factor: float
    source: str
    plan_flags: str
    description: str


REFERENCE_VARIANTS = {
    "nominal": ReferenceVariant("", 1.0, "to", "", "the TO with the robot's own model, fine-grid (0.01 s) feasible"),
    "half_mass": ReferenceVariant(
        "half_mass",
        0.5,
        "to",
        "--mass-scale 0.5",
        "the TO with half the robot's mass (the thesis's hardware runs, §3.4; the benchmark's mass_mismatch)",
    ),
    "relaxed": ReferenceVariant(
        "relaxed",
        1.0,
        "relaxed",
        "--relaxed",
        "the TO with the thesis's / TOWR's coarse settings (`planners.to.formulation.relaxed_config`): "
        "dynamically consistent at its 0.04 s collocation points only",
    ),
}
"""The shipped reference sets by name."""


def _variant(variant: str) -> ReferenceVariant:
    if variant not in REFERENCE_VARIANTS:
        raise UnknownNameError("reference variant", variant, REFERENCE_VARIANTS)
    return REFERENCE_VARIANTS[variant]


def cached_reference_path(name: str, variant: str = "nominal") -> Path:
    """Where the shipped reference of a registered scenario lives (it may not exist)."""
    folder = resources.files("wl_envs") / "data" / "references"
    sub = _variant(variant).folder
    if sub:
        folder = folder / sub
    return Path(str(folder / f"{name}.npz"))


def load_reference_variant(name: str, params: RobotParams, variant: str) -> Trajectory:
    """The shipped TO reference of registered scenario `name` in set `variant`
    (`REFERENCE_VARIANTS`). Raises ConfigError when it is not shipped (the message gives the
    ``wl-plan`` command that makes it) or was not planned as the set says (mass, source)."""
    spec = _variant(variant)
    path = cached_reference_path(name, variant)
    if not path.exists():
        flags = f" {spec.plan_flags}" if spec.plan_flags else ""
        raise ConfigError(
            f"no {variant!r} reference shipped for {name!r} (expected {path}); "
            f"make it with: wl-plan {name}{flags} --out {path}"
        )
    trajectory = Trajectory.load(path)
    expected = spec.mass_factor * params.total_mass
    if abs(trajectory.meta["mass"] - expected) > 1e-6:
        raise ConfigError(f"{path} was planned for {trajectory.meta['mass']} kg; {variant!r} expects {expected} kg")
    if trajectory.source != spec.source:
        raise ConfigError(f"{path} has source {trajectory.source!r}; {variant!r} expects {spec.source!r}")
    return trajectory


REFERENCE_KINDS = {
    "to": "the TO reference (planner config `TOConfig`): shipped, cached on disk, or planned on demand",
    "relaxed": "the TO with the thesis's coarse settings (`relaxed_config`): shipped, cached, or planned",
    "kinematic": "the provisional kinematic reference (not dynamically consistent; never planned)",
}
"""What ``gym.make(..., reference=...)`` accepts besides a `Trajectory`."""

CACHE_ENV = "WL_ENVS_CACHE"
"""The environment variable that moves the on-demand reference cache (`reference_cache_dir`)."""

_PLANNING_SOURCES = ("planners", "wl_envs/robot", "wl_envs/terrain.py", "wl_envs/scenarios.py", "wl_envs/gaits.py")
_PLANNING_SOURCES += ("wl_envs/reference.py", "wl_envs/trajectory.py", "wl_envs/constants.py", "wl_envs/rotations.py")

log = logging.getLogger("wl_envs.reference")


def cache_root() -> Path:
    """The project's cache folder: ``$WL_ENVS_CACHE``, else ``$XDG_CACHE_HOME/wl_envs``, else
    ``~/.cache/wl_envs``."""
    root = os.environ.get(CACHE_ENV)
    if not root:
        root = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "wl_envs"
    return Path(root)


def reference_cache_dir() -> Path:
    """Where on-demand plans are kept: ``<cache_root>/references``. Each plan is one
    `Trajectory` pair (``<key>.npz`` + ``.json``) named by `reference_key`; delete the folder to
    re-plan everything."""
    return cache_root() / "references"


@functools.cache
def planner_code_version() -> str:
    """A hash of the source files a plan depends on (the planner, the robot, terrains, scenarios,
    gaits, the trajectory format): editing any of them invalidates every cached plan."""
    root = Path(__file__).resolve().parent.parent
    digest = hashlib.sha256()
    for entry in _PLANNING_SOURCES:
        path = root / entry
        files = sorted(path.rglob("*.py")) if path.is_dir() else [path]
        for f in files:
            digest.update(f.relative_to(root).as_posix().encode() + b"\0" + f.read_bytes() + b"\0")
    return digest.hexdigest()[:16]


def reference_key(scenario: Scenario, params: RobotParams, config) -> str:
    """The content address of a plan: scenario (terrain included), robot, TO configuration and
    `planner_code_version`, hashed (the cache file's stem: ``<scenario name>-<hash>``)."""
    content = {
        "scenario": {
            f.name: (scenario.terrain.describe() if f.name == "terrain" else getattr(scenario, f.name))
            for f in dataclasses.fields(scenario)
            if f.name not in ("name", "description", "nominal_speed")
        },
        "robot": dataclasses.asdict(params),
        "config": {"class": type(config).__name__, **dataclasses.asdict(config)},
        "code": planner_code_version(),
    }
    text = json.dumps(content, sort_keys=True, default=repr)
    return f"{scenario.name}-{hashlib.sha256(text.encode()).hexdigest()[:20]}"


def shipped_reference(scenario: Scenario, params: RobotParams, kind: str = "to", mass_factor: float = 1.0):
    """The shipped reference of a registered, unmodified `scenario` for the default robot in the set
    of this `kind` and planner mass, or None."""
    from wl_envs.robot.params import default_robot_params

    if SCENARIOS.get(scenario.name) != scenario or params != default_robot_params():
        return None
    for name, spec in REFERENCE_VARIANTS.items():
        if spec.source == kind and abs(spec.mass_factor - mass_factor) < 1e-12:
            if cached_reference_path(scenario.name, name).exists():
                return load_reference_variant(scenario.name, params, name)
    return None


def nearest_shipped_reference(scenario: Scenario, source: str = "to", mass_factor: float = 1.0):
    """A shipped reference to start the TO of `scenario` from, its nearest solved neighbour: the
    registered scenario it derives from (its name, without `make_scenario`'s ``-custom``), in the
    shipped set of `source` whose planner mass factor is nearest `mass_factor` (any robot: it is
    only a starting point). The TO takes its contact schedule from the guess, so the variant must
    keep the registered gait and duration. Returns (the set's name, the Trajectory), or None when
    `scenario` is not such a variant of a registered one, or no such set holds it."""
    name = scenario.name.removesuffix("-custom")
    base = SCENARIOS.get(name)
    if base is None or (base.gait, base.duration) != (scenario.gait, scenario.duration):
        return None
    candidates = [(abs(spec.mass_factor - mass_factor), key) for key, spec in REFERENCE_VARIANTS.items()]
    for _, key in sorted(candidates):
        spec = REFERENCE_VARIANTS[key]
        if spec.source == source and cached_reference_path(name, key).exists():
            return key, Trajectory.load(cached_reference_path(name, key))
    return None


def resolve_reference(
    scenario: Scenario,
    params: RobotParams,
    reference: str | Trajectory = "to",
    mass_factor: float = 1.0,
    cache_dir: Path | None = None,
) -> Trajectory:
    """The reference an env of `scenario` tracks: the one path for ``gym.make``, the expert, the
    WBC alone and ``wl-bench``.

    Args:
        scenario: the scenario (registered or custom).
        params: the simulated robot.
        reference: a `Trajectory` (returned as given), or a kind of `REFERENCE_KINDS`:
            ``"kinematic"`` builds the provisional kinematic reference; ``"to"`` and ``"relaxed"``
            give the shipped plan of a registered, unmodified scenario for the default robot,
            else the plan cached in `reference_cache_dir` under its `reference_key`, else plan it
            now (`planners.to.solver.plan_with_fallback`: from the learned warm start where a
            shipped checkpoint's family holds the scenario, else from the gait's heuristic, else
            from the nearest shipped reference; a log line on ``wl_envs.reference`` says so and how
            long it took: seconds with the NLP's structure cached on disk, `planners.to.nlp_cache`,
            tens of seconds on a first call) and cache it.
        mass_factor: plan for this factor times the robot's mass (0.5: the half-mass plans).
        cache_dir: the cache folder (default `reference_cache_dir()`).

    Raises `PlanningError` when the TO fails or its plan fails the fine-grid check (the message
    says why; ``reference="kinematic"`` tracks the provisional reference instead), `ConfigError`
    for a kind not in `REFERENCE_KINDS`.
    """
    if isinstance(reference, Trajectory):
        return reference
    if reference not in REFERENCE_KINDS:
        raise UnknownNameError("reference", reference, [*REFERENCE_KINDS, "a Trajectory"])
    if reference == "kinematic":
        return kinematic_reference(scenario, params)
    shipped = shipped_reference(scenario, params, reference, mass_factor)
    if shipped is not None:
        return shipped
    from planners.to.formulation import TOConfig, relaxed_config

    mass = None if mass_factor == 1.0 else mass_factor * params.total_mass
    config = (relaxed_config if reference == "relaxed" else TOConfig)(mass=mass)
    path = (Path(cache_dir) if cache_dir is not None else reference_cache_dir()) / (
        reference_key(scenario, params, config) + ".npz"
    )
    if path.exists():
        try:
            return Trajectory.load(path)
        except WlEnvsError as e:  # a damaged file is planned again
            log.warning("the cached reference %s is unreadable (%s); planning it again", path, e)
    return _plan_and_cache(scenario, params, config, path)


def _plan_and_cache(scenario: Scenario, params: RobotParams, config, path: Path) -> Trajectory:
    from planners.to.solver import plan_with_fallback

    log.warning("no %s reference of %s cached: planning it (TO, typically 10-90 s) into %s", config.source,
                scenario.name, path)  # fmt: skip
    t0 = time.perf_counter()
    try:
        result = plan_with_fallback(scenario, params, config)
    except PlanningError as e:
        raise PlanningError(
            f"no {config.source} reference for {scenario.name}: {e}; pass reference='kinematic' to track the "
            "provisional kinematic reference instead",
            status=e.status,
            last_iterate=e.last_iterate,
            stats=e.stats,
            violations=e.violations,
            failed=e.failed,
            trajectory=e.trajectory,
        ) from e
    st = result.stats
    log.warning(
        "planned %s in %.1f s (from %s: build %.1f s, solve %.1f s, %d iterations; checked); cached as %s",
        scenario.name, time.perf_counter() - t0, st["initial_guess"], st["build_time_s"], st["solve_time_s"],
        st["iterations"], path,
    )  # fmt: skip
    path.parent.mkdir(parents=True, exist_ok=True)
    result.trajectory.save(path)
    return result.trajectory
