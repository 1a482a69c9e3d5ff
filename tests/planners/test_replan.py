"""Re-planning a solved TO from a measured state (`planners.replan`) on the same NLP, and the
expert re-planning in the loop (`controllers.replanning`)."""

import numpy as np
import pytest

from planners.replan import BaseState, replan, replan_bounds
from planners.to import solver
from planners.to.solver import plan
from wl_envs.errors import ConfigError
from wl_envs.scenarios import make_scenario


@pytest.fixture(scope="module")
def short_trot():
    return plan(make_scenario("TrotForward", duration=1.2, goal_xy=(0.3, 0.0)))


def _measured(result, t, dy=0.0, dv=0.0):
    s = result.sample([t])
    state = BaseState(
        s["base_pos"][0] + [0, dy, 0], s["base_vel"][0] + [0, dv, 0], s["base_euler"][0], s["base_euler_rate"][0]
    )
    return state, s["wheel_pos"][0] + [0, dy, 0]


def test_row_times_cover_every_row_within_the_motion(short_trot):
    nlp = short_trot.nlp
    times = nlp.row_times(short_trot.w)
    assert times.shape == (nlp.g.numel(),) and np.isfinite(times).all()
    assert times.min() >= 0 and times.max() <= nlp.T + 1e-9
    families = np.asarray(nlp.g_families)
    # the dynamics are collocated on the grid, six rows per point
    assert np.allclose(np.unique(times[families == "dynamics"]), nlp.grid(nlp.config.dynamics_dt))


def test_a_replan_starts_at_the_measured_state_and_keeps_the_past(short_trot):
    nlp, t = short_trot.nlp, 0.5
    state, points = _measured(short_trot, t, dy=0.03, dv=0.15)
    solvers = len(solver._SOLVERS)
    new = replan(short_trot, t, state, points)
    assert len(solver._SOLVERS) == solvers, "a re-plan built a solver of its own (an IPOPT setup)"
    s = new.sample([t])
    for key, want in (("base_pos", state.pos), ("base_vel", state.vel), ("base_euler", state.euler)):
        assert np.abs(s[key][0] - want).max() < 1e-6, key
    assert np.abs(s["wheel_pos"][0][:, :2] - points[:, :2]).max() < 0.01  # where the wheels are
    before = np.linspace(0.0, t - nlp.base_dt, 5)
    assert np.abs(new.sample(before)["base_pos"] - short_trot.sample(before)["base_pos"]).max() < 1e-9
    # the motion from t on passes the fine-grid check and ends at the goal
    report = new.stats["feasibility_from_t"]
    assert report["goal_pos"] < 1e-3 and report["dynamics_linear"] < 0.08
    # only rows about the motion before t were let go (and the base continuity at t)
    released = replan_bounds(short_trot, t, state, points)[5]
    times = nlp.row_times(short_trot.w)
    assert (times[released] <= t + 1e-6).all() and released.sum() > 0


def test_a_replan_off_a_base_node_is_refused(short_trot):
    state, points = _measured(short_trot, 0.5)
    with pytest.raises(ConfigError, match="interior base node"):
        replan(short_trot, 0.52, state, points)
    with pytest.raises(ConfigError, match="BaseState needs"):
        replan(short_trot, 0.5, BaseState(np.full(3, np.nan), state.vel, state.euler, state.euler_rate), points)


def test_a_push_triggers_one_replan_and_the_expert_tracks_it_from_then_on():
    import gymnasium as gym

    import wl_envs
    from controllers.expert import ExpertPolicy
    from controllers.mpc import MpcConfig
    from controllers.replanning import ReplanConfig
    from wl_envs.wrappers import Push

    # 600 N against the motion for 0.1 s: the trot falls 0.12 m behind its plan by t = 1.2 s
    env = Push(gym.make(wl_envs.env_id("TrotForward")), start_s=1.0, duration_s=0.1, force=(-600.0, 0.0, 0.0))
    policy = ExpertPolicy(env, mpc_config=MpcConfig(model="wheels"), replan_config=ReplanConfig(max_replans=1))
    base = env.unwrapped
    obs, _ = env.reset(seed=0)
    policy.reset()
    errors = {}
    for k in range(1, round(1.3 / base.control_dt) + 1):
        obs, *_ = env.step(policy.predict(obs)[0])
        t = k * base.control_dt
        errors[round(t, 4)] = np.linalg.norm(
            base.data.qpos[:2] - policy.reference.base_pos[policy.reference.index(t), :2]
        )
    out = policy.info()
    assert out["replans"] == 1 and out["replan_failures"] == 0, policy.replanner.stats.errors
    assert policy.replanner.stats.times == [pytest.approx(1.2)] and errors[1.2] > 0.1
    # from the re-plan on the expert tracks a plan that starts where the robot is
    assert max(v for t, v in errors.items() if 1.2 < t <= 1.3) < 0.01
    early = policy.trajectory.t < 1.2 - 1e-9
    assert np.array_equal(policy.trajectory.base_pos[early], base.reference.base_pos[early])
    assert policy.trajectory.meta["replanned_at"] == pytest.approx(1.2)
    # a new episode tracks the original reference again
    policy.reset()
    assert policy.trajectory is base.reference
