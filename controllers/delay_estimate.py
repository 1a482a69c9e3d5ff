"""The loop delay the controller does not know, identified online from its own commands.

A robot's torques act some time after the controller computed them: the state it measured is
old by the estimator's latency, and the drives add a transport delay (the benchmark's
``actuator`` and ``hardware`` conditions draw 0-25 ms and 0-5 ms of them per episode,
`wl_envs.wrappers.actuator`, `wl_envs.wrappers.sensing`). Computing each tick's torques for
the state predicted that far ahead (`WbcConfig.delay_compensation_s`, `controllers.policy`)
removes most of what the delay costs, but only with the right delay: a fixed 12.5 ms, the
range's middle, costs 3.7 mm of tracking error where there is none
(`results/robustness_ablation.md`, ``delay``), while the episode's true delay, given to the
wheel-aware expert (an oracle, *exploratory*), lifts its ``hardware`` survival on `to` and
`relaxed` references from 179 to 197 of 200 episodes (those with more than 22.5 ms: 27 of 40
to 40 of 40).

**What is measured.** Each tick the WBC says which joint accelerations ``a_k`` it expects of
the torques it sends (its QP's ``qdd``). If they act ``d`` ticks late, the measured joint
velocities follow them ``d`` ticks late: over a window of ``W`` ticks,

    v_k - v_(k-W) = dt * sum_(j=k-W)^(k-1) a_(j-d) + noise.

For every candidate ``d`` in ``0 .. max_steps - 1`` the norm of that relation's residual over
the 16 joints accumulates from the episode's start; the estimate is the candidate with the
smallest sum. (The norm, not its square: an impact or a slip puts into one tick a residual that
no command explains, and squared it outweighed a second of evidence: a no-delay drive and the
end of a stop read 6-13 ticks for a few ticks, *exploratory*.) The state estimate's velocity
noise enters every candidate alike and averages out; the commands' changes (touch-downs, swing,
wheel torque steps) tell the candidates apart. The residuals use only what the robot has: the
estimated joint velocities and its own commands. (The loop delay is a property of the robot: it
is not re-estimated per tick from a short window, which the noise would swamp.)

**When it is used.** The estimate is compensated once it is at least `min_steps` ticks, its
accumulated residual is below the no-delay candidate's by the factor `min_ratio`, after
`settle_s`, and all of that has held, for the same candidate, for `hold_s`; a change (back to
none too) must hold as long. Without a delay the ``estimation`` condition's correlated velocity
noise biases the estimate by 1-3 ticks at times, and a 2-tick observation latency (the ``latency``
condition's most) reads 2-3: 4 ticks is the smallest delay compensated (a 7.5 ms loop delay
costs nothing measurable: the wheel-aware expert survives every ``hardware`` episode with 7.5 ms
or less, 50 of 50). Replayed on 42 recorded episodes of the four torque controllers
(uncompensated, *exploratory*): none of the 24 with 0-2 ticks of delay is ever compensated,
and 14 of the 18 with 4-12 ticks are compensated within a tick of the truth from a median
0.5 s on; driving, where the legs hardly move, tells the candidates apart least (ratios of
1.05 at 7-9 ticks, left uncompensated) and needs it least.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from wl_envs.errors import ConfigError


class DelayEstimate:
    """The loop delay in control ticks, from measured joint velocities and the joint
    accelerations the controller expected of its commands (see the module docstring).

    Args:
        dt: control period [s].
        max_steps: the candidates are delays of 0 .. max_steps - 1 ticks.
        window_steps: the residual's window ``W`` [ticks].
        min_steps: the smallest estimate that is compensated [ticks].
        min_ratio: the no-delay candidate's residual over the estimate's, at least, to
            compensate it.
        settle_s: nothing is compensated before this much time [s].
        hold_s: how long a candidate (or none) must have been the one to compensate before it
            is [s].
    """

    def __init__(
        self,
        dt: float,
        max_steps: int = 15,
        window_steps: int = 4,
        min_steps: int = 4,
        min_ratio: float = 1.05,
        settle_s: float = 0.25,
        hold_s: float = 0.1,
    ):
        if not (dt > 0 and max_steps >= 1 and window_steps >= 1 and min_steps >= 1 and min_ratio >= 1):
            raise ConfigError(
                "DelayEstimate needs dt > 0, max_steps >= 1, window_steps >= 1, min_steps >= 1 and min_ratio >= 1; "
                f"got {dt!r}, {max_steps!r}, {window_steps!r}, {min_steps!r}, {min_ratio!r}"
            )
        self.dt, self.max_steps, self.window = float(dt), int(max_steps), int(window_steps)
        self.min_steps, self.min_ratio = int(min_steps), float(min_ratio)
        self.settle = round(settle_s / dt)
        self.hold = round(hold_s / dt)
        self.reset()

    def reset(self) -> None:
        """Forget everything (call at episode start)."""
        self.cost = np.zeros(self.max_steps)  # accumulated residual norm per candidate
        self.ticks = 0  # ticks seen
        self.steps = 0  # the delay compensated now [ticks]
        self._want, self._held = 0, 0  # the delay the evidence asks for, and for how many ticks
        self._v: deque = deque(maxlen=self.window + 1)  # measured joint velocities, newest last
        # the running sums c_i = sum_(j<i) a_j, newest last: c_k .. c_(k - max_steps - window + 1)
        self._c: deque = deque(maxlen=self.max_steps + self.window)

    @property
    def estimate(self) -> int:
        """The candidate with the smallest accumulated residual [ticks] (0 before any)."""
        return int(np.argmin(self.cost)) if self.cost.any() else 0

    @property
    def ratio(self) -> float:
        """The no-delay candidate's accumulated residual over the estimate's (1 before any)."""
        best = self.cost[self.estimate]
        return float(self.cost[0] / best) if best > 0 else 1.0

    def update(self, v_joint: np.ndarray) -> int:
        """The tick's measured joint velocities (n,) [rad/s], before its command: the delay to
        compensate for this tick's command [ticks]."""
        self.ticks += 1
        self._v.append(np.array(v_joint, dtype=float))
        if not self._c:
            self._c.append(np.zeros_like(self._v[-1]))
        full = len(self._v) > self.window and len(self._c) == self._c.maxlen
        if full:
            c = np.array(self._c)  # c[-1] = c_k, c[-1 - i] = c_(k - i)
            W = self.window
            expected = self.dt * (c[: W - 1 : -1] - c[-1 - W :: -1])  # (max_steps, n_joints): d = 0, 1, ..
            residual = self._v[-1] - self._v[0] - expected
            self.cost += np.sqrt(np.einsum("dj,dj->d", residual, residual))
            d_hat = int(self.cost.argmin())  # `estimate` (argmin is 0 on all-zero costs too)
            use = self.ticks >= self.settle and d_hat >= self.min_steps and self.ratio >= self.min_ratio
            want = d_hat if use else 0
            self._held = self._held + 1 if want == self._want else 0
            self._want = want
            if self._held >= self.hold:
                self.steps = want
        return self.steps

    def commanded(self, qdd_joint: np.ndarray | None) -> None:
        """The joint accelerations (n,) [rad/s^2] the controller expects of the tick's command
        (None on a failed tick: counted as zero)."""
        last = self._c[-1]
        self._c.append(last + (0.0 if qdd_joint is None else np.asarray(qdd_joint, dtype=float)))
