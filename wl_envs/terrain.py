"""Terrains from one description: MuJoCo geometry *and* the planner's height function.

Each terrain is a frozen dataclass that

- adds its geoms to a MuJoCo spec (`add_to_spec`),
- gives the exact height of that geometry, `height(x, y)` [m], and its normal, `normal(x, y)`,
  as the simulator sees it (vertical faces of steps and gaps excluded), and
- gives the planner a smoothed height, `height_smooth(x, y)`, that accepts numpy arrays *or*
  casadi symbols, with `normal_smooth` derived from its gradient (as TOWR derives normals from
  height). Discontinuities become steep slopes (thesis §2.2.3): a step of height h at x0 is
  ``h * sigmoid((x - x0) / edge_width)``; kinks are rounded with a softplus of the same width.
  Away from edges (more than ~4 edge widths) the smoothed and exact heights agree to < 1e-6 m.

`edge_distance(x, y)` is the distance to the nearest discontinuity or kink of the exact
geometry [m] (inf for none), so tests and planners can tell where the two descriptions differ.

All lengths in m, angles in rad. x points along the course (the scenarios drive toward +x).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, ClassVar

import casadi as ca
import numpy as np

from wl_envs.errors import ConfigError, UnknownNameError
from wl_envs.lazy import mujoco  # imported on first use: planning needs no simulator
from wl_envs.robot.builder import TERRAIN_CONAFFINITY, TERRAIN_CONTYPE

TERRAIN_GROUP = 0
"""MuJoCo geom group of terrain geoms (robot geoms use groups 2 and 3)."""
_FAR = 50.0  # half-extent of "infinite" platforms [m]


def _xp(*values: Any):
    """The math namespace for these values: casadi for symbols, numpy otherwise."""
    return ca if any(isinstance(v, (ca.SX, ca.MX, ca.DM)) for v in values) else np


def _broadcast(x, y) -> tuple[np.ndarray, np.ndarray]:
    """x and y as float arrays of one shape (`np.broadcast_arrays`, skipped when the shapes
    already agree: the controllers ask for the four wheels' points at every tick)."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    return (x, y) if x.shape == y.shape else tuple(np.broadcast_arrays(x, y))


def _sigmoid(u, xp):
    return 0.5 * (1 + xp.tanh(u))


def _softplus(u, w, xp):
    """w * log(1 + exp(u / w)), written to stay finite for large |u| in numpy."""
    if xp is np:
        return w * np.logaddexp(0.0, u / w)
    return w * ca.log(1 + ca.exp(u / w))


def _smooth_step(s, xp):
    """0 for s <= 0, 1 for s >= 1, smooth (every derivative continuous) between: the classic
    ``g(s) / (g(s) + g(1 - s))`` with ``g(s) = exp(-1 / s)``, exactly 0 and 1 outside (0, 1)."""

    def g(u):
        return xp.exp(-1.0 / xp.fmax(u, 1e-3))  # exp(-1000) is 0.0 in double precision

    a, b = g(s), g(1 - s)
    return a / (a + b)


def _kink(u, w, change, xp):
    """A kink of the slope by `change` at u = 0, rounded over `w` and never below the sharp kink
    ``change * max(0, u)``: a valley (change > 0) is the softplus (above it by at most
    ``change w ln 2``); a ridge (change < 0) takes ``w sech(u / w)`` off the softplus, which
    exceeds the softplus's own excess ``w log(1 + exp(-|u| / w))`` everywhere (above the sharp
    ridge by at most ``0.414 |change| w``, at |u| = 0.46 w). Both tend to the sharp kink as ``w e^(-|u|/w)``."""
    if change >= 0:
        return change * _softplus(u, w, xp)
    z = u / w
    z = xp.fmin(xp.fmax(z, -300.0), 300.0)  # cosh stays finite (sech there is below 1e-130)
    return change * (_softplus(u, w, xp) - w / xp.cosh(z))


FEATURE_MATERIAL = "terrain_feature"
"""The material of the geoms a scenario is about (a stair, the platform past a gap): visible in
renders."""


def _checker_material(spec: mujoco.MjSpec, name: str, rgb1, rgb2) -> None:
    """A material `name` of a 256 px checker texture of colours `rgb1`, `rgb2` (0-1), repeated
    twice per metre in world units."""
    spec.add_texture(
        name=f"{name}_grid",
        type=mujoco.mjtTexture.mjTEXTURE_2D,
        builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
        width=256,
        height=256,
        rgb1=list(rgb1),
        rgb2=list(rgb2),
    )
    material = spec.add_material(name=name, texrepeat=[2, 2], texuniform=True)
    material.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = f"{name}_grid"


@dataclass(frozen=True)
class Terrain:
    """Base class. Subclasses define the geometry; see the module docstring for the contract.

    Attributes:
        friction: Coulomb friction coefficient of the surface (the planner's mu); MuJoCo uses
            it for wheel contacts (terrain geoms have contact priority).
        edge_width: smoothing length of `height_smooth` at edges and kinks [m].
    """

    friction: float = 0.8
    edge_width: float = 0.02
    kind: ClassVar[str] = ""

    def __post_init__(self) -> None:
        if not (0 < self.friction < 5):
            raise ConfigError(f"terrain friction must be in (0, 5), got {self.friction!r}")
        if not self.edge_width > 0:
            raise ConfigError(f"terrain edge_width must be positive, got {self.edge_width!r}")

    # -- exact geometry ----------------------------------------------------------------------
    def height(self, x, y) -> np.ndarray:
        """Height of the simulated surface at (x, y) [m]; arrays broadcast."""
        raise NotImplementedError

    def height_at(self, x: float, y: float) -> float:
        """`height` at one point, as a float (cheap: the env calls it every step)."""
        return float(self.height(x, y))

    def normal(self, x, y) -> np.ndarray:
        """Unit normal of the simulated surface. Shape (..., 3)."""
        x, y = _broadcast(x, y)
        n = np.zeros((*x.shape, 3))
        n[..., 2] = 1.0
        return n

    def edge_distance(self, x, y) -> np.ndarray:
        """Distance from (x, y) to the nearest edge or kink of the exact surface [m]."""
        x, _ = _broadcast(x, y)
        return np.full(x.shape, np.inf)

    # -- the planner's smoothed surface --------------------------------------------------------
    def height_smooth(self, x, y):
        """Smoothed height [m] for the planner: numpy arrays in, numpy out; casadi in, casadi out."""
        raise NotImplementedError

    def gradient_smooth(self, x, y) -> np.ndarray:
        """(dh/dx, dh/dy) of `height_smooth`. Shape (..., 2)."""
        fn = self._gradient_function()
        x, y = _broadcast(x, y)
        g = np.asarray(fn(x.ravel()[None, :], y.ravel()[None, :]))
        return g.T.reshape(*x.shape, 2)

    def normal_smooth(self, x, y) -> np.ndarray:
        """Unit normal of `height_smooth`. Shape (..., 3)."""
        g = self.gradient_smooth(x, y)
        n = np.concatenate([-g, np.ones((*g.shape[:-1], 1))], axis=-1)
        return n / np.linalg.norm(n, axis=-1, keepdims=True)

    def _gradient_function(self) -> ca.Function:
        cached = self.__dict__.get("_grad_fn")
        if cached is None:
            sx, sy = ca.SX.sym("x"), ca.SX.sym("y")
            h = self.height_smooth(sx, sy)
            # called with (1, N) rows, casadi maps the scalar function over the N columns
            cached = ca.Function("grad_h", [sx, sy], [ca.vertcat(ca.jacobian(h, sx), ca.jacobian(h, sy))])
            object.__setattr__(self, "_grad_fn", cached)
        return cached

    # -- MuJoCo ------------------------------------------------------------------------------
    def add_to_spec(self, spec: mujoco.MjSpec) -> None:
        """Add the terrain's geoms (and their material) to `spec`'s world body."""
        if spec.material("terrain") is None:
            _checker_material(spec, "terrain", [0.42, 0.45, 0.48], [0.32, 0.35, 0.38])
            # what the robot must step, jump or climb over, in a colour the grey ground does not
            # have (the same grey made a stair's riser a thin line and a gap a black stripe)
            _checker_material(spec, FEATURE_MATERIAL, [0.80, 0.62, 0.36], [0.70, 0.53, 0.30])
        self._add_geoms(spec)

    def _add_geoms(self, spec: mujoco.MjSpec) -> None:
        raise NotImplementedError

    def _geom(self, spec: mujoco.MjSpec, **kwargs) -> mujoco.MjsGeom:
        return spec.worldbody.add_geom(
            contype=TERRAIN_CONTYPE,
            conaffinity=TERRAIN_CONAFFINITY,
            group=TERRAIN_GROUP,
            priority=1,
            friction=[self.friction, 0.005, 0.0001],
            condim=3,
            solref=[0.005, 1.0],
            **({"material": "terrain"} | kwargs),
        )

    def describe(self) -> dict:
        """A JSON-serializable description (kind and fields)."""
        out = {"kind": self.kind}
        for f in self.__dataclass_fields__.values():
            if f.init:
                value = getattr(self, f.name)
                out[f.name] = list(value) if isinstance(value, tuple) else value
        return out


@dataclass(frozen=True)
class FlatTerrain(Terrain):
    """An infinite plane at z = 0."""

    kind: ClassVar[str] = "flat"

    def height(self, x, y):
        x, _ = _broadcast(x, y)
        return np.zeros(x.shape)

    def height_at(self, x, y):
        return 0.0

    def height_smooth(self, x, y):
        return 0 * x + 0 * y

    def _add_geoms(self, spec):
        self._geom(spec, name="ground", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 0.05])


