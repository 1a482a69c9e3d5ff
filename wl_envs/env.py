"""The Gymnasium environment: the wheeled quadruped tracking a scenario's reference in MuJoCo."""

from __future__ import annotations

import copy
import math
from typing import Any, ClassVar

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces

from wl_envs.errors import ConfigError, UnknownNameError
from wl_envs.metrics import ActuationMetrics, RolloutLog, TrackingErrors, actuation_metrics, tracking_errors
from wl_envs.observation import PREVIEW_S, ObservationMap
from wl_envs.reference import resolve_reference
from wl_envs.robot.actuators import dc_motor_envelopes
from wl_envs.robot.indices import LEG_JOINT_SLOTS, WHEEL_JOINT_SLOTS, MjIndex
from wl_envs.robot.params import LEGS, RobotParams, default_robot_params
from wl_envs.rotations import euler_to_quat, quat_to_euler
from wl_envs.scenarios import Scenario, make_scenario
from wl_envs.scene import ACTUATIONS, PdGains, SimOptions, build_scene
from wl_envs.terrain import Terrain
from wl_envs.trajectory import Trajectory

CONTROL_RATE_HZ = {"torque": 400.0, "pd": 50.0}
_GROUND_SEARCH_DROP = 0.2  # [m]: the base box reaches the ground only this far below its reference
_DIVERGENCE_WARNINGS = (
    mujoco.mjtWarning.mjWARN_BADQPOS,
    mujoco.mjtWarning.mjWARN_BADQVEL,
    mujoco.mjtWarning.mjWARN_BADQACC,
)
REWARD_TERMS = ("reward_tracking_position", "reward_tracking_orientation", "reward_alive", "reward_ctrl")


_XYZ, _WHEELS = np.arange(3), np.arange(4)  # `wheel_contact_forces`' index grids


