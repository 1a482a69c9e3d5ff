"""Trajectory optimization: solves, meets its constraints on a fine grid, reports failures."""

from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np
import pytest

from planners.to.constraints import CONSTRAINTS
from planners.to.feasibility import DEFAULT_TOLERANCES, feasibility_report, passes, wheel_disc_depth
from planners.to.formulation import ALL_CONSTRAINTS, NlpFormulation, TOConfig
from planners.to.initialization import heuristic_guess
from planners.to.solver import goal_sensitivity, plan, sample
from wl_envs.errors import ConfigError, PlanningError
from wl_envs.gaits import ContactSchedule
from wl_envs.reference import load_reference_variant
from wl_envs.scenarios import make_scenario

FAMILIES = (
    "terrain",
    "rolling",
    "unilateral",
    "friction",
    "traction",
    "swing_force",
    "wheel_clearance",
    "kinematic_range",
    "hip_torque",
    "leg_joint_speed",
    "wheel_spin",
)


@pytest.fixture(scope="module")
def short_drive():
    return plan(make_scenario("Drive", duration=1.0, goal_xy=(0.8, 0.0)))


@pytest.fixture(scope="module")
def short_trot():
    return plan(make_scenario("TrotForward", duration=1.2, goal_xy=(0.3, 0.0)))


def _start_goal(result, params):
    traj, scenario = result.trajectory, result.nlp.scenario
    start, start_euler = scenario.start_pose(params)
    goal, goal_euler = scenario.goal_pose(params)
    assert np.linalg.norm(traj.base_pos[0] - start) <= 1e-3
    assert np.linalg.norm(traj.base_pos[-1] - goal) <= 1e-3
    assert np.abs(traj.base_euler[0] - start_euler).max() <= 1e-3
    assert np.abs(traj.base_euler[-1] - goal_euler).max() <= 1e-3


@pytest.mark.parametrize("fixture", ["short_drive", "short_trot"])
def test_solves_and_is_feasible_on_a_fine_grid(fixture, request, params):
    result = request.getfixturevalue(fixture)
    assert result.stats["success"] and result.trajectory.source == "to"
    assert result.stats["constraint_violation"] < 1e-5
    _start_goal(result, params)
    report = feasibility_report(result, dt=0.01)
    for family in (*FAMILIES, "dynamics_linear", "dynamics_angular"):
        assert report[family] <= DEFAULT_TOLERANCES[family], (family, report[family])
    assert passes(report)
    # at the collocation points themselves the dynamics hold to the solver's tolerance
    assert feasibility_report(result, dt=result.nlp.config.dynamics_dt)["dynamics_linear"] < 1e-4


def test_the_trot_keeps_its_gait(short_trot):
    nlp, traj = short_trot.nlp, short_trot.trajectory
    solved = traj.meta["contact_schedule"]
    for i, initial in enumerate(nlp.schedule.phases):
        assert len(solved[i]) == len(initial)  # same phases, same order
        shift = np.abs(np.cumsum(solved[i]) - np.cumsum(initial)).max()
        assert shift <= nlp.config.max_switch_shift + 1e-6  # IPOPT relaxes bounds by ~1e-8
        assert sum(solved[i]) == pytest.approx(nlp.T, abs=1e-9)
    # diagonal pairs stay together and no wheel carries force in the air
    assert np.abs(traj.wheel_force[~traj.contact]).max(initial=0.0) == 0.0
    assert (traj.contact.sum(axis=1) >= 2).all()


def test_initial_guess_api(short_drive):
    """The solution's decision vector, handed back, is already optimal."""
    again = plan(short_drive.nlp.scenario, initial_guess=short_drive.w)
    assert again.stats["iterations"] < short_drive.stats["iterations"]
    np.testing.assert_allclose(again.trajectory.base_pos, short_drive.trajectory.base_pos, atol=5e-3)
    assert [b["name"] for b in again.layout] == [b["name"] for b in short_drive.layout]
    # ... and a Trajectory works as a starting point too
    from_traj = plan(short_drive.nlp.scenario, initial_guess=short_drive.trajectory)
    assert from_traj.stats["success"]
    np.testing.assert_allclose(from_traj.trajectory.base_pos, short_drive.trajectory.base_pos, atol=5e-3)


