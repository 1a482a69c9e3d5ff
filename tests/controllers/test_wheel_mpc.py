"""The wheel-aware MPC (`MpcConfig(model="wheels")`): its model is the rigid body's with rolling
contact points under the non-holonomic constraint, its gains are its QP's sensitivity, and it
absorbs a push the fixed-contact MPC does not."""

from __future__ import annotations

import numpy as np
import pytest

from baselines.bench.episode import Task, make_env
from controllers.expert import ExpertPolicy
from controllers.mpc import NS, NU, NX, NXW, MpcConfig, _srb_step_linearization, _wheel_step_linearization
from controllers.policy import rollout
from wl_envs.env import WheeledLeggedEnv
from wl_envs.errors import ConfigError
from wl_envs.robot.control_model import ControlModel
from wl_envs.robot.params import default_robot_params
from wl_envs.rotations import euler_to_matrix, matrix_to_euler

H = 0.05


def _models():
    model = ControlModel(default_robot_params(), 0.8)
    args = (model.mass, np.array(model.inertia_B), np.array(model.com_B), model.gravity_W, H)
    return _srb_step_linearization(*args), _wheel_step_linearization(*args)


def _state(rng, omega=True):
    x = np.r_[rng.normal(size=3), rng.uniform(-0.3, 0.3, 3), rng.normal(size=3), rng.normal(size=3) * omega]
    points = rng.normal(size=12) * 0.4
    return x, points


def test_with_wheels_at_rest_the_model_is_the_rigid_body_and_swings_follow_the_plan():
    """s = 0 in contact: the contact points stay, and the body's step is the single rigid body's
    with those points, to rounding; in the air a point moves by h w (RK4 of a constant)."""
    srb, wheels = _models()
    rng = np.random.default_rng(0)
    up = np.tile([0.0, 0.0, 1.0], 4)
    for _ in range(5):
        x, points = _state(rng)
        u = rng.normal(size=NU)
        F_srb = np.asarray(srb(x, u, points)[0]).ravel()
        F = np.asarray(wheels(np.r_[x, points], u, np.zeros(NS), np.ones(NS), np.zeros(NU), up)[0]).ravel()
        assert np.abs(F[:NX] - F_srb).max() <= 1e-12 * max(1.0, np.abs(F_srb).max())
        assert np.array_equal(F[NX:], points)
        w = rng.normal(size=NU)
        F_air = np.asarray(wheels(np.r_[x, points], u, rng.normal(size=NS), np.zeros(NS), w, up)[0]).ravel()
        assert np.abs(F_air[NX:] - (points + H * w)).max() <= 1e-12


def test_stance_wheels_roll_along_their_heading_only():
    """A stance wheel's contact point moves h s_i along the base's x axis at the step's start,
    projected onto its terrain plane: never sideways (the non-holonomic constraint), even with the
    base sliding sideways and turning."""
    _, wheels = _models()
    rng = np.random.default_rng(1)
    for _ in range(5):
        x, points = _state(rng)
        x[6:9] = rng.normal(size=3)  # a base velocity with a lateral part
        s = rng.normal(size=NS)
        normals = rng.normal(size=(4, 3)) * 0.2 + [0.0, 0.0, 1.0]
        normals /= np.linalg.norm(normals, axis=1, keepdims=True)
        F = np.asarray(wheels(np.r_[x, points], np.zeros(NU), s, np.ones(NS), np.zeros(NU), normals.ravel())[0])
        moved = (F.ravel()[NX:] - points).reshape(4, 3)
        heading = euler_to_matrix(x[3:6])[:, 0]
        for i in range(4):
            d = heading - heading @ normals[i] * normals[i]
            d /= np.linalg.norm(d)
            assert np.abs(moved[i] - H * s[i] * d).max() <= 1e-12
            assert abs(moved[i] @ np.cross(normals[i], d)) <= 1e-12  # no lateral slip
            assert abs(moved[i] @ normals[i]) <= 1e-12  # stays on the terrain plane


