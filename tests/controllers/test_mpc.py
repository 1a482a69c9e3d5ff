"""Feedback MPC: its gains are the QP solution's sensitivity, it converges on its own model, and
solver failures keep the last plan; the expert completes the scenarios in MuJoCo."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import controllers.mpc as mpc_module
import wl_envs
from controllers.expert import ExpertPolicy
from controllers.mpc import MpcConfig, simulate_srb
from controllers.policy import rollout
from controllers.qp_terms import FRICTION_FACETS
from wl_envs.env import WheeledLeggedEnv
from wl_envs.rotations import matrix_to_euler


def _reference_state(ref, t):
    k = ref.index(t)
    return np.concatenate([ref.base_pos[k], matrix_to_euler(ref.base_R[k]), ref.base_vel[k], ref.base_omega[k]])


@pytest.mark.parametrize("name, tol", [("Drive", 1e-4), ("TrotForward", 1e-2)])
def test_gains_equal_the_qp_solution_sensitivity(name, tol):
    """K(0) from the Riccati recursion = d u*(0) / d x0 of the QP (its local model fixed), by
    central differences, at a time where the QP's active set does not matter: K is the gain of
    the problem without its inequalities (on TrotForward's reference at t = 0.5-0.6 s the two
    differ by 2-9 % whatever the step, which points at an active inequality there)."""
    policy = ExpertPolicy(WheeledLeggedEnv(name), mpc_config=MpcConfig(eps=1e-9, max_iter=100000, polish=True))
    mpc = policy.mpc
    t = 0.7
    x = _reference_state(policy.reference, t) + np.r_[0.01, 0.0, 0.01, 0.02, 0.0, 0.0, np.zeros(6)]
    mpc.reset()
    assert mpc.update(t, x)
    K = mpc.plan.K[0]
    fd = np.zeros((12, 12))
    h = 1e-3  # u*(x0) is piecewise affine: a larger step only averages out the solver's tolerance
    for i in range(12):
        dx = np.zeros(12)
        dx[i] = h
        assert mpc.update(t, x + dx, keep_model=True)
        up = mpc.plan.u[0].copy()
        assert mpc.update(t, x - dx, keep_model=True)
        fd[:, i] = (up - mpc.plan.u[0]) / (2 * h)
    assert np.abs(fd - K).max() <= tol * np.abs(K).max()


def test_converges_back_to_the_reference_on_its_own_model():
    policy = ExpertPolicy(WheeledLeggedEnv("TrotForward"))
    ref = policy.reference
    x0 = _reference_state(ref, 0.0) + np.r_[0.05, -0.05, 0.05, 0.1, -0.1, 0.1, np.zeros(6)]
    t, xs = simulate_srb(policy.mpc, x0, 1.5)
    pos_err = np.array([np.linalg.norm(xs[i, :3] - ref.base_pos[ref.index(ti)]) for i, ti in enumerate(t)])
    rot_err = np.array(
        [np.abs(xs[i, 3:6] - matrix_to_euler(ref.base_R[ref.index(ti)])).max() for i, ti in enumerate(t)]
    )
    after = t >= 1.0
    assert pos_err[0] > 0.08 and pos_err[after].max() <= 0.01
    assert rot_err[0] >= 0.1 and rot_err[after].max() <= 0.02
    assert policy.mpc.stats.failures == 0


class _FailedResult:
    class info:  # mimics the result object of OSQP
        status_val = -2
        status = "forced failure"
        iter = 0

    x = None


def test_failed_solves_keep_the_last_plan_and_never_nan(monkeypatch):
    env = WheeledLeggedEnv("TrotForward")
    policy = ExpertPolicy(env)
    real = mpc_module.osqp.OSQP.solve
    calls = {"n": 0}

    def flaky(self, *args, **kwargs):
        calls["n"] += 1
        if 10 <= calls["n"] < 14:  # four updates in a row: 0.2 s on the old plan
            return _FailedResult()
        return real(self, *args, **kwargs)

    monkeypatch.setattr(mpc_module.osqp.OSQP, "solve", flaky)
    obs, _ = env.reset(seed=0)
    plans = []
    for _ in range(env.max_episode_steps):
        action, _ = policy.predict(obs)
        assert np.all(np.isfinite(action))
        plans.append(policy.mpc.plan)
        obs, _, terminated, _, _ = env.step(action)
        assert not terminated
    info = policy.info()
    assert info["mpc_failures"] == 4 and info["mpc_updates"] == 48
    update = policy.update_every
    assert plans[9 * update] is plans[12 * update + update - 1]  # held through the failures
    assert plans[14 * update] is not plans[9 * update]
    assert env.tracking_errors().position_m <= 0.075


@pytest.mark.parametrize("name", list(wl_envs.SCENARIOS))
def test_expert_completes_the_scenario(name):
    env = gym.make(f"wl_envs/{name}-v0")
    policy = ExpertPolicy(env)
    _, terminated, info = rollout(env, policy)
    assert not terminated, f"{name}: fell at t = {info['time']:.2f} s"
    errors = env.unwrapped.tracking_errors()
    assert errors.coverage == 1.0 and errors.position_m <= 0.075
    assert info["is_success"]
    stats = policy.info()
    assert stats["mpc_failures"] == 0 and stats["wbc_failures"] == 0


def test_one_control_model_reaches_the_ik_the_to_the_mpc_and_the_wbc(monkeypatch):
    """A friction of 0.5 given to gym.make, and a believed robot 5 kg heavier than the simulated
    one, reach every component: the IK (its robot), the MPC (mass, composite inertia, cones), the
    WBC (its rigid bodies, pyramids) and the TO (mass, inertia, CoM, friction) -- one
    `ControlModel`, shared, not copies that can drift apart. The simulation is not told."""
    import dataclasses

    import pinocchio as pin

    import controllers.policy as policy_module
    from controllers.expert import ExpertPolicy
    from controllers.mpc_terms import ForceCones
    from controllers.qp_terms import friction_polygon
    from controllers.wbc_terms import FrictionCone
    from planners.to.formulation import NlpFormulation, TOConfig
    from planners.to.initialization import heuristic_guess
    from wl_envs.robot.control_model import ControlModel
    from wl_envs.scenarios import make_scenario

    seen = []
    real_ik = policy_module.solve_ik

    def recording_ik(trajectory, params, terrain):
        seen.append(params)
        return real_ik(trajectory, params, terrain)

    monkeypatch.setattr(policy_module, "solve_ik", recording_ik)
    env = gym.make("wl_envs/Drive-v0", friction=0.5, reference="kinematic")
    simulated = env.unwrapped.robot
    heavier = ControlModel(dataclasses.replace(simulated, base_mass=simulated.base_mass + 5.0), friction=0.5)
    for model, friction, mass in ((None, 0.5, simulated.total_mass), (heavier, 0.5, simulated.total_mass + 5.0)):
        policy = ExpertPolicy(env, model=model)
        belief = policy.control_model
        assert belief == (model or ControlModel.from_env(env)) and (belief.friction, belief.mass) == (friction, mass)
        assert policy.wbc.control_model is belief and policy.mpc.control_model is belief
        assert seen[-1] is belief.params  # the IK's robot
        assert pin.computeTotalMass(policy.wbc.model) == pytest.approx(mass)  # the WBC's dynamics
        # the told friction is where the friction estimate starts; the cones keep its margin
        used = policy.wbc.config.friction_margin * friction
        assert policy.friction_estimate.told == friction and policy.friction_estimate.used == pytest.approx(used)
        assert all(c.mu == pytest.approx(used) for c in policy.wbc.constraints if isinstance(c, FrictionCone))
        assert policy.mpc.mass == mass and np.array_equal(policy.mpc.inertia_B, belief.inertia_B)
        (cones,) = [c for c in policy.mpc.qp.constraints if isinstance(c, ForceCones)]
        pyramid = friction_polygon(np.array([0.0, 0.0, 1.0]), used, FRICTION_FACETS).reshape(-1)
        facets = cones._data[cones._head : cones._head + pyramid.size]
        assert cones.mu == pytest.approx(used) and np.allclose(facets, pyramid)
    assert env.unwrapped.model.body_mass.sum() == pytest.approx(simulated.total_mass)  # the sim is not told
    assert ExpertPolicy(gym.make("wl_envs/Drive-v0")).mpc.control_model.friction == 0.8
    # the TO, planned with the same model
    scenario = make_scenario("Drive", duration=0.6, goal_xy=(0.3, 0.0), friction=0.5)
    guess, schedule = heuristic_guess(scenario, heavier.params, heavier.mass)
    nlp = NlpFormulation(scenario, heavier.params, schedule, guess, TOConfig(), model=heavier)
    assert (nlp.mass, nlp.mu) == (heavier.mass, 0.5)
    assert np.array_equal(nlp.inertia, heavier.inertia_B) and np.array_equal(nlp.com_B, heavier.com_B)
    # the composite body, not the base alone: the legs make it 4-7x the base's own inertia, and
    # the nominal robot's CoM hangs 6.9 cm below the base origin
    nominal = ControlModel.from_env(env)
    assert (np.diag(nominal.inertia_B) > 2 * np.array(nominal.params.base_inertia)).all()
    assert nominal.com_B[2] == pytest.approx(-0.0686, abs=1e-3)


def test_mpc_torque_limits_follow_the_envelope_at_the_reference_joint_speeds():
    """With torque limits on, the MPC's leg-torque rows are bounded by margin x the DC envelope
    at the reference's joint speeds (less driving torque where the plan turns a joint fast),
    with the env's drives; by margin x the constant caps on an ideal-actuator env."""
    from controllers.mpc_terms import LegTorqueLimits
    from wl_envs.robot.actuators import dc_motor_envelopes

    limits = {}
    for ideal in (False, True):
        env = WheeledLeggedEnv("TrotForward", ideal_actuators=ideal)
        policy = ExpertPolicy(env, mpc_config=MpcConfig(torque_limits=True))
        (rows,) = [c for c in policy.mpc.qp.constraints if isinstance(c, LegTorqueLimits)]
        limits[ideal] = rows.lower, rows.upper
        x = _reference_state(policy.reference, 0.5)
        assert policy.mpc.update(0.5, x)
    margin = MpcConfig().torque_margin
    ref = policy.reference
    low, high = dc_motor_envelopes(env.robot).limits(ref.joint_vel)
    assert np.allclose(limits[False][0], margin * low) and np.allclose(limits[False][1], margin * high)
    caps = env.robot.joint_torque_limits
    assert np.allclose(limits[True][1], margin * caps) and np.allclose(limits[True][0], -margin * caps)
    # the reference turns some leg joint fast enough that less than the cap is left
    assert (np.minimum(-limits[False][0], limits[False][1]) < margin * caps - 1.0).any()


