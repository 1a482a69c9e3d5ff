"""The hardware-like conditions do what their documentation says, measured in the simulation."""

from __future__ import annotations

import math
import pickle

import gymnasium as gym
import mujoco
import numpy as np
import pytest

import wl_envs  # noqa: F401
from baselines.wbc_only import WbcOnlyPolicy
from wl_envs.errors import ConfigError
from wl_envs.robot.indices import JOINT_NAMES
from wl_envs.scenarios import SCENARIOS
from wl_envs.terrain import GapTerrain, StepTerrain
from wl_envs.wrappers import (
    Actuator,
    Latency,
    ModelMismatch,
    StateEstimate,
    condition_params,
    hardware,
    perturbed_terrain,
    sample_model_mismatch,
    with_sim_terrain,
)

DT = 0.0025


def _joint(name: str) -> int:
    return JOINT_NAMES.index(name)


def _applied_torque(env) -> np.ndarray:
    """The torque MuJoCo applied on the last step, joint order [N m]."""
    base = env.unwrapped
    return base.data.actuator_force[base.index.actuator].copy()


def test_actuator_step_response_shows_its_delay_then_its_lag():
    delay_steps, lag_s = 3, 0.01
    env = Actuator(gym.make("wl_envs/Drive-v0"), lag_s=lag_s, delay_s=delay_steps * DT, envelope=None)
    env.reset(seed=0)
    knee = _joint("LF_KFE")
    action = np.zeros(16)
    action[knee] = 0.5  # a 40 N m step command at t = 0
    torque = []
    for _ in range(12):
        env.step(action)
        torque.append(_applied_torque(env)[knee])
    torque = np.array(torque)
    assert np.all(torque[:delay_steps] == 0.0)  # nothing for exactly the delay's 3 steps
    assert torque[delay_steps] > 0
    # lag_s = 4 steps after the command arrived: 1 - 1/e of it, and the exact exponential throughout
    arrived = np.arange(1, 12 - delay_steps + 1) * DT
    assert np.allclose(torque[delay_steps:], 40.0 * (1 - np.exp(-arrived / lag_s)), rtol=0, atol=1e-9)
    assert torque[delay_steps + round(lag_s / DT) - 1] / 40.0 == pytest.approx(1 - math.exp(-1), abs=1e-9)
    with pytest.raises(ConfigError, match="torque"):
        Actuator(gym.make("wl_envs/Drive-v0", action_mode="pd"), lag_s=0.0, delay_s=0.0)
    with pytest.raises(ConfigError, match="whole number"):
        Actuator(gym.make("wl_envs/Drive-v0"), lag_s=0.0, delay_s=0.001)


SPINS = {"LF_KFE": 6.0, "RF_KFE": -6.0, "LF_HFE": 10.0, "LF_WHEEL": 30.0, "RF_WHEEL": 10.0}
# IsaacLab's DC motor: min(cap, stall (1 - qd / w0)) when driving, the full cap when braking
ENVELOPE_TORQUE = {
    "LF_KFE": 120 * (1 - 6 / 7.5),
    "RF_KFE": 80.0,
    "LF_HFE": 0.0,
    "LF_WHEEL": 60 * (1 - 30 / 40),
    "RF_WHEEL": 40.0,
}


def _spin(base, spins: dict) -> None:
    for name, speed in spins.items():
        base.data.qvel[base.index.qvel_joint[_joint(name)]] = speed
    mujoco.mj_forward(base.model, base.data)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_the_env_holds_every_torque_to_the_dc_envelope_by_default(sign):
    """A step of full torque command on spinning joints yields at most the envelope's torque;
    ``ideal_actuators=True`` gives the caps whatever the speed."""
    spins = {name: sign * speed for name, speed in SPINS.items()}
    caps = np.where(["WHEEL" in n for n in JOINT_NAMES], 40.0, 80.0)
    for ideal in (False, True):
        env = gym.make("wl_envs/Drive-v0", ideal_actuators=ideal)
        env.reset(seed=0)
        base = env.unwrapped
        _spin(base, spins)
        _, _, _, _, info = env.step(sign * np.ones(16))
        torque = _applied_torque(env)
        if ideal:
            assert np.allclose(torque, sign * caps, atol=1e-9) and info["envelope_saturated"] == 0.0
            continue
        for name, tau in ENVELOPE_TORQUE.items():
            assert torque[_joint(name)] == pytest.approx(sign * tau, abs=1e-9), name
        assert torque[_joint("LH_KFE")] == pytest.approx(sign * 80.0)  # at rest: the cap
        assert info["envelope_saturated"] == pytest.approx(3 / 16)  # LF_KFE, LF_HFE, LF_WHEEL were cut
        assert info["envelope_saturated_total"] == 3
        low, high = base.envelopes.limits(np.array([spins.get(n, 0.0) for n in JOINT_NAMES]))
        assert np.all(torque >= low - 1e-9) and np.all(torque <= high + 1e-9)


