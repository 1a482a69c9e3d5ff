"""Cubic Hermite splines written once for numpy values and casadi symbols alike.

A spline is a chain of nodes (value, derivative) joined by cubic polynomials of given durations
(thesis eq. 2.5: the cubic's coefficients follow from the two nodes and the duration). Durations
may be symbols (phase-based parameterization, TOWR): `piecewise` then selects the active
polynomial with 0/1 factors whose derivatives are zero, which is how TOWR differentiates through
a phase switch.
"""

from __future__ import annotations

from collections.abc import Sequence

import casadi as ca

_SYMBOLIC = (ca.SX, ca.MX)
_HERMITE: dict[tuple[int, int], ca.Function] = {}


def hermite(x0, v0, x1, v1, duration, s):
    """(position, velocity, acceleration) at local time `s` of the cubic from (x0, v0) to (x1, v1).

    On casadi symbols it calls one cached casadi Function of the same arithmetic: casadi builds
    the expression in C++ instead of one Python operator call per node (the TO's construction
    calls this ~5,000 times)."""
    args = (x0, v0, x1, v1, duration, s)
    if any(isinstance(a, _SYMBOLIC) for a in args):
        shape = next((_matrix_shape(a) for a in args[:4] if hasattr(a, "shape")), (1, 1))
        if shape not in _HERMITE:
            sym = [ca.SX.sym(name, *shape) for name in ("x0", "v0", "x1", "v1")]
            d, t = ca.SX.sym("duration"), ca.SX.sym("s")
            _HERMITE[shape] = ca.Function("hermite", [*sym, d, t], list(_hermite(*sym, d, t)))
        return tuple(_HERMITE[shape](*args))
    return _hermite(*args)


def _matrix_shape(a) -> tuple[int, int]:
    shape = tuple(a.shape)
    return shape if len(shape) == 2 else ((shape[0], 1) if shape else (1, 1))


def _hermite(x0, v0, x1, v1, duration, s):
    tau = s / duration
    t2, t3 = tau * tau, tau * tau * tau
    h00, h10, h01, h11 = 2 * t3 - 3 * t2 + 1, t3 - 2 * t2 + tau, -2 * t3 + 3 * t2, t3 - t2
    d00, d10, d01, d11 = 6 * t2 - 6 * tau, 3 * t2 - 4 * tau + 1, -6 * t2 + 6 * tau, 3 * t2 - 2 * tau
    a00, a10, a01, a11 = 12 * tau - 6, 6 * tau - 4, -12 * tau + 6, 6 * tau - 2
    D = duration
    pos = h00 * x0 + h10 * D * v0 + h01 * x1 + h11 * D * v1
    vel = (d00 * x0 + d10 * D * v0 + d01 * x1 + d11 * D * v1) / D
    acc = (a00 * x0 + a10 * D * v0 + a01 * x1 + a11 * D * v1) / (D * D)
    return pos, vel, acc


def active(t, start, end, open_end: bool = False):
    """1 for start <= t < end (for t >= start with `open_end`), else 0; its derivative is zero.

    Consecutive pieces must pass the *same* number as one's end and the next one's start, or a
    time can fall between them by a rounding error."""
    return (t >= start) if open_end else (t >= start) * (t < end)


def piecewise(t, bounds: Sequence, nodes: Sequence, derivs: Sequence):
    """A chain of cubics at a (possibly symbolic) time `t`.

    Polynomial k spans [bounds[k], bounds[k+1]) and joins (nodes[k], derivs[k]) to
    (nodes[k+1], derivs[k+1]); the last one has no upper end, so t = T is covered even where the
    bounds sum to T only within a solver's tolerance. Returns (position, velocity, acceleration).
    """
    pos = vel = acc = 0
    n = len(bounds) - 1
    for k in range(n):
        a = active(t, bounds[k], bounds[k + 1], open_end=k == n - 1)
        p, v, ac = hermite(nodes[k], derivs[k], nodes[k + 1], derivs[k + 1], bounds[k + 1] - bounds[k], t - bounds[k])
        pos, vel, acc = pos + a * p, vel + a * v, acc + a * ac
    return pos, vel, acc


NEVER = 1e9  # [s] start and end of a padding polynomial: never active (`NlpFormulation.selection_args`)


def select_spline(x0s, v0s, x1s, v1s, starts, ends, durations, opens, t):
    """A spline at `t` from its candidate polynomials (columns: their nodes, start and end times,
    durations, and 1 where the polynomial has no upper end): the active one's nodes, start and
    duration are selected by 0/1 factors, then one cubic is evaluated (zero if none is active).
    `planners.to.formulation.NlpFormulation._piecewise_subset` with the open ends as values instead of flags."""
    x0 = v0 = x1 = v1 = start = 0
    duration, any_active = 0, 0
    for k in range(x0s.shape[1]):
        on = (t >= starts[k]) * ((t < ends[k]) + opens[k] * (t >= ends[k]))
        x0, v0 = x0 + on * x0s[:, k], v0 + on * v0s[:, k]
        x1, v1 = x1 + on * x1s[:, k], v1 + on * v1s[:, k]
        start, duration, any_active = start + on * starts[k], duration + on * durations[k], any_active + on
    duration = duration + (1 - any_active)
    return hermite(x0, v0, x1, v1, duration, t - start)


def euler_rates_matrix(euler):
    """E(theta) with omega_W = E theta_dot for (roll, pitch, yaw), R = Rz Ry Rx (casadi or numpy-like)."""
    pitch, yaw = euler[1], euler[2]
    cp, sp, cy, sy = ca.cos(pitch), ca.sin(pitch), ca.cos(yaw), ca.sin(yaw)
    return ca.vertcat(
        ca.horzcat(cy * cp, -sy, 0),
        ca.horzcat(sy * cp, cy, 0),
        ca.horzcat(-sp, 0, 1),
    )


_ROTATION: list[ca.Function] = []


def rotation_matrix(euler):
    """R_WB = Rz(yaw) Ry(pitch) Rx(roll) as a casadi expression (on a casadi symbol through one
    cached casadi Function of the same arithmetic, as `hermite`)."""
    if isinstance(euler, _SYMBOLIC):
        if not _ROTATION:
            sym = ca.SX.sym("euler", 3)
            _ROTATION.append(ca.Function("rotation_matrix", [sym], [_rotation_matrix(sym)]))
        return _ROTATION[0](euler)
    return _rotation_matrix(euler)


def _rotation_matrix(euler):
    r, p, y = euler[0], euler[1], euler[2]
    cr, sr, cp, sp, cy, sy = ca.cos(r), ca.sin(r), ca.cos(p), ca.sin(p), ca.cos(y), ca.sin(y)
    return ca.vertcat(
        ca.horzcat(cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr),
        ca.horzcat(sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr),
        ca.horzcat(-sp, cp * sr, cp * cr),
    )
