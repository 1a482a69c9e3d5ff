"""Gaits as contact schedules: per wheel, alternating rolling (contact) and swing phase durations.

A schedule starts every wheel in contact, as TOWR's phase-based parameterization does, and its
phases sum to the trajectory's duration. Periodic gaits place fixed-length swings (sized after
the thesis's 2.4 s motions) for as many cycles as fit; terrain-driven gaits (``gap_jump``,
``stair_step``) place each swing where the wheel's planned path crosses the terrain feature.

Gaits (legs LF, RF, LH, RH):

- ``drive``: all wheels rolling throughout.
- ``trot``: diagonal pairs (LF+RH, RF+LH) swing in turn, 0.2 s swings with 0.08 s of
  all-wheel rolling between them (the load changes pairs there), 9 phases per leg over 2.4 s
  (thesis Fig. 3.1).
- ``pace``: lateral pairs (LF+LH, RF+RH) swing in turn with all-wheel rolling phases between the
  swings (thesis Fig. 2.2).
- ``overlap_walk``: one wheel at a time (LH, LF, RH, RF), 0.2 s swings with 0.05 s of
  all-wheel rolling between them.
- ``gap_jump``: front pair, then hind pair, in the air while over the gap.
- ``stair_step``: one wheel at a time onto the stair, order LF, RF, LH, RH (thesis §3.1.2).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from wl_envs.errors import ConfigError, UnknownNameError
from wl_envs.robot.params import LEGS

GAITS = ("drive", "trot", "pace", "overlap_walk", "gap_jump", "stair_step")
REFERENCE_DURATION = 2.4
MIN_PHASE = 0.02  # [s]


@dataclass(frozen=True)
class ContactSchedule:
    """Phase durations [s] per wheel (LF, RF, LH, RH), alternating contact / swing, starting in contact."""

    phases: tuple[tuple[float, ...], ...]

    def __post_init__(self):
        if len(self.phases) != len(LEGS):
            raise ConfigError(f"a contact schedule needs one phase list per leg {LEGS}, got {len(self.phases)}")
        totals = [sum(p) for p in self.phases]
        if max(totals) - min(totals) > 1e-9:
            raise ConfigError(f"phase durations must sum to the same total for every leg, got {totals}")
        if any(d <= 0 for p in self.phases for d in p):
            raise ConfigError("phase durations must be positive")

    @property
    def duration(self) -> float:
        return float(sum(self.phases[0]))

    def swings(self, leg_index: int) -> list[tuple[float, float]]:
        """(lift-off, touch-down) times [s] of the leg's swing phases."""
        out, t = [], 0.0
        for k, d in enumerate(self.phases[leg_index]):
            if k % 2 == 1:
                out.append((t, t + d))
            t += d
        return out

    def contact(self, times: np.ndarray) -> np.ndarray:
        """Contact flags at `times` [s]. Shape (len(times), 4), bool."""
        times = np.asarray(times, float)
        out = np.ones((len(times), len(LEGS)), dtype=bool)
        for i in range(len(LEGS)):
            for t0, t1 in self.swings(i):
                out[(times >= t0 - 1e-9) & (times < t1 - 1e-9), i] = False
        return out

    def describe(self) -> list[list[float]]:
        return [list(p) for p in self.phases]


def _from_swings(swings: list[list[tuple[float, float]]], duration: float) -> ContactSchedule:
    phases = []
    for leg_swings in swings:
        p, t = [], 0.0
        for t0, t1 in sorted(leg_swings):
            t0, t1 = max(t0, t + MIN_PHASE), min(t1, duration - MIN_PHASE)
            if t1 - t0 < MIN_PHASE:
                continue
            p += [t0 - t, t1 - t0]
            t = t1
        p.append(duration - t)
        phases.append(tuple(float(d) for d in p))
    return ContactSchedule(tuple(phases))