def test_pd_drives_meet_the_dc_envelope():
    """In ``pd`` mode the envelope bounds the drives' force on each physics step: a knee of a
    robot in the air turning at 6 rad/s towards a target far along its motion gets at most the
    envelope's driving torque (24 N m at 6 rad/s, 120 (1 - qd / 7.5)); ideal drives push with
    the PD's full cap."""
    force, speeds = {}, {}
    for ideal in (False, True):
        env = gym.make("wl_envs/Drive-v0", action_mode="pd", ideal_actuators=ideal)
        env.reset(seed=0)
        base = env.unwrapped
        base.data.qpos[base.index.qpos_root + 2] += 1.0  # in the air: the leg swings freely
        _spin(base, {"LF_KFE": 6.0})
        action = np.zeros(16)
        action[_joint("LF_KFE")] = 1.0  # the target 0.5 rad along the motion
        env.step(action)
        a = base.index.actuator[_joint("LF_KFE")]
        force[ideal] = float(base.data.actuator_force[a])
        speeds[ideal] = float(base.data.qvel[base.index.qvel_joint[_joint("LF_KFE")]])
        if not ideal:  # the last substep's bound: the envelope at a speed above the start's
            high = float(base.model.actuator_forcerange[a, 1])
            assert speeds[ideal] > 6.0 and 0.0 <= high <= 120 * (1 - 6.0 / 7.5) + 1e-9
            assert force[ideal] <= high + 1e-9
    assert speeds[False] < 7.5  # no drive can push a joint past its no-load speed
    assert speeds[True] > 10.0  # the ideal drive does (11.6 rad/s after the 20 ms step)


def test_full_torque_at_speed_is_at_most_the_dc_envelope():
    spins, expected = SPINS, ENVELOPE_TORQUE
    measured = {}
    for envelope in ("dc", None):
        # on ideal drives, so that the wrapper's envelope is the only one
        env = Actuator(gym.make("wl_envs/Drive-v0", ideal_actuators=True), lag_s=0.0, delay_s=0.0, envelope=envelope)
        env.reset(seed=0)
        _spin(env.unwrapped, spins)
        _, _, _, _, info = env.step(np.ones(16))
        measured[envelope] = (_applied_torque(env), info)
    torque, info = measured["dc"]
    for name, tau in expected.items():
        assert torque[_joint(name)] == pytest.approx(tau, abs=1e-9), name
    assert torque[_joint("LH_KFE")] == pytest.approx(80.0)  # at rest: the cap
    assert info["actuator_saturated"] == pytest.approx(3 / 16)  # LF_KFE, LF_HFE, LF_WHEEL were cut
    assert info["actuator_saturated_total"] == 3
    torque, info = measured[None]
    caps = np.where(["WHEEL" in n for n in JOINT_NAMES], 40.0, 80.0)
    assert np.allclose(torque, caps) and info["actuator_saturated"] == 0.0


def test_latency_returns_the_observation_of_exactly_n_steps_before():
    n = 3
    plain = gym.make("wl_envs/Drive-v0")
    late = Latency(gym.make("wl_envs/Drive-v0"), delay_s=n * DT)
    o_plain, _ = plain.reset(seed=0)
    o_late, _ = late.reset(seed=0)
    history = [o_plain]
    rng = np.random.default_rng(0)
    for k in range(10):
        action = 0.05 * rng.standard_normal(16)
        o_plain, _, _, _, i_plain = plain.step(action)
        o_late, _, _, _, i_late = late.step(action)
        history.append(o_plain)
        assert np.array_equal(o_late, history[max(k + 1 - n, 0)])
        assert i_late == i_plain  # info (the true state's) passes through
    assert not np.array_equal(history[-1], history[-1 - n])


def _replay(env, actions):
    observations = [env.reset(seed=0)[0]]
    for a in actions:
        observations.append(env.step(a)[0])
    return np.array(observations), env.unwrapped.tracking_errors()


