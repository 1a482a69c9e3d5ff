"""The QPs' terms one at a time (`controllers.qp_terms`, `controllers.wbc_terms`,
`controllers.mpc_terms`), and their assembly: the friction polygon admits forces inside the cone
and rejects forces outside; the WBC's dynamics and torque rows are pinocchio's rnea; its rolling
rows are the contact point's acceleration (finite differences); each task's minimizer is the
motion it asks for; the MPC's dynamics rows hold along its local model's rollout, its force
cones admit what the cone admits, its costs vanish at their targets; and the assembled WBC and
MPC matrices are the ones the code before the composition built at recorded states
(``data/qp_reference.npz``, made by ``data/make_qp_reference.py`` at c81b2a9, with constant
torque caps and the TrotForward reference shipped then, ``data/TrotForward_792d824``)."""

from __future__ import annotations

from dataclasses import fields
from pathlib import Path

import numpy as np
import osqp
import pinocchio as pin
import pytest
from scipy import sparse

from controllers.expert import ExpertPolicy
from controllers.mpc import FeedbackMpc, MpcConfig
from controllers.mpc_terms import (
    BaseAcceleration,
    ForceCones,
    ForceTracking,
    MpcStep,
    SparseQpAssembler,
    SrbDynamics,
    StateTracking,
)
from controllers.qp import INF
from controllers.qp_terms import FRICTION_FACETS, VariableLayout, friction_polygon
from controllers.wbc import WbcTarget, WholeBodyController
from controllers.wbc_terms import (
    AirborneWheels,
    BaseOrientationTask,
    BasePositionTask,
    ContactForceTask,
    FloatingBaseDynamics,
    PostureTask,
    RollingContact,
    SwingWheelTask,
    TorqueLimits,
)
from wl_envs.constants import GRAVITY_W
from wl_envs.env import WheeledLeggedEnv
from wl_envs.robot.control_model import ControlModel
from wl_envs.robot.indices import JOINT_NAMES, LEG_JOINT_SLOTS
from wl_envs.robot.params import LEGS, default_robot_params
from wl_envs.scenarios import make_scenario
from wl_envs.terrain import FlatTerrain
from wl_envs.trajectory import Trajectory

REFERENCE = np.load(Path(__file__).parent / "data" / "qp_reference.npz")
QP_FIELDS = ("H", "g", "lo", "hi", "A", "l", "u", "eq", "soft")


def _tangent_basis(n):
    t1 = np.cross(n, [0.3, 0.9, 0.1])
    t1 /= np.linalg.norm(t1)
    return t1, np.cross(n, t1)


@pytest.mark.parametrize("normal", [(0.0, 0.0, 1.0), (0.3, -0.2, 0.93), (-0.5, 0.1, 0.86)])
@pytest.mark.parametrize("mu", [0.3, 0.8])
def test_friction_polygon_admits_forces_inside_the_cone_and_rejects_forces_outside(normal, mu):
    n = np.asarray(normal) / np.linalg.norm(normal)
    G = friction_polygon(n, mu)
    assert G.shape == (FRICTION_FACETS, 3)
    t1, t2 = _tangent_basis(n)
    f_n = 120.0
    apothem = mu * np.cos(np.pi / FRICTION_FACETS)
    for angle in np.linspace(0.0, 2 * np.pi, 97):
        direction = np.cos(angle) * t1 + np.sin(angle) * t2
        inside = f_n * n + 0.999 * apothem * f_n * direction  # within the inscribed circle
        outside = f_n * n + 1.001 * mu * f_n * direction  # beyond the cone itself
        assert (G @ inside <= 0.0).all()
        assert (G @ outside > 0.0).any()
    # inscribed: every vertex of the polygon lies on the cone, |f_t| = mu f_n
    for k in range(FRICTION_FACETS):
        a, b = G[k], G[(k + 1) % FRICTION_FACETS]
        # the vertex between facets k and k+1 at unit normal force: G_k f = G_k+1 f = 0, f . n = 1
        vertex = np.linalg.solve(np.vstack([a, b, n]), [0.0, 0.0, 1.0])
        assert np.linalg.norm(vertex - (vertex @ n) * n) == pytest.approx(mu, rel=1e-12)


