"""Which wheels are on the ground, and where the ground is: the WBC's contact estimate.

The reference's contact schedule says when each wheel should be down, on the *planned* terrain.
A real robot meets ground that is higher or lower than planned and reads its base orientation a
little wrong, so a wheel's height over the planned terrain, from the leg kinematics in the
estimated state, is off by a few centimetres even while the wheel stands on the ground. Judged
against the planned terrain alone (`controllers.wbc.effective_contact`), a standing wheel then
looks airborne (``late``): the WBC takes its force away and pulls it down onto a point below the
real ground, and the robot chatters and falls (measured on the ``hardware`` condition: with the
ground 1.8 cm above the plan and a 0.02 rad attitude error the expert fell while *driving*, and
either error alone was harmless).

`ContactEstimate` keeps, per wheel, the **ground offset** it has felt: the wheel's measured
clearance over the planned terrain while it is in contact, low-pass filtered (time constant
`filter_s`) and bounded by `max_offset_m`. The clearance the contact rules see is the measured
one less that offset, and the WBC aims a swinging wheel's touchdown that much higher or lower
(`shift`), so it lands on the ground it left rather than on the plan's. What the offset absorbs:
a terrain lower or higher than planned (to the extent it is the same where the wheel lands as
where it lifted off), the wheel's penetration, and the part of an attitude error that is seen at
that wheel. It is the kinematic terrain estimate of legged robots (feet as height probes), for a
wheel at a time; nothing in it reads the simulator.

A wheel the reference keeps down stays in contact once it has touched (**latched**) until its
corrected clearance exceeds `release_m` (it has clearly left the ground, e.g. rolled off an edge).
The first tick after a reset takes the wheels the reference has down as down: an episode starts
standing on them.
"""

from __future__ import annotations

import numpy as np

from wl_envs.errors import ConfigError


class ContactEstimate:
    """Per-wheel ground offsets and latched contacts (see the module docstring).

    Args:
        n_wheels: wheels.  dt: control period [s].
        filter_s: time constant of the offsets' low-pass filter [s] (0: no filter).
        max_offset_m: bound on each offset's magnitude [m] (0 turns the estimate off, latching
            included: the contact state is `effective_contact`'s on the planned terrain).
        release_m: corrected clearance above which a latched wheel is in the air again [m].
    """

    def __init__(self, n_wheels: int, dt: float, filter_s: float = 0.05, max_offset_m: float = 0.05, release_m=0.05):
        if not (dt > 0 and filter_s >= 0 and max_offset_m >= 0 and release_m > 0):
            raise ConfigError(
                "ContactEstimate needs dt > 0, filter_s >= 0, max_offset_m >= 0 and release_m > 0 "
                f"(got dt={dt!r}, filter_s={filter_s!r}, max_offset_m={max_offset_m!r}, release_m={release_m!r})"
            )
        self.n = n_wheels
        self.alpha = 1.0 if filter_s == 0 else dt / (filter_s + dt)
        self.max_offset_m, self.release_m = float(max_offset_m), float(release_m)
        self.reset()

    def reset(self) -> None:
        """Forget every offset and latch (call at episode start)."""
        self.offset = np.zeros(self.n)  # [m], measured clearance over the planned terrain in contact
        self.known = np.zeros(self.n, bool)  # an offset has been measured since the reset
        self.latched = np.zeros(self.n, bool)
        self.first = True

    def corrected(self, clearance: np.ndarray) -> np.ndarray:
        """The clearance over the ground the wheels have felt [m]: `clearance` (over the planned
        terrain) less the offsets."""
        return np.asarray(clearance, float) - self.offset

    def shift(self) -> np.ndarray:
        """Shape (n, 3): how far to move each wheel's reference point (world z) to put it on the
        felt ground [m]."""
        out = np.zeros((self.n, 3))
        out[:, 2] = self.offset
        return out

    def update(self, ref_contact: np.ndarray, contact: np.ndarray, clearance: np.ndarray) -> np.ndarray:
        """One tick: the contact state after latching, with the offsets updated from it.

        `ref_contact` (the schedule), `contact` (`effective_contact` on the corrected clearance)
        and `clearance` (the measured clearance over the planned terrain [m]), each (n,)."""
        if self.max_offset_m == 0:  # off: the planned terrain is trusted
            return np.asarray(contact, bool)
        ref_contact = np.asarray(ref_contact, bool)
        clearance = np.asarray(clearance, float)
        held = ref_contact & self.latched & (clearance - self.offset < self.release_m)
        if self.first:  # the episode starts on the wheels the reference has down
            held, self.first = ref_contact, False
        contact = np.asarray(contact, bool) | held
        offset = np.where(contact & ~self.known, clearance, self.offset)  # the first touch sets it
        offset = np.where(contact, offset + self.alpha * (clearance - offset), offset)  # the filter follows
        self.offset = np.minimum(np.maximum(offset, -self.max_offset_m), self.max_offset_m)
        self.known |= contact
        self.latched = contact & ref_contact
        return contact
