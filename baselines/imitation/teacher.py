"""The expert as a teacher in the env's ``pd`` action mode (50 Hz joint targets and wheel speeds).

The expert (`controllers.expert.ExpertPolicy`) computes 400 Hz torques. A learner in torque mode
must reproduce high-gain feedback on millimetre deviations (measured: behaviour cloning there
falls within 0.35 s, `baselines.imitation`); the pd mode puts that feedback into the joint drives
and leaves the learner the slower part. The teacher turns the expert's answer to an observation
-- its torques tau and the accelerations qdd its whole-body QP planned -- into the pd action
that delivers them, with the drive gains (`wl_envs.scene.PdGains`) and the 20 ms the action is
held:

- leg joint j (``anchor="measured"``, the default): the target at which the PD drive gives tau_j
  where the joint is expected to be `anchor_s` later,
  ``q + dq h + qdd h^2 / 2 + (tau + kd (dq + qdd h)) / kp`` with h = `anchor_s` -- the expert's
  torque, its feedback included; or (``anchor="reference"``) about the IK reference joint
  trajectory, ``q_ref + (tau + kd dq_ref) / kp``: the expert's torque plus the drive's own PD
  toward the reference;
- wheel j: the speed the expert's acceleration leads to, ``dq + qdd L`` (`wheel_lead`: the wheel
  drive integrates the speed error, and L makes that turn its force as the expert's
  acceleration needs).

The expert is built for a torque-mode twin of the env (same scenario, robot, reference and
terrain) and is fed the pd env's observations, once every 20 ms: it runs its MPC and WBC on
each, as it would at 400 Hz on every eighth tick.

Measured (nominal, seeds 0 and 1, mean base error [mm]; the expert in torque mode on the table's
10 seeds in brackets): measured anchor: Drive 2.0-2.1 (2.1), TrotForward 4.7-5.1 (6.8), TrotCurve
4.5 (5.7), PaceForward 15.4-15.5 (16.5), OverlapWalkCurve 4.2-4.3 (4.7), Gap 22.4-22.7 (17.3),
Stairs 6.9-8.8 (8.1); reference anchor: 7.3-9.4, 5.2-5.7, 5.5-6.1, 6.1-6.6, 8.9-11.7, and on the
Gap (falls) and the Stairs (96-165 mm) it fails: better on the pace only. Before two fixes -- `wheel_lead`
(it was one control period) and the MPC's 20 Hz kept under 50 Hz calls (`ExpertPolicy` updates
on its grid; an every-20th-call rule gave 10 Hz) -- the Gap ended 0.41 m off its reference.
"""

from __future__ import annotations

import numpy as np

from controllers.policy import unwrap_env
from wl_envs.errors import ConfigError, UnknownNameError
from wl_envs.robot.indices import WHEEL_JOINT_SLOTS
from wl_envs.scene import PdGains


def wheel_lead(gains: PdGains, control_dt: float) -> float:
    """How far ahead [s] the wheel speed command leads the expert's wheel acceleration.

    The wheel drive's force is ``kp (a - q) - kv dq``, ``a`` integrating the command. Held for
    ``dt`` while the wheel accelerates at qdd, a command ``dq + L qdd`` changes the force by
    ``(kp (L - dt / 2) - kv) qdd dt``: with ``L = kv / kp + dt / 2`` the integral's growth makes up
    for the damping's, and the force the acceleration took is kept instead of eroded. Measured on
    Drive (seeds 0, 1), mean base error: 14 mm with L = dt (20 ms), 3.0 mm with 50 ms, 2.0 mm with
    this (0.11 s) and with 0.2 s; the expert in torque mode: 2.1 mm."""
    return gains.wheel_kd / gains.wheel_kp + 0.5 * control_dt


ANCHORS = ("measured", "reference")


class PdTeacher:
    """``PdTeacher(env).predict(obs) -> (pd action, None)`` for a ``pd``-mode env; ``reset()``."""

    def __init__(
        self,
        env,
        anchor_s: float = 0.01,
        wheel_lead_s: float | None = None,
        expert_factory=None,
        anchor: str = "measured",
    ):
        """`anchor_s`: h above [s]; `wheel_lead_s`: the wheels' lead on the expert's acceleration [s]
        (default `wheel_lead`: the drive's kv / kp plus half the control period); `anchor`: the
        leg targets about the measured joints (``"measured"``) or about the IK reference
        (``"reference"``, see the module docstring)."""
        if anchor not in ANCHORS:
            raise UnknownNameError("anchor", anchor, ANCHORS)
        from controllers.expert import ExpertPolicy
        from wl_envs.env import WheeledLeggedEnv

        base = unwrap_env(env)
        if base.action_mode != "pd":
            raise ConfigError(f"PdTeacher labels a 'pd'-mode env, got action_mode={base.action_mode!r}")
        self.env, self.anchor_s, self.anchor = base, float(anchor_s), anchor
        self.twin = WheeledLeggedEnv(**(base._init_kwargs | {"action_mode": "torque", "render_mode": None}))
        self.expert = (expert_factory or ExpertPolicy)(self.twin)
        # the torques applied are the pd law's, not the expert's, and it is called every 20 ms:
        # its slip detector goes by the contact schedule alone, whatever the forces it commanded
        self.expert.contact_force = None
        if self.expert.friction_estimate is not None:
            self.expert.friction_estimate.opposition = None
        self.expert.delay_estimate = None  # the pd law acts on its own clock: no loop delay to find
        self.expert.lookahead = self.expert.fixed_lookahead
        self.gains = base._init_kwargs["pd_gains"] or PdGains()
        self.wheel_lead_s = wheel_lead(self.gains, base.control_dt) if wheel_lead_s is None else float(wheel_lead_s)
        self.wheel = np.isin(np.arange(16), WHEEL_JOINT_SLOTS)
        self.offset, self.scale = base._ctrl_offset, base._ctrl_scale
        self.v_joint = self.expert.wbc.v_joint
        self._last = self.offset.copy()  # the nominal posture, at rest

    @property
    def mpc(self):
        """The expert's MPC (its plan is what a recorded dataset's infos summarize)."""
        return self.expert.mpc

    def reset(self) -> None:
        self.expert.reset()
        self._last = self.offset.copy()

    def command(self, obs) -> np.ndarray:
        """The joint targets [rad] (legs) and wheel speeds [rad/s] answering `obs` (16,)."""
        k, qpos, qvel = self.env.decode_observation(np.asarray(obs))
        self.expert.predict(obs)
        out = self.expert.last_output
        if out.qdd is None:  # a failed WBC tick: the expert holds its last torques; hold the last command
            return self._last
        idx = self.env.index
        q, dq = qpos[idx.qpos_joint], qvel[idx.qvel_joint]
        qdd = out.qdd[self.v_joint]
        h, g = self.anchor_s, self.gains
        if self.anchor == "reference":
            ref = self.expert.reference
            j = min(round((k * self.env.control_dt + h) / ref.dt), len(ref.joint_pos) - 1)
            leg = ref.joint_pos[j] + (out.tau + g.kd * ref.joint_vel[j]) / g.kp
        else:
            leg = q + dq * h + 0.5 * qdd * h * h + (out.tau + g.kd * (dq + qdd * h)) / g.kp
        wheel = dq + qdd * self.wheel_lead_s
        self._last = np.where(self.wheel, wheel, leg)
        return self._last

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        if episode_start is not None and bool(np.any(episode_start)):
            self.reset()
        action = (self.command(observation) - self.offset) / self.scale
        return np.clip(action, -1.0, 1.0).astype(np.float32), state

    def info(self) -> dict:
        return self.expert.info()