class WheeledLeggedEnv(gym.Env):
    """A wheeled-legged quadruped tracking the reference trajectory of a scenario.

    ## Description
    An ANYmal-like robot with a torque-driven, non-steerable wheel at the end of each leg
    (`wl_envs.robot`) on the scenario's terrain (`wl_envs.terrain`), simulated by MuJoCo with a
    2.5 ms implicit-fast step. The task is to follow the scenario's reference
    (`wl_envs.trajectory.Trajectory`): by default its TO plan -- shipped for the registered
    scenarios, planned on first use and cached on disk for custom ones
    (`wl_envs.reference.resolve_reference`) -- or, when asked for, the provisional kinematic one
    (``reference="kinematic"``, flagged by ``reference.source == "kinematic"``).

    ## Action Space
    ``Box(-1, 1, (16,), float32)``, joints in the order of `wl_envs.robot.indices.JOINT_NAMES`
    (per leg LF, RF, LH, RH: HAA, HFE, KFE, WHEEL); values outside [-1, 1] are clipped.

    - ``action_mode="torque"`` (default): joint torques as fractions of the torque limits
      (80 N m legs, 40 N m wheels), applied for one 2.5 ms step: a 400 Hz control rate.
    - ``action_mode="pd"``: leg joint targets as offsets from the nominal posture
      (``pd_action_scale`` rad per unit) and wheel speed targets as fractions of the wheel speed
      limit, tracked by PD drives inside MuJoCo (`wl_envs.scene.PdGains`) for 8 physics steps:
      50 Hz.

    ## Actuators
    By default the drives are DC motors (`wl_envs.robot.actuators.dc_motor_envelopes` of
    ``robot``; IsaacLab's ANYdrive model): on every physics step each joint's torque is
    saturated to its torque–speed envelope at the joint's current speed. A leg drive gives its
    full 80 N m up to 2.5 rad/s, driving torque falling linearly to zero at the 7.5 rad/s no-load
    speed (``120 (1 - |q_dot| / 7.5)`` N m), and the full cap when braking; the wheels alike
    (40 N m cap, 60 N m stall, 40 rad/s). ``info["envelope_saturated"]`` is the fraction of the 16
    joints the envelope cut on the step (by more than 1e-9 N m; in ``"pd"`` mode: of joint-substeps
    whose drive force ended on an envelope bound tighter than its cap), ``info["envelope_saturated_total"]``
    the count since the reset. ``ideal_actuators=True`` gives the constant caps alone (±80 N m,
    ±40 N m at any speed: the robot before the envelope). The benchmark's ``actuator`` condition
    (`wl_envs.wrappers.Actuator`) adds delay, lag and strength on top.

    A NaN or infinite action, or one of the wrong shape, raises ``ValueError`` naming the
    offending entries; nothing non-finite ever reaches the simulator. A finite action of any
    size (1e300 included) is clipped like any other out-of-range action.

    ## Observation Space
    ``Box(-inf, inf, (60,), float32)`` (`wl_envs.observation`); `obs_slices` names the parts:
    ``height`` (1) base height over the terrain [m]; ``quat`` (4) base orientation (w, x, y, z);
    ``lin_vel`` (3) and ``ang_vel`` (3) base velocity in the base frame [m/s, rad/s];
    ``q_legs`` (12) and ``dq_legs`` (12) leg joint positions and velocities [rad, rad/s];
    ``wheel_speed`` (4) [rad/s]; ``preview`` (16): for 0, 0.1, 0.2, 0.3 s ahead, the desired
    base position relative to the measured one in the yaw-aligned frame (3) [m] and the yaw
    error (1) [rad]; ``ref_contact`` (4) the reference's contact flags now; ``phase`` (1)
    time / duration.

    ## Rewards
    The sum of the terms in `REWARD_TERMS`, each also in ``info`` (they add up to the reward
    exactly), with e_p the base's distance to the reference [m] and e_yaw its yaw error [rad]:
    ``reward_tracking_position = position_reward_weight exp(-(e_p / tracking_position_scale)^2)``
    (defaults 1.0, 0.1 m), ``reward_tracking_orientation = orientation_reward_weight
    exp(-(e_yaw / tracking_orientation_scale)^2)`` (0.5, 0.2 rad), ``reward_alive =
    alive_reward`` (0.1; 0 on the step that falls), ``reward_ctrl = -ctrl_cost_weight |a|^2``
    (1e-3).

    ## Starting State
    The reference's start pose at the nominal posture, at rest. With ``reset_noise_scale`` s > 0
    (Gymnasium's convention; drawn from ``self.np_random``, so ``reset(seed=...)`` fixes it):
    uniform noise in [-s, s] on the base x, y [m], the base yaw and every leg joint [rad],
    Gaussian noise of standard deviation s [m/s] on the base linear velocity; the base is then
    moved vertically so that its lowest wheel keeps the clearance over the terrain it had
    unperturbed (no wheel starts inside the ground). The benchmark uses s = 0.02.

    ## Episode End
    Terminated when the robot falls (base tilt > `max_tilt_rad`, 1 rad by default; base touching
    the terrain; or base more than `max_height_drop`, 0.3 m, below the reference) or the
    simulation diverges (non-finite state or MuJoCo's ``mjWARN_BADQACC``;
    ``info["diverged"]``). Truncated by ``TimeLimit`` at the end of the
    reference (``max_episode_steps`` = duration x control rate).

    Termination latches until ``reset``: a `step` after a terminated one (a fall or a
    divergence) does not step the physics; it returns the terminal observation again (all
    zeros after a divergence, whose state MuJoCo has reset), reward 0.0 (every reward term
    0.0), ``terminated=True``, ``truncated=False`` and the terminal step's info with
    ``is_success=False``, and warns once per episode (``gymnasium.logger.warn``). The action is
    still validated. A `step` before the first ``reset`` raises ``gymnasium.error.ResetNeeded``.

    The env itself never truncates: stepped past ``max_episode_steps`` without ``TimeLimit``
    (``env.unwrapped``, or a `WheeledLeggedEnv` built directly), it keeps simulating
    against the reference's last sample held (the goal pose, at rest; ``phase`` stays 1.0),
    reports ``is_success`` on every such step, and its `rollout_log` keeps growing.

    ``info``: ``tracking_error`` (distance of the base to the reference now [m]), ``is_success``
    (True on the last step if the robot did not fall and ended within `success_radius` of the
    goal), ``fell``, ``diverged`` (with ``divergence_warnings``, MuJoCo's counts, on that step),
    ``time`` [s], and the reward terms.

    ## Arguments
    ``scenario`` (a name from `wl_envs.scenarios.SCENARIOS` or a `Scenario`), ``action_mode``,
    ``robot`` (`RobotParams`), ``reference`` (``"to"``, the default, ``"relaxed"``,
    ``"kinematic"`` -- see `wl_envs.reference.REFERENCE_KINDS` -- or a `Trajectory` to track),
    ``pd_gains``, ``pd_action_scale``, ``sim_options``, ``reset_noise_scale``,
    ``ctrl_cost_weight``, ``tracking_position_scale`` [m], ``tracking_orientation_scale`` [rad],
    ``position_reward_weight``, ``orientation_reward_weight``, ``alive_reward`` (see Rewards),
    ``max_tilt_rad`` [rad], ``max_height_drop`` [m] (see Episode End), ``success_radius`` [m],
    ``log_contact_forces`` (record the wheels' contact forces in `rollout_log`; off by default,
    it costs ~10 us a step), ``render_mode`` ("rgb_array" or "human"), ``width``, ``height``,
    ``ideal_actuators`` (see Actuators), ``sim_terrain`` (a `Terrain` MuJoCo simulates in place
    of the scenario's, for a terrain mismatch: ``terrain``, the observation's ``height`` and the
    metric keep the scenario's, which the controllers plan on; default None: the scenario's), and
    keyword overrides of the scenario (``goal_xy``, ``gap_width``, ``step_height``, ``gait``, ...;
    see `wl_envs.scenarios.make_scenario`).

    ## Attributes for controllers
    ``model``, ``data`` (MuJoCo), ``robot`` (`RobotParams`), ``index`` (`MjIndex`),
    ``terrain`` (what the controllers plan on), ``sim_terrain`` (what MuJoCo simulates),
    ``scenario``, ``reference``, ``control_dt`` [s], ``rollout_log()``.

    ## Version History
    * v0: initial release.
    """

    metadata: ClassVar[dict] = {"render_modes": ["human", "rgb_array"], "render_fps": 50}

    def __init__(
        self,
        scenario: str | Scenario = "Drive",
        action_mode: str = "torque",
        robot: RobotParams | None = None,
        reference: str | Trajectory | None = "to",
        pd_gains: PdGains | None = None,
        pd_action_scale: float = 0.5,
        sim_options: SimOptions | None = None,
        reset_noise_scale: float = 0.0,
        ctrl_cost_weight: float = 1e-3,
        tracking_position_scale: float = 0.1,
        tracking_orientation_scale: float = 0.2,
        position_reward_weight: float = 1.0,
        orientation_reward_weight: float = 0.5,
        alive_reward: float = 0.1,
        max_tilt_rad: float = 1.0,
        max_height_drop: float = 0.3,
        success_radius: float = 0.2,
        log_contact_forces: bool = False,
        render_mode: str | None = None,
        width: int = 640,
        height: int = 480,
        sim_terrain: Terrain | None = None,
        ideal_actuators: bool = False,
        **scenario_overrides: Any,
    ):
        if action_mode not in ACTUATIONS:
            raise UnknownNameError("action_mode", action_mode, ACTUATIONS)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise UnknownNameError("render_mode", render_mode, self.metadata["render_modes"])
        if isinstance(scenario, Scenario):
            if scenario_overrides:
                raise ConfigError("pass scenario overrides with a scenario name, not with a Scenario instance")
        else:
            scenario = make_scenario(scenario, **scenario_overrides)
        self._init_kwargs = dict(
            scenario=scenario,
            action_mode=action_mode,
            robot=robot,
            reference=reference,
            pd_gains=pd_gains,
            pd_action_scale=pd_action_scale,
            sim_options=sim_options,
            reset_noise_scale=reset_noise_scale,
            ctrl_cost_weight=ctrl_cost_weight,
            tracking_position_scale=tracking_position_scale,
            tracking_orientation_scale=tracking_orientation_scale,
            position_reward_weight=position_reward_weight,
            orientation_reward_weight=orientation_reward_weight,
            alive_reward=alive_reward,
            max_tilt_rad=max_tilt_rad,
            max_height_drop=max_height_drop,
            success_radius=success_radius,
            log_contact_forces=log_contact_forces,
            render_mode=render_mode,
            width=width,
            height=height,
            sim_terrain=sim_terrain,
            ideal_actuators=ideal_actuators,
        )
        if sim_terrain is not None and not isinstance(sim_terrain, Terrain):
            raise ConfigError(f"sim_terrain must be a Terrain or None, got {type(sim_terrain).__name__}")
        self.scenario = scenario
        self.terrain = scenario.terrain
        self.sim_terrain = sim_terrain if sim_terrain is not None else scenario.terrain
        self.robot = robot or default_robot_params()
        self.action_mode = action_mode
        self.reference = resolve_reference(scenario, self.robot, "to" if reference is None else reference)
        self._init_kwargs["reference"] = self.reference  # a rebuilt copy tracks this one, never re-plans
        self.reset_noise_scale = float(reset_noise_scale)
        self.ctrl_cost_weight = float(ctrl_cost_weight)
        self._set_reward_and_termination(
            tracking_position_scale,
            tracking_orientation_scale,
            position_reward_weight,
            orientation_reward_weight,
            alive_reward,
            max_tilt_rad,
            max_height_drop,
        )
        self.success_radius = float(success_radius)
        self.log_contact_forces = bool(log_contact_forces)
        self.render_mode = render_mode
        self.width, self.height = int(width), int(height)

        self.model = build_scene(self.robot, self.sim_terrain, action_mode, pd_gains, sim_options)
        self.data = mujoco.MjData(self.model)
        self.index = MjIndex.from_model(self.model)
        self._wheel_of_geom = np.full(self.model.ngeom, -1)  # geom id -> wheel index, -1 elsewhere
        self._wheel_of_geom[self.index.wheel_geom] = np.arange(len(self.index.wheel_geom))
        rate = CONTROL_RATE_HZ[action_mode]
        self.frame_skip = max(1, round(1.0 / (rate * self.model.opt.timestep)))
        self.control_dt = self.frame_skip * self.model.opt.timestep
        self.metadata = {**self.metadata, "render_fps": round(1.0 / self.control_dt)}
        self.max_episode_steps = round(self.reference.duration / self.control_dt)

        nominal = np.zeros(16)
        for k, leg in enumerate(LEGS):
            nominal[4 * k : 4 * k + 3] = self.robot.nominal_leg_angles(leg)
        self.nominal_joint_pos = nominal
        if action_mode == "torque":
            self._ctrl_offset, self._ctrl_scale = np.zeros(16), self.robot.joint_torque_limits
        else:
            self._ctrl_offset = np.where(np.isin(np.arange(16), WHEEL_JOINT_SLOTS), 0.0, nominal)
            self._ctrl_scale = np.where(
                np.isin(np.arange(16), WHEEL_JOINT_SLOTS), self.robot.wheel_velocity_limit, pd_action_scale
            )
        # ctrl is written in actuator order; the action is in joint order
        identity = np.array_equal(self.index.actuator, np.arange(self.model.nu))
        self._actuator = slice(None) if identity else self.index.actuator  # a slice is cheaper to write

        self.ideal_actuators = bool(ideal_actuators)
        self.envelopes = None if self.ideal_actuators else dc_motor_envelopes(self.robot)
        if self.envelopes is not None:
            self._env_cap = self.envelopes.per_joint()[1]  # [N m], joint order: which bounds are tighter than a cap
            # the actuators' forcerange rows in joint order (pd mode saturates through them)
            self._forcerange = self.model.actuator_forcerange
            self._act_of_joint = self.index.actuator if not identity else np.arange(16)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(16,), dtype=np.float32)
        self._qpos_legs = self.index.qpos_joint[LEG_JOINT_SLOTS]
        self._warnings = tuple(self.data.warning[int(w)] for w in _DIVERGENCE_WARNINGS)  # live views
        self._renderer = None
        self._prepare_reference()
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(self._observation.size,), dtype=np.float32)
        self.obs_slices = self._observation.slices
        self._allocate_log()

    def _set_reward_and_termination(
        self, position_scale, orientation_scale, position_weight, orientation_weight, alive, max_tilt, max_drop
    ) -> None:
        """Check and keep the reward's and the fall test's parameters (see Rewards, Episode End)."""
        for name, value, low_ok in (
            ("tracking_position_scale", position_scale, False),
            ("tracking_orientation_scale", orientation_scale, False),
            ("position_reward_weight", position_weight, True),
            ("orientation_reward_weight", orientation_weight, True),
            ("alive_reward", alive, True),
            ("max_height_drop", max_drop, False),
        ):
            if not (math.isfinite(value) and (value >= 0 if low_ok else value > 0)):
                bound = ">= 0" if low_ok else "> 0"
                raise ConfigError(f"{name} must be a finite number {bound}, got {value!r}")
        if not (0 < max_tilt <= math.pi):
            raise ConfigError(f"max_tilt_rad must be in (0, pi] [rad], got {max_tilt!r}")
        self.tracking_position_scale = float(position_scale)
        self.tracking_orientation_scale = float(orientation_scale)
        self.position_reward_weight = float(position_weight)
        self.orientation_reward_weight = float(orientation_weight)
        self.alive_reward = float(alive)
        self.max_tilt_rad = float(max_tilt)
        self.max_height_drop = float(max_drop)
        self._cos_max_tilt = math.cos(self.max_tilt_rad)

    # -- reference at the control rate ----------------------------------------------------------
    def _prepare_reference(self) -> None:
        """The reference at every control step (and the preview past the end): base position
        and yaw for the reward, and the observation's encoder and decoder."""
        ref = self.reference
        preview_steps = [round(s / self.control_dt) for s in PREVIEW_S]
        n = self.max_episode_steps + int(preview_steps[-1]) + 1
        times = np.minimum(np.arange(n) * self.control_dt, ref.duration)
        self._ref_pos = np.stack([np.interp(times, ref.t, ref.base_pos[:, k]) for k in range(3)], -1)
        self._ref_pos_list = self._ref_pos.tolist()
        yaw = np.unwrap(ref.base_euler[:, 2])
        self._ref_yaw = np.interp(times, ref.t, yaw)
        idx = np.clip(np.floor(times / (ref.t[1] - ref.t[0]) + 1e-9).astype(int), 0, len(ref.t) - 1)
        self._observation = ObservationMap(
            self.model,
            self.index,
            self.terrain,
            self.control_dt,
            ref.duration,
            self.max_episode_steps,
            self._ref_pos,
            self._ref_yaw,
            ref.contact[idx],
        )
        self._goal = np.asarray(ref.base_pos[-1])

    def _allocate_log(self) -> None:
        # one row of qpos per control step; positions of bodies are recomputed when scored
        n = self.max_episode_steps + 1
        self._log_qpos = np.zeros((n, self.model.nq))
        self._log_force = np.zeros((n, 4, 3))
        self._log_joint = np.zeros((n, 2, 16))  # joint velocity [rad/s] and actuator torque [N m]
        self._log_len = 0

    # -- gymnasium API -------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        ref = self.reference
        d.qpos[self.index.qpos_root : self.index.qpos_root + 3] = ref.base_pos[0]
        d.qpos[self.index.qpos_root + 3 : self.index.qpos_root + 7] = euler_to_quat(ref.base_euler[0])
        d.qpos[self.index.qpos_joint] = self.nominal_joint_pos
        if self.reset_noise_scale > 0:
            self._perturb_initial_state(self.reset_noise_scale)
        d.ctrl[:] = 0.0
        if self.action_mode == "pd":
            d.ctrl[self._actuator] = self._ctrl_offset
        mujoco.mj_forward(m, d)
        self._step_count = 0
        self._envelope_cut_total = 0
        self._fell = False
        self._diverged = False
        self._log_len = 0
        self._record()
        if self.render_mode == "human":
            self.render()
        return self._get_obs(), {"time": 0.0, "tracking_error": self._tracking_error()}

    def _wheel_clearance(self) -> float:
        """Lowest wheel's height over the simulated terrain below it [m] (kinematics of `data`)."""
        mujoco.mj_kinematics(self.model, self.data)
        terrain = getattr(self, "sim_terrain", self.terrain)
        centres = self.data.xpos[self.index.wheel_body]
        ground = np.asarray(terrain.height(centres[:, 0], centres[:, 1]), dtype=float)
        return float(np.min(centres[:, 2] - self.robot.wheel_radius - ground))

    def _perturb_initial_state(self, s: float) -> None:
        """The reset noise of size `s` (see Starting State), the robot then lowered or raised so
        that its lowest wheel keeps the clearance it had at the unperturbed start."""
        d, r, rv = self.data, self.index.qpos_root, self.index.qvel_root
        before = self._wheel_clearance()
        rng = self.np_random
        dx, dy, dyaw = rng.uniform(-s, s, 3)
        d.qpos[r : r + 2] += (dx, dy)
        euler = quat_to_euler(d.qpos[r + 3 : r + 7][None])[0]
        d.qpos[r + 3 : r + 7] = euler_to_quat(euler + np.array([0.0, 0.0, dyaw]))
        d.qpos[self._qpos_legs] += rng.uniform(-s, s, 12)
        d.qvel[rv : rv + 3] += s * rng.standard_normal(3)
        d.qpos[r + 2] += before - self._wheel_clearance()

    def step(self, action):
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (16,):
            raise ValueError(
                f"action must have shape (16,) (joint order of wl_envs.robot.indices.JOINT_NAMES), got {a.shape}"
            )
        # |a| by math.hypot: cheaper than a @ a on 16 entries, and it scales instead of overflowing
        norm = math.hypot(*a.tolist())
        if not norm <= 1.0:  # only then can an entry lie outside [-1, 1] (or be NaN)
            if not math.isfinite(norm):
                bad = np.flatnonzero(~np.isfinite(a))
                if len(bad):
                    raise ValueError(
                        f"action has non-finite entries at {bad.tolist()} ({a[bad].tolist()}); "
                        "actions must be finite numbers (values outside [-1, 1] are clipped)"
                    )
            a = a.clip(-1.0, 1.0)
            norm = math.hypot(*a.tolist())
        aa = norm * norm
        try:
            ended = self._fell or self._diverged
        except AttributeError:
            raise gym.error.ResetNeeded("call reset() before step()") from None
        if ended:
            return self._terminated_step()
        m, d = self.model, self.data
        command = self._ctrl_offset + self._ctrl_scale * a
        w_pos, w_vel, w_acc = self._warnings
        warnings_before = w_pos.number + w_vel.number + w_acc.number
        if self.envelopes is None:
            d.ctrl[self._actuator] = command
            mujoco.mj_step(m, d, nstep=self.frame_skip)
            cut = 0
        elif self.action_mode == "torque":
            cut = 0
            for _ in range(self.frame_skip):  # one physics step at the default timestep
                low, high = self._envelope_limits()
                torque = np.minimum(np.maximum(command, low), high)
                cut += int(np.count_nonzero(np.abs(torque - command) > 1e-9))
                d.ctrl[self._actuator] = torque
                mujoco.mj_step(m, d)
            cut = cut / self.frame_skip if self.frame_skip > 1 else cut
        else:
            d.ctrl[self._actuator] = command
            cut = 0
            for _ in range(self.frame_skip):
                low, high = self._envelope_limits()
                self._forcerange[self._act_of_joint, 0] = low
                self._forcerange[self._act_of_joint, 1] = high
                mujoco.mj_step(m, d)
                force = d.actuator_force[self._act_of_joint]
                at_low = (low > -self._env_cap) & (force <= low + 1e-9)
                at_high = (high < self._env_cap) & (force >= high - 1e-9)
                cut += int(np.count_nonzero(at_low | at_high))
            cut = cut / self.frame_skip
        self._envelope_cut_total += cut
        self._step_count += 1
        # MuJoCo resets a diverged simulation inside mj_step and counts mjWARN_BADQPOS/BADQVEL/BADQACC
        if w_pos.number + w_vel.number + w_acc.number != warnings_before:
            return self._diverged_step()
        qpos = d.qpos

        k = self._ref_k()
        r = self.index.qpos_root
        x, y, zb, qw, qx, qy, qz = qpos[r : r + 7].tolist()
        yaw = math.atan2(2 * (qw * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))
        rx, ry, rz = self._ref_pos_list[k]
        e_pos = math.sqrt((x - rx) ** 2 + (y - ry) ** 2 + (zb - rz) ** 2)
        e_yaw = (self._ref_yaw[k] - yaw + math.pi) % (2 * math.pi) - math.pi
        fell = self._check_fall(zb - rz, 1 - 2 * (qx * qx + qy * qy))
        self._fell = fell
        self._record()
        terms = {
            "reward_tracking_position": self.position_reward_weight
            * math.exp(-((e_pos / self.tracking_position_scale) ** 2)),
            "reward_tracking_orientation": self.orientation_reward_weight
            * math.exp(-((e_yaw / self.tracking_orientation_scale) ** 2)),
            "reward_alive": 0.0 if fell else self.alive_reward,
            "reward_ctrl": -self.ctrl_cost_weight * aa,
        }
        reward = 0.0
        for value in terms.values():
            reward += value
        success = False
        if self._step_count >= self.max_episode_steps and not fell:
            gx, gy, gz = self._goal
            success = (x - gx) ** 2 + (y - gy) ** 2 + (zb - gz) ** 2 <= self.success_radius**2
        info = {
            "time": self._step_count * self.control_dt,
            "tracking_error": e_pos,
            "is_success": success,
            "fell": fell,
            "diverged": False,
            "envelope_saturated": cut / 16,
            "envelope_saturated_total": self._envelope_cut_total,
            **terms,
        }
        if self.render_mode == "human":
            self.render()
        obs = self._get_obs()
        if fell:
            self._terminal = [obs.copy(), dict(info), False]  # (observation, info, warned) until reset
        return obs, reward, fell, False, info

    def _envelope_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """(lowest, highest) torque [N m] of the 16 drives at the joints' current speeds (joint order)."""
        return self.envelopes.limits(self.data.qvel[self.index.qvel_joint])

    def _terminated_step(self):
        """A step after termination: the terminal observation again, reward 0, no physics."""
        obs, info, warned = self._terminal
        if not warned:
            gym.logger.warn(
                "step() called after the episode terminated (terminated=True); the env stays terminated, "
                "without stepping the physics, until reset()"
            )
            self._terminal[2] = True
        info = {**info, "is_success": False, **dict.fromkeys(REWARD_TERMS, 0.0)}
        if "divergence_warnings" in info:
            info["divergence_warnings"] = dict(info["divergence_warnings"])
        return obs.copy(), 0.0, True, False, info

    def _diverged_step(self):
        """End the episode on a diverged simulation without handing back a non-finite state."""
        self._diverged = True
        warnings = {w.name: self.data.warning[int(w)].number for w in _DIVERGENCE_WARNINGS}
        mujoco.mj_resetData(self.model, self.data)
        mujoco.mj_forward(self.model, self.data)
        info = {
            "time": self._step_count * self.control_dt,
            "tracking_error": float("nan"),
            "is_success": False,
            "fell": False,
            "diverged": True,
            "divergence_warnings": warnings,
            **dict.fromkeys(REWARD_TERMS, 0.0),
        }
        zeros = np.zeros(self.observation_space.shape, dtype=np.float32)
        self._terminal = [zeros.copy(), {**info, "divergence_warnings": dict(warnings)}, False]
        return zeros, 0.0, True, False, info

    # -- state ---------------------------------------------------------------------------------
    def _base_pos(self) -> np.ndarray:
        r = self.index.qpos_root
        return self.data.qpos[r : r + 3]

    def _ref_k(self) -> int:
        return self._step_count if self._step_count < self.max_episode_steps else self.max_episode_steps

    def _tracking_error(self) -> float:
        diff = self._base_pos() - self._ref_pos[self._ref_k()]
        return math.sqrt(float(diff @ diff))

    def _check_fall(self, height_error: float, up_z: float) -> bool:
        """A fall: tilt over `max_tilt_rad`, the base `max_height_drop` [m] below the reference,
        or the base on the ground.

        `up_z` is the z component of the base's z axis. The base box can only reach the ground
        when it is 0.2 m or more below its reference, so contacts are searched only then.
        """
        if up_z < self._cos_max_tilt or height_error < -self.max_height_drop:
            return True
        d = self.data
        if height_error < -_GROUND_SEARCH_DROP and d.ncon:
            return bool((d.contact.geom[: d.ncon] == self.index.base_geom).any())
        return False

    def _record(self) -> None:
        k = self._log_len
        if k == len(self._log_qpos):  # stepped past the reference's end without a TimeLimit: grow
            self._log_qpos = np.concatenate([self._log_qpos, np.zeros_like(self._log_qpos)])
            self._log_force = np.concatenate([self._log_force, np.zeros_like(self._log_force)])
            self._log_joint = np.concatenate([self._log_joint, np.zeros_like(self._log_joint)])
        self._log_qpos[k] = self.data.qpos
        dofs = self.index.qvel_joint
        self._log_joint[k, 0] = self.data.qvel[dofs]
        self._log_joint[k, 1] = self.data.qfrc_actuator[dofs]
        if self.log_contact_forces:
            self._log_force[k] = self.wheel_contact_forces()
        self._log_len = k + 1

    def wheel_contact_forces(self) -> np.ndarray:
        """Contact force of the terrain on each wheel, world frame [N]. Shape (4, 3)."""
        d = self.data
        n = d.ncon
        if not n:
            return np.zeros((4, 3))
        con = d.contact
        wheel = self._wheel_of_geom[con.geom[:n]]  # (ncon, 2): wheel index or -1
        address = con.efc_address[:n]
        # elliptic cones (`wl_envs.scene`): a contact's force in its own frame is its first three
        # constraint forces (what mj_contactForce copies); the frame's rows are its axes in the
        # world, and the force acts on geom[1]
        local = d.efc_force[np.maximum(address, 0)[:, None] + _XYZ]
        world = (local[:, None, :] @ con.frame[:n].reshape(n, 3, 3))[:, 0]
        # each contact's sign on each wheel: +1 on geom[1]'s, -1 on geom[0]'s
        sign = (wheel[:, 1, None] == _WHEELS).astype(float) - (wheel[:, 0, None] == _WHEELS)
        sign[address < 0] = 0.0  # a contact outside the constraints carries nothing
        return sign.T @ world

    def _get_obs(self) -> np.ndarray:
        """The observation now (`wl_envs.observation.ObservationMap.encode`)."""
        return self._observation.encode(self.data, self._ref_k())

    def decode_observation(self, obs: np.ndarray) -> tuple[int, np.ndarray, np.ndarray]:
        """The control step and MuJoCo state an observation encodes: ``(k, qpos, qvel)``
        (`wl_envs.observation.ObservationMap.decode`: exact up to float32 rounding; wheel
        angles come back as zero)."""
        return self._observation.decode(obs)

    # -- scoring -------------------------------------------------------------------------------
    def rollout_log(self) -> RolloutLog:
        """The measured motion since the last reset, one row per control step."""
        n = self._log_len
        qpos = self._log_qpos[:n]
        r = self.index.qpos_root
        scratch = mujoco.MjData(self.model)
        wheels = np.empty((n, 4, 3))
        for k in range(n):
            scratch.qpos[:] = qpos[k]
            mujoco.mj_kinematics(self.model, scratch)
            wheels[k] = scratch.xpos[self.index.wheel_body]
        return RolloutLog(
            t=np.arange(n) * self.control_dt,
            base_pos=qpos[:, r : r + 3].copy(),
            base_euler=quat_to_euler(qpos[:, r + 3 : r + 7]),
            wheel_centre=wheels,
            wheel_force=self._log_force[:n].copy(),
            joint_vel=self._log_joint[:n, 0].copy(),
            joint_torque=self._log_joint[:n, 1].copy(),
        )

    def actuation_metrics(self) -> ActuationMetrics:
        """Joint speeds, torque-envelope use, power, energy and cost of transport of the episode so
        far (`wl_envs.metrics.actuation_metrics`, against the DC-motor envelopes of `robot` and the
        simulated model's total mass)."""
        mass = float(mujoco.mj_getTotalmass(self.model))
        return actuation_metrics(self.rollout_log(), dc_motor_envelopes(self.robot), mass)

    def tracking_errors(self) -> TrackingErrors:
        """The shared metric (`wl_envs.metrics.tracking_errors`) of the episode so far, scored over
        the reference's whole duration: an unfinished episode holds its last measured state (so
        after one step it reads the distance to the whole reference, not to its start; `coverage`
        says how much was measured)."""
        return tracking_errors(self.reference, self.rollout_log(), self.terrain, self.robot.wheel_radius)

    # -- rendering -----------------------------------------------------------------------------
    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' to make()")
            return None
        if self._renderer is None:
            from gymnasium.envs.mujoco.mujoco_rendering import MujocoRenderer

            self._renderer = MujocoRenderer(
                self.model, self.data, None, self.width, self.height, camera_name="track", visual_options={}
            )
        return self._renderer.render(self.render_mode)

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    # -- pickling --------------------------------------------------------------------------------
    # the runtime attributes of an episode; the rest is rebuilt from the constructor's arguments
    _RUNTIME = (
        "_step_count",
        "_fell",
        "_diverged",
        "_terminal",
        "_log_qpos",
        "_log_force",
        "_log_joint",
        "_log_len",
        "_envelope_cut_total",
    )

    def __getstate__(self):
        """The constructor's arguments, the whole `MjData` (every input of ``mj_step``: state,
        ``qacc_warmstart``, ``ctrl``, ``act``, ``qfrc_applied``, ``xfrc_applied``, mocap, userdata,
        plugin state, time, warning counters, and the derived quantities, contacts included) with
        the `MjModel` it carries (so a model edited in place, e.g. by `TerrainFriction`, comes along),
        the episode's runtime attributes and the generator: a copy steps bit-identically."""
        # copies, so that even a shallow copy.copy gets a simulation of its own
        runtime = copy.deepcopy({k: getattr(self, k) for k in self._RUNTIME if hasattr(self, k)})
        rng = self._np_random.bit_generator.state if self._np_random is not None else None
        return {
            "kwargs": self._init_kwargs,
            "data": copy.deepcopy(self.data),
            "runtime": runtime,
            "rng": rng,
            "rng_seed": self._np_random_seed,
        }

    def __setstate__(self, state):
        self.__init__(**state["kwargs"])
        data = state["data"]  # a copy of MjData carries a copy of its MjModel
        if data.model.nq != self.model.nq or data.model.nu != self.model.nu:
            raise ConfigError("the pickled simulation does not match the env rebuilt from its arguments")
        self.model, self.data = data.model, data
        self._warnings = tuple(self.data.warning[int(w)] for w in _DIVERGENCE_WARNINGS)  # live views
        if self.envelopes is not None:
            self._forcerange = self.model.actuator_forcerange  # the copied model's rows
        for k, v in state["runtime"].items():
            setattr(self, k, v)
        if state["rng"] is not None:
            self._np_random = np.random.Generator(np.random.PCG64())
            self._np_random.bit_generator.state = state["rng"]
            self._np_random_seed = state["rng_seed"]