# -- WBC terms at a random state -----------------------------------------------------------------
@pytest.fixture(scope="module")
def wbc():
    return WholeBodyController(ControlModel(default_robot_params(), FlatTerrain().friction), FlatTerrain())


def _random_state(wbc, rng, height=1.0):
    """A configuration with random joint angles and base orientation, the base `height` [m] up."""
    model = wbc.model
    q = pin.neutral(model)
    q[0:3] = (rng.normal(), rng.normal(), height)
    q[3:7] = pin.Quaternion(pin.exp3(rng.normal(0.0, 0.2, 3))).coeffs()
    q[wbc.robot.q_joint] = rng.uniform(-0.5, 0.5, len(JOINT_NAMES))
    return q, rng.normal(0.0, 1.0, model.nv)


def _target(wbc, q, contact=True, force=None):
    centres = wbc.robot.wheel_centres(q)
    z3, z43 = np.zeros(3), np.zeros((len(LEGS), 3))
    n_joints = len(JOINT_NAMES)
    return WbcTarget(
        base_pos=q[0:3].copy(),
        base_vel=z3,
        base_acc=np.array([0.3, -0.2, 0.5]),
        base_R=pin.Quaternion(q[6], q[3], q[4], q[5]).toRotationMatrix(),
        base_omega=z3,
        base_alpha=np.array([0.1, 0.4, -0.3]),
        wheel_centre=centres,
        wheel_centre_vel=z43,
        wheel_centre_acc=np.full((len(LEGS), 3), 0.2),
        wheel_force=z43 if force is None else force,
        contact=np.full(len(LEGS), contact),
        joint_pos=q[wbc.robot.q_joint].copy(),
        joint_vel=np.zeros(n_joints),
        joint_acc=np.linspace(-1.0, 1.0, n_joints),
    )


def _rows_residual(constraint, layout, x):
    """``A x`` of one constraint's rows."""
    out = np.zeros(len(constraint.l))
    for block, cols, matrix in constraint.A:
        out += matrix @ x[layout.columns(block, cols)]
    return out


def _generalized_contact_forces(wbc, q, state, f):
    """sum_k J_c,k^T f_k with the contact Jacobians from `PinRobot.contact_jacobian`."""
    r = wbc.params.wheel_radius
    r_eff = np.clip(r + 0.5 * state.clearance, r - 0.01, r)
    wbc.robot.wheel_centres(q)
    return sum(
        wbc.robot.contact_jacobian(q, k, state.normal[k], r_eff[k]).T @ f[3 * k : 3 * k + 3] for k in range(len(LEGS))
    )


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_dynamics_and_torque_rows_are_rnea(wbc, seed):
    rng = np.random.default_rng(seed)
    q, v = _random_state(wbc, rng)
    state = wbc.measure(q, v, _target(wbc, q))
    layout = wbc.layout
    qdd, f = rng.normal(0.0, 3.0, layout["qdd"].stop), rng.normal(0.0, 50.0, layout["f"].stop - layout["f"].start)
    x = np.r_[qdd, f]
    rnea = pin.rnea(wbc.model, wbc.model.createData(), q, v, qdd) + wbc.damping * v
    tau = rnea - _generalized_contact_forces(wbc, q, state, f)  # what the joints must give
    dyn = FloatingBaseDynamics(6).compute(state, None)
    assert np.array_equal(dyn.l, dyn.u) and dyn.eq
    assert np.abs(_rows_residual(dyn, layout, x) - dyn.l - tau[:6]).max() <= 1e-9 * max(1.0, np.abs(tau).max())
    limits = TorqueLimits(wbc.v_joint, wbc.tau_max)
    rows = limits.compute(state, None)
    joint_tau = _rows_residual(rows, layout, x) - (rows.l + wbc.tau_max)
    assert np.abs(joint_tau - tau[wbc.v_joint]).max() <= 1e-9 * max(1.0, np.abs(tau).max())
    assert np.abs(limits.torques(state, qdd, f) - tau[wbc.v_joint]).max() <= 1e-9 * max(1.0, np.abs(tau).max())
    assert rows.soft and np.allclose(rows.u - rows.l, 2 * wbc.tau_max)