def test_primal_dual_warm_start(short_drive):
    """The solution with its multipliers is a KKT point: IPOPT's warm-start mode stops at once,
    where the decision vector alone costs it its barrier re-centring."""
    scenario, w = short_drive.nlp.scenario, short_drive.w
    lam = (short_drive.lam_g, short_drive.lam_x)
    assert lam[0].shape == short_drive.nlp.lbg.shape and lam[1].shape == w.shape
    warm = plan(scenario, initial_guess=w, multipliers=lam)
    assert warm.stats["iterations"] <= 2 < plan(scenario, initial_guess=w).stats["iterations"]
    np.testing.assert_allclose(warm.trajectory.base_pos, short_drive.trajectory.base_pos, atol=1e-4)
    with pytest.raises(ConfigError, match="multipliers must have"):
        plan(scenario, initial_guess=w, multipliers=(lam[0][:3], lam[1]))
    with pytest.raises(ConfigError, match="need a decision vector"):
        plan(scenario, multipliers=lam)


def test_the_optimum_is_unique(short_trot):
    """Re-solved from its own decision vector (IPOPT re-centres it), the trot comes back to the
    same plan: no wheel node moves along a direction the costs leave free. Measured: 0.24 mm; with
    the lift-off nodes left out of `wheel_offset`, 4.1 mm here (and up to 15 cm on trot-family
    members), at an equal cost."""
    again = plan(short_trot.nlp.scenario, initial_guess=short_trot.w)
    for leg in ("LF", "RF", "LH", "RH"):
        block = short_trot.nlp.layout.blocks[f"{leg}_pos"]
        assert np.abs(again.w[block.slice] - short_trot.w[block.slice]).max() <= 1e-3


def test_lifted_base_states_are_the_same_nlp(short_trot):
    """`TOConfig.lift_base_states` adds variables and the equality rows that tie them, not a new
    problem: the same optimum (cost and motion), every lifted row met."""
    lifted = plan(short_trot.nlp.scenario, config=TOConfig(lift_base_states=True))
    families = np.asarray(lifted.nlp.g_families)
    n_lift = int((families == "base_lift").sum())
    assert n_lift > 0 and n_lift % 12 == 0
    assert lifted.stats["n_variables"] == short_trot.stats["n_variables"] + n_lift
    assert lifted.stats["n_constraints"] == short_trot.stats["n_constraints"] + n_lift
    g = np.asarray(lifted.nlp.constraint_function()(lifted.w)).ravel()
    assert np.abs(g[families == "base_lift"]).max() <= 1e-6
    assert abs(lifted.stats["cost"] - short_trot.stats["cost"]) <= 1e-4 * short_trot.stats["cost"]
    assert np.abs(lifted.trajectory.base_pos - short_trot.trajectory.base_pos).max() <= 1e-3
    assert np.abs(lifted.trajectory.wheel_pos - short_trot.trajectory.wheel_pos).max() <= 1e-3


@pytest.mark.parametrize(("name", "lift"), [("Stairs", False), ("TrotForward", True)])
def test_kernel_calls_in_mx_are_the_same_nlp(params, name, lift):
    """Built on MX symbols, the per-point kernels (`planners.to.kernels`) stay calls of shared
    Functions instead of being inlined: the same cost and rows at two points (the initial one and
    a perturbed one), on a graph several times smaller."""
    scenario = make_scenario(name)
    guess, schedule = heuristic_guess(scenario, params, params.total_mass)
    config = TOConfig(lift_base_states=lift)
    sx = NlpFormulation(scenario, params, schedule, guess, config)
    mx = NlpFormulation(scenario, params, schedule, guess, config, symbols=ca.MX)
    assert len(mx.kernels) >= 8
    f_sx, f_mx = (ca.Function("fg", [n.w], [n.f, n.g]) for n in (sx, mx))
    assert f_mx.n_nodes() * 4 <= f_sx.n_nodes()
    rng = np.random.default_rng(0)
    w0 = np.clip(sx.w0, sx.lbw, sx.ubw)
    for w in (w0, np.clip(w0 + 0.01 * rng.standard_normal(w0.size), sx.lbw, sx.ubw)):
        for a, b in zip(f_sx(w), f_mx(w), strict=True):
            assert np.abs(np.asarray(a) - np.asarray(b)).max() <= 1e-12
    np.testing.assert_array_equal(sx.lbg, mx.lbg)
    np.testing.assert_array_equal(sx.ubw, mx.ubw)
    with pytest.raises(ConfigError, match=r"casadi\.SX or casadi\.MX"):
        NlpFormulation(scenario, params, schedule, guess, config, symbols=float)


