"""Scenarios as data, their contact schedules, and the provisional references."""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pytest

import wl_envs
from wl_envs.constants import STANDARD_GRAVITY
from wl_envs.errors import ConfigError, UnknownNameError
from wl_envs.gaits import GAITS, periodic_schedule
from wl_envs.reference import kinematic_reference
from wl_envs.scenarios import SCENARIOS, make_scenario

REQUIRED = {"TrotForward", "TrotCurve", "PaceForward", "OverlapWalkCurve", "Gap", "Stairs", "Drive"}


def test_every_required_scenario_is_registered():
    assert REQUIRED <= set(SCENARIOS)
    for name in SCENARIOS:
        assert f"wl_envs/{name}-v0" in gym.registry
        assert SCENARIOS[name].duration == 2.4


def test_unknown_scenario_lists_the_valid_ones():
    with pytest.raises(UnknownNameError) as err:
        make_scenario("Moonwalk")
    for name in REQUIRED:
        assert name in str(err.value)
    with pytest.raises(UnknownNameError, match="TrotForward"):
        wl_envs.env_id("Moonwalk")


def test_custom_scenarios_through_make():
    env = gym.make("wl_envs/Gap-v0", gap_width=0.3, goal_xy=(2.2, 0.0), reference="kinematic")
    scenario = env.unwrapped.scenario
    assert scenario.name == "Gap-custom"
    assert scenario.terrain.gap_width == 0.3 and scenario.goal_xy == (2.2, 0.0)
    # the simulated geometry follows: the far platform starts 0.3 m after the gap's start
    m = env.unwrapped.model
    far = m.geom("platform_goal")
    assert far.pos[0] - far.size[0] == pytest.approx(scenario.terrain.gap_start + 0.3)
    env.close()
    stairs = make_scenario("Stairs", step_height=0.18)
    assert stairs.terrain.step_height == 0.18
    assert make_scenario("TrotForward", gait="pace").gait == "pace"


def test_bad_scenario_arguments():
    with pytest.raises(ConfigError, match="accepted"):
        make_scenario("Gap", gap_wdth=0.3)
    with pytest.raises(ConfigError, match="finite"):
        make_scenario("Drive", goal_xy=(float("nan"), 0.0))
    with pytest.raises(ConfigError, match="duration"):
        make_scenario("Drive", duration=-1.0)
    with pytest.raises(UnknownNameError, match="trot"):
        make_scenario("Drive", gait="gallop")


@pytest.mark.parametrize("gait", ["drive", "trot", "pace", "overlap_walk"])
def test_periodic_schedules_sum_to_the_duration(gait):
    for duration in (1.0, 2.4, 3.0):
        schedule = periodic_schedule(gait, duration)
        for phases in schedule.phases:
            assert sum(phases) == pytest.approx(duration)
            assert len(phases) % 2 == 1  # starts and ends in contact
    trot = periodic_schedule("trot")
    assert len(trot.phases[0]) == 9  # thesis Fig. 3.1: 9 phases for LF
    contact = trot.contact(np.arange(0, 2.4, 0.01))
    # diagonal pairs move together and never both pairs at once
    np.testing.assert_array_equal(contact[:, 0], contact[:, 3])
    np.testing.assert_array_equal(contact[:, 1], contact[:, 2])
    assert (contact.sum(axis=1) >= 2).all()


@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_kinematic_reference_meets_start_goal_and_terrain(name, params):
    scenario = SCENARIOS[name]
    ref = kinematic_reference(scenario, params)
    assert ref.source == "kinematic" and ref.meta["gait"] in GAITS
    start, _ = scenario.start_pose(params)
    goal, goal_euler = scenario.goal_pose(params)
    np.testing.assert_allclose(ref.base_pos[0], start, atol=1e-9)
    np.testing.assert_allclose(ref.base_pos[-1], goal, atol=1e-9)
    assert ref.base_euler[-1, 2] == pytest.approx(goal_euler[2], abs=1e-6)
    # wheels in contact lie on the planner's surface; swinging wheels above it
    h = scenario.terrain.height_smooth(ref.wheel_pos[..., 0], ref.wheel_pos[..., 1])
    gap = ref.wheel_pos[..., 2] - h
    assert np.abs(gap[ref.contact]).max() < 1e-9
    assert (gap[~ref.contact] > -1e-9).all()
    # no force on a wheel in the air, and the forces carry the weight on average
    assert np.abs(ref.wheel_force[~ref.contact]).max(initial=0.0) == 0.0
    mean_fz = ref.wheel_force[..., 2].sum(axis=1).mean()
    assert mean_fz == pytest.approx(params.total_mass * STANDARD_GRAVITY, rel=0.05)


