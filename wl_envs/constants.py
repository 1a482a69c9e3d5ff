"""Physical constants shared by the simulator side, the planners and the controllers.

Gravity has one sign convention: `GRAVITY_W` is the gravitational acceleration in the world
frame W (z up), so its z component is negative; `STANDARD_GRAVITY` is its magnitude. MuJoCo's
and pinocchio's default gravity equal `GRAVITY_W` (checked in tests/wl_envs/test_constants.py).
"""

from __future__ import annotations

import numpy as np

STANDARD_GRAVITY = 9.81
"""Magnitude of the gravitational acceleration [m/s^2]."""

GRAVITY_W = np.array([0.0, 0.0, -STANDARD_GRAVITY])
"""Gravitational acceleration in the world frame [m/s^2]. Shape (3,), read-only."""
GRAVITY_W.flags.writeable = False

FRICTION_FACETS = 8
"""Facets of the friction pyramids the planner and the controllers use: a regular octagon
inscribed in the friction cone (each facet's apothem is mu cos(pi / 8) f_n). A 4-sided pyramid with
mu per axis would let the tangential force reach sqrt(2) mu f_n, outside MuJoCo's elliptic cone,
and the wheel would slip."""