def test_rolling_rows_are_the_contact_point_acceleration(wbc):
    """J_c qdd + drift = d/dt (J_c v) along (v, qdd), r_c held fixed in the world: central
    differences of the contact point's velocity."""
    rng = np.random.default_rng(3)
    q, v = _random_state(wbc, rng)
    qdd = rng.normal(0.0, 3.0, wbc.model.nv)
    state = wbc.measure(q, v, _target(wbc, q))
    r = wbc.params.wheel_radius
    r_eff = np.clip(r + 0.5 * state.clearance, r - 0.01, r)
    h = 1e-6

    def point_velocity(t):
        qt = pin.integrate(wbc.model, q, t * v)
        wbc.robot.wheel_centres(qt)
        J = np.vstack([wbc.robot.contact_jacobian(qt, k, state.normal[k], r_eff[k]) for k in range(len(LEGS))])
        return J @ (v + t * qdd)

    fd = (point_velocity(h) - point_velocity(-h)) / (2 * h)
    predicted = state.contact_J @ qdd + state.contact_drift
    assert np.abs(predicted - fd).max() <= 1e-6 * max(1.0, np.abs(fd).max())


def test_rolling_rows_hold_wheels_in_contact_and_free_wheels_in_the_air(wbc):
    q, v = _random_state(wbc, np.random.default_rng(4))
    state = wbc.measure(q, v, _target(wbc, q))
    state.contact = np.array([True, False, True, False])
    rows = RollingContact().compute(state, None)
    held = np.repeat(state.contact, 3)
    assert np.array_equal(rows.eq, held)
    assert np.array_equal(rows.l[held], -state.contact_drift[held]) and np.array_equal(rows.u[held], rows.l[held])
    assert (rows.l[~held] == -INF).all() and (rows.u[~held] == INF).all()
    bounds = AirborneWheels().compute(state, None)
    assert (bounds.lo[~held] == 0.0).all() and (bounds.hi[~held] == 0.0).all()
    assert (bounds.lo[held] == -INF).all() and (bounds.hi[held] == INF).all()


def _minimizer(objective, n):
    """argmin of 0.5 x'Hx + c'x for a dense objective on an n-block (least norm)."""
    return np.linalg.lstsq(objective.H, -objective.c, rcond=None)[0][:n]


def test_base_tasks_ask_for_the_target_acceleration_at_zero_error(wbc):
    q, v = _random_state(wbc, np.random.default_rng(5))
    v[:] = 0.0  # at rest: zero velocity error, no Coriolis drift
    target = _target(wbc, q)
    state = wbc.measure(q, v, target)
    cfg = wbc.config
    for task, J, drift, expected in (
        (BasePositionTask(cfg.base_kp, cfg.base_kd, 2.0), state.base_J[:3], state.base_drift.linear, target.base_acc),
        (
            BaseOrientationTask(cfg.base_rot_kp, cfg.base_rot_kd, 2.0),
            state.base_J[3:],
            state.base_drift.angular,
            target.base_alpha,
        ),
    ):
        o = task.compute(state, target)
        qdd = _minimizer(o, wbc.model.nv)
        assert np.abs(J @ qdd + drift - expected).max() <= 1e-9


def test_swing_task_acts_only_in_the_air_and_asks_for_the_swing_acceleration(wbc):
    q, v = _random_state(wbc, np.random.default_rng(6))
    v[:] = 0.0
    target = _target(wbc, q, contact=False)
    state = wbc.measure(q, v, target)
    assert not state.contact.any()  # the wheels are 1 m up: late touchdown keeps them in the air
    task = SwingWheelTask(1, 400.0, 40.0, 1.0)
    qdd = _minimizer(task.compute(state, target), wbc.model.nv)
    a = state.wheel_J[1][:3] @ qdd + state.wheel_drift[1].linear
    assert np.abs(a - target.wheel_centre_acc[1]).max() <= 1e-9
    state.contact = np.ones(len(LEGS), bool)
    assert task.compute(state, target) is None


