"""The WBC's contact estimate (`controllers.contact_estimate`): felt ground offsets and latched
contacts, as numbers and in closed loop on ground higher than planned."""

import numpy as np
import pytest

from controllers.contact_estimate import ContactEstimate
from controllers.wbc import effective_contact
from wl_envs.errors import ConfigError

DT = 0.0025


def _tick(est, ref, clearance, late=0.02, early=0.003):
    ref, clearance = np.asarray(ref, bool), np.asarray(clearance, float)
    contact = effective_contact(ref, est.corrected(clearance), np.zeros(len(ref), bool), late, early)
    return est.update(ref, contact, clearance)


def test_a_standing_wheel_on_higher_ground_stays_down_and_sets_the_offset():
    est = ContactEstimate(4, DT, filter_s=0.05)
    ref = [True, True, True, True]
    # wheel 0 stands 2.6 cm above the planned terrain (ground 1.8 cm higher, an attitude error):
    # judged against the plan alone it would be a late touchdown, in the air
    clearance = [0.026, 0.0, -0.002, 0.001]
    assert not effective_contact(np.array(ref), np.array(clearance), np.zeros(4, bool), 0.02, 0.003)[0]
    for _ in range(200):
        contact = _tick(est, ref, clearance)
        assert contact.all()
    assert est.offset == pytest.approx(clearance, abs=1e-12)
    # it lifts off: the swing aims 2.6 cm above the plan, and comes back down on the felt ground
    ref = [False, True, True, True]
    assert not _tick(est, ref, [0.05, 0.0, -0.002, 0.001])[0]
    assert est.shift()[0] == pytest.approx([0.0, 0.0, 0.026])
    ref = [True, True, True, True]
    assert _tick(est, ref, [0.030, 0.0, -0.002, 0.001])[0]  # 4 mm over the felt ground: down


def test_the_filter_follows_a_noisy_clearance_with_its_time_constant():
    rng = np.random.default_rng(0)
    est = ContactEstimate(1, DT, filter_s=0.05)
    _tick(est, [True], [0.0])
    steps = round(0.05 / DT)
    for _ in range(steps):  # a step of 1 cm: 1 - 1/e of it after one time constant
        _tick(est, [True], [0.01], late=1.0)
    assert est.offset[0] == pytest.approx(0.01 * (1 - (1 - DT / (0.05 + DT)) ** steps), rel=1e-12)
    assert 0.0061 < est.offset[0] < 0.0065
    samples = []
    for _ in range(4000):  # 5 mm white noise about 1 cm: the offset's spread is ~0.5 mm
        _tick(est, [True], [0.01 + 0.005 * rng.standard_normal()], late=1.0)
        samples.append(est.offset[0])
    assert abs(np.mean(samples[400:]) - 0.01) < 5e-4 and np.std(samples[400:]) < 1e-3


def test_a_latched_wheel_is_released_once_clearly_off_the_ground_and_offsets_are_bounded():
    est = ContactEstimate(2, DT, filter_s=0.0, max_offset_m=0.05, release_m=0.05)
    _tick(est, [True, True], [0.0, 0.0])
    # 3 cm up (over late_touchdown_m) while latched: still down; the offset follows (no filter)
    assert _tick(est, [True, True], [0.03, 0.0]).tolist() == [True, True]
    assert not _tick(est, [True, True], [0.09, 0.0])[0]  # 6 cm over the felt 3 cm: released
    _tick(est, [True, True], [0.0, 0.2], late=1.0, early=1.0)
    assert np.abs(est.offset).max() <= 0.05
    est.reset()
    assert not est.known.any() and not est.latched.any() and not est.offset.any()


def test_off_trusts_the_planned_terrain():
    est = ContactEstimate(4, DT, max_offset_m=0.0)
    for _ in range(10):
        assert _tick(est, [True] * 4, [0.026, 0.0, 0.0, 0.0]).tolist() == [False, True, True, True]
    assert not est.offset.any()


@pytest.mark.parametrize("bad", [{"dt": 0.0}, {"filter_s": -1.0}, {"max_offset_m": -0.1}, {"release_m": 0.0}])
def test_bad_settings_are_refused(bad):
    kwargs = {"n_wheels": 4, "dt": DT} | bad
    with pytest.raises(ConfigError, match="ContactEstimate needs"):
        ContactEstimate(**kwargs)


def _drive_on_raised_ground(**wbc):
    """Drive with the simulated ground 1.8 cm above the plan and a 0.019 rad attitude error (the
    estimate's only error), tracked by the WBC alone."""
    import gymnasium as gym

    import wl_envs
    from baselines.wbc_only import WbcOnlyPolicy
    from controllers.policy import rollout
    from controllers.wbc import WbcConfig
    from wl_envs.terrain import FlatTerrain
    from wl_envs.wrappers.mismatch import ShiftedTerrain
    from wl_envs.wrappers.sensing import StateEstimate

    exact = dict(lin_vel_bias=0, lin_vel_std=0, ang_vel_std=0, joint_vel_std=0, joint_pos_std=0, position_walk=0)
    raised = ShiftedTerrain(base=FlatTerrain(), dz=0.018)
    env = StateEstimate(gym.make(wl_envs.env_id("Drive"), sim_terrain=raised), seed=1, tilt_max=0.02, **exact)
    policy = WbcOnlyPolicy(env, wbc_config=WbcConfig(**wbc))
    _, info = env.reset(seed=0)
    assert info["state_estimate"]["tilt_rad"] > 0.015  # the case is the one built for the test
    _, _, info = rollout(env, policy, seed=0)
    return env, policy, info


def test_driving_on_raised_ground_with_an_attitude_error_needs_the_estimate():
    # judged against the planned terrain, the hind wheels look airborne: the WBC drops them and falls
    _, _, info = _drive_on_raised_ground(ground_offset_max_m=0.0)
    assert info["fell"]
    env, policy, info = _drive_on_raised_ground()
    assert not info["fell"] and info["is_success"]
    assert env.unwrapped.tracking_errors().position_m < 0.01
    # the felt offsets: the 1.8 cm less the wheels' penetration (a few mm), tilted by the
    # attitude error (0.019 rad over the ~0.6 m wheelbase: about 1.1 cm front to hind)
    offsets = policy.wbc.contact_estimate.offset
    assert abs(offsets.mean() - 0.018) < 0.005 and np.ptp(offsets) < 0.02
    assert np.all(policy.wbc.contact_estimate.known)