@pytest.mark.parametrize("lift", [False, True])
def test_assembled_derivatives_are_casadis(params, lift):
    """The rows, the cost's gradient, the rows' Jacobian and the Lagrangian's Hessian assembled
    from the kernels' points (`planners.to.assembly`, what `plan` gives IPOPT: the local
    derivatives compiled, and in casadi's VM) equal casadi's differentiation of the inlined graph
    at a perturbed point, to rounding (1e-12 relative)."""
    scenario = make_scenario("TrotForward", duration=1.2, goal_xy=(0.3, 0.0))
    guess, schedule = heuristic_guess(scenario, params, params.total_mass)
    config = TOConfig(lift_base_states=lift)
    inline = NlpFormulation(scenario, params, schedule, guess, config)
    recorded = NlpFormulation(scenario, params, schedule, guess, config, record_kernels=True)
    assert recorded.recorded and not inline.recorded
    groups = recorded.assembled().groups
    assert {g.function.name().split("_")[0] for g in groups} >= {"dynamics", "kinematic", "hip", "joint"}
    lam_f, lam_g = ca.SX.sym("lam_f"), ca.SX.sym("lam_g", inline.g.numel())
    hessian, _ = ca.hessian(lam_f * inline.f + ca.dot(lam_g, inline.g), inline.w)
    reference = ca.Function(
        "ref",
        [inline.w, lam_f, lam_g],
        [inline.f, inline.g, ca.gradient(inline.f, inline.w), ca.jacobian(inline.g, inline.w), ca.triu(hessian)],
    )
    rng = np.random.default_rng(3)
    w = np.clip(inline.w0 + 0.01 * rng.standard_normal(inline.w0.size), inline.lbw, inline.ubw)
    lam = rng.standard_normal(inline.g.numel())
    refs = [np.asarray(ca.densify(v)) for v in reference(w, 0.7, lam)]
    for compiled in (True, False):
        problem, derivatives = recorded.assembled().functions(compiled)
        if compiled:  # every local derivative is a compiled library (a compiler is at hand here)
            locals_ = recorded.assembled().local_derivatives(True)
            assert all(f.class_name() == "External" for fns in locals_ for f in fns)
        f, g = ca.Function("fg", [problem["x"]], [problem["f"], problem["g"]])(w)
        _, grad = derivatives["grad_f"](w, [])
        _, jac = derivatives["jac_g"](w, [])
        hess = derivatives["hess_lag"](w, [], 0.7, lam)
        for value, ref in zip((f, g, grad, jac, hess), refs, strict=True):
            assert np.abs(np.asarray(ca.densify(value)) - ref).max() <= 1e-12 * max(1.0, np.abs(ref).max())
    np.testing.assert_array_equal(recorded.lbg, inline.lbg)
    np.testing.assert_array_equal(recorded.w0, inline.w0)
    with pytest.raises(ConfigError, match="record_kernels needs SX"):
        NlpFormulation(scenario, params, schedule, guess, config, symbols=ca.MX, record_kernels=True)


def test_two_terrains_of_one_layout_do_not_share_a_solver():
    """Drive and Slope have one layout, and their contact rows are kernels that close over the
    terrain, so their graphs differ only in the kernels: the in-process solver cache's key
    (`NlpFormulation.graph_hash`) holds the kernels too. Before it did, a Slope planned after a
    Drive got the Drive's IPOPT, flat ground in its rows, and failed as infeasible."""
    drive, slope = plan("Drive"), plan("Slope")
    assert (len(drive.w), len(drive.lam_g)) == (len(slope.w), len(slope.lam_g))
    assert drive.nlp.graph_hash != slope.nlp.graph_hash
    assert slope.stats["success"] and slope.trajectory.base_pos[-1, 2] - slope.trajectory.base_pos[0, 2] > 0.05