def test_wheel_aware_gains_equal_the_qp_solution_sensitivity():
    """K(0) of the 24-state model (forces and rolling speeds) = d [u*(0), s*(0)] / d x0 of its QP,
    local model fixed, by central differences (Drive: no inequality active)."""
    policy = ExpertPolicy(
        WheeledLeggedEnv("Drive"), mpc_config=MpcConfig(model="wheels", eps=1e-9, max_iter=100000, polish=True)
    )
    mpc, ref = policy.mpc, policy.reference
    t = 0.7
    k = ref.index(t)
    points = (ref.wheel_centre[k] - mpc.wheel_radius * ref.normal[k]).ravel()
    x = np.r_[ref.base_pos[k], matrix_to_euler(ref.base_R[k]), ref.base_vel[k], ref.base_omega[k], points]
    x += np.r_[0.01, 0.0, 0.01, 0.02, 0.0, 0.0, np.zeros(6), 0.01, -0.005, 0.0, np.zeros(9)]
    assert mpc.update(t, x)
    K = mpc.plan.K[0]
    assert K.shape == (NU + NS, NXW)

    def answer():
        return np.r_[mpc.plan.u[0], mpc.plan.s[0]]

    fd = np.zeros_like(K)
    h = 1e-3
    for i in range(NXW):
        dx = np.zeros(NXW)
        dx[i] = h
        assert mpc.update(t, x + dx, keep_model=True)
        up = answer()
        assert mpc.update(t, x - dx, keep_model=True)
        fd[:, i] = (up - answer()) / (2 * h)
    assert np.abs(fd[:NU] - K[:NU]).max() <= 1e-4 * np.abs(K[:NU]).max()
    assert np.abs(fd[NU:] - K[NU:]).max() <= 1e-4 * np.abs(K[NU:]).max()


def test_wheel_aware_mpc_absorbs_a_push_the_fixed_contact_mpc_does_not():
    """The benchmark's own episode (PaceForward, push, seed 0: 15 N s sideways while pacing): the
    MPC with the plan's contact points falls; the one that starts from the measured contact
    points and rolls them completes the pace within a few cm."""
    task = Task("PaceForward", "expert", "to", "push", 0)
    out = {}
    for model in ("srb", "wheels"):
        env, _ = make_env(task)
        policy = ExpertPolicy(env, mpc_config=MpcConfig(model=model))
        _, _, info = rollout(env, policy, seed=task.env_seed)
        out[model] = (bool(info.get("is_success", False)), env.unwrapped.tracking_errors().position_m)
        env.close()
    assert out["srb"][0] is False and out["srb"][1] > 0.1
    assert out["wheels"][0] is True and out["wheels"][1] < 0.03


def test_gains_between_whole_recursions_stay_close_and_the_plan_is_the_same():
    """`gain_refresh`: between whole Riccati recursions (every 4th update) only the first stages
    are recomputed. The QP does not see K, so the plans are bit for bit those of an MPC that runs
    the whole recursion every update; the first gain differs by under 3 % (max-norm) in between and
    not at all at a whole recursion. Off the knot grid (100 Hz updates) every recursion is whole."""
    mpcs = {
        r: ExpertPolicy(WheeledLeggedEnv("TrotForward"), mpc_config=MpcConfig(model="wheels", gain_refresh=r)).mpc
        for r in (1, 4)
    }
    ref = mpcs[1].reference
    rng = np.random.default_rng(3)
    differences = []
    for n in range(8):
        t = 0.05 * n
        k = ref.index(t)
        points = (ref.wheel_centre[k] - mpcs[1].wheel_radius * ref.normal[k]).ravel()
        x = np.r_[ref.base_pos[k], matrix_to_euler(ref.base_R[k]), ref.base_vel[k], ref.base_omega[k], points]
        x += rng.normal(scale=0.01, size=NXW)
        for mpc in mpcs.values():
            assert mpc.update(t, x)
        whole, partial = mpcs[1].plan, mpcs[4].plan
        assert np.array_equal(whole.u, partial.u) and np.array_equal(whole.x, partial.x)
        differences.append(np.abs(partial.K[0] - whole.K[0]).max() / np.abs(whole.K[0]).max())
    assert differences[0] == 0.0 and differences[4] == 0.0
    assert all(0.0 < differences[n] < 0.03 for n in (1, 2, 3, 5, 6, 7)), differences
    fast = ExpertPolicy(WheeledLeggedEnv("TrotForward"), mpc_config=MpcConfig(model="wheels", update_rate_hz=100.0)).mpc
    for n in range(3):
        assert fast.update(0.01 * n, x)
        assert fast._riccati.since == 0 and fast._riccati.t == 0.01 * n  # a whole recursion each time


def test_bad_model_and_state_are_rejected():
    with pytest.raises(ConfigError, match="valid"):
        MpcConfig(model="kinodynamic")
    for bad in ({"gain_refresh": 0}, {"gain_stages": 0}, {"gain_refresh": 2.5}):
        with pytest.raises(ConfigError, match="integer"):
            MpcConfig(**bad)
    policy = ExpertPolicy(WheeledLeggedEnv("Drive"), mpc_config=MpcConfig(model="wheels"))
    with pytest.raises(ValueError, match="24"):
        policy.mpc.update(0.0, np.zeros(NX))