@dataclass(frozen=True)
class GapTerrain(Terrain):
    """Two platforms with top at z = 0 and a gap between x = gap_start and gap_start + gap_width,
    whose floor lies at z = -depth."""

    gap_start: float = 1.0
    gap_width: float = 0.25
    depth: float = 0.5
    kind: ClassVar[str] = "gap"

    def __post_init__(self):
        super().__post_init__()
        if not (0 < self.gap_width < 2):
            raise ConfigError(f"gap_width must be in (0, 2) m, got {self.gap_width!r}")
        if not self.depth > 0:
            raise ConfigError(f"gap depth must be positive, got {self.depth!r}")

    @property
    def gap_end(self) -> float:
        return self.gap_start + self.gap_width

    def height(self, x, y):
        x, _ = _broadcast(x, y)
        return np.where((x > self.gap_start) & (x < self.gap_end), -self.depth, 0.0)

    def height_at(self, x, y):
        return -self.depth if self.gap_start < x < self.gap_end else 0.0

    def edge_distance(self, x, y):
        x, _ = _broadcast(x, y)
        return np.minimum(np.abs(x - self.gap_start), np.abs(x - self.gap_end))

    def height_smooth(self, x, y):
        xp = _xp(x, y)
        w = self.edge_width
        inside = _sigmoid((x - self.gap_start) / w, xp) - _sigmoid((x - self.gap_end) / w, xp)
        return -self.depth * inside + 0 * y

    def _add_geoms(self, spec):
        self._geom(
            spec,
            name="gap_floor",
            type=mujoco.mjtGeom.mjGEOM_PLANE,
            size=[0, 0, 0.05],
            pos=[0, 0, -self.depth],
        )
        t = self.depth / 2
        left = (self.gap_start - (-_FAR)) / 2
        right = (_FAR - self.gap_end) / 2
        self._geom(
            spec,
            name="platform_start",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[left, _FAR, t],
            pos=[self.gap_start - left, 0, -t],
        )
        self._geom(
            spec,
            name="platform_goal",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[right, _FAR, t],
            pos=[self.gap_end + right, 0, -t],
            material=FEATURE_MATERIAL,
        )


