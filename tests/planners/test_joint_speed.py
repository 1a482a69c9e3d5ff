"""Joint speeds (issue 15): the TO's closed-form leg rates are the leg Jacobian's inverse, and
the shipped trot stays within the limits (the fine-grid check's own test: tests/planners/test_to.py)."""

from __future__ import annotations

import itertools

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest

from planners.ik import _gauss_newton, _leg_columns, joint_speeds, solve_ik, solve_ik_samples
from planners.to.formulation import TOConfig
from planners.to.joint_speed import leg_geometry, leg_joint_rates
from planners.to.solver import plan
from wl_envs.reference import cached_reference_path
from wl_envs.robot.indices import leg_joint_slots
from wl_envs.robot.params import LEGS
from wl_envs.robot.pin_model import PinRobot
from wl_envs.scenarios import make_scenario
from wl_envs.trajectory import Trajectory


def _box_configurations(params, n: int = 5, margin: float = 0.03):
    """Wheel-centre targets on an n^3 grid of the TO's kinematic box widened by the fine-grid
    tolerance (`margin`), every leg at once, with pinocchio's IK of those in reach:
    yields (q, centres (4, 3))."""
    robot = PinRobot.from_params(params)
    cfg = TOConfig()
    low, high = np.array(cfg.box_low) - margin, np.array(cfg.box_high) + margin
    nominal = np.array([params.nominal_wheel_centre_B(leg) for leg in LEGS])
    q0 = np.concatenate([[*params.nominal_leg_angles(leg), 0.0] for leg in LEGS])
    lo = np.array([params.joint_range(leg, j)[0] for leg in LEGS for j in ("HAA", "HFE", "KFE")])
    hi = np.array([params.joint_range(leg, j)[1] for leg in LEGS for j in ("HAA", "HFE", "KFE")])
    slots = np.array([s for leg in LEGS for s in leg_joint_slots(leg)])
    for offset in itertools.product(*(np.linspace(low[d], high[d], n) for d in range(3))):
        q = pin.neutral(robot.model)  # base at the origin: base frame = world
        centres = nominal + np.array(offset)
        _gauss_newton(robot, q, q0.copy(), centres, slots, lo, hi, 1e-10, 100)
        if np.linalg.norm(centres - robot.wheel_centres(q), axis=1).max() <= 1e-8:
            yield robot, q, centres


def test_closed_form_leg_rates_are_the_inverse_leg_jacobian(params):
    """At configurations across the kinematic box (5^3 targets, 3 cm beyond it, all four legs)
    the NLP's leg rates (casadi) and their numpy twin equal pinocchio's J_leg^-1 v for random v:
    bounding them bounds the joint speeds the IK returns."""
    c, v = ca.SX.sym("c", 3), ca.SX.sym("v", 3)
    geoms = [leg_geometry(params, leg) for leg in LEGS]
    symbolic = [ca.Function("rates", [c, v], [ca.vertcat(*leg_joint_rates(c, v, g, ca.sqrt, ca.fmax))]) for g in geoms]
    rng = np.random.default_rng(0)
    checked, worst = 0, 0.0
    for robot, q, centres in _box_configurations(params):
        pin.computeJointJacobians(robot.model, robot.data, q)
        for k, leg in enumerate(LEGS):
            J = pin.getFrameJacobian(
                robot.model, robot.data, int(robot.wheel_frame[k]), pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
            )[:3, _leg_columns(robot, leg)]
            vel = rng.normal(size=3)
            expected = np.linalg.solve(J, vel)
            rel = centres[k] - geoms[k].haa_B
            scale = max(1.0, np.abs(expected).max())
            worst = max(worst, np.abs(np.array(leg_joint_rates(rel, vel, geoms[k])) - expected).max() / scale)
            worst = max(worst, np.abs(np.asarray(symbolic[k](rel, vel)).ravel() - expected).max() / scale)
            checked += 1
    assert checked >= 4 * 100  # most of the widened box is in reach
    assert worst <= 1e-6


def test_shipped_trot_forward_is_within_the_speed_limits(params):
    """The shipped TrotForward reference: its plan's 0.01 s check (after IK, recorded when it was
    planned) and the IK of its 50 Hz samples (what the controllers get) within the limits."""
    shipped = Trajectory.load(cached_reference_path("TrotForward"))
    fine = shipped.meta["feasibility"]["dt_0.01"]
    assert fine["leg_joint_speed"] == 0.0 and fine["wheel_spin"] == 0.0
    terrain = make_scenario("TrotForward").terrain
    top = joint_speeds(solve_ik(shipped, params, terrain), params)
    assert top["leg_over"] == 0.0 and top["wheel_over"] == 0.0, top


@pytest.mark.slow
def test_trot_forward_reference_is_within_the_speed_limits_on_the_fine_grid(params):
    """Re-planned, the shipped TrotForward (its 50 Hz samples are the file's) within the limits
    on the 0.01 s grid after IK (~2 min)."""
    result = plan("TrotForward")
    shipped = Trajectory.load(cached_reference_path("TrotForward"))
    for key in ("base_pos", "base_vel", "wheel_pos", "wheel_vel", "wheel_force"):
        np.testing.assert_allclose(getattr(result.trajectory, key), getattr(shipped, key), atol=1e-6, err_msg=key)
    times = np.linspace(0.0, result.nlp.T, round(result.nlp.T / 0.01) + 1)
    top = joint_speeds(solve_ik_samples(times, result.sample(times), params, result.nlp.terrain), params)
    assert top["leg"] <= params.joint_velocity_limit and top["leg_angle_rate"] <= params.joint_velocity_limit, top
    assert top["wheel"] <= params.wheel_velocity_limit, top