def test_diagonal_tasks_ask_for_their_targets(wbc):
    q, v = _random_state(wbc, np.random.default_rng(7))
    v[wbc.v_joint] = 0.0
    force = np.arange(12.0).reshape(4, 3)
    target = _target(wbc, q, force=force)
    state = wbc.measure(q, v, target)
    cfg = wbc.config
    posture = PostureTask(LEG_JOINT_SLOTS, wbc.q_leg, wbc.v_leg, 50.0, 10.0, 0.5).compute(state, target)
    # diagonal: cost w/2 |qdd_leg - a|^2, a = the target's joint accelerations at zero error
    assert np.array_equal(posture.cols, wbc.v_leg)
    assert np.allclose(-posture.c / posture.H, target.joint_acc[LEG_JOINT_SLOTS], rtol=0, atol=1e-12)
    forces = ContactForceTask(12, cfg.w_force).compute(state, target)
    assert forces.block == "f" and np.allclose(-forces.c / forces.H, force.reshape(-1), rtol=0, atol=1e-12)


def test_dimensions_come_from_the_model(wbc):
    q, v = _random_state(wbc, np.random.default_rng(8))
    wbc.compute(q, v, _target(wbc, q))
    problem = wbc.last_problem
    nv, n_wheels = wbc.model.nv, len(LEGS)
    assert problem.H.shape == (nv + 3 * n_wheels,) * 2
    base = wbc.model.joints[1].nv
    rows = base + 3 * n_wheels + (1 + FRICTION_FACETS) * n_wheels + len(JOINT_NAMES)
    assert problem.A.shape == (rows, nv + 3 * n_wheels)
    assert problem.soft.sum() == len(JOINT_NAMES)


def _recorded(prefix):
    return sorted({"/".join(k.split("/")[:3]) for k in REFERENCE.files if k.startswith(prefix) and k.count("/") >= 3})


@pytest.mark.parametrize("key", _recorded("wbc/"))
def test_assembled_wbc_qp_equals_the_one_before_the_composition(key):
    _, name, _ = key.split("/")
    wbc = WholeBodyController(
        ControlModel(default_robot_params(), float(REFERENCE[f"wbc/{name}/mu"]), envelope=False),  # as recorded
        make_scenario(name).terrain,
    )
    target = WbcTarget(**{f.name: REFERENCE[f"{key}/target/{f.name}"] for f in fields(WbcTarget)})
    wbc.compute(REFERENCE[f"{key}/q"], REFERENCE[f"{key}/v"], target)
    for name_ in QP_FIELDS:
        got, want = getattr(wbc.last_problem, name_), REFERENCE[f"{key}/{name_}"]
        assert got.shape == want.shape, name_
        np.testing.assert_allclose(got, want, rtol=1e-13, atol=1e-13, err_msg=f"{key}: {name_}")


# -- MPC terms ---------------------------------------------------------------------------------
N_KNOTS, NX, N_WHEELS = 3, 12, 4
NU = 3 * N_WHEELS


def _mpc_step(rng, contact=None):
    models = [(rng.normal(size=(NX, NX)), rng.normal(size=(NX, NU)), rng.normal(size=NX)) for _ in range(N_KNOTS)]
    contact = np.ones((N_KNOTS, N_WHEELS), bool) if contact is None else contact
    f_ref = rng.normal(100.0, 20.0, (N_KNOTS, N_WHEELS, 3)) * contact[..., None]
    return MpcStep(
        x0=rng.normal(size=NX),
        x_ref=rng.normal(size=(N_KNOTS + 1, NX)),
        contact=contact,
        mid=np.arange(N_KNOTS),
        f_ref=f_ref,
        base_acc_ref=rng.normal(size=(N_KNOTS, 3)),
        models=models,
    )


def _rows(assembler, step):
    """The assembled constraint matrix and bounds, per constraint term."""
    q, Ax, lower, upper = assembler.assemble(step)
    A = assembler.matrix(Ax).toarray()
    out, r = {}, 0
    for c in assembler.constraints:
        out[type(c).__name__] = (A[r : r + c.n_rows], lower[r : r + c.n_rows], upper[r : r + c.n_rows])
        r += c.n_rows
    return q, out


