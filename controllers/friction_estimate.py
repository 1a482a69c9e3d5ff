"""Friction the controllers are not told: a margin, slip detection, and a friction that falls
when the wheels slip.

The controllers start from the friction coefficient they are told (`ControlModel.friction`, the
planned terrain's) and keep every force inside ``margin`` times what they currently believe
(`FrictionEstimate.used`). When a wheel in contact slips, they lower the belief by the factor
`decrease` (at most once per `refractory_s`, never below `mu_min`), and never raise it again
within an episode: a wheel that slipped once says the ground is slippery, while ground that
grips says little about how much more it would take. (Lowering it instead to the
tangential-to-normal ratio the controller had asked of the sliding wheel was tried: that ratio
sat at the cone's edge, above the decreased belief, and changed nothing; exploratory.)

**The floor** `mu_min` = 0.5 (before the margin: forces within 0.4): the lowest friction of wet
rubber (0.45-0.75), of the benchmark's sampled range (`wl_envs.wrappers.mismatch.FRICTION_RANGE`,
legged_gym's 0.5-1.25) and OCS2's assumed cone (``../shared/REALISM.md``). It was 0.3, and that
was the ``hardware`` condition's main failure mode: under the actuator delay and the estimate's
errors a trot bounces, a wheel the schedule has down is in the air for tens of milliseconds, and
its apparent contact-point speed passes the slip threshold (TrotForward seed 2, true friction
1.17: three "slips" in 0.6 s, forces held within 0.24 of the normal force, and the robot,
unable to brake, ended 0.21 m past the goal; against MuJoCo's contacts, 228 of 316 ticks over the
threshold had the wheel loaded but only 6 truly sliding, exploratory). Raising the floor keeps
most of what the lowered belief gives under ``hardware`` -- gentler forces, fewer falls: with the
adaptation off 4 of 6 such seeds fall -- and lets the robot stop: `results/robustness_ablation.md`
(``friction_floor``, 35 seeds per cell) ``hardware`` survival 74 -> 80 % (expert), 83 -> 89 % (WBC
alone), 86 -> 86 % (wheel-aware), ``low_friction`` 97 -> 100 % (expert), ``nominal`` unchanged. On
ground below 0.5 the controllers would keep asking more than it gives: not modelled here.

**Slip** is the tangential velocity of a stance wheel's contact point, which is zero while the
wheel rolls. It is measured over a sliding window of `window_s`, from the change of the
estimated configuration over the window (base pose and leg joint angles: their estimates are
precise, a few millimetres) and the window's mean measured wheel spin rate, mapped through the
contact Jacobian at the window's end. The instantaneous joint velocities are not used: an
estimator's joint-velocity noise (0.87 rad/s in the benchmark's ``estimation`` condition) puts
the contact points' apparent speed at 0.65 m/s median on a robot that does not slip, as large
as a real slip on low friction (0.63 m/s median on PaceForward at friction 0.5). The robot is
slipping when a wheel that has been in contact for the whole window exceeds `slip_speed_m_s`
for `slip_time_s` on end.

**Load.** A wheel's slip counts only once it has been in contact and carried at least
`min_load_n` (40 N; the robot weighs 490 N) for the whole window, its load estimated from the
commanded torques and the measured motion (`controllers.contact_force`). The schedule alone
took airborne wheels for slipping ones: in the table's 167 ``hardware`` episodes where the
wheel-aware expert had lowered its friction, the wheels over the threshold at the decreases
were, in MuJoCo, unloaded for up to all of the ticks that counted (exploratory), and the trot
bounced. Counting loaded wheels only, those episodes see 0.62 decreases each instead of 1.59;
their survival is unchanged (128 against 127 of 167): the remaining false slips come from the
load estimate, which reads commanded torques, not delivered ones, and in a 62 ms flight phase
under ``hardware`` read 200-550 N on two wheels that carried nothing (SlopeTrot, relaxed,
seed 1, exploratory). On ``low_friction`` (true 0.5), in the 70 episodes of the expert, the
wheel-aware expert and the WBC alone that had slipped, the decreases fall from 1.22-1.32 to
0.92-1.09 per episode and 69 still succeed (70 before); over the whole table see
``results/table_change.md``.

**Direction.** Kinetic friction opposes sliding: a wheel that slides because the ground cannot
give the tangential force the controller asks of it slides against that force. A slip counts
only while the wheel's tangential velocity over the window points against the window's mean
commanded tangential force, the cosine between them at most ``-opposition`` (0.5 by default,
`WbcConfig.slip_opposition`). At the 97 detections in the wheel-aware expert's table episodes
where its estimate fired, the cosine (mean over the ticks that counted, *exploratory*) was
-0.96 to -1.0 at all 25 on ``low_friction`` (true 0.5), while on the ``hardware`` condition's
grippy ground (true friction over 0.8) it spread from -1 to +0.96, a bouncing wheel moving
wherever its leg swings it. Re-running the 300 table episodes of the four torque controllers
where the estimate had fired with the gate alone (before the delay estimate, *exploratory*),
the decreases per episode fell from 1.23-1.47 to 0.84-1.07 and every ``low_friction`` detection
stayed at its tick; survival moved by +3 / +1 / +2 / -2 episodes (wheel-aware expert, learned
reference, WBC alone, rigid-body expert). The table's 175 ``low_friction`` episodes of the four torque controllers are
unchanged by it to the bit (``results/table_change_delay.md``, with the delay estimate).

The defaults were chosen on measurements (expert, friction adaptation off, largest speed over
the wheels per tick): under the ``hardware`` condition's estimate on grippy ground (friction
1.07) the 0.1 s window's speed stays below 0.36 m/s (0.05 s window: up to 0.57 m/s, 0.8 in 11
ticks on end), and its runs over 0.4 m/s last at most 14 ticks where no wheel slides; on
friction 0.5 it exceeds 0.4 m/s for 200 ticks and more, from 0.13-0.2 s into the episode.
Told the true friction less a margin (0.45 at a true 0.5) the expert completes PaceForward
5 times of 5 (0.014 m); told 0.6 it falls 5 times of 5, as it does told the planned 0.8. The
margin 0.8 costs nothing measurable on ``nominal`` (expert, 3 seeds: Gap 0.0195, PaceForward
0.0141, Stairs 0.0082 m, against 0.0204, 0.0146 and 0.0080 m told 0.8 with no margin), and on
friction 0.5 the expert completes PaceForward 5 times of 5 (0.034 m) against 4 of 5 (0.12 m)
with a margin of 0.9, which detects the slip later.
"""