def test_a_config_without_kernel_rows_is_solved_unassembled():
    """With no kernel calls to record (only the base's continuity rows, no wheel costs; every
    contact, dynamics, kinematic, torque and speed row is a kernel's) `plan` solves the NLP with
    casadi's derivatives: the rows it has are met."""
    config = TOConfig(constraints=("base_continuity",), costs={"base_acc": 1e-3})
    result = plan(make_scenario("Drive", duration=1.0, goal_xy=(0.8, 0.0)), config=config, check=False)
    assert not result.nlp.recorded and result.stats["success"]
    g = np.asarray(result.nlp.constraint_function()(result.w)).ravel()
    assert np.all(g >= result.nlp.lbg - 1e-6) and np.all(g <= result.nlp.ubg + 1e-6)


def test_goal_sensitivity_predicts_a_nearby_solution(short_trot):
    """The first-order prediction w + dw/dp dp of the solution for a goal moved by dp (4 mm,
    -3 mm, 5 mrad) is much closer to that solution than w itself."""
    scenario = short_trot.nlp.scenario
    sens = goal_sensitivity(short_trot)
    assert sens["w"].shape == (short_trot.w.size, 3) and sens["lam_g"].shape == (short_trot.lam_g.size, 3)
    assert np.abs(sens["w"][short_trot.nlp.goal_indices[[0, 1, 5]]] - np.eye(3)).max() <= 1e-6  # the goal's own
    dp = np.array([0.004, -0.003, 0.005])
    moved = dataclasses.replace(
        scenario, goal_xy=(scenario.goal_xy[0] + dp[0], scenario.goal_xy[1] + dp[1]), goal_yaw=scenario.goal_yaw + dp[2]
    )
    exact = plan(moved, initial_guess=short_trot.w, multipliers=(short_trot.lam_g, short_trot.lam_x)).w
    zeroth = np.abs(exact - short_trot.w).max()
    first = np.abs(exact - (short_trot.w + sens["w"] @ dp)).max()
    assert zeroth >= 1e-3 and first <= 0.2 * zeroth


def test_constraint_jacobians_match_finite_differences(params):
    scenario = make_scenario("TrotForward", duration=0.6, goal_xy=(0.2, 0.0))
    guess, schedule = heuristic_guess(scenario, params, params.total_mass)
    nlp = NlpFormulation(scenario, params, schedule, guess, TOConfig(dynamics_dt=0.05))
    g = ca.Function("g", [nlp.w], [nlp.g])
    jac = ca.Function("J", [nlp.w], [ca.jacobian(nlp.g, nlp.w)])
    rng = np.random.default_rng(0)
    w = np.clip(nlp.w0 + 1e-3 * rng.standard_normal(nlp.w0.size), nlp.lbw, nlp.ubw)
    J = np.asarray(jac(w))
    eps = 1e-6
    for _ in range(5):
        d = rng.standard_normal(w.size)
        fd = (np.asarray(g(w + eps * d)) - np.asarray(g(w - eps * d))).ravel() / (2 * eps)
        np.testing.assert_allclose(J @ d, fd, rtol=1e-4, atol=1e-5)


def test_constraints_switch_off_by_name(params):
    scenario = make_scenario("Drive", duration=0.6, goal_xy=(0.3, 0.0))
    guess, schedule = heuristic_guess(scenario, params, params.total_mass)
    full = NlpFormulation(scenario, params, schedule, guess, TOConfig())
    fewer = NlpFormulation(
        scenario, params, schedule, guess, TOConfig(constraints=tuple(c for c in ALL_CONSTRAINTS if c != "friction"))
    )
    assert "friction" in full.g_families and "friction" not in fewer.g_families
    assert full.g.numel() - fewer.g.numel() == full.g_families.count("friction")
    with pytest.raises(ValueError, match="unknown constraint"):
        NlpFormulation(scenario, params, schedule, guess, TOConfig(constraints=("gravity_off",)))


def test_every_registered_family_adds_its_rows_in_registry_order(params):
    """One registry (`planners.to.constraints.CONSTRAINTS`): the config's default families are its
    keys, and the NLP's rows come family by family in that order."""
    scenario = make_scenario("TrotForward", duration=0.6, goal_xy=(0.2, 0.0))
    guess, schedule = heuristic_guess(scenario, params, params.total_mass)
    nlp = NlpFormulation(scenario, params, schedule, guess, TOConfig())
    assert ALL_CONSTRAINTS == tuple(CONSTRAINTS) == TOConfig().constraints
    order = list(dict.fromkeys(nlp.g_families))
    on_flat = [c for c in CONSTRAINTS if c != "wheel_clearance"]  # nothing rises on flat ground
    assert order == on_flat
    assert sum(a != b for a, b in zip(nlp.g_families[:-1], nlp.g_families[1:], strict=True)) == len(on_flat) - 1