@dataclass(frozen=True)
class StepTerrain(Terrain):
    """Ground at z = 0 and, from x = step_x on, a stair of height step_height."""

    step_x: float = 1.0
    step_height: float = 0.12
    kind: ClassVar[str] = "step"

    def __post_init__(self):
        super().__post_init__()
        if not (0 < abs(self.step_height) <= 0.4):
            raise ConfigError(f"step_height must be non-zero and at most 0.4 m, got {self.step_height!r}")

    def height(self, x, y):
        x, _ = _broadcast(x, y)
        return np.where(x >= self.step_x, self.step_height, 0.0)

    def height_at(self, x, y):
        return self.step_height if x >= self.step_x else 0.0

    def edge_distance(self, x, y):
        x, _ = _broadcast(x, y)
        return np.abs(x - self.step_x)

    def height_smooth(self, x, y):
        xp = _xp(x, y)
        return self.step_height * _sigmoid((x - self.step_x) / self.edge_width, xp) + 0 * y

    def _add_geoms(self, spec):
        self._geom(spec, name="ground", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 0.05])
        h = self.step_height / 2
        self._geom(
            spec,
            name="stair",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[_FAR / 2, _FAR, abs(h)],
            pos=[self.step_x + _FAR / 2, 0, h],
            material=FEATURE_MATERIAL,
        )