from __future__ import annotations

from collections import deque

import numpy as np
import pinocchio as pin

from wl_envs.errors import ConfigError


class _WindowMean:
    """The mean of the last `n` arrays pushed, kept as a running sum."""

    def __init__(self, n: int):
        self.values: deque = deque(maxlen=n)
        self.sum = 0.0

    def push(self, x) -> None:
        x = np.array(x, dtype=float)
        if len(self.values) == self.values.maxlen:
            self.sum = self.sum - self.values[0]
        self.values.append(x)
        self.sum = self.sum + x

    def mean(self) -> np.ndarray:
        return self.sum / len(self.values)


class FrictionEstimate:
    """The friction the controllers assume, lowered when a stance wheel slips (see the module
    docstring). Units: friction coefficients (dimensionless), seconds, metres per second.

    Args:
        told: the friction coefficient the controllers are told (the plan's terrain).
        dt: control period [s].
        model: the controller's pinocchio model (its configuration space).
        spin_idx: the wheel joints' indices in its velocity vector.
        margin: the fraction of the believed friction the controllers use (`used`).
        decrease: factor on the belief at each detected slip.
        mu_min: the lowest belief (see the module docstring's floor).
        slip_speed_m_s: contact-point speed that counts as slip [m/s].
        window_s: the slip measurement's window [s].
        slip_time_s: how long a wheel must be over `slip_speed_m_s` to count as slipping [s].
        refractory_s: the shortest time between two decreases [s].
        min_load_n: with loads given to `update`, a wheel's slip counts only while the wheel has
            carried at least this [N] for the whole window (`controllers.contact_force`).
        opposition: with the commanded forces given to `update`, a wheel's slip counts only while
            its tangential velocity over the window points against the window's mean commanded
            tangential force: the cosine between them at most ``-opposition`` (see *Direction*
            in the module docstring). None: any direction.
    """

    def __init__(
        self,
        told: float,
        dt: float,
        model: pin.Model,
        spin_idx: np.ndarray,
        margin: float = 0.8,
        decrease: float = 0.7,
        mu_min: float = 0.5,
        slip_speed_m_s: float = 0.4,
        window_s: float = 0.1,
        slip_time_s: float = 0.05,
        refractory_s: float = 0.1,
        min_load_n: float = 0.0,
        opposition: float | None = None,
    ):
        if not (0 < margin <= 1 and 0 < decrease <= 1 and 0 < mu_min and told > 0 and dt > 0):
            raise ConfigError(
                "FrictionEstimate needs told > 0, dt > 0, 0 < margin <= 1, 0 < decrease <= 1 and mu_min > 0; "
                f"got told={told!r}, dt={dt!r}, margin={margin!r}, decrease={decrease!r}, mu_min={mu_min!r}"
            )
        if opposition is not None and not (-1 <= opposition <= 1):
            raise ConfigError(f"FrictionEstimate needs opposition in [-1, 1] or None; got {opposition!r}")
        if not (slip_speed_m_s > 0 and window_s >= dt and slip_time_s >= 0 and refractory_s >= 0):
            raise ConfigError(
                "FrictionEstimate needs slip_speed_m_s > 0, window_s >= dt, slip_time_s >= 0 and refractory_s >= 0; "
                f"got {slip_speed_m_s!r}, {window_s!r}, {slip_time_s!r}, {refractory_s!r}"
            )
        self.model, self.spin_idx = model, np.asarray(spin_idx)
        self.told, self.dt, self.margin, self.decrease = float(told), float(dt), float(margin), float(decrease)
        self.mu_min, self.slip_speed = float(mu_min), float(slip_speed_m_s)
        self.window = max(1, round(window_s / dt))
        self.persistence = max(1, round(slip_time_s / dt))
        self.refractory = round(refractory_s / dt)
        self.min_load = float(min_load_n)
        self.opposition = None if opposition is None else float(opposition)
        self.reset()

    def reset(self) -> None:
        """Back to the told friction; forget the window (call at episode start)."""
        self.believed = self.told
        self.slips = 0  # decreases this episode
        self.slip_speed_max = 0.0  # the largest measured slip speed this episode [m/s]
        self._q: deque = deque(maxlen=self.window + 1)
        self._spin = _WindowMean(self.window)  # the wheels' spin rates [rad/s]
        self._force = _WindowMean(self.window)  # the commanded forces (n, 3) [N]
        self._vt: np.ndarray | None = None  # the last window's tangential velocities (n, 3) [m/s]
        self._held: np.ndarray | None = None  # per wheel, ticks in contact on end
        self._loaded: np.ndarray | None = None  # per wheel, ticks in contact and loaded on end
        self._since = self.refractory  # ticks since the last decrease
        self._slipping = 0  # consecutive ticks with a wheel over the slip speed

    @property
    def used(self) -> float:
        """The friction coefficient the controllers' force cones use: ``margin * believed``."""
        return self.margin * self.believed

    def slip_speeds(self, q: np.ndarray, contact_J: np.ndarray, normal: np.ndarray) -> np.ndarray:
        """Shape (n,): each wheel's tangential contact-point speed over the window [m/s] (NaN
        before a full window, or for a wheel not in contact all through it)."""
        n = normal.shape[0]
        out = np.full(n, np.nan)
        held = self._held > self.window if self._held is not None else np.zeros(n, bool)
        if len(self._q) <= self.window or not held.any():
            return out
        v = pin.difference(self.model, self._q[0], q) / (self.window * self.dt)
        v[self.spin_idx] = self._spin.mean()
        vc = (contact_J @ v).reshape(n, 3)
        vt = self._vt = vc - np.einsum("ni,ni->n", vc, normal)[:, None] * normal
        out[held] = np.sqrt(np.einsum("ni,ni->n", vt, vt))[held]
        return out

    def opposes(self, normal: np.ndarray) -> np.ndarray:
        """Shape (n,): per wheel, whether the last window's tangential velocity points against
        the window's mean commanded tangential force (cosine at most ``-opposition``); all True
        without `opposition` or commanded forces."""
        n = normal.shape[0]
        if self.opposition is None or not self._force.values or self._vt is None:
            return np.ones(n, bool)
        f = self._force.mean()
        ft = f - np.sum(f * normal, axis=1, keepdims=True) * normal
        dot = np.sum(self._vt * ft, axis=1)
        return dot <= -self.opposition * np.linalg.norm(self._vt, axis=1) * np.linalg.norm(ft, axis=1) - 1e-12

    def update(
        self,
        q: np.ndarray,
        wheel_spin: np.ndarray,
        contact: np.ndarray,
        contact_J: np.ndarray,
        normal: np.ndarray,
        load: np.ndarray | None = None,
        force: np.ndarray | None = None,
    ) -> bool:
        """One tick: the estimated configuration `q`, the measured wheel spin rates [rad/s], the
        contact state, the contact Jacobian (3n, nv), the terrain normals (n, 3) and, if known,
        each wheel's load [N] (a wheel's slip then counts only after a whole window in contact
        with at least `min_load_n`; `slip_speed_max` stays the largest over every wheel in
        contact) and, if known, the forces (n, 3) [N] the controller commanded of the ground this
        tick (a wheel's slip then counts only against them, `opposition`). True when the belief
        was lowered."""
        self._q.append(np.array(q, copy=True))
        self._spin.push(wheel_spin)
        if force is not None and self.opposition is not None:
            self._force.push(np.reshape(force, (-1, 3)))
        contact = np.asarray(contact, bool)
        self._held = np.where(contact, (0 if self._held is None else self._held) + 1, 0)
        if load is not None:
            loaded = contact & (np.asarray(load) >= self.min_load)
            self._loaded = np.where(loaded, (0 if self._loaded is None else self._loaded) + 1, 0)
        self._since += 1
        speeds = self.slip_speeds(q, contact_J, normal)
        fastest = max((x for x in speeds.tolist() if x == x), default=0.0)  # NaN != NaN: skipped
        self.slip_speed_max = max(self.slip_speed_max, fastest)
        over = speeds > self.slip_speed
        if load is not None:
            over &= self._loaded > self.window
        if over.any():
            over &= self.opposes(normal)
        self._slipping = self._slipping + 1 if over.any() else 0
        if self._slipping >= self.persistence and self._since >= self.refractory and self.believed > self.mu_min:
            self.believed = max(self.mu_min, self.decrease * self.believed)
            self.slips += 1
            self._since = self._slipping = 0
            return True
        return False