def _alternating(groups: list[tuple[int, ...]], start: float, swing: float, gap: float, duration: float):
    """Swings of `swing` s cycling through leg groups, `gap` s apart, from `start` while they fit."""
    swings: list[list[tuple[float, float]]] = [[] for _ in LEGS]
    t, k = start, 0
    while t + swing <= duration - 0.15 + 1e-9:
        for leg in groups[k % len(groups)]:
            swings[leg].append((t, t + swing))
        t += swing + gap
        k += 1
    return swings


def periodic_schedule(gait: str, duration: float = REFERENCE_DURATION) -> ContactSchedule:
    """Contact schedule of a periodic gait over `duration` [s]: its swings keep their length in
    seconds (long enough for a 10 cm swing) and as many cycles as fit are placed."""
    if not (np.isfinite(duration) and duration > 0):
        raise ConfigError(f"duration must be a positive number of seconds, got {duration!r}")
    s = 1.0
    LF, RF, LH, RH = range(4)
    if gait == "drive":
        swings = [[] for _ in LEGS]
    elif gait == "trot":
        swings = _alternating([(LF, RH), (RF, LH)], 0.2 * s, 0.2 * s, 0.08 * s, duration)
    elif gait == "pace":
        swings = _alternating([(LF, LH), (RF, RH)], 0.3 * s, 0.3 * s, 0.2 * s, duration)
    elif gait == "overlap_walk":
        swings = _alternating([(LH,), (LF,), (RH,), (RF,)], 0.2 * s, 0.2 * s, 0.05 * s, duration)
    elif gait in GAITS:
        raise ConfigError(f"gait {gait!r} depends on the terrain: use terrain_schedule")
    else:
        raise UnknownNameError("gait", gait, GAITS)
    return _from_swings(swings, duration)


def terrain_schedule(
    gait: str,
    duration: float,
    wheel_x: Callable[[np.ndarray], np.ndarray],
    feature: tuple[float, float],
    margin: tuple[float, float] = (0.12, 0.08),
    step_swing: float = 0.3,
) -> ContactSchedule:
    """Schedule of a terrain-driven gait: each wheel swings while its x is within the feature.

    Args:
        gait: ``"gap_jump"`` (front wheels share one swing, hind wheels another) or
            ``"stair_step"`` (each wheel its own swing; RF and RH trail LF and LH by 0.04 s).
        duration: total duration [s].
        wheel_x: maps times (N,) to the planned wheel x positions (N, 4) [m].
        feature: (x_start, x_end) of the gap or the stair edge [m].
        margin: for the gap, the distance before and after it over which a wheel is in the air [m].
        step_swing: for the stair, the swing duration [s]; it starts 0.6 of it before the
            wheel reaches the edge (thesis §3.1.2: 0.3 s swings).
    """
    times = np.linspace(0.0, duration, round(duration / 0.005) + 1)
    x = wheel_x(times)
    lo, hi = (feature[0] - margin[0], feature[1] + margin[1]) if gait == "gap_jump" else (feature[0], np.inf)
    windows = []
    for i in range(len(LEGS)):
        over = np.flatnonzero((x[:, i] >= lo) & (x[:, i] <= hi))
        if len(over) == 0:
            raise ConfigError(
                f"wheel {LEGS[i]} never reaches the terrain feature at x in {feature}: "
                "the goal is too short for this scenario"
            )
        windows.append((times[over[0]], times[over[-1]]))
    if gait == "gap_jump":
        front = (min(windows[0][0], windows[1][0]), max(windows[0][1], windows[1][1]))
        hind = (min(windows[2][0], windows[3][0]), max(windows[2][1], windows[3][1]))
        if hind[0] < front[1] + 0.05:
            raise ConfigError("front and hind wheels would be over the gap together: slow down or widen the base")
        swings = [[front], [front], [hind], [hind]]
    elif gait == "stair_step":
        lag = (0.0, 0.04, 0.0, 0.04)
        swings = [
            [(w[0] - 0.6 * step_swing + d, w[0] + 0.4 * step_swing + d)] for w, d in zip(windows, lag, strict=True)
        ]
    else:
        raise UnknownNameError("terrain gait", gait, ("gap_jump", "stair_step"))
    return _from_swings(swings, duration)
