"""The whole-body controller: exact statics, constraint satisfaction of its QP, failure handling,
and closed-loop standing and driving in MuJoCo."""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin

import controllers.wbc as wbc_module
from baselines.wbc_only import WbcOnlyPolicy
from controllers.policy import rollout
from controllers.qp import QpResult
from controllers.wbc import WbcTarget, WholeBodyController, effective_contact
from wl_envs.constants import STANDARD_GRAVITY
from wl_envs.env import WheeledLeggedEnv
from wl_envs.robot.control_model import ControlModel
from wl_envs.robot.params import LEGS
from wl_envs.terrain import FlatTerrain


def _nominal_state(controller: WholeBodyController, params):
    robot = controller.robot
    q = pin.neutral(robot.model)
    q[2] = params.nominal_base_height
    for k, leg in enumerate(LEGS):
        q[robot.q_joint[4 * k : 4 * k + 3]] = params.nominal_leg_angles(leg)
    return q, np.zeros(robot.model.nv)


def _target_at(controller, q, force):
    robot = controller.robot
    centres = robot.wheel_centres(q)
    z3 = np.zeros(3)
    return WbcTarget(
        base_pos=q[0:3].copy(),
        base_vel=z3,
        base_acc=z3,
        base_R=pin.Quaternion(q[6], q[3], q[4], q[5]).toRotationMatrix(),
        base_omega=z3,
        base_alpha=z3,
        wheel_centre=centres,
        wheel_centre_vel=np.zeros((4, 3)),
        wheel_centre_acc=np.zeros((4, 3)),
        wheel_force=force,
        contact=np.ones(4, bool),
        joint_pos=q[robot.q_joint].copy(),
        joint_vel=np.zeros(16),
        joint_acc=np.zeros(16),
    )


def _static_forces(robot, q):
    """The least-norm contact forces that hold the robot still: J_c,b^T f = g_b."""
    g = pin.computeGeneralizedGravity(robot.model, robot.data, q)
    robot.wheel_centres(q)
    Jc = np.vstack([robot.contact_jacobian(q, k, np.array([0.0, 0.0, 1.0])) for k in range(4)])
    f = np.linalg.lstsq(Jc[:, :6].T, g[:6], rcond=None)[0]
    return g, Jc, f


def test_standing_torques_equal_gravity_compensation(params):
    controller = WholeBodyController(ControlModel(params, FlatTerrain().friction), FlatTerrain())
    q, v = _nominal_state(controller, params)
    g, Jc, f = _static_forces(controller.robot, q)
    assert abs(f.reshape(4, 3)[:, 2].sum() - params.total_mass * STANDARD_GRAVITY) < 1e-9
    out = controller.compute(q, v, _target_at(controller, q, f.reshape(4, 3)))
    assert out.ok, out.status
    expected = (g - Jc.T @ f)[controller.v_joint]
    assert np.abs(out.tau - expected).max() <= 1e-6
    assert np.abs(out.qdd).max() <= 1e-6


def test_qp_output_satisfies_friction_torque_limits_and_dynamics(params):
    env = WheeledLeggedEnv("TrotForward")
    policy = WbcOnlyPolicy(env)
    wbc = policy.wbc
    mu = wbc.control_model.friction
    obs, _ = env.reset(seed=0)
    robot = wbc.robot
    checked = 0
    for i in range(300):
        action, _ = policy.predict(obs)
        out = policy.last_output
        assert out.ok, out.status
        f = out.force
        fn = f[:, 2]  # flat ground: the normal is z
        ft = np.linalg.norm(f[:, :2], axis=1)
        assert (fn >= -1e-7).all()
        assert (ft <= mu * fn + 1e-7).all(), f"tick {i}: tangential {ft} over mu f_n {mu * fn}"
        assert np.abs(f[~out.contact]).max(initial=0.0) <= 1e-9, "a wheel in the air carries force"
        assert out.torque_slack <= 1e-3, f"tick {i}: torques {out.torque_slack} N m over the limit"  # soft rows
        if i % 25 == 0:  # the base rows of the dynamics, recomputed independently with pinocchio
            _, qpos, qvel = env.decode_observation(obs)
            q = robot.q_from_mujoco(qpos, env.index.qpos_joint, env.index.qpos_root)
            v = robot.v_from_mujoco(qpos, qvel, env.index.qvel_joint, env.index.qpos_root, env.index.qvel_root)
            M = pin.crba(robot.model, robot.data, q)
            M = np.triu(M) + np.triu(M, 1).T
            h = pin.nonLinearEffects(robot.model, robot.data, q, v) + robot.model.damping * v
            centres = robot.wheel_centres(q)
            r = params.wheel_radius
            r_eff = np.clip(r + 0.5 * (centres[:, 2] - r), r - 0.01, r)  # the WBC's rolling radius
            up = np.array([0.0, 0.0, 1.0])
            Jc = np.vstack([robot.contact_jacobian(q, leg, up, r_eff[leg]) for leg in range(4)])
            residual = M[:6] @ out.qdd + h[:6] - Jc[:, :6].T @ f.reshape(12)
            assert np.abs(residual).max() <= 1e-6, f"tick {i}: base dynamics residual {residual}"
            checked += 1
        obs, _, terminated, _, _ = env.step(action)
        assert not terminated
    assert checked == 12