def test_wheel_mpc_qp_encodings_and_prepared_solver_give_the_same_plan():
    """The wheel-aware MPC's defaults (lifted wheels held by their rows' coefficients, OSQP set up
    at reset) solve the same QP as the bounds encoding set up in the first update: to a tight
    tolerance the plans agree, and at the default tolerance the prepared solver's first plan is
    the unprepared one's (the setup moved out of the update, not the solve changed)."""
    env = WheeledLeggedEnv("TrotForward")
    plans = {}
    for air_rows, prepare, eps in ((True, True, 1e-9), (False, False, 1e-9), (True, True, 1e-4), (True, False, 1e-4)):
        config = MpcConfig(model="wheels", air_rows=air_rows, prepare_at_reset=prepare, eps=eps, max_iter=100000)
        mpc = ExpertPolicy(env, mpc_config=config).mpc
        assert mpc.cones.air_rows is air_rows and (mpc._solver is not None) is prepare
        ref, k = mpc.reference, mpc.reference.index(0.0)
        points = ref.wheel_centre[k] - mpc.wheel_radius * ref.normal[k]
        x = np.concatenate([_reference_state(ref, 0.0), points.ravel()])
        x[:3] += [0.01, -0.005, 0.005]
        assert mpc.update(0.0, x)
        plans[air_rows, prepare, eps] = mpc.plan
    coefficients, bounds = plans[True, True, 1e-9], plans[False, False, 1e-9]
    np.testing.assert_allclose(coefficients.u, bounds.u, atol=1e-3)  # [N]
    np.testing.assert_allclose(coefficients.x, bounds.x, atol=1e-6)
    prepared, unprepared = plans[True, True, 1e-4], plans[True, False, 1e-4]
    np.testing.assert_allclose(prepared.u, unprepared.u, atol=1e-6)