def test_bad_input_is_reported():
    with pytest.raises(ConfigError, match="finite"):
        make_scenario("Drive", goal_xy=(np.nan, 0.0))
    with pytest.raises(ConfigError, match="duration"):
        make_scenario("Drive", duration=-1.0)
    with pytest.raises(ConfigError, match="m/s on average"):
        plan(make_scenario("Drive", goal_xy=(20.0, 0.0)))
    with pytest.raises(ConfigError, match="needs a gap or step terrain"):
        plan(make_scenario("Drive", gait="gap_jump"))  # an inconsistent gait
    with pytest.raises(ConfigError, match="sum to the same total"):
        ContactSchedule(((1.0,), (1.0,), (1.0,), (0.5, 0.2, 0.2)))
    with pytest.raises(ConfigError, match="entries"):
        plan(make_scenario("Drive", duration=0.6, goal_xy=(0.3, 0.0)), initial_guess=np.zeros(3))


def test_a_failed_solve_raises_with_status_and_iterate():
    with pytest.raises(PlanningError) as err:
        plan(make_scenario("Drive", duration=0.6, goal_xy=(0.3, 0.0)), config=TOConfig(max_iter=1))
    assert err.value.status == "Maximum_Iterations_Exceeded"
    assert err.value.last_iterate is not None and np.isfinite(err.value.last_iterate).all()
    assert err.value.stats["iterations"] == 1


@pytest.mark.slow
def test_gap_solves_and_no_wheel_rolls_into_it(params):
    result = plan("Gap")
    _start_goal(result, params)
    report = feasibility_report(result, dt=0.01)
    for family in FAMILIES:
        assert report[family] <= DEFAULT_TOLERANCES[family], (family, report[family])
    traj, terrain = result.trajectory, result.nlp.terrain
    x = traj.wheel_pos[..., 0]
    assert not (traj.contact & (x > terrain.gap_start) & (x < terrain.gap_end)).any()


def test_hip_torque_estimate_matches_the_joint_torques_of_the_contact_force(params):
    """The TO's hip torques (moments of the contact force about the HAA / HFE axes) against
    pinocchio's J_c^T f at the IK posture of the shipped Gap reference: the HAA axis is exact;
    the HFE axis turns with the HAA angle (a few degrees here)."""
    import gymnasium as gym
    import pinocchio as pin

    import wl_envs  # noqa: F401
    from planners.ik import solve_ik
    from wl_envs.robot.params import LEGS
    from wl_envs.robot.pin_model import PinRobot
    from wl_envs.rotations import euler_to_matrix, euler_to_quat

    env = gym.make("wl_envs/Gap-v0").unwrapped
    ref = env.reference
    joints = solve_ik(ref, params, env.terrain)
    robot = PinRobot.from_params(params)
    worst = np.zeros(2)
    for i in range(0, len(ref.t), 3):
        q = pin.neutral(robot.model)
        q[0:3] = ref.base_pos[i]
        w, x, y, z = euler_to_quat(ref.base_euler[i])
        q[3:7] = (x, y, z, w)
        q[robot.q_joint] = joints.q[i]
        robot.wheel_centres(q)
        R = euler_to_matrix(ref.base_euler[i])
        for k, leg in enumerate(LEGS):
            if not ref.contact[i, k]:
                continue
            f = ref.wheel_force[i, k]
            n = env.terrain.normal_smooth(ref.wheel_pos[i, k, 0], ref.wheel_pos[i, k, 1])
            J = robot.contact_jacobian(q, k, n)
            tau = J[:, robot.v_joint[4 * k : 4 * k + 2]].T @ f  # HAA, HFE
            for axis, origin in enumerate(params.hip_joints_B(leg)):
                joint = ref.base_pos[i] + R @ origin
                moment = R[:, axis] @ np.cross(ref.wheel_pos[i, k] - joint, f)
                worst[axis] = max(worst[axis], abs(abs(moment) - abs(tau[axis])))
    assert worst[0] <= 1e-3 * params.leg_torque_limit
    assert worst[1] <= 0.08 * params.leg_torque_limit  # measured 4.4 N m (HAA up to a few degrees)