@dataclass(frozen=True)
class SlopeTerrain(Terrain):
    """Flat until x = slope_start, a ramp of angle `angle` [rad] over the horizontal length
    `slope_length`, then a plateau: up for angle > 0, down for angle < 0 (the plateau lies
    `rise` = slope_length tan(angle) [m] above the start's level).

    The planner's kinks are rounded over `edge_width` = 0.08 m, four times a step's: with 0.02 m
    the TO of a drive up a 0.25 rad ramp had not converged after 414 iterations (112 s), with
    0.08 m it converged in 17 (3.3 s solve; exploratory). The rounded surface never lies below the
    simulated one (`_kink`): a softplus, which rounds a ridge from below (by ``edge_width ln 2
    tan(angle)``, 11 mm at 0.2 rad), let a trot's swinging wheels pass 8 mm into the ridge of a
    descent (the fine grid's ``wheel_clearance``). It lies above the simulated surface by at most
    ``edge_width ln 2 tan(angle)`` in a valley and ``0.414 edge_width tan(angle)`` on a ridge
    (11 and 7 mm at 0.2 rad). The price is a bump at the ridge: the rounded surface rises by up
    to 0.23 tan(angle) before it and falls by up to 1.23 tan(angle) past it (the planner sees 14 deg
    on SlopeTrot's 11.5 deg descent)."""

    slope_start: float = 1.0
    slope_length: float = 1.5
    angle: float = 0.15
    edge_width: float = 0.08
    kind: ClassVar[str] = "slope"

    def __post_init__(self):
        super().__post_init__()
        if not (0 < abs(self.angle) < 0.6):
            raise ConfigError(f"slope angle must be non-zero with |angle| < 0.6 rad, got {self.angle!r}")
        if not self.slope_length > 0:
            raise ConfigError(f"slope_length must be positive, got {self.slope_length!r}")

    @property
    def rise(self) -> float:
        return self.slope_length * math.tan(self.angle)

    def height(self, x, y):
        x, _ = _broadcast(x, y)
        return np.clip(x - self.slope_start, 0.0, self.slope_length) * math.tan(self.angle)

    def normal(self, x, y):
        n = super().normal(x, y)
        x = np.broadcast_to(np.asarray(x, float), n.shape[:-1])
        on_ramp = (x > self.slope_start) & (x < self.slope_start + self.slope_length)
        n[on_ramp] = (-math.sin(self.angle), 0.0, math.cos(self.angle))
        return n

    def edge_distance(self, x, y):
        x, _ = _broadcast(x, y)
        return np.minimum(np.abs(x - self.slope_start), np.abs(x - self.slope_start - self.slope_length))

    def height_smooth(self, x, y):
        xp = _xp(x, y)
        w, x0, t = self.edge_width, self.slope_start, math.tan(self.angle)
        return _kink(x - x0, w, t, xp) + _kink(x - x0 - self.slope_length, w, -t, xp) + 0 * y

    def _add_geoms(self, spec):
        # the lower level is a plane, the higher one a box: the plateau past an ascent, or the
        # platform before a descent (a plane at z = 0 would cover a descending ramp)
        rise, top = self.rise, self.slope_start + self.slope_length
        self._geom(spec, name="ground", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 0.05], pos=[0, 0, min(0.0, rise)])
        a, thick = self.angle, 0.1
        half_len = self.slope_length / math.cos(a) / 2
        # the box's own z is the ramp's normal (-sin a, 0, cos a): the top face's centre lies at
        # (middle of the ramp, rise / 2), the box's centre half a thickness below it along that normal
        cx = self.slope_start + self.slope_length / 2 + math.sin(a) * thick / 2
        cz = rise / 2 - math.cos(a) * thick / 2
        self._geom(
            spec,
            name="ramp",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[half_len, _FAR, thick / 2],
            pos=[cx, 0, cz],
            quat=[math.cos(-a / 2), 0, math.sin(-a / 2), 0],
            material=FEATURE_MATERIAL,
        )
        x_high = top + _FAR / 2 if rise > 0 else self.slope_start - _FAR / 2
        self._geom(
            spec,
            name="plateau" if rise > 0 else "platform",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[_FAR / 2, _FAR, abs(rise) / 2],
            pos=[x_high, 0, min(0.0, rise) + abs(rise) / 2],
            material=FEATURE_MATERIAL if rise > 0 else "terrain",
        )


