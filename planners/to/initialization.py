"""Initial guesses of the TO (thesis §2.2.3, §3.1.2): the gait's contact schedule placed on the
scenario's path (`wl_envs.reference`), or any Trajectory, sampled at the NLP's node times.

The heuristic ("smart") initialization per gait is the provisional kinematic reference of the
scenario: wheels at their nominal offsets under a minimum-jerk base path, 10 cm swings where
the gait (drive, trot, pace, overlap walk) or the terrain (gap jump: front pair then hind pair
over the gap; stair: one wheel at a time, LF, RF, LH, RH, 0.3 s swings as in the thesis) puts
them, and the weight shared by the wheels in contact. Swing phases are at least 0.2 s, enough
for a 10 cm swing height.
"""

from __future__ import annotations

import numpy as np

from wl_envs.constants import GRAVITY_W
from wl_envs.gaits import ContactSchedule
from wl_envs.reference import contact_schedule, kinematic_reference
from wl_envs.robot.params import RobotParams
from wl_envs.scenarios import Scenario
from wl_envs.trajectory import Trajectory


def _interp(t_src, values, times):
    flat = values.reshape(len(t_src), -1)
    out = np.stack([np.interp(times, t_src, flat[:, k]) for k in range(flat.shape[1])], -1)
    return out.reshape(len(times), *values.shape[1:])


class TrajectoryGuess:
    """Samples a Trajectory at the node times of the NLP, as `NlpFormulation` asks for them."""

    def __init__(self, trajectory: Trajectory, schedule: ContactSchedule, mass: float):
        self.traj, self.schedule, self.mass = trajectory, schedule, mass

    def base_samples(self, times):
        tr = self.traj
        return tuple(
            _interp(tr.t, getattr(tr, k), times) for k in ("base_pos", "base_vel", "base_euler", "base_euler_rate")
        )

    def wheel_samples(self, i, times):
        tr = self.traj
        return _interp(tr.t, tr.wheel_pos[:, i], times), _interp(tr.t, tr.wheel_vel[:, i], times)

    def force_samples(self, i, times):
        """The weight m (a + g) shared by the wheels the schedule puts in contact (this one included)."""
        acc = _interp(self.traj.t, np.gradient(self.traj.base_vel, self.traj.t, axis=0), times)
        contact = self.schedule.contact(times)
        contact[:, i] = True
        force = self.mass * (acc - GRAVITY_W) / contact.sum(axis=1, keepdims=True)
        return force, np.gradient(force, times, axis=0) if len(times) > 1 else np.zeros_like(force)


def heuristic_guess(
    scenario: Scenario, robot: RobotParams, mass: float, schedule: ContactSchedule | None = None
) -> tuple[TrajectoryGuess, ContactSchedule]:
    """The gait's smart initialization (see the module docstring); with `schedule`, the NLP laid
    out on that one instead (a pinned-schedule family's, `baselines.warmstart.families`), the
    kinematic reference's values sampled on it."""
    schedule = schedule or contact_schedule(scenario, robot)
    return TrajectoryGuess(kinematic_reference(scenario, robot), schedule, mass), schedule


def guess_from_trajectory(trajectory: Trajectory, mass: float) -> tuple[TrajectoryGuess, ContactSchedule]:
    """An initial guess from any Trajectory; its contact schedule is read off its `contact` flags."""
    contact = trajectory.contact
    phases = []
    for i in range(contact.shape[1]):
        changes = np.flatnonzero(np.diff(contact[:, i].astype(int)) != 0) + 1
        edges = np.r_[0, changes, len(trajectory.t) - 1]
        durations = np.diff(trajectory.t[edges]).tolist()
        if not contact[0, i]:
            durations = [1e-3, *durations]  # schedules start in contact
        if len(durations) % 2 == 0:  # ends in swing: close with a short contact phase
            durations.append(1e-3)
        phases.append(tuple(durations))
    total = [sum(p) for p in phases]
    phases = [tuple(np.asarray(p) * trajectory.duration / s) for p, s in zip(phases, total, strict=True)]
    schedule = ContactSchedule(tuple(tuple(float(d) for d in p) for p in phases))
    return TrajectoryGuess(trajectory, schedule, mass), schedule
