"""The WBC-only baseline (thesis §3.6, "WBC without MPC"): the TO reference, through the IK,
tracked directly by the whole-body controller at 400 Hz. Its base, swing-wheel, force and
posture targets are the reference's at the current time; nothing re-plans or corrects the
reference's infeasibility, which is what the MPC of the expert adds."""

from __future__ import annotations

import numpy as np

from controllers.policy import WbcPolicy
from controllers.wbc import WbcTarget


class WbcOnlyPolicy(WbcPolicy):
    """``WbcOnlyPolicy(env).predict(obs) -> (action, None)``; see `controllers.policy`."""

    name = "wbc_only"

    def target(self, k: int, q: np.ndarray, v: np.ndarray) -> WbcTarget:
        return self.reference.target(k)
