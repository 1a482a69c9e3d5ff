"""Terrains: the MuJoCo geometry and the planner's height function come from one description."""

from __future__ import annotations

import casadi as ca
import mujoco
import numpy as np
import pytest

from wl_envs.errors import ConfigError, UnknownNameError
from wl_envs.scene import build_scene
from wl_envs.terrain import TERRAIN_GROUP, TERRAINS, make_terrain, terrain_from_description

N_RAYS = 250
EDGE_CLEARANCE = 0.01  # [m] points this close to an edge are skipped (the exact height jumps there)


def _ray_heights(terrain, params, xs, ys):
    m = build_scene(params, terrain)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    groups = np.zeros(6, np.uint8)
    groups[TERRAIN_GROUP] = 1
    geom = np.zeros(1, np.int32)
    top = 5.0
    out = np.array(
        [
            top - mujoco.mj_ray(m, d, np.array([x, y, top]), np.array([0.0, 0.0, -1.0]), groups, 1, -1, geom)
            for x, y in zip(xs, ys, strict=True)
        ]
    )
    return out


TERRAIN_CASES = [(kind, {}) for kind in sorted(TERRAINS)] + [("slope", {"angle": -0.25})]  # + a descent


@pytest.mark.parametrize(("kind", "overrides"), TERRAIN_CASES, ids=lambda c: c if isinstance(c, str) else "")
def test_height_matches_raycast(kind, overrides, params):
    terrain = make_terrain(kind, **overrides)
    rng = np.random.default_rng(3)
    xs, ys = rng.uniform(-1.5, 5.5, N_RAYS), rng.uniform(-1.8, 1.8, N_RAYS)
    away = terrain.edge_distance(xs, ys) > EDGE_CLEARANCE
    assert away.sum() >= 200
    error = np.abs(_ray_heights(terrain, params, xs[away], ys[away]) - terrain.height(xs[away], ys[away]))
    assert error.max() <= 1e-3, f"{kind}: max |ray - height| = {error.max():.2e} m"
    # scalar fast path used by the env agrees with the array version
    for x, y in zip(xs[:20], ys[:20], strict=True):
        assert terrain.height_at(x, y) == pytest.approx(float(terrain.height(x, y)), abs=1e-12)


@pytest.mark.parametrize("kind", sorted(TERRAINS))
def test_smoothed_surface_agrees_away_from_edges_and_is_symbolic(kind):
    terrain = make_terrain(kind)
    rng = np.random.default_rng(4)
    xs, ys = rng.uniform(-1.5, 5.5, 400), rng.uniform(-1.8, 1.8, 400)
    far = terrain.edge_distance(xs, ys) > 5 * terrain.edge_width
    tol = 1e-3 if kind == "rough" else 1e-4  # rough: triangle interpolation of the analytic surface
    assert np.abs(terrain.height_smooth(xs[far], ys[far]) - terrain.height(xs[far], ys[far])).max() < tol
    # the same function evaluates on casadi symbols, with the same values
    x, y = ca.SX.sym("x"), ca.SX.sym("y")
    f = ca.Function("h", [x, y], [terrain.height_smooth(x, y)])
    np.testing.assert_allclose(np.array(f(xs[None], ys[None])).ravel(), terrain.height_smooth(xs, ys), atol=1e-12)


@pytest.mark.parametrize("kind", sorted(TERRAINS))
def test_normals_are_gradients(kind):
    terrain = make_terrain(kind)
    rng = np.random.default_rng(5)
    xs, ys = rng.uniform(-1.5, 5.5, 50), rng.uniform(-1.8, 1.8, 50)
    eps = 1e-6
    gx = (terrain.height_smooth(xs + eps, ys) - terrain.height_smooth(xs - eps, ys)) / (2 * eps)
    gy = (terrain.height_smooth(xs, ys + eps) - terrain.height_smooth(xs, ys - eps)) / (2 * eps)
    n = np.stack([-gx, -gy, np.ones_like(gx)], -1)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    np.testing.assert_allclose(terrain.normal_smooth(xs, ys), n, atol=1e-6)
    # exact normals: unit length and, away from edges, equal to the smooth ones (rough: to the slope error)
    exact = terrain.normal(xs, ys)
    np.testing.assert_allclose(np.linalg.norm(exact, axis=-1), 1.0, atol=1e-12)
    far = terrain.edge_distance(xs, ys) > 8 * terrain.edge_width  # a gap's tanh tail is steep
    assert np.abs(exact[far] - n[far]).max() < (0.05 if kind == "rough" else 1e-4)