def test_state_estimate_drifts_at_its_velocity_bias_while_the_metric_scores_the_truth():
    plain = gym.make("wl_envs/Drive-v0")
    policy = WbcOnlyPolicy(plain)
    obs, _ = plain.reset(seed=0)
    actions = []
    for _ in range(plain.unwrapped.max_episode_steps):
        actions.append(policy.predict(obs)[0])
        obs, *_ = plain.step(actions[-1])
    true_obs, true_errors = _replay(plain, actions)

    quiet = {k: 0.0 for k in ("tilt_max", "lin_vel_std", "ang_vel_std", "joint_vel_std", "joint_pos_std")}
    biased = StateEstimate(gym.make("wl_envs/Drive-v0"), position_walk=0.0, **quiet)
    est_obs, est_errors = _replay(biased, actions)
    assert est_errors == true_errors  # the metric reads the simulated state, not the estimate
    base = plain.unwrapped
    bias = np.array(biased.episode["lin_vel_bias"])
    t = np.arange(len(actions) + 1) * base.control_dt
    decoded = [base.decode_observation(o)[1][:2] for o in est_obs]
    drift = np.array(decoded) - np.array([base.decode_observation(o)[1][:2] for o in true_obs])
    # Drive runs straight along x (yaw ~ 0): the position error is the bias times the time
    assert np.abs(drift - np.outer(t, bias[:2])).max() < 2e-4
    assert np.linalg.norm(drift[-1]) == pytest.approx(np.linalg.norm(bias[:2]) * 2.4, rel=0.01)

    noisy = StateEstimate(gym.make("wl_envs/Drive-v0"))
    est_obs, est_errors = _replay(noisy, actions)
    assert est_errors == true_errors
    sl = base.obs_slices
    joints = np.r_[sl["dq_legs"], sl["wheel_speed"]]
    noise = (est_obs - true_obs)[:, joints]
    # colored joint-velocity noise: the stated std (0.87 rad/s), correlation 1/e at 20 ms (8 steps)
    assert noise.std() == pytest.approx(1.5 / math.sqrt(3), rel=0.1)
    corr = np.mean([np.corrcoef(noise[:-8, j], noise[8:, j])[0, 1] for j in range(16)])
    assert corr == pytest.approx(math.exp(-1), abs=0.1)
    assert np.mean([np.corrcoef(noise[:-80, j], noise[80:, j])[0, 1] for j in range(16)]) < 0.15
    tilt = noisy.episode["tilt_rad"]
    up_est = np.array([base.decode_observation(o)[1][3:7] for o in est_obs[:1]])
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, up_est[0])
    R_true = np.zeros(9)
    mujoco.mju_quat2Mat(R_true, base.decode_observation(true_obs[0])[1][3:7])
    # the estimated base z axis is off the true one by the drawn tilt
    cos = R.reshape(3, 3)[:, 2] @ R_true.reshape(3, 3)[:, 2]
    assert math.acos(min(cos, 1.0)) == pytest.approx(tilt, abs=1e-4)


def test_payload_changes_the_simulated_mass_not_the_controllers_model():
    env = gym.make("wl_envs/Drive-v0")
    base = env.unwrapped
    model, b = base.model, base.index.base_body
    mass0 = mujoco.mj_getTotalmass(model)

    def inertia_about_origin() -> np.ndarray:
        R = np.zeros(9)
        mujoco.mju_quat2Mat(R, model.body_iquat[b])
        R = R.reshape(3, 3)
        c, m = model.body_ipos[b], model.body_mass[b]
        return R @ np.diag(model.body_inertia[b]) @ R.T + m * (c @ c * np.eye(3) - np.outer(c, c))

    before = inertia_about_origin()
    payload, where = 3.0, np.array([0.05, -0.04, 0.01])
    wrapped = ModelMismatch(env, payload_kg=payload, payload_com_B=where, link_mass_scale=1.1)
    links = 4 * (1.8 + 2.0 + 0.6 + 0.8)  # hip, thigh, shank, wheel [kg]
    assert mujoco.mj_getTotalmass(model) == pytest.approx(mass0 + payload + 0.1 * links, abs=1e-9)
    assert model.body_subtreemass[b] == pytest.approx(48.8 + payload + 0.1 * links, abs=1e-9)  # mj_setConst
    assert base.robot.total_mass == pytest.approx(48.8)  # the controllers' model is not told
    assert np.allclose(model.body_ipos[b], payload * where / (28.0 + payload))
    point = payload * (where @ where * np.eye(3) - np.outer(where, where))
    assert np.allclose(inertia_about_origin() - before, point, atol=1e-12)  # parallel axis, consistent
    wrapped.restore()
    assert mujoco.mj_getTotalmass(model) == pytest.approx(mass0, abs=1e-12)
    assert np.allclose(inertia_about_origin(), before, atol=1e-15)
    with pytest.raises(ConfigError, match="payload"):
        ModelMismatch(gym.make("wl_envs/Drive-v0"), payload_kg=-1.0)

    drawn = sample_model_mismatch(gym.make("wl_envs/Drive-v0"), np.random.default_rng(5))
    p = drawn.params
    links_now = drawn.unwrapped.model.body_mass[drawn.links]
    scaled = float(np.sum(links_now * (1 - 1 / drawn.link_mass_scale)))  # what the scaling added [kg]
    assert p["sim_total_mass_kg"] == pytest.approx(48.8 + p["payload_kg"] + scaled, abs=1e-9)
    assert 0 <= p["payload_kg"] <= 5 and all(0.9 <= s <= 1.1 for s in p["link_mass_scale"].values())
    assert abs(p["payload_com_B"][0]) <= 0.05 and abs(p["payload_com_B"][2]) <= 0.01
    restored = pickle.loads(pickle.dumps(drawn))  # the env is rebuilt nominal: the mismatch re-applied
    assert mujoco.mj_getTotalmass(restored.unwrapped.model) == pytest.approx(p["sim_total_mass_kg"])


