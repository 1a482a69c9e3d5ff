"""Regularizing costs of the TO, registered by name (weights in `TOConfig.costs`).

The thesis poses the TO as a feasibility problem; these small terms pick a smooth solution
among the feasible ones.
"""

from __future__ import annotations

import casadi as ca

from wl_envs.robot.params import LEGS


def base_acc(nlp):
    """Mean squared base acceleration [m^2/s^4] at the dynamic collocation points."""
    times = nlp.grid(nlp.config.dynamics_dt)
    return sum(ca.sumsqr(nlp.base_at(t)[2]) for t in times) / len(times)


def euler_acc(nlp):
    """Mean squared Euler-angle acceleration [rad^2/s^4] at the collocation points."""
    times = nlp.grid(nlp.config.dynamics_dt)
    return sum(ca.sumsqr(nlp.base_at(t)[5]) for t in times) / len(times)


def force_rate(nlp):
    """Sum of squared force derivatives at the force nodes [N^2/s^2]."""
    return sum(ca.sumsqr(d) for i in range(len(LEGS)) for d in nlp.force[i][1])


def wheel_speed(nlp):
    """Mean squared velocity of the wheels' nodes relative to the base's velocity [m^2/s^2]:
    wheels roll under their hips and swing no faster than they must. Without it the node
    velocities, which no constraint fixes along the rolling direction, let the cubics flail
    between the nodes where the constraints hold."""
    total, count = 0, 0
    for i in range(len(LEGS)):
        V = nlp.motion[i][1]
        for poly in nlp.motion_polys(i):
            frac = poly.f0
            window = nlp.time_window(i, poly.phase, frac, frac)
            _, _, v_base = nlp.base_pose_at(poly.start, window, with_velocity=True)
            total, count = total + ca.sumsqr(V[poly.node] - v_base), count + 1
    return total / count


COSTS = {"base_acc": base_acc, "euler_acc": euler_acc, "force_rate": force_rate, "wheel_speed": wheel_speed}