def test_the_fine_grid_check_reports_a_plan_too_fast_for_the_joints(short_trot, params):
    """The short trot's samples with one wheel's swings and another's rolling sped up: the check
    measures by how much the speeds after IK exceed the limits."""
    from planners.to.feasibility import check

    nlp = short_trot.nlp
    times = np.linspace(0.0, nlp.T, round(nlp.T / 0.01) + 1)
    sample = short_trot.sample(times)
    sample["t"] = times

    def report(s):
        start, goal = nlp.scenario.start_pose(params), nlp.scenario.goal_pose(params)
        box = (nlp.config.box_low, nlp.config.box_high)
        return check(
            s, nlp.terrain, params, nlp.mass, nlp.inertia, nlp.mu, start, goal, box, speeds=True, com_B=nlp.com_B
        )

    assert report(sample)["leg_joint_speed"] == 0.0 and report(sample)["wheel_spin"] == 0.0
    fast = {k: v.copy() for k, v in sample.items()}
    fast["wheel_vel"][~sample["contact"][:, 0], 0, 2] += 2.0  # LF's centre 2 m/s upward in its swings
    slow_knee = report(fast)
    assert slow_knee["leg_joint_speed"] > 1.0 and slow_knee["wheel_spin"] == 0.0  # the knee: ~6 rad/s per m/s
    assert not passes(slow_knee)
    rolling = sample["contact"][:, 3]
    fast = {k: v.copy() for k, v in sample.items()}
    fast["wheel_vel"][rolling, 3, 0] += 4.0  # RH rolls 4 m/s faster than planned
    spin = report(fast)
    expected = (sample["wheel_vel"][rolling, 3, 0].max() + 4.0) / params.wheel_radius - params.wheel_velocity_limit
    assert spin["wheel_spin"] == pytest.approx(expected, rel=1e-3)
    assert not passes(spin)


def test_the_disc_depth_is_the_rims_reach_into_a_step():
    """A wheel (r = 0.075 m) whose lowest point is 3 cm before a 0.12 m step and 5 cm up: its rim
    3 cm ahead of the bottom point is r - sqrt(r^2 - 0.03^2) = 6.3 mm up, 63.7 mm below the step's
    top; that is the deepest rim point inside the step. Turned around (yaw pi) the disc's plane is
    the same; 1 mm over the step's top, its bottom point is the nearest, 1 mm clear."""
    terrain, r = make_scenario("Stairs").terrain, 0.075
    far = [terrain.step_x + 1.0, 0.0, terrain.step_height + 0.5]
    wheels = np.array([[[terrain.step_x - 0.03, 0.0, 0.05], far, far, far]])
    expected = terrain.step_height - (0.05 + r - np.sqrt(r**2 - 0.03**2))
    for yaw in (0.0, np.pi):
        depth = wheel_disc_depth(wheels, np.array([yaw]), terrain, r)
        assert depth[0, 0] == pytest.approx(expected, abs=1e-9) and (depth[0, 1:] < 0).all()
    wheels[0, 0] = [terrain.step_x + 0.1, 0.0, terrain.step_height + 0.001]  # 1 mm over the top
    assert wheel_disc_depth(wheels, np.zeros(1), terrain, r)[0, 0] == pytest.approx(-0.001)


@pytest.mark.parametrize("variant", ["nominal", "half_mass", "relaxed"])
def test_the_shipped_stairs_wheels_clear_the_step(variant, params):
    """Every swinging wheel of the shipped Stairs references, as a disc, above the sharp step at
    the stored samples (and in the fine-grid check recorded when it was planned)."""
    traj = load_reference_variant("Stairs", params, variant)
    terrain = make_scenario("Stairs").terrain
    depth = wheel_disc_depth(traj.wheel_pos, traj.base_euler[:, 2], terrain, params.wheel_radius)
    assert np.where(traj.contact, -np.inf, depth).max() <= DEFAULT_TOLERANCES["wheel_clearance"]
    assert traj.meta["feasibility"]["dt_0.01"]["wheel_clearance"] <= DEFAULT_TOLERANCES["wheel_clearance"]


