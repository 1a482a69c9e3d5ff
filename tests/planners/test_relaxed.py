"""The ``relaxed`` references: the TO with the thesis's / TOWR's coarse settings, shipped for every
scenario, converged and consistent at their collocation points, not between them."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

import planners.cli
from planners.ik import solve_ik
from planners.to.feasibility import DEFAULT_TOLERANCES, feasibility_report
from planners.to.formulation import ALL_CONSTRAINTS, RELAXED_CONSTRAINTS, TOConfig, relaxed_config
from planners.to.solver import plan
from tests.planners.test_to import FAMILIES
from wl_envs.errors import ConfigError, UnknownNameError
from wl_envs.reference import REFERENCE_VARIANTS, cached_reference_path, load_reference_variant
from wl_envs.scenarios import SCENARIOS, make_scenario

# families the relaxation leaves alone: held on the fine grid as the `to` references are
OTHER_FAMILIES = tuple(f for f in FAMILIES if f not in ("hip_torque", "leg_joint_speed", "wheel_spin"))


def _jsonable(config) -> dict:
    return {k: (list(v) if isinstance(v, tuple) else v) for k, v in dataclasses.asdict(config).items()}


def test_the_relaxed_config_is_the_default_with_the_thesis_settings():
    config, default = relaxed_config(), TOConfig()
    assert (config.base_poly_duration, config.dynamics_dt) == (0.1, 0.04)
    assert "base_continuity" not in config.constraints and "hip_torque" not in config.constraints
    assert set(config.constraints) == set(ALL_CONSTRAINTS) - {"base_continuity", "hip_torque"}
    assert config.constraints == RELAXED_CONSTRAINTS
    changed = {"base_poly_duration", "dynamics_dt", "constraints", "check_dt"}
    for f in dataclasses.fields(TOConfig):
        if f.name not in changed:
            assert getattr(config, f.name) == getattr(default, f.name), f.name
    assert config.source == "relaxed" and default.source == "to"
    assert (config.check_dt, default.check_dt) == (0.04, 0.01)  # checked at its own points, not between
    # the default is untouched: the fine grid's settings and every family
    assert (default.base_poly_duration, default.dynamics_dt, default.constraints) == (0.05, 0.05, ALL_CONSTRAINTS)
    # overrides go on top, and the result is still marked relaxed
    half = relaxed_config(mass=12.2, max_cpu_time=5.0)
    assert (half.mass, half.max_cpu_time, half.base_poly_duration, half.source) == (12.2, 5.0, 0.1, "relaxed")
    assert dataclasses.replace(half, tol=1e-5).source == "relaxed"


def test_wl_plan_relaxed_plans_with_the_relaxed_config(monkeypatch):
    seen = []

    def solve_one(name, out, config, *args, **kwargs):
        seen.append(config)
        return True

    monkeypatch.setattr(planners.cli, "_solve_one", solve_one)
    assert planners.cli.main(["Drive", "--relaxed", "--max-cpu-time", "7"]) == 0
    assert planners.cli.main(["Drive"]) == 0
    assert seen[0] == relaxed_config(max_cpu_time=7.0) and seen[0].source == "relaxed"
    assert seen[1] == TOConfig() and seen[1].source == "to"


@pytest.fixture(scope="module")
def short_relaxed_trot():
    return plan(make_scenario("TrotForward", duration=1.2, goal_xy=(0.3, 0.0)), config=relaxed_config())


def test_a_relaxed_solve_holds_at_its_points_and_breaks_between_them(short_relaxed_trot):
    result = short_relaxed_trot
    assert result.stats["success"] and result.stats["constraint_violation"] < 1e-5
    assert result.trajectory.source == "relaxed"
    assert result.nlp.base_dt == pytest.approx(0.1)
    at_points = feasibility_report(result, 0.04)
    assert at_points["dynamics_linear"] < 1e-5 and at_points["dynamics_angular"] < 1e-5
    fine = feasibility_report(result, 0.01)
    # the base acceleration jumps at its 0.1 s nodes: measured 0.31 m g on this short trot
    assert fine["dynamics_linear"] > 2 * DEFAULT_TOLERANCES["dynamics_linear"]
    assert "hip_torque" not in fine  # not a constraint of the relaxed TO, so not checked


@pytest.fixture(scope="module")
def shipped(params):
    return {name: load_reference_variant(name, params, "relaxed") for name in SCENARIOS}


NEWER_SETTINGS = ("lift_base_states",)
"""`TOConfig` fields added after the shipped relaxed plans were made (each off by default, which
is how those plans were made)."""


def _to_feasibility(name: str) -> dict:
    return json.loads(cached_reference_path(name).with_suffix(".json").read_text())["feasibility"]


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_every_scenario_ships_a_converged_relaxed_reference(name, shipped, params):
    trajectory = shipped[name]
    meta = trajectory.meta
    assert cached_reference_path(name, "relaxed").parent.name == "relaxed"
    assert meta["source"] == "relaxed" and meta["scenario"] == name
    # the relaxed config, up to IPOPT's CPU cap (raised for the gap and the stair on this 2-core machine);
    # a setting newer than the plan is recorded by its absence: the plan was made as its default makes them
    expected = _jsonable(relaxed_config(max_cpu_time=meta["to_config"]["max_cpu_time"]))
    assert {**{k: expected[k] for k in NEWER_SETTINGS}, **meta["to_config"]} == expected
    assert meta["mass"] == pytest.approx(params.total_mass)
    assert meta["solver"]["success"] and meta["solver"]["constraint_violation"] < 1e-5
    scenario = make_scenario(name)
    (start, start_euler), (goal, goal_euler) = scenario.start_pose(params), scenario.goal_pose(params)
    np.testing.assert_allclose(trajectory.base_pos[[0, -1]], [start, goal], atol=1e-6)
    np.testing.assert_allclose(trajectory.base_euler[[0, -1]], [start_euler, goal_euler], atol=1e-6)
    np.testing.assert_allclose(meta["goal_pos"], goal, atol=1e-12)


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_relaxed_dynamics_hold_at_the_points_and_break_between_them(name, shipped):
    feasibility = shipped[name].meta["feasibility"]
    fine, at_points = feasibility["dt_0.01"], feasibility["dt_0.04"]
    assert at_points["dynamics_linear"] < 1e-5 and at_points["dynamics_angular"] < 1e-5
    # C1 base splines: the base acceleration jumps at every node and the forces do not follow
    assert fine["dynamics_linear"] > _to_feasibility(name)["dt_0.01"]["dynamics_linear"]
    if SCENARIOS[name].gait != "drive":  # a drive barely accelerates: 0.0065 m g, within tolerance
        assert fine["dynamics_linear"] > DEFAULT_TOLERANCES["dynamics_linear"]
    # ... and only the dynamics: the other families meet the fine-grid tolerances
    for family in OTHER_FAMILIES:
        assert fine[family] <= DEFAULT_TOLERANCES[family], (family, fine[family])


def test_the_trots_break_most(shipped):
    fine = {name: shipped[name].meta["feasibility"]["dt_0.01"]["dynamics_linear"] for name in SCENARIOS}
    assert fine["TrotForward"] == pytest.approx(0.406, abs=0.01) and fine["TrotCurve"] == pytest.approx(0.406, abs=0.01)
    assert 0.08 < min(fine[n] for n in ("PaceForward", "OverlapWalkCurve", "Gap", "Stairs")) < 0.15


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_relaxed_references_are_within_reach(name, shipped, params):
    joints = solve_ik(shipped[name], params, make_scenario(name).terrain)
    assert joints.residual.max() < 1e-3  # m; solve_ik raises beyond this
    assert np.isfinite(joints.q).all() and joints.q.shape == (len(shipped[name].t), 16)


def test_variants_keep_their_mass_and_source(params):
    assert {"nominal", "half_mass", "relaxed"} <= set(REFERENCE_VARIANTS)
    relaxed = REFERENCE_VARIANTS["relaxed"]
    assert (relaxed.folder, relaxed.mass_factor, relaxed.source) == ("relaxed", 1.0, "relaxed")
    half = load_reference_variant("Drive", params, "half_mass")
    assert half.meta["mass"] == pytest.approx(0.5 * params.total_mass) and half.source == "to"
    assert cached_reference_path("Drive") == cached_reference_path("Drive", "nominal")
    heavier = dataclasses.replace(params, base_mass=params.base_mass + 1.0)
    with pytest.raises(ConfigError, match="kg"):
        load_reference_variant("Drive", heavier, "relaxed")
    with pytest.raises(UnknownNameError, match="relaxed"):
        cached_reference_path("Drive", "coarse")