def _layout():
    return VariableLayout(x=N_KNOTS * NX, u=N_KNOTS * NU)


def test_mpc_dynamics_rows_hold_along_the_local_models_rollout():
    rng = np.random.default_rng(10)
    step = _mpc_step(rng)
    assembler = SparseQpAssembler(
        _layout(), N_KNOTS, [StateTracking(np.ones(NX), 2.0, N_KNOTS)], [SrbDynamics(N_KNOTS, NX, NU)]
    )
    u = rng.normal(size=(N_KNOTS, NU))
    x, xs = step.x0, []
    for (Phi, G, c), uk in zip(step.models, u, strict=True):
        x = Phi @ x + G @ uk + c
        xs.append(x)
    z = np.r_[np.concatenate(xs), u.reshape(-1)]
    _, rows = _rows(assembler, step)
    A, lower, upper = rows["SrbDynamics"]
    assert np.array_equal(lower, upper)
    assert np.abs(A @ z - lower).max() <= 1e-9 * np.abs(lower).max()
    z[5] += 1e-3  # a state off the model's rollout breaks its rows
    assert np.abs(A @ z - lower).max() > 1e-4


@pytest.mark.parametrize("air_rows", [False, True])
def test_mpc_force_cones_admit_forces_in_the_cone_and_none_in_the_air(air_rows):
    rng = np.random.default_rng(11)
    contact = np.array([[True, True, False, True]] * N_KNOTS)
    step = _mpc_step(rng, contact)
    mu, fz_max = 0.6, 15.0
    cones = ForceCones(N_KNOTS, N_WHEELS, mu, fz_max, FRICTION_FACETS, air_rows)
    assembler = SparseQpAssembler(_layout(), N_KNOTS, [StateTracking(np.ones(NX), 1.0, N_KNOTS)], [cones])
    _, rows = _rows(assembler, step)
    A, lower, upper = rows["ForceCones"]

    def admitted(u):
        r = A @ np.r_[np.zeros(N_KNOTS * NX), u.reshape(-1)]
        return bool(np.all((lower - 1e-12 <= r) & (r <= upper + 1e-12)))

    fz = 5.0
    inside = np.zeros((N_KNOTS, N_WHEELS, 3))
    inside[..., 2] = fz
    inside[..., 0] = 0.99 * mu * np.cos(np.pi / FRICTION_FACETS) * fz
    inside[:, 2] = 0.0  # the wheel in the air
    assert admitted(inside)
    for change in (
        lambda u: u[0, 0].__setitem__(0, 1.01 * mu * fz),  # outside the cone
        lambda u: u[1, 1].__setitem__(2, -0.1),  # pulling
        lambda u: u[2, 3].__setitem__(2, fz_max + 0.1),  # over the largest normal force
        lambda u: u[0, 2].__setitem__(2, 0.1),  # force on a wheel in the air
    ):
        u = inside.copy()
        change(u)
        assert not admitted(u)


def test_mpc_air_rows_keep_every_rows_bounds_when_the_contacts_change():
    """With ``air_rows`` a lifted wheel is held at zero force by its rows' coefficients, so no
    row changes kind (equality, inequality, free) between updates; with the bounds encoding the
    lifted wheel's three component rows do."""
    rng = np.random.default_rng(13)
    stance = _mpc_step(rng)
    lifted = _mpc_step(rng, np.array([[True, False, True, True]] * N_KNOTS))
    for air_rows, changed in ((True, 0), (False, 3 * N_KNOTS)):
        cones = ForceCones(N_KNOTS, N_WHEELS, 0.6, 15.0, FRICTION_FACETS, air_rows)
        assembler = SparseQpAssembler(_layout(), N_KNOTS, [StateTracking(np.ones(NX), 1.0, N_KNOTS)], [cones])
        (_, a, b), (_, c, d) = (_rows(assembler, s)[1]["ForceCones"] for s in (stance, lifted))
        assert np.count_nonzero((a != c) | (b != d)) == changed