@dataclass(frozen=True)
class RoughTerrain(Terrain):
    """A heightfield sampled from a smooth random surface.

    The surface is a sum of `n_waves` plane waves with random directions, wavelengths in
    `wavelength` [m] and phases drawn from `seed`, scaled so that its standard deviation is
    `amplitude` [m], and faded: exactly zero within `flat_radius` [m] of the start (the robot
    stands on level ground: its wheels lie within 0.51 m of the base), full beyond `fade_radius`,
    a smooth (C-infinity) blend between (`_smooth_step`).
    The planner's `height_smooth` *is* that analytic surface; MuJoCo collides with its samples on
    a grid of spacing `resolution` [m] over `extent` = (x_min, x_max, y_min, y_max), linearly
    interpolated on triangles, which `height` reproduces exactly (the difference between the
    two is the interpolation error: below 0.3 mm in height and 0.03 in the normal at the
    defaults). Outside the extent lies a plane 0.1 m below the lowest node (a floor to fall on,
    not a surface to drive on).
    """

    seed: int = 0
    amplitude: float = 0.02
    wavelength: tuple[float, float] = (0.5, 2.0)
    n_waves: int = 12
    resolution: float = 0.02
    extent: tuple[float, float, float, float] = (-2.0, 6.0, -2.0, 2.0)
    flat_radius: float = 0.55
    fade_radius: float = 1.0
    kind: ClassVar[str] = "rough"
    _waves: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        super().__post_init__()
        if not (0 <= self.amplitude <= 0.2):
            raise ConfigError(f"rough amplitude must be in [0, 0.2] m, got {self.amplitude!r}")
        x0, x1, y0, y1 = self.extent
        if not (x0 < 0 < x1 and y0 < 0 < y1):
            raise ConfigError(f"rough extent must contain the origin, got {self.extent!r}")
        if not (0 <= self.flat_radius < self.fade_radius):
            raise ConfigError(
                f"rough terrain needs 0 <= flat_radius < fade_radius, got {self.flat_radius!r}, {self.fade_radius!r}"
            )
        rng = np.random.default_rng(self.seed)
        k = 2 * np.pi / rng.uniform(*self.wavelength, self.n_waves)
        heading = rng.uniform(0, 2 * np.pi, self.n_waves)
        phase = rng.uniform(0, 2 * np.pi, self.n_waves)
        scale = self.amplitude * np.sqrt(2.0 / self.n_waves)  # std of a sum of unit sines
        waves = np.stack([k * np.cos(heading), k * np.sin(heading), phase, np.full(self.n_waves, scale)], 1)
        object.__setattr__(self, "_waves", waves)

    # the analytic surface (numpy or casadi)
    def height_smooth(self, x, y):
        xp = _xp(x, y)
        h = 0
        for kx, ky, phase, a in self._waves:
            h = h + a * xp.sin(kx * x + ky * y + phase)
        r0, r1 = self.flat_radius**2, self.fade_radius**2
        return h * _smooth_step((x * x + y * y - r0) / (r1 - r0), xp)

    def grid(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(xs, ys, heights[ny, nx]) of the MuJoCo heightfield's nodes."""
        x0, x1, y0, y1 = self.extent
        nx = round((x1 - x0) / self.resolution) + 1
        ny = round((y1 - y0) / self.resolution) + 1
        xs, ys = np.linspace(x0, x1, nx), np.linspace(y0, y1, ny)
        X, Y = np.meshgrid(xs, ys)
        return xs, ys, np.asarray(self.height_smooth(X, Y))

    def _grid_cached(self):
        cached = self.__dict__.get("_grid")
        if cached is None:
            cached = self.grid()
            object.__setattr__(self, "_grid", cached)
        return cached

    def _locate(self, x, y):
        xs, ys, H = self._grid_cached()
        x, y = _broadcast(x, y)
        dx, dy = xs[1] - xs[0], ys[1] - ys[0]
        u = np.clip((x - xs[0]) / dx, 0, len(xs) - 1 - 1e-9)
        v = np.clip((y - ys[0]) / dy, 0, len(ys) - 1 - 1e-9)
        i, j = np.floor(u).astype(int), np.floor(v).astype(int)
        fu, fv = u - i, v - j
        h00, h10 = H[j, i], H[j, i + 1]
        h01, h11 = H[j + 1, i], H[j + 1, i + 1]
        inside = (x >= xs[0]) & (x <= xs[-1]) & (y >= ys[0]) & (y <= ys[-1])
        return fu, fv, h00, h10, h01, h11, inside, dx, dy

    def height(self, x, y):
        # MuJoCo splits each cell along the diagonal from node (i, j) to (i+1, j+1).
        fu, fv, h00, h10, h01, h11, inside, _, _ = self._locate(x, y)
        lower = fu >= fv
        h = np.where(lower, h00 + fu * (h10 - h00) + fv * (h11 - h10), h00 + fv * (h01 - h00) + fu * (h11 - h01))
        return np.where(inside, h, self._floor)

    def normal(self, x, y):
        fu, fv, h00, h10, h01, h11, inside, dx, dy = self._locate(x, y)
        lower = fu >= fv
        gx = np.where(lower, (h10 - h00), (h11 - h01)) / dx
        gy = np.where(lower, (h11 - h10), (h01 - h00)) / dy
        n = np.stack([-gx, -gy, np.ones_like(gx)], -1)
        n[~inside] = (0.0, 0.0, 1.0)
        return n / np.linalg.norm(n, axis=-1, keepdims=True)

    @property
    def _floor(self) -> float:
        return float(self._grid_cached()[2].min()) - 0.1

    def _add_geoms(self, spec):
        xs, ys, H = self._grid_cached()
        lo, hi = float(H.min()), float(H.max())
        span = max(hi - lo, 1e-6)
        x0, x1, y0, y1 = self.extent
        hfield = spec.add_hfield(
            name="rough", nrow=len(ys), ncol=len(xs), size=[(x1 - x0) / 2, (y1 - y0) / 2, span, 0.1]
        )
        hfield.userdata = ((H - lo) / span).ravel().tolist()
        self._geom(
            spec,
            name="ground_rough",
            type=mujoco.mjtGeom.mjGEOM_HFIELD,
            hfieldname="rough",
            pos=[(x0 + x1) / 2, (y0 + y1) / 2, lo],
            material=FEATURE_MATERIAL,
        )
        self._geom(spec, name="ground", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 0.05], pos=[0, 0, self._floor])


TERRAINS: dict[str, type[Terrain]] = {
    cls.kind: cls for cls in (FlatTerrain, GapTerrain, StepTerrain, SlopeTerrain, RoughTerrain)
}


def make_terrain(kind: str, **kwargs) -> Terrain:
    """A terrain by kind ("flat", "gap", "step", "slope", "rough") with keyword overrides."""
    if kind not in TERRAINS:
        raise UnknownNameError("terrain", kind, TERRAINS)
    cls = TERRAINS[kind]
    fields = {f.name for f in cls.__dataclass_fields__.values() if f.init}
    unknown = set(kwargs) - fields
    if unknown:
        raise ConfigError(f"unknown argument(s) {sorted(unknown)} for terrain {kind!r}; accepted: {sorted(fields)}")
    return cls(**kwargs)


def terrain_from_description(desc: dict) -> Terrain:
    """Inverse of `Terrain.describe`."""
    desc = dict(desc)
    kind = desc.pop("kind")
    for key in ("wavelength", "extent"):
        if key in desc:
            desc[key] = tuple(desc[key])
    return make_terrain(kind, **desc)