def _ray_height(env, x: float) -> float:
    """Height of the simulated terrain at (x, 0), from a ray cast down onto terrain geoms [m]."""
    base = env.unwrapped
    geomid = np.zeros(1, dtype=np.int32)
    groups = np.array([1, 0, 0, 0, 0, 0], dtype=np.uint8)  # terrain geoms only
    dist = mujoco.mj_ray(base.model, base.data, np.array([x, 0.0, 2.0]), np.array([0, 0, -1.0]), groups, 1, -1, geomid)
    return 2.0 - dist


def test_sim_terrain_differs_from_the_planners_by_the_drawn_amount():
    planned = SCENARIOS["Stairs"].terrain
    sim = perturbed_terrain(planned, np.random.default_rng(2))
    dz, step = sim.dz, sim.base
    assert isinstance(step, StepTerrain) and abs(dz) <= 0.02
    assert abs(step.step_height - planned.step_height) <= 0.02 and abs(step.step_x - planned.step_x) <= 0.03
    env = with_sim_terrain(gym.make("wl_envs/Stairs-v0"), sim)
    base = env.unwrapped
    env.reset(seed=0)
    assert base.terrain == planned and base.sim_terrain == sim  # the planner keeps the nominal terrain
    for x in (0.3, step.step_x - 0.002, step.step_x + 0.002, 1.8):
        assert _ray_height(env, x) == pytest.approx(sim.height_at(x, 0.0), abs=1e-9)
    assert _ray_height(env, 0.3) - base.terrain.height_at(0.3, 0.0) == pytest.approx(dz, abs=1e-9)
    top = _ray_height(env, 1.8) - base.terrain.height_at(1.8, 0.0)
    assert top == pytest.approx(dz + step.step_height - planned.step_height, abs=1e-9)
    stair = mujoco.mj_name2id(base.model, mujoco.mjtObj.mjOBJ_GEOM, "stair")
    edge = base.model.geom_pos[stair][0] - base.model.geom_size[stair][0]
    assert edge - planned.step_x == pytest.approx(step.step_x - planned.step_x, abs=1e-9)
    assert condition_params(env)["terrain"]["ground_dz"] == pytest.approx(dz)
    assert pickle.loads(pickle.dumps(base)).sim_terrain == sim

    gap = perturbed_terrain(SCENARIOS["Gap"].terrain, np.random.default_rng(3))
    env = with_sim_terrain(gym.make("wl_envs/Gap-v0"), gap)
    env.reset(seed=0)
    inner = gap.base
    assert isinstance(inner, GapTerrain) and 0.22 <= inner.gap_width <= 0.28
    assert _ray_height(env, inner.gap_start - 0.002) == pytest.approx(gap.dz, abs=1e-9)
    assert _ray_height(env, inner.gap_start + 0.002) == pytest.approx(gap.dz - inner.depth, abs=1e-9)
    assert _ray_height(env, inner.gap_end + 0.002) == pytest.approx(gap.dz, abs=1e-9)
    with pytest.raises(ConfigError, match="before other conditions"):
        with_sim_terrain(Latency(gym.make("wl_envs/Drive-v0"), 0.0), gap)


def test_same_seed_same_draws_different_seed_different_draws():
    def draw(seed):
        env = hardware(gym.make("wl_envs/Stairs-v0"), np.random.default_rng(seed))
        obs, info = env.reset(seed=0)
        return condition_params(env), obs, info["state_estimate"]

    a, b, c = draw(11), draw(11), draw(12)
    assert a[0] == b[0] and np.array_equal(a[1], b[1]) and a[2] == b[2]
    assert set(a[0]) == {"terrain", "friction", "model", "actuator", "state_estimate", "latency"}
    for name in ("terrain", "friction", "model", "state_estimate"):
        assert a[0][name] != c[0][name], name
    assert a[0]["actuator"]["strength"] != c[0]["actuator"]["strength"]
    assert a[2] != c[2] and not np.array_equal(a[1], c[1])
    assert 0.5 <= a[0]["friction"]["mu"] <= 1.25 and 0 <= a[0]["actuator"]["delay_steps"] <= 10
