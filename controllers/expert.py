"""The expert: TO reference (the env's: shipped, cached or planned on demand,
`wl_envs.reference.resolve_reference`) -> IK -> feedback MPC -> WBC, behind the same policy
interface as the baselines (`controllers.policy`).

At every MPC update (20 Hz by default) the MPC re-plans the base motion and contact forces over
its horizon from the measured state; at every 400 Hz tick the WBC tracks the MPC's predicted base
state x*(t) and the force policy ``u*(t) + K(t)(x - x*(t))`` evaluated at the measured state,
with the swing wheels, posture and wheel spin from the reference's IK. Until the first MPC
solution exists, or if the MPC never succeeded, the WBC tracks the reference directly.

With the wheel-aware MPC (``MpcConfig(model="wheels")``) the MPC's state also holds the wheels'
measured contact points (forward kinematics at the measured posture, on the reference's terrain
normals), the base's angular-acceleration target takes its lever arms from them, and the wheel-spin
targets of the stance wheels follow the MPC's rolling speeds (with their feedback) instead of
the IK's.

With a `controllers.replanning.ReplanConfig` (off by default) the expert also re-plans its TO from
the measured state when the base is farther than a threshold from its reference, and tracks the
new plan from then on (`controllers.replanning`; the simulation is paused while the TO solves).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from controllers.mpc import FeedbackMpc, MpcConfig
from controllers.policy import WbcPolicy
from controllers.qp_terms import cross3
from controllers.reference import ControlReference
from controllers.replanning import ReplanConfig, Replanner, splice
from controllers.wbc import WbcConfig, WbcTarget
from planners.ik import JointTrajectory, solve_ik_samples
from wl_envs.robot.control_model import ControlModel
from wl_envs.robot.indices import WHEEL_JOINT_SLOTS
from wl_envs.rotations import euler_to_matrix
from wl_envs.trajectory import Trajectory

_IK_KEYS = ("base_pos", "base_vel", "base_euler", "base_euler_rate", "wheel_pos", "wheel_vel", "contact")


class ExpertPolicy(WbcPolicy):
    """``ExpertPolicy(env).predict(obs) -> (action, None)``; the MPC is `self.mpc`."""

    name = "expert"

    def __init__(
        self,
        env,
        mpc_config: MpcConfig | None = None,
        wbc_config: WbcConfig | None = None,
        reference: Trajectory | None = None,
        model: ControlModel | None = None,
        replan_config: ReplanConfig | None = None,
    ):
        super().__init__(env, wbc_config, reference, model)
        # the MPC believes what the IK and the WBC believe (`self.control_model`)
        self.mpc = FeedbackMpc(self.control_model, self.reference, mpc_config)
        if self.friction_estimate is not None:
            self.mpc.set_friction(self.friction_estimate.used)
        self.update_every = max(1, round(1.0 / (self.mpc.config.update_rate_hz * self.env.control_dt)))
        self.predictions: list = []  # (t0, x*) of every update, for plots (thesis Fig. 3.3)
        # re-planning (off by default): the TO re-solved from the measured state when far from the plan
        self.replanner = (
            Replanner(self.trajectory, self.env.scenario, self.control_model, replan_config)
            if replan_config is not None
            else None
        )
        self._initial = (self.trajectory, self.joints, self.reference)
        self._gravity = self.control_model.gravity_W  # [m/s^2], world frame

    def set_friction(self, mu: float) -> None:
        super().set_friction(mu)
        if hasattr(self, "mpc"):
            self.mpc.set_friction(mu)

    def reset(self) -> None:
        super().reset()
        if hasattr(self, "mpc"):
            self.mpc.reset()
            self.predictions = []
        if getattr(self, "replanner", None) is not None:
            self.replanner.reset()
            self._use(*self._initial)
        self._next_update = 0

    def _use(self, trajectory: Trajectory, joints: JointTrajectory, reference: ControlReference) -> None:
        """Track another reference from now on (the MPC's too)."""
        self.trajectory, self.joints, self.reference = trajectory, joints, reference
        self.mpc.reference = reference

    def _replan(self, t: float, x: np.ndarray, points: np.ndarray) -> None:
        """Re-plan at `t` from the measured state and track the new plan from `t` on (the joints
        of the IK from `t` on, the old ones before)."""
        result = self.replanner(t, x[:12], points)
        if result is None:
            return
        trajectory = splice(self.trajectory, result.trajectory, t)
        later = trajectory.t >= t - 1e-9
        params, terrain = self.control_model.params, self.env.terrain
        samples = {k: getattr(trajectory, k)[later] for k in _IK_KEYS}
        future = solve_ik_samples(trajectory.t[later], samples, params, terrain)
        old = self.joints
        joints = JointTrajectory(
            trajectory.t,
            np.concatenate([old.q[~later], future.q]),
            np.concatenate([old.dq[~later], future.dq]),
            np.concatenate([old.residual[~later], future.residual]),
        )
        reference = ControlReference.from_trajectory(trajectory, joints, terrain, params, self.env.control_dt)
        self._use(trajectory, joints, reference)

    def target(self, k: int, q: np.ndarray, v: np.ndarray) -> WbcTarget:
        ref = self.reference.target(k)
        t = k * self.env.control_dt
        x = FeedbackMpc.state_from_pinocchio(self.robot, q, v)
        mpc = self.mpc
        i = self.reference.index(t)
        if mpc.wheels:  # the wheel-aware MPC starts from where the wheels are
            measured_points = self.robot.wheel_centres(q) - mpc.wheel_radius * self.reference.normal[i]
            x = np.concatenate([x, measured_points.reshape(-1)])
        # on the grid of every `update_every`-th tick, also when called less often than every tick
        # (the pd teacher calls every eighth: the MPC then still updates at its rate on average)
        if mpc.plan is None or k >= self._next_update:
            self._next_update = (k // self.update_every + 1) * self.update_every
            if self.replanner is not None:
                points = self.robot.wheel_centres(q) - mpc.wheel_radius * self.reference.normal[i]
                if self.replanner.due(t, float(np.linalg.norm(x[0:2] - self.reference.base_pos[i, 0:2]))):
                    self._replan(t, x, points)
                    ref = self.reference.target(k)
            if mpc.update(t, x):
                self.predictions.append((t, mpc.plan.x.copy()))
        plan = mpc.plan
        if plan is None:
            return ref
        xs = plan.state(t)
        force = plan.policy(t, x).reshape(4, 3)
        force[~np.asarray(ref.contact, bool)] = 0.0
        R = pin.Quaternion(q[6], q[3], q[4], q[5]).toRotationMatrix()
        com = q[0:3] + R @ mpc.com_B
        joint_vel = ref.joint_vel
        if mpc.wheels:
            points = measured_points
        else:
            points = self.reference.wheel_centre[i] - mpc.wheel_radius * self.reference.normal[i]
        if mpc.wheels and mpc.config.track_rolling:
            # the planned rolling speeds (with their feedback) as wheel-spin targets: a wheel
            # spinning at w about its axis (+y of its leg) rolls forward at w r
            ref_rate = np.sum(
                self.reference.wheel_centre_vel[i]
                * mpc.rolling_directions(self.reference.base_R[i], self.reference.normal[i]),
                axis=-1,
            )
            change = (plan.rolling(t, x) - ref_rate) / mpc.wheel_radius
            joint_vel = ref.joint_vel.copy()
            joint_vel[WHEEL_JOINT_SLOTS] += np.where(np.asarray(ref.contact, bool), change, 0.0)
        moment = cross3(points - com, force).sum(axis=0)
        I_W = R @ mpc.inertia_B @ R.T
        return WbcTarget(
            base_pos=xs[0:3],
            base_vel=xs[6:9],
            base_acc=force.sum(axis=0) / mpc.mass + self._gravity,
            base_R=euler_to_matrix(xs[3:6]),
            base_omega=xs[9:12],
            base_alpha=np.linalg.solve(I_W, moment),
            wheel_centre=ref.wheel_centre,
            wheel_centre_vel=ref.wheel_centre_vel,
            wheel_centre_acc=ref.wheel_centre_acc,
            wheel_force=force,
            contact=ref.contact,
            joint_pos=ref.joint_pos,
            joint_vel=joint_vel,
            joint_acc=ref.joint_acc,
        )

    def info(self) -> dict:
        out = super().info()
        st = self.mpc.stats
        solve = np.asarray(st.solve_times_s) * 1e3
        out.update(
            {
                "mpc_updates": st.updates,
                "mpc_failures": st.failures,
                "mpc_late": st.late,
                "mpc_solve_ms_median": float(np.median(solve)) if len(solve) else float("nan"),
                "mpc_solve_ms_p99": float(np.percentile(solve, 99)) if len(solve) else float("nan"),
                "mpc_iterations_median": float(np.median(st.iterations)) if st.iterations else float("nan"),
            }
        )
        if self.replanner is not None:
            out.update(self.replanner.info())
        return out


def replanning_expert(env) -> ExpertPolicy:
    """The wheel-aware expert that re-plans its TO when far from it (`ReplanConfig`'s defaults):
    ``wl-bench --controllers expert_replan=controllers.expert:replanning_expert``."""
    return ExpertPolicy(env, mpc_config=MpcConfig(model="wheels"), replan_config=ReplanConfig())