def test_mpc_costs_vanish_at_their_targets_and_sum_in_the_hessian():
    rng = np.random.default_rng(12)
    step = _mpc_step(rng)
    S = np.tile(np.eye(3), N_WHEELS) * 2.0
    state = StateTracking(rng.uniform(1.0, 5.0, NX), 3.0, N_KNOTS)
    force, acc = ForceTracking(0.7, NU), BaseAcceleration(1.3, S)
    for k in range(N_KNOTS):  # gradient H x + c = 0 at the cost's own target
        assert np.abs(state.hessian(k) @ step.x_ref[k + 1] + state.linear(step)[k]).max() <= 1e-12
        assert np.abs(force.hessian(k) @ step.u_ref[k] + force.linear(step)[k]).max() <= 1e-12
        u = np.linalg.pinv(S) @ (step.base_acc_ref[k] - GRAVITY_W)  # S u = a_ref - g
        assert np.abs(acc.hessian(k) @ u + acc.linear(step)[k]).max() <= 1e-9
    assert np.array_equal(state.hessian(N_KNOTS - 1), 3.0 * state.hessian(0))
    assembler = SparseQpAssembler(_layout(), N_KNOTS, [state, force, acc], [SrbDynamics(N_KNOTS, NX, NU)])
    P = assembler.P.toarray()
    assert not np.tril(P, -1).any() and np.all(assembler.P.data != 0)  # upper triangle, no stored zeros
    P = P + np.triu(P, 1).T
    u0 = assembler.layout["u"].start
    assert np.array_equal(P[u0 : u0 + NU, u0 : u0 + NU], force.hessian(0) + acc.hessian(0))
    q, *_ = assembler.assemble(step)
    assert np.array_equal(q[u0:], (force.linear(step) + acc.linear(step)).reshape(-1))


@pytest.fixture(scope="module")
def trot_policy():
    """The expert on the TrotForward reference the MPC's matrices were recorded with."""
    reference = Trajectory.load(Path(__file__).parent / "data" / "TrotForward_792d824.npz")
    return ExpertPolicy(WheeledLeggedEnv("TrotForward"), reference=reference)


@pytest.mark.parametrize("key", _recorded("mpc/"))
def test_assembled_mpc_qp_equals_the_one_before_the_composition(key, trot_policy, monkeypatch):
    _, torque_limits, t = key.split("/")
    seen = {}
    real = osqp.OSQP.setup

    def recording(self, P, q, A, l, u, **kwargs):
        seen.update(P=P, q=q.copy(), A=A, l=l.copy(), u=u.copy())
        return real(self, P, q, A, l, u, **kwargs)

    monkeypatch.setattr(osqp.OSQP, "setup", recording)
    config = MpcConfig(torque_limits=bool(int(torque_limits)))
    model = ControlModel(trot_policy.env.robot, 0.8, envelope=False)  # as recorded
    mpc = FeedbackMpc(model, trot_policy.reference, config)
    assert mpc.update(float(t), REFERENCE[f"{key}/x"])
    for name in ("P", "A"):  # the same matrices (the patterns now leave out structural zeros)
        recorded = sparse.csc_matrix(
            tuple(REFERENCE[f"{key}/{name}_{part}"] for part in ("data", "indices", "indptr")), shape=seen[name].shape
        ).toarray()
        if name == "P":  # recorded whole, now its upper triangle
            recorded = np.triu(recorded)
        np.testing.assert_allclose(seen[name].toarray(), recorded, rtol=1e-13, atol=1e-13, err_msg=name)
    for name in ("q", "l", "u"):
        np.testing.assert_allclose(seen[name], REFERENCE[f"{key}/{name}"], rtol=1e-13, atol=1e-13, err_msg=name)
    # the same QP, factorized with a smaller pattern: the solution agrees to rounding [N]
    np.testing.assert_allclose(mpc.plan.u, REFERENCE[f"{key}/plan_u"], rtol=1e-7, atol=1e-7)
    np.testing.assert_allclose(mpc.plan.K[0], REFERENCE[f"{key}/plan_K0"], rtol=1e-9, atol=1e-9)