def test_torques_stay_in_the_envelope_at_the_measured_joint_speeds(params):
    """Asked to lift the base at 10 m/s^2 while the LF knee turns at 7 rad/s along the torque
    it must give: with constant caps the knee gives ~12.7 N m; with the DC envelope only
    120 (1 - 7/7.5) = 8 N m is left at that speed, and the WBC's knee torque stays at it (the
    other legs take the load) while every torque stays within the envelope's (low, high)."""
    out = {}
    for envelope in (True, False):
        controller = WholeBodyController(ControlModel(params, 0.8, envelope=envelope), FlatTerrain())
        q, v = _nominal_state(controller, params)
        g, Jc, f = _static_forces(controller.robot, q)
        knee = 2  # LF_KFE (JOINT_NAMES order)
        static = (g - Jc.T @ f)[controller.v_joint]
        v[controller.v_joint[knee]] = np.sign(static[knee]) * 7.0  # rad/s
        lift = 10.0  # m/s^2
        target = _target_at(controller, q, f.reshape(4, 3) * (1 + lift / STANDARD_GRAVITY))
        target = dataclasses.replace(target, base_acc=np.array([0.0, 0.0, lift]))
        res = out[envelope] = controller.compute(q, v, target)
        assert res.ok, res.status
        low, high = controller.torque_limits.limits(controller.measure(q, v, target))
        assert np.all(res.tau >= low - 1e-9) and np.all(res.tau <= high + 1e-9)
    drive_left = 120 * (1 - 7.0 / 7.5)  # N m
    assert abs(out[True].tau[knee]) <= drive_left + 1e-9 < abs(out[False].tau[knee]) - 2.0


def test_forced_solver_failures_hold_decayed_torques_and_never_nan(monkeypatch):
    env = WheeledLeggedEnv("TrotForward")
    policy = WbcOnlyPolicy(env)
    obs, _ = env.reset(seed=0)
    real_solve = wbc_module.solve_qp
    calls = {"n": 0}

    def flaky(problem, solver="daqp"):
        calls["n"] += 1
        if 100 <= calls["n"] < 104:
            return QpResult(None, False, "forced failure", 0.0, 0)
        return real_solve(problem, solver)

    monkeypatch.setattr(wbc_module, "solve_qp", flaky)
    taus, errors = [], []
    for _ in range(300):
        action, _ = policy.predict(obs)
        taus.append(policy.last_output.tau.copy())
        assert np.all(np.isfinite(action))
        obs, _, terminated, _, info = env.step(action)
        errors.append(info["tracking_error"])
        assert not terminated
    assert policy.info()["wbc_failures"] == 4
    decay = policy.wbc.config.torque_decay
    for j in range(100, 104):  # solver call j is tick j - 1
        assert np.allclose(taus[j - 1], decay ** (j - 99) * taus[98], atol=1e-12)
    assert np.mean(errors) < 0.05, "the robot did not recover from four failed ticks"


def test_non_finite_state_is_a_counted_failure(params):
    controller = WholeBodyController(ControlModel(params, FlatTerrain().friction), FlatTerrain())
    q, v = _nominal_state(controller, params)
    _, _, f = _static_forces(controller.robot, q)
    target = _target_at(controller, q, f.reshape(4, 3))
    assert controller.compute(q, v, target).ok
    v[3] = np.nan
    out = controller.compute(q, v, target)
    assert not out.ok and controller.failures == 1 and np.all(np.isfinite(out.tau))


def test_early_and_late_touchdown():
    ref = np.array([True, True, False, False])
    clearance = np.array([0.001, 0.05, 0.001, 0.001])
    descending = np.array([False, False, True, False])
    got = effective_contact(ref, clearance, descending, late_touchdown_m=0.02, early_touchdown_m=0.003)
    # in contact; late (still 5 cm up): in the air; early (lowered and touching): contact; lifting: air
    assert got.tolist() == [True, False, True, False]


def test_stands_ten_seconds(params):
    env = WheeledLeggedEnv("Drive", goal_xy=(0.0, 0.0), duration=10.0, log_contact_forces=True, reference="kinematic")
    policy = WbcOnlyPolicy(env)
    _, terminated, _ = rollout(env, policy)
    assert not terminated
    log = env.rollout_log()
    settle = round(0.5 / env.control_dt)
    drift = np.linalg.norm(log.base_pos[settle:] - log.base_pos[settle], axis=1).max()
    assert drift <= 0.01
    total = log.wheel_force[settle:, :, 2].sum(axis=1)
    assert np.abs(total / (params.total_mass * STANDARD_GRAVITY) - 1).max() <= 0.02
    assert policy.info()["wbc_failures"] == 0


def test_drives_two_metres_on_the_reference():
    env = WheeledLeggedEnv("Drive")
    assert np.linalg.norm(env.reference.base_pos[-1] - env.reference.base_pos[0]) >= 2.0 - 1e-9
    policy = WbcOnlyPolicy(env)
    _, terminated, info = rollout(env, policy)
    assert not terminated
    errors = env.tracking_errors()
    assert errors.coverage == 1.0 and errors.position_m <= 0.05
    assert info["is_success"]