def test_the_wheel_clearance_rows_are_the_rims_height_over_the_smoothed_terrain(params):
    """The NLP's rows on a step, evaluated at its initial guess, against the rim's height over
    `height_smooth` computed here from the same guess's wheel and base splines (numpy)."""
    scenario = make_scenario("Stairs")
    guess, schedule = heuristic_guess(scenario, params, params.total_mass)
    cfg = TOConfig()
    nlp = NlpFormulation(scenario, params, schedule, guess, cfg)
    rows = [k for k, f in enumerate(nlp.g_families) if f == "wheel_clearance"]
    swings = sum(not c for ws in nlp.wheels for c in ws.contact)
    per_swing = cfg.swing_polys * len(cfg.joint_speed_points_swing) - 1  # short of the touch-down
    assert len(rows) == swings * per_swing * len(cfg.wheel_clearance_angles)
    g = np.asarray(ca.Function("g", [nlp.w], [nlp.g])(nlp.w0)).ravel()[rows]
    # the first swing of wheel 0, a quarter into its first polynomial: the family's first rows
    poly = next(p for p in nlp.motion_polys(0) if not nlp.wheels[0].contact[p.phase])
    f = cfg.joint_speed_points_swing[0]
    t = float(ca.Function("t", [nlp.w], [poly.start + f * poly.duration])(nlp.w0))
    at = sample(nlp, nlp.w0, [t])
    p, yaw, r = at["wheel_pos"][0, 0], at["base_euler"][0, 2], params.wheel_radius
    dx, dz = cfg.wheel_clearance_margin
    expected = []
    for a in np.radians(cfg.wheel_clearance_angles):
        reach = r * np.sin(a) + np.sign(a) * dx
        ground = float(scenario.terrain.height_smooth(p[0] + reach * np.cos(yaw), p[1] + reach * np.sin(yaw)))
        expected.append(p[2] + r * (1 - np.cos(a)) - ground - (dz if a != 0 else 0.0))
    np.testing.assert_allclose(g[: len(expected)], expected, atol=1e-9)


def test_a_checked_iterate_at_the_iteration_cap_is_accepted_and_flagged(short_drive, monkeypatch):
    """IPOPT held to an optimality it cannot reach (tol 1e-14, no 'acceptable' exit) stops at its
    iteration cap on a feasible point: that plan is returned, flagged, and is the converged one;
    one iteration in (far from feasible), the cap still raises (see the test above)."""
    import planners.to.solver as solver_module

    real = solver_module._options
    monkeypatch.setattr(
        solver_module, "_options", lambda config, verbose=False: real(config, verbose) | {"ipopt.acceptable_iter": 0}
    )
    scenario = short_drive.nlp.scenario
    result = plan(scenario, config=TOConfig(tol=1e-14, max_iter=25))
    st = result.stats
    assert st["status"] == "Maximum_Iterations_Exceeded" and not st["success"] and st["accepted_at_cap"]
    assert result.trajectory.meta["solver"]["accepted_at_cap"]
    assert st["constraint_violation"] <= 1e-6 and passes(feasibility_report(result))
    np.testing.assert_allclose(result.trajectory.base_pos, short_drive.trajectory.base_pos, atol=1e-4)
    with pytest.raises(PlanningError):
        plan(scenario, config=TOConfig(tol=1e-14, max_iter=1))


# -- issue 19, item 1: plans only when checked; the friction pyramid inside the cone -------------
def test_the_friction_check_measures_the_cone_not_the_pyramid(short_trot, params):
    """Tangential forces of 0.95 mu f_n along both the rolling and the lateral axis passed the
    thesis's per-axis pyramid; their resultant, 1.34 mu f_n, is outside the cone MuJoCo simulates,
    and the check reports by how much."""
    from planners.to.feasibility import check

    nlp = short_trot.nlp
    times = np.linspace(0.0, nlp.T, round(nlp.T / 0.01) + 1)
    sample = short_trot.sample(times)
    start, goal = nlp.scenario.start_pose(params), nlp.scenario.goal_pose(params)
    box = (nlp.config.box_low, nlp.config.box_high)

    def friction(s):
        return check(s, nlp.terrain, params, nlp.mass, nlp.inertia, nlp.mu, start, goal, box, com_B=nlp.com_B)[
            "friction"
        ]

    assert friction(sample) <= DEFAULT_TOLERANCES["friction"]
    yaw = sample["base_euler"][:, 2]
    rolling = np.stack([np.cos(yaw), np.sin(yaw), np.zeros_like(yaw)], -1)[:, None, :]  # flat ground: n = z
    lateral = np.stack([-np.sin(yaw), np.cos(yaw), np.zeros_like(yaw)], -1)[:, None, :]
    fn = sample["wheel_force"][..., 2:3]
    skewed = dict(sample, wheel_force=fn * np.array([0.0, 0.0, 1.0]) + 0.95 * nlp.mu * fn * (rolling + lateral))
    expected = np.where(sample["contact"], (0.95 * np.sqrt(2) - 1.0) * nlp.mu * fn[..., 0], 0.0).max()
    assert friction(skewed) == pytest.approx(expected, rel=1e-9) and expected > 10.0