def test_gap_and_stair_swings_cover_the_feature(params):
    for name in ("Gap", "Stairs"):
        scenario = SCENARIOS[name]
        ref = kinematic_reference(scenario, params)
        terrain = scenario.terrain
        x = ref.wheel_pos[..., 0]
        if name == "Gap":
            over = (x > terrain.gap_start) & (x < terrain.gap_end)
            assert not (ref.contact & over).any()  # no wheel rolls into the gap
        else:
            # every wheel crosses the edge in the air
            for i in range(4):
                k = np.flatnonzero(x[:, i] >= terrain.step_x)[0]
                assert not ref.contact[k, i]


def test_scenario_specs_name_variants_for_the_command_lines(tmp_path):
    """``NAME:key=value,...`` and scenario files build the same variants as ``make_scenario``; the
    canonical form sorts the overrides, writes numbers alike and drops the ones equal to the
    default; a comma list keeps each spec's own overrides together."""
    from wl_envs.scenarios import canonical_spec, parse_scenario, split_specs

    want = make_scenario("Gap", gap_width=0.3, goal_xy=(2.2, 0.0))
    assert parse_scenario("Gap:gap_width=0.3,goal_x=2.2") == want
    (tmp_path / "gap.json").write_text('{"scenario": "Gap", "gap_width": 0.3, "goal_xy": [2.2, 0.0]}')
    assert parse_scenario(str(tmp_path / "gap.json")) == want
    assert parse_scenario("TrotForward:gait=pace").gait == "pace"
    assert parse_scenario("Drive") is make_scenario("Drive")
    for spec in ("Gap: goal_x=2.2, gap_width=.3", str(tmp_path / "gap.json"), "Gap:gap_width=0.3,goal_x=2.2,goal_y=0"):
        assert canonical_spec(spec) == "Gap:gap_width=0.3,goal_x=2.2"
    assert canonical_spec("Drive:goal_x=2") == "Drive"
    assert split_specs("Drive,Gap:gap_width=0.3,goal_x=2.2,Stairs") == [
        "Drive",
        "Gap:gap_width=0.3,goal_x=2.2",
        "Stairs",
    ]
    with pytest.raises(ConfigError, match="give goal_xy or goal_x, not both"):
        make_scenario("Drive", goal_x=1.0, goal_xy=(1.0, 0.0))
    with pytest.raises(ConfigError, match="not key=value"):
        parse_scenario("Gap:gap_width")
    with pytest.raises(ConfigError, match="cannot read the scenario file"):
        parse_scenario(str(tmp_path / "missing.json"))
    with pytest.raises(UnknownNameError, match="TrotForward"):
        parse_scenario("Gapp:gap_width=0.3")
    # an integer field (the rough surface's seed) from a spec's number, and not from a fraction
    rough = parse_scenario("Rough:seed=3,amplitude=0.03")
    assert rough.terrain.seed == 3 and isinstance(rough.terrain.seed, int) and rough.terrain.amplitude == 0.03
    with pytest.raises(ConfigError, match=r"seed must be an integer, got 3\.5"):
        parse_scenario("Rough:seed=3.5")


def test_parameter_ranges_cover_every_scenario_and_hold_its_default():
    """`PARAMETER_RANGES` documents every registered scenario; each range is accepted by
    `make_scenario` at both ends, is not empty, and holds the registered scenario's own value."""
    from wl_envs.scenarios import PARAMETER_RANGES

    assert set(PARAMETER_RANGES) == set(SCENARIOS)
    for name, ranges in PARAMETER_RANGES.items():
        base = SCENARIOS[name]
        default = {
            "goal_x": base.goal_xy[0],
            "goal_y": base.goal_xy[1],
            "goal_yaw": base.goal_yaw,
            **{f.name: getattr(base.terrain, f.name) for f in dataclasses.fields(base.terrain)},
        }
        for key, (low, high) in ranges.items():
            assert low < high, (name, key)
            assert low <= default[key] <= high, (name, key, default[key])
            for value in (low, high):
                variant = make_scenario(name, **{key: value})
                read = {
                    "goal_x": variant.goal_xy[0],
                    "goal_y": variant.goal_xy[1],
                    "goal_yaw": variant.goal_yaw,
                }.get(key, getattr(variant.terrain, key, None))
                assert read == value, (name, key)
