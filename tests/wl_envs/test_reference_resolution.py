"""Which reference an env tracks: the shipped TO plan of a registered scenario; for a custom one,
the plan cached on disk or planned on demand (checked, then cached); the kinematic reference only
when asked for (issue 19, item 2)."""

from __future__ import annotations

import dataclasses
import logging

import gymnasium as gym
import numpy as np
import pytest

import planners.to.solver as solver_module
import wl_envs  # noqa: F401  (registers the ids)
import wl_envs.reference as reference_module
from planners.to.feasibility import passes
from planners.to.formulation import TOConfig, relaxed_config
from wl_envs.errors import PlanningError, UnknownNameError
from wl_envs.reference import load_reference_variant, reference_key, resolve_reference
from wl_envs.scenarios import make_scenario

SHORT = {"duration": 1.0, "goal_xy": (0.8, 0.0)}  # a short drive: ~15 s to build and solve


@pytest.fixture
def empty_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("WL_ENVS_CACHE", str(tmp_path))
    return tmp_path / "references"


def test_registered_scenarios_track_their_shipped_plans(params, empty_cache):
    for name, variant, kind, factor in (("Gap", "nominal", "to", 1.0), ("Stairs", "half_mass", "to", 0.5),
                                        ("PaceForward", "relaxed", "relaxed", 1.0)):  # fmt: skip
        shipped = load_reference_variant(name, params, variant)
        got = resolve_reference(make_scenario(name), params, kind, mass_factor=factor)
        np.testing.assert_array_equal(got.base_pos, shipped.base_pos)
        assert got.meta["mass"] == pytest.approx(factor * params.total_mass)
    assert gym.make("wl_envs/Gap-v0").unwrapped.reference.source == "to"
    assert not empty_cache.exists()  # nothing planned


def test_a_custom_scenario_is_planned_once_checked_and_cached(params, empty_cache, caplog, monkeypatch):
    with caplog.at_level(logging.WARNING, "wl_envs.reference"):
        env = gym.make("wl_envs/Drive-v0", **SHORT)
    ref = env.unwrapped.reference
    assert ref.source == "to" and ref.meta["scenario"] == "Drive-custom"
    assert passes(ref.meta["feasibility"]["dt_0.01"])  # checked before it was returned
    goal, _ = env.unwrapped.scenario.goal_pose(params)
    assert np.linalg.norm(ref.base_pos[-1] - goal) < 1e-3 and ref.duration == pytest.approx(1.0)
    assert "no to reference of Drive-custom cached: planning it" in caplog.text
    assert "planned Drive-custom in" in caplog.text and "checked" in caplog.text
    (cached,) = empty_cache.glob("*.npz")
    assert cached.stem == reference_key(env.unwrapped.scenario, params, TOConfig())
    # the next env loads it: the planner is never called again
    monkeypatch.setattr(solver_module, "plan", lambda *a, **k: pytest.fail("re-planned a cached reference"))
    again = gym.make("wl_envs/Drive-v0", **SHORT).unwrapped.reference
    np.testing.assert_array_equal(again.base_pos, ref.base_pos)
    np.testing.assert_array_equal(again.wheel_force, ref.wheel_force)
    # asked for, the kinematic reference; nothing planned for it
    kinematic = gym.make("wl_envs/Drive-v0", **SHORT, reference="kinematic").unwrapped.reference
    assert kinematic.source == "kinematic" and len(list(empty_cache.glob("*.npz"))) == 1


def test_the_key_is_the_content(params):
    scenario = make_scenario("Drive", **SHORT)
    key = reference_key(scenario, params, TOConfig())
    assert key == reference_key(make_scenario("Drive", duration=1.0, goal_x=0.8), params, TOConfig())
    others = [
        reference_key(make_scenario("Drive", duration=1.0, goal_xy=(0.81, 0.0)), params, TOConfig()),
        reference_key(make_scenario("Drive", **SHORT, friction=0.5), params, TOConfig()),
        reference_key(scenario, dataclasses.replace(params, base_mass=30.0), TOConfig()),
        reference_key(scenario, params, relaxed_config()),
        reference_key(scenario, params, TOConfig(mass=0.5 * params.total_mass)),
    ]
    assert len({key, *others}) == 6


def test_a_damaged_cache_file_is_planned_again(params, empty_cache, monkeypatch):
    scenario = make_scenario("Drive", **SHORT)
    path = empty_cache / (reference_key(scenario, params, TOConfig()) + ".npz")
    path.parent.mkdir(parents=True)
    path.write_bytes(b"not a trajectory")
    planned = []
    monkeypatch.setattr(reference_module, "_plan_and_cache", lambda *a: planned.append(a[3]) or "re-planned")
    assert resolve_reference(scenario, params) == "re-planned" and planned == [path]


def test_a_failed_plan_raises_and_names_the_way_out(params, empty_cache, monkeypatch):
    real = solver_module._options
    monkeypatch.setattr(solver_module, "_options", lambda config, verbose=False: real(config) | {"ipopt.max_iter": 1})
    with pytest.raises(PlanningError, match="reference='kinematic'") as err:
        gym.make("wl_envs/Drive-v0", **SHORT)
    assert err.value.status == "Maximum_Iterations_Exceeded" and err.value.last_iterate is not None
    assert not empty_cache.exists() or not list(empty_cache.glob("*.npz"))  # nothing cached


def test_an_unknown_reference_kind_lists_the_valid_ones():
    with pytest.raises(UnknownNameError, match="kinematic, relaxed, to"):
        gym.make("wl_envs/Drive-v0", reference="towr")
