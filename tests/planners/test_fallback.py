"""The on-demand planner's second start: a variant the heuristic guess fails is planned from the
nearest shipped reference."""

from __future__ import annotations

import numpy as np
import pytest

from planners.to import solver
from planners.to.feasibility import feasibility_report, passes
from planners.to.formulation import relaxed_config
from wl_envs.errors import PlanningError
from wl_envs.reference import nearest_shipped_reference
from wl_envs.scenarios import make_scenario


def test_the_nearest_shipped_reference_is_the_registered_scenarios_plan_of_that_kind():
    name, traj = nearest_shipped_reference(make_scenario("Gap", gap_width=0.2, goal_x=2.0))
    assert name == "nominal" and traj.meta["scenario"] == "Gap" and traj.source == "to"
    assert nearest_shipped_reference(make_scenario("Gap"), "relaxed")[0] == "relaxed"
    name, traj = nearest_shipped_reference(make_scenario("Stairs"), "to", mass_factor=0.4)
    assert name == "half_mass" and traj.meta["mass"] < 30
    # its schedule is the guess's: a variant with another gait or duration has no neighbour
    assert nearest_shipped_reference(make_scenario("Drive", gait="trot")) is None
    assert nearest_shipped_reference(make_scenario("Drive", duration=1.0, goal_xy=(0.8, 0.0))) is None


def test_a_variant_the_heuristic_start_fails_is_planned_from_the_shipped_one(monkeypatch, params):
    real_plan, starts = solver.plan, []

    def plan(scenario, robot=None, config=None, initial_guess=None, **kw):
        starts.append(initial_guess)
        if initial_guess is None:  # the heuristic start, made to fail as on a hard gap
            raise PlanningError("IPOPT did not solve it", status="Maximum_Iterations_Exceeded", failed=())
        return real_plan(scenario, robot, config, initial_guess=initial_guess, **kw)

    monkeypatch.setattr(solver, "plan", plan)
    scenario = make_scenario("Drive", goal_x=1.7, goal_y=0.1)
    result = solver.plan_with_fallback(scenario, params, learned=False)  # (a drive-family goal)
    assert starts[0] is None and starts[1].meta["scenario"] == "Drive"
    assert result.stats["initial_guess"] == "shipped:nominal"
    assert [a["initial_guess"] for a in result.stats["attempts"]] == ["heuristic", "shipped:nominal"]
    assert result.trajectory.meta["initial_guess"] == "shipped:nominal"
    # a plan of the variant, not the shipped one: its goal, and the fine-grid check passed
    goal, _ = scenario.goal_pose(params)
    assert np.linalg.norm(result.trajectory.base_pos[-1] - goal) <= 1e-3
    assert passes(feasibility_report(result, 0.01))

    def fails(scenario, robot=None, config=None, initial_guess=None, **kw):
        raise PlanningError("capped", status="Maximum_CpuTime_Exceeded", failed=())

    monkeypatch.setattr(solver, "plan", fails)
    with pytest.raises(PlanningError, match="tried from heuristic: Maximum_CpuTime_Exceeded; from shipped:relaxed"):
        solver.plan_with_fallback(scenario, params, relaxed_config())


def test_a_stale_learned_start_falls_back_to_the_heuristic(monkeypatch, caplog):
    """A checkpoint that no longer fits the NLP (`plan` refuses its sizes) is skipped, with a
    warning, and the plan comes from the heuristic start."""
    from baselines.warmstart import inference

    monkeypatch.setattr(inference, "learned_start", lambda *a: ("drive", (np.zeros(3), np.zeros(2), np.zeros(3)), None))
    with caplog.at_level("WARNING", logger="planners.to"):
        result = solver.plan_with_fallback(make_scenario("Drive", duration=1.0, goal_xy=(0.8, 0.0)))
    assert result.stats["initial_guess"] == "heuristic" and result.stats["success"]
    assert "does not fit its NLP" in caplog.text