def test_the_nlp_pyramid_is_inscribed_in_the_cone(short_trot):
    """Each force node has FRICTION_FACETS rows (an octagon with apothem mu cos(pi/8) f_n); at the
    solution every node's tangential force is within mu cos(pi/8) f_n of every facet direction, so
    within mu f_n in every direction."""
    from wl_envs.constants import FRICTION_FACETS

    nlp = short_trot.nlp
    g = np.asarray(nlp.constraint_function()(short_trot.w)).ravel()
    rows = np.array([f == "friction" for f in nlp.g_families])
    unilateral = np.array([f == "unilateral" for f in nlp.g_families])
    assert rows.sum() == FRICTION_FACETS * unilateral.sum()  # one octagon per force node
    assert (g[rows] >= -1e-6).all()
    # the octagon's rows of a node: a f_n -/+ d_k . f_t, so their mean is a f_n (a = mu cos(pi/8))
    per_node = (g[rows] * nlp.f_scale).reshape(-1, FRICTION_FACETS)
    fn = g[unilateral] * nlp.f_scale
    np.testing.assert_allclose(per_node.mean(axis=1), nlp.mu * np.cos(np.pi / FRICTION_FACETS) * fn, atol=1e-6)
    tangential_bound = np.abs(per_node - per_node.mean(axis=1, keepdims=True)).max(axis=1)  # max_k |d_k . f_t|
    assert (tangential_bound <= nlp.mu * np.cos(np.pi / FRICTION_FACETS) * fn + 1e-6).all()


def test_a_converged_plan_that_fails_the_check_is_refused_with_its_violations(short_drive, monkeypatch):
    """`plan` returns checked plans only: held to a tolerance the short drive does not meet between
    its knots (0.018 m g of linear dynamics), its converged solve raises, with the iterate and the
    report."""
    monkeypatch.setitem(DEFAULT_TOLERANCES, "dynamics_linear", 1e-3)
    with pytest.raises(PlanningError, match=r"fails the 0\.01 s feasibility check: dynamics_linear") as err:
        plan(short_drive.nlp.scenario)
    e = err.value
    assert e.status == "Check_Failed" and e.failed == ("dynamics_linear",) and e.stats["success"]
    shipped_report = short_drive.trajectory.meta["feasibility"]["dt_0.01"]
    assert e.violations["dynamics_linear"] == pytest.approx(shipped_report["dynamics_linear"], rel=1e-6)
    assert e.violations["dynamics_linear"] > 1e-3
    np.testing.assert_allclose(e.last_iterate, short_drive.w, atol=1e-8)
    np.testing.assert_allclose(e.trajectory.base_pos, short_drive.trajectory.base_pos, atol=1e-8)
    assert e.trajectory.meta["feasibility"]["dt_0.01"] == e.violations


@pytest.mark.parametrize("variant", ["nominal", "half_mass", "relaxed"])
def test_every_shipped_reference_stays_in_the_friction_cone(variant, params):
    """Re-planned with the inscribed pyramid: on their 50 Hz samples no shipped reference asks a
    wheel for more than mu f_n (the check's 2 N tolerance), where PaceForward and OverlapWalkCurve
    asked 1.13 and 1.41 mu f_n."""
    from wl_envs.scenarios import SCENARIOS

    for name in SCENARIOS:
        trajectory = load_reference_variant(name, params, variant)
        p, f = trajectory.wheel_pos, trajectory.wheel_force
        n = make_scenario(name).terrain.normal_smooth(p[..., 0], p[..., 1])
        fn = np.einsum("nkj,nkj->nk", f, n)
        ft = np.linalg.norm(f - fn[..., None] * n, axis=-1)
        excess = np.where(trajectory.contact, ft - trajectory.meta["mu"] * fn, 0.0)
        assert excess.max() <= DEFAULT_TOLERANCES["friction"], (name, excess.max())
