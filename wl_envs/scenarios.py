"""Scenarios as data: terrain, gait, start and goal base pose, duration, nominal speed.

`SCENARIOS` maps each name to its default; `make_scenario(name, **overrides)` builds a custom
variant (another goal, gap width, step height, gait, ...) and is what `gym.make("wl_envs/<Name>-v0",
**kwargs)` calls. The base height of a pose is not stored: it is the terrain's height under the
base plus the robot's nominal standing height (`Scenario.start_pose(params)`).
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from wl_envs.errors import ConfigError, UnknownNameError
from wl_envs.gaits import GAITS
from wl_envs.robot.params import RobotParams
from wl_envs.terrain import FlatTerrain, GapTerrain, RoughTerrain, SlopeTerrain, StepTerrain, Terrain


@dataclass(frozen=True)
class Scenario:
    """One motion task.

    Attributes:
        name: registry name (the env id is ``wl_envs/<name>-v0``).
        terrain: the terrain description.
        gait: one of `wl_envs.gaits.GAITS`.
        start_xy, goal_xy: base position in the ground plane [m].
        start_yaw, goal_yaw: base heading [rad] (roll and pitch follow the terrain: zero on flat).
        duration: trajectory duration [s].
        nominal_speed: the speed the motion is designed around [m/s] (informative; the
            planner takes the duration).
        description: one line for humans.
    """

    name: str
    terrain: Terrain
    gait: str
    goal_xy: tuple[float, float]
    goal_yaw: float = 0.0
    start_xy: tuple[float, float] = (0.0, 0.0)
    start_yaw: float = 0.0
    duration: float = 2.4
    nominal_speed: float = 1.0
    description: str = ""

    def __post_init__(self):
        if self.gait not in GAITS:
            raise UnknownNameError("gait", self.gait, GAITS)
        values = [*self.goal_xy, self.goal_yaw, *self.start_xy, self.start_yaw, self.duration]
        if len(self.goal_xy) != 2 or len(self.start_xy) != 2:
            raise ConfigError(f"start_xy and goal_xy must be (x, y) pairs, got {self.start_xy}, {self.goal_xy}")
        if not np.all(np.isfinite(values)):
            raise ConfigError(f"scenario {self.name!r}: start, goal and duration must be finite, got {values}")
        if not (0.5 <= self.duration <= 20.0):
            raise ConfigError(f"duration must be in [0.5, 20] s, got {self.duration!r}")

    @property
    def distance(self) -> float:
        """Straight-line distance from start to goal [m]."""
        return float(np.hypot(self.goal_xy[0] - self.start_xy[0], self.goal_xy[1] - self.start_xy[1]))

    def _pose(self, xy, yaw, params: RobotParams) -> tuple[np.ndarray, np.ndarray]:
        z = float(self.terrain.height_smooth(np.array(xy[0]), np.array(xy[1]))) + params.nominal_base_height
        return np.array([xy[0], xy[1], z]), np.array([0.0, 0.0, yaw])

    def start_pose(self, params: RobotParams) -> tuple[np.ndarray, np.ndarray]:
        """(position [m], Euler angles [rad]) of the base at the start."""
        return self._pose(self.start_xy, self.start_yaw, params)

    def goal_pose(self, params: RobotParams) -> tuple[np.ndarray, np.ndarray]:
        """(position [m], Euler angles [rad]) of the base at the goal."""
        return self._pose(self.goal_xy, self.goal_yaw, params)


_GAP = GapTerrain(gap_start=0.95, gap_width=0.25)
_STEP = StepTerrain(step_x=1.05, step_height=0.12)
_SLOPE = SlopeTerrain(slope_start=0.8, slope_length=0.8, angle=0.25)
_SLOPE_DOWN = SlopeTerrain(slope_start=0.6, slope_length=0.6, angle=-0.2)
_ROUGH = RoughTerrain(seed=0, amplitude=0.02)

SCENARIOS: dict[str, Scenario] = {
    s.name: s
    for s in (
        Scenario(
            "TrotForward",
            FlatTerrain(),
            "trot",
            goal_xy=(1.2, 0.0),
            nominal_speed=0.5,
            description="hybrid trot forward on flat ground (thesis Table 3.1)",
        ),
        Scenario(
            "TrotCurve",
            FlatTerrain(),
            "trot",
            goal_xy=(1.0, 0.5),
            goal_yaw=0.8,
            nominal_speed=0.5,
            description="hybrid trot along a left curve",
        ),
        Scenario(
            "PaceForward",
            FlatTerrain(),
            "pace",
            goal_xy=(1.2, 0.0),
            nominal_speed=0.5,
            description="pace with overlapping rolling phases (thesis Fig. 2.2)",
        ),
        Scenario(
            "OverlapWalkCurve",
            FlatTerrain(),
            "overlap_walk",
            goal_xy=(1.0, 0.4),
            goal_yaw=0.6,
            nominal_speed=0.45,
            description="overlap walk along a left curve",
        ),
        Scenario(
            "Gap",
            _GAP,
            "gap_jump",
            goal_xy=(2.0, 0.0),
            nominal_speed=0.85,
            description="front pair then hind pair over a 0.25 m gap",
        ),
        Scenario(
            "Stairs",
            _STEP,
            "stair_step",
            goal_xy=(2.2, 0.0),
            nominal_speed=0.95,
            description="step onto a 0.12 m stair while driving, order LF, RF, LH, RH",
        ),
        Scenario(
            "Drive",
            FlatTerrain(),
            "drive",
            goal_xy=(2.0, 0.0),
            nominal_speed=0.85,
            description="all wheels rolling, 2 m forward",
        ),
        Scenario(
            "Slope",
            _SLOPE,
            "drive",
            goal_xy=(2.3, 0.0),
            nominal_speed=0.95,
            description="all wheels rolling up a 0.25 rad (14 deg) ramp onto a 0.2 m plateau",
        ),
        Scenario(
            "SlopeTrot",
            _SLOPE_DOWN,
            "trot",
            goal_xy=(1.6, 0.0),
            nominal_speed=0.67,
            description="hybrid trot down a 0.2 rad (11 deg) ramp, 0.12 m down",
        ),
        Scenario(
            "Rough",
            _ROUGH,
            "trot",
            goal_xy=(1.2, 0.0),
            nominal_speed=0.5,
            description="hybrid trot over a heightfield of 2 cm standard deviation",
        ),
    )
}

PARAMETER_RANGES: dict[str, dict[str, tuple[float, float]]] = {
    "TrotForward": {"goal_x": (0.9, 1.5), "goal_y": (-0.2, 0.2)},
    "TrotCurve": {"goal_x": (0.8, 1.2), "goal_y": (0.3, 0.7), "goal_yaw": (0.5, 1.0)},
    "PaceForward": {"goal_x": (0.9, 1.5), "goal_y": (-0.1, 0.1)},
    "OverlapWalkCurve": {"goal_x": (0.8, 1.2), "goal_y": (0.2, 0.6), "goal_yaw": (0.4, 0.8)},
    "Gap": {"gap_width": (0.15, 0.25), "goal_x": (1.9, 2.2)},
    "Stairs": {"step_height": (0.06, 0.14), "goal_x": (2.0, 2.4)},
    "Drive": {"goal_x": (1.5, 2.5), "goal_y": (-0.3, 0.3)},
    "Slope": {"angle": (0.17, 0.35), "goal_x": (2.1, 2.5)},
    "SlopeTrot": {"angle": (-0.2, -0.15), "goal_x": (1.5, 1.7)},
    "Rough": {"amplitude": (0.01, 0.03), "goal_x": (0.9, 1.5)},
}
"""The range [low, high] of every overridable parameter of each registered scenario (m, rad) that
the project claims to plan and track, the rest at the scenario's default (duration 2.4 s): goals
at 0.4-1.05 m/s on average, gaps of 0.15-0.25 m (0.3 m plans converge on motions that fail the
0.01 s dynamics check), steps of 6-14 cm, ramps of 10-20 deg driven up and 9-11.5 deg trotted down,
rough ground of 1-3 cm standard deviation. `benchmarks/variant_sweep.py` draws variants uniformly
from these ranges and measures how many plan, pass the check and are tracked
(`results/variant_sweep.md`; the slope and rough scenarios: `results/variant_sweep_terrains.md`)."""

_SCENARIO_KEYS = {"goal_xy", "goal_yaw", "start_xy", "start_yaw", "duration", "gait", "nominal_speed", "terrain"}
_COORDINATE_KEYS = {
    "goal_x": ("goal_xy", 0),
    "goal_y": ("goal_xy", 1),
    "start_x": ("start_xy", 0),
    "start_y": ("start_xy", 1),
}
"""Single coordinates of the start and goal positions, accepted as keywords of their own."""


def scenario_names() -> list[str]:
    return list(SCENARIOS)


def make_scenario(name: str, **overrides) -> Scenario:
    """The registered scenario `name`, with keyword overrides.

    Accepted keywords: the `Scenario` fields ``goal_xy``, ``goal_yaw``, ``start_xy``,
    ``start_yaw``, ``duration``, ``gait``, ``nominal_speed``, ``terrain`` (a `Terrain`), one
    coordinate of a position (``goal_x``, ``goal_y``, ``start_x``, ``start_y`` [m]), and any
    field of the scenario's terrain (e.g. ``gap_width``, ``step_height``, ``friction``).
    A scenario that differs from its default gets the name ``<name>-custom``.
    """
    if name not in SCENARIOS:
        raise UnknownNameError("scenario", name, SCENARIOS)
    base = SCENARIOS[name]
    if not overrides:
        return base
    coordinates = {k: overrides.pop(k) for k in list(overrides) if k in _COORDINATE_KEYS}
    for key in coordinates:
        if _COORDINATE_KEYS[key][0] in overrides:
            raise ConfigError(f"give {_COORDINATE_KEYS[key][0]} or {key}, not both")
    for key, value in coordinates.items():
        field, axis = _COORDINATE_KEYS[key]
        xy = list(overrides.get(field, getattr(base, field)))
        xy[axis] = value
        overrides[field] = xy
    terrain = overrides.pop("terrain", base.terrain)
    if not isinstance(terrain, Terrain):
        raise ConfigError(f"terrain must be a Terrain instance, got {type(terrain).__name__}")
    terrain_fields = {f.name for f in dataclasses.fields(terrain) if f.init}
    terrain_kwargs = {k: overrides.pop(k) for k in list(overrides) if k in terrain_fields}
    unknown = set(overrides) - _SCENARIO_KEYS
    if unknown:
        raise ConfigError(
            f"unknown scenario argument(s) {sorted(unknown)} for {name!r}; accepted: "
            f"{sorted(_SCENARIO_KEYS - {'terrain'} | set(_COORDINATE_KEYS))} and the terrain's {sorted(terrain_fields)}"
        )
    for key, value in terrain_kwargs.items():  # integer fields (a rough terrain's seed) from a spec's floats
        if isinstance(getattr(terrain, key), int) and not isinstance(value, int):
            if not (isinstance(value, float) and value.is_integer()):
                raise ConfigError(f"terrain argument {key} must be an integer, got {value!r}")
            terrain_kwargs[key] = int(value)
    if terrain_kwargs:
        terrain = dataclasses.replace(terrain, **terrain_kwargs)
    for key in ("goal_xy", "start_xy"):
        if key in overrides:
            overrides[key] = tuple(float(v) for v in overrides[key])
    custom = dataclasses.replace(base, terrain=terrain, **overrides)
    return custom if custom == base else dataclasses.replace(custom, name=f"{name}-custom")


def _spec_items(spec: str) -> tuple[str, dict]:
    """(name, overrides) of a scenario spec (see `parse_scenario`), values still unvalidated."""
    if not isinstance(spec, str) or not spec.strip():
        raise ConfigError(f"a scenario spec is a name, NAME:key=value,... or a .json file; got {spec!r}")
    spec = spec.strip()
    if spec.endswith(".json"):
        try:
            data = json.loads(Path(spec).read_text())
        except (OSError, ValueError) as e:
            raise ConfigError(f"cannot read the scenario file {spec!r}: {e}") from None
        if not isinstance(data, dict) or not isinstance(data.get("scenario"), str):
            raise ConfigError(f'scenario file {spec!r}: expected {{"scenario": NAME, key: value, ...}}')
        overrides = {k: v for k, v in data.items() if k != "scenario"}
        for field in ("goal_xy", "start_xy"):  # as coordinates, so that a spec string can say the same
            if field in overrides:
                xy = overrides.pop(field)
                if not (isinstance(xy, list) and len(xy) == 2):
                    raise ConfigError(f"scenario file {spec!r}: {field} must be [x, y], got {xy!r}")
                overrides[field[:-1]], overrides[field[:-2] + "y"] = xy
        return data["scenario"], overrides
    name, _, rest = spec.partition(":")
    overrides: dict = {}
    for item in filter(None, (p.strip() for p in rest.split(","))):
        key, eq, value = item.partition("=")
        key, value = key.strip(), value.strip()
        if not eq or not key or not value:
            raise ConfigError(f"scenario spec {spec!r}: {item!r} is not key=value")
        if key in overrides:
            raise ConfigError(f"scenario spec {spec!r}: {key!r} given twice")
        overrides[key] = value
    if ":" in spec and not overrides:
        raise ConfigError(f"scenario spec {spec!r}: no key=value after ':'")
    return name.strip(), overrides


def _typed(spec: str, key: str, value):
    if key == "gait":
        return str(value)
    try:
        return float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"scenario spec {spec!r}: {key}={value!r} is not a number") from None


def parse_scenario(spec: str) -> Scenario:
    """The scenario a spec names: ``"Gap"``; a registered name with overrides,
    ``"Gap:gap_width=0.3,goal_x=2.2"`` (the keywords of `make_scenario`; numbers are floats,
    ``gait`` a name); or a ``.json`` file, ``{"scenario": "Gap", "gap_width": 0.3,
    "goal_xy": [2.2, 0.0]}``. Raises `UnknownNameError` / `ConfigError` naming what was wrong, as
    `make_scenario` and ``gym.make`` do."""
    name, overrides = _spec_items(spec)
    return make_scenario(name, **{k: _typed(spec, k, v) for k, v in overrides.items()})


def canonical_spec(spec: str) -> str:
    """`spec` (or a scenario file) as one string with its overrides sorted and numbers written
    alike (``"Gap:gap_width=0.3,goal_x=2.2"``): the name of a custom scenario in the benchmark's
    rows; a registered name stays as it is. Validated by `parse_scenario`."""
    parse_scenario(spec)
    name, overrides = _spec_items(spec)
    base = SCENARIOS[name]

    def default(key):
        if key in _COORDINATE_KEYS:
            field, axis = _COORDINATE_KEYS[key]
            return getattr(base, field)[axis]
        return getattr(base, key) if hasattr(base, key) else getattr(base.terrain, key)

    typed = {k: _typed(spec, k, v) for k, v in overrides.items()}
    items = {k: (v if k == "gait" else repr(v)) for k, v in typed.items() if v != default(k)}
    return name + (":" + ",".join(f"{k}={items[k]}" for k in sorted(items)) if items else "")


def split_specs(text: str) -> list[str]:
    """A comma list of scenario specs: ``"Drive,Gap:gap_width=0.3,goal_x=2.2,Stairs"`` ->
    ``["Drive", "Gap:gap_width=0.3,goal_x=2.2", "Stairs"]`` (an item with ``=`` belongs to the spec
    before it)."""
    specs: list[str] = []
    for item in (p.strip() for p in text.split(",")):
        if "=" in item and ":" not in item and specs:
            specs[-1] += "," + item
        elif item:
            specs.append(item)
    return specs