def test_terrain_descriptions_round_trip():
    for kind in TERRAINS:
        terrain = make_terrain(kind)
        assert terrain_from_description(terrain.describe()) == terrain


def test_bad_terrain_input():
    with pytest.raises(UnknownNameError, match="flat, gap, rough, slope, step"):
        make_terrain("lava")
    with pytest.raises(ConfigError, match="accepted"):
        make_terrain("gap", gap_wdth=0.3)
    with pytest.raises(ConfigError, match="gap_width"):
        make_terrain("gap", gap_width=-0.1)


@pytest.mark.parametrize("angle", [0.25, -0.25])
def test_a_ramps_rounded_surface_never_lies_below_the_simulated_one(angle):
    """A swinging wheel planned on the rounded surface stays out of the simulated ramp: the rounding
    lies above both kinks, by at most w ln 2 tan(a) in the valley and 0.414 w tan(a) on the ridge,
    and goes back to the exact surface away from them."""
    import math

    terrain = make_terrain("slope", angle=angle)
    x = np.linspace(-1.0, 4.0, 100_001)
    excess = terrain.height_smooth(x, 0 * x) - terrain.height(x, 0 * x)
    assert excess.min() >= -1e-12
    w, t = terrain.edge_width, abs(math.tan(angle))
    foot, top = terrain.slope_start, terrain.slope_start + terrain.slope_length
    valley, ridge = (foot, top) if angle > 0 else (top, foot)
    near = lambda x0: np.abs(x - x0) < 3 * w  # noqa: E731
    assert excess[near(valley)].max() == pytest.approx(w * math.log(2) * t, rel=1e-3)
    z = np.linspace(-5, 5, 100_001)  # the ridge's excess over w: sech(z) - log(1 + exp(-|z|))
    assert excess[near(ridge)].max() == pytest.approx(
        w * t * (1 / np.cosh(z) - np.log1p(np.exp(-abs(z)))).max(), rel=1e-3
    )
    assert excess[terrain.edge_distance(x, 0 * x) > 8 * w].max() < 1e-5


def test_the_rough_surface_is_exactly_level_under_the_standing_robot(params):
    """Within `flat_radius` of the start the rough surface is exactly 0 (the robot stands level
    there: every wheel lies inside it), its gradient too; beyond `fade_radius` it is the full
    surface; the casadi gradient is finite everywhere, the origin included."""
    terrain = make_terrain("rough", amplitude=0.03)
    wheel_r = max(np.hypot(*params.nominal_wheel_centre_B(leg)[:2]) for leg in ("LF", "RF", "LH", "RH"))
    assert wheel_r + params.wheel_radius < terrain.flat_radius
    r, a = np.meshgrid(np.linspace(0, terrain.flat_radius, 50), np.linspace(0, 2 * np.pi, 50))
    x, y = r * np.cos(a), r * np.sin(a)
    assert np.all(terrain.height_smooth(x, y) == 0.0) and np.all(terrain.gradient_smooth(x, y) == 0.0)
    far = make_terrain("rough", amplitude=0.03, flat_radius=0.0, fade_radius=1e-3)  # no fade beyond 1 mm
    xs, ys = np.linspace(1.0, 5.0, 200), np.linspace(-1.5, 1.5, 200)
    np.testing.assert_array_equal(terrain.height_smooth(xs, ys), far.height_smooth(xs, ys))
    assert np.isfinite(terrain.gradient_smooth(np.r_[0.0, 0.55, 0.7, 1.0], np.zeros(4))).all()
