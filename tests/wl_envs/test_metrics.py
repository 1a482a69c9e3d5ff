"""The shared tracking metric."""

from __future__ import annotations

import numpy as np
import pytest

from wl_envs.metrics import RolloutLog, tracking_errors
from wl_envs.reference import kinematic_reference
from wl_envs.rotations import euler_to_matrix, euler_to_quat, matrix_to_euler, quat_to_euler
from wl_envs.scenarios import SCENARIOS


def _log_from(reference, terrain, params, offset=(0.0, 0.0, 0.0), yaw_offset=0.0, until=None):
    n = len(reference.t) if until is None else until
    offset = np.asarray(offset)
    centres = reference.wheel_pos + params.wheel_radius * terrain.normal(
        reference.wheel_pos[..., 0], reference.wheel_pos[..., 1]
    )
    euler = reference.base_euler.copy()
    euler[:, 2] += yaw_offset
    return RolloutLog(
        t=reference.t[:n],
        base_pos=reference.base_pos[:n] + offset,
        base_euler=euler[:n],
        wheel_centre=centres[:n] + offset,
        wheel_force=reference.wheel_force[:n],
    )


@pytest.mark.parametrize("name", ["TrotCurve", "Stairs"])
def test_perfect_and_offset_rollouts(name, params):
    scenario = SCENARIOS[name]
    ref = kinematic_reference(scenario, params)
    perfect = tracking_errors(ref, _log_from(ref, scenario.terrain, params), scenario.terrain, params.wheel_radius)
    assert perfect.position_m < 1e-12 and perfect.orientation_rad < 1e-6 and perfect.coverage == 1.0
    flat = scenario.terrain.kind == "flat"
    assert perfect.wheel_m < (1e-12 if flat else 1e-3)  # stair: exact normal vs smoothed surface at the edge
    off = tracking_errors(
        ref,
        _log_from(ref, scenario.terrain, params, offset=np.array([0.03, 0.04, 0.0]), yaw_offset=0.1),
        scenario.terrain,
        params.wheel_radius,
    )
    assert off.position_m == pytest.approx(0.05, abs=1e-12)
    assert off.orientation_rad == pytest.approx(0.1, abs=1e-9)
    assert off.max_position_m == pytest.approx(0.05, abs=1e-12)


def test_an_early_end_holds_the_last_state(params):
    scenario = SCENARIOS["Drive"]
    ref = kinematic_reference(scenario, params)
    half = len(ref.t) // 2
    log = _log_from(ref, scenario.terrain, params, until=half)
    e = tracking_errors(ref, log, scenario.terrain, params.wheel_radius)
    held = np.linalg.norm(ref.base_pos[half:] - ref.base_pos[half - 1], axis=1)
    expected = held.sum() / len(ref.t)  # zero error while measured, the held state after
    assert e.position_m == pytest.approx(expected, rel=1e-9)
    assert e.coverage == pytest.approx(ref.t[half - 1] / ref.duration)


def test_rotation_conventions_are_consistent():
    rng = np.random.default_rng(0)
    euler = rng.uniform([-1, -1.4, -3], [1, 1.4, 3], size=(50, 3))
    np.testing.assert_allclose(matrix_to_euler(euler_to_matrix(euler)), euler, atol=1e-12)
    np.testing.assert_allclose(quat_to_euler(euler_to_quat(euler)), euler, atol=1e-12)
