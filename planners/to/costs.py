"""Regularizing costs of the TO, registered by name (weights in `TOConfig.costs`).

The thesis poses the TO as a feasibility problem; these small terms pick a smooth solution
among the feasible ones, and a unique one: `wheel_offset` and `force_norm` (and the last node in
`wheel_speed`) fix directions that nothing else does, so the plans of nearby goals are close
(`benchmarks/to_uniqueness.py` checks it) and the problem is better conditioned (IPOPT needs
fewer iterations). `swing_acc` fixes the swings' middle nodes, which the `joint_speed` rows'
barriers otherwise move along directions no cost sees.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import casadi as ca

from planners.to.kernels import with_state
from planners.to.splines import hermite, rotation_matrix
from wl_envs.robot.params import LEGS

if TYPE_CHECKING:
    from planners.to.formulation import NlpFormulation


def base_acc(nlp: NlpFormulation):
    """Mean squared base acceleration [m^2/s^4] at the dynamic collocation points."""
    times = nlp.grid(nlp.config.dynamics_dt)
    return sum(ca.sumsqr(nlp.base_at(t)[2]) for t in times) / len(times)


def euler_acc(nlp: NlpFormulation):
    """Mean squared Euler-angle acceleration [rad^2/s^4] at the collocation points."""
    times = nlp.grid(nlp.config.dynamics_dt)
    return sum(ca.sumsqr(nlp.base_at(t)[5]) for t in times) / len(times)


def force_rate(nlp: NlpFormulation):
    """Sum of squared force derivatives at the force nodes [N^2/s^2]."""
    return sum(ca.sumsqr(d) for i in range(len(LEGS)) for d in nlp.force[i][1])


def _wheel_nodes(nlp: NlpFormulation, i: int, contact_only: bool = False):
    """(node index, base state source) at every node of wheel i's motion spline: each
    polynomial's start (at a symbolic time, within its window) and the spline's last node (at the
    fixed final time T); the source is `NlpFormulation.base_state_source`'s (name, function,
    arguments) of the base state there. With `contact_only`, the nodes on the ground: those of
    the contact phases, their lift-off nodes (the first of the next swing) included."""
    out, contact = [], nlp.wheels[i].contact
    for poly in nlp.motion_polys(i):
        lift_off = poly.index == 0 and poly.phase > 0 and contact[poly.phase - 1]
        if contact_only and not (contact[poly.phase] or lift_off):
            continue
        window = nlp.time_window(i, poly.phase, poly.f0, poly.f0)
        out.append((poly.node, nlp.base_state_source(poly.start, window)))
    if not contact_only or nlp.wheels[i].contact[-1]:
        pos, vel, _, eul, erate, _ = nlp.base_at(nlp.T)
        out.append((len(nlp.motion[i][0]) - 1, ("fixed", lambda *state: state, [pos, eul, vel, erate])))
    return out


def _node_term(nlp: NlpFormulation, name: str, term, before: list, source) -> ca.SX:
    """One node's cost term, `term(*before, pos, eul, vel, erate)`, as a batched kernel call
    taking the base state by its source (`NlpFormulation.base_state_source`)."""
    tag, state, args = source
    fn = with_state(term, len(before), len(args), state)
    return nlp.kernels(f"{name}_{tag}", fn, [*before, *args], batch=True)[0]


def _speed_term(v, pos, eul, vel, erate):
    return ca.sumsqr(v - vel)


def _offset_term(p, nominal, pos, eul, vel, erate):
    return ca.sumsqr(rotation_matrix(eul).T @ (p - pos) - nominal)


def wheel_speed(nlp: NlpFormulation):
    """Mean squared velocity of the wheels' nodes relative to the base's velocity [m^2/s^2]:
    wheels roll under their hips and swing no faster than they must. Without it the node
    velocities, which no constraint fixes along the rolling direction, let the cubics flail
    between the nodes where the constraints hold; the last node is included for the same
    reason (nothing else fixes its velocity)."""
    total, count = 0, 0
    for i in range(len(LEGS)):
        V = nlp.motion[i][1]
        for node, source in _wheel_nodes(nlp, i):
            total, count = total + _node_term(nlp, "wheel_speed", _speed_term, [V[node]], source), count + 1
    return total / count


def wheel_offset(nlp: NlpFormulation):
    """Mean squared offset [m^2] of the wheels' nodes on the ground (contact phases and their
    lift-off nodes) from their nominal positions under the hips (base frame). Nothing else fixes
    where along its rolling direction, within the kinematic box, a wheel rolls: without it (and
    `force_norm`) a small change of the goal moves planned wheels by centimetres. The lift-off
    nodes are included because a swing's start is otherwise free as well: re-solving a plan from
    its own solution could move it at an equal cost."""
    total, count = 0, 0
    for i in range(len(LEGS)):
        P = nlp.motion[i][0]
        for node, source in _wheel_nodes(nlp, i, contact_only=True):
            term = _node_term(nlp, "wheel_offset", _offset_term, [P[node], nlp.nominal_contact_B[i]], source)
            total, count = total + term, count + 1
    return total / max(count, 1)


def force_norm(nlp: NlpFormulation):
    """Mean squared contact force at the force nodes, in units of a quarter of the robot's weight: picks the
    least internal force among the distributions that balance the base."""
    total, count = 0, 0
    for i in range(len(LEGS)):
        for f in nlp.force[i][0]:
            total, count = total + ca.sumsqr(f / nlp.f_scale), count + 1
    return total / max(count, 1)


def swing_acc(nlp: NlpFormulation):
    """Mean squared acceleration [m^2/s^4] of the wheels' swing polynomials at their ends. Nothing
    else fixes where a swing's middle node lies above its clearance (its velocity is
    `wheel_speed`'s): with the `joint_speed` rows' barriers a re-solve of a short trot from its
    own plan moved such nodes by up to 3.8 mm at an equal cost (`test_the_optimum_is_unique`
    allows 1 mm); convex in the node positions, this picks the smoothest swing."""
    total, count = 0, 0
    for i in range(len(LEGS)):
        P, V = nlp.motion[i]
        for poly in nlp.motion_polys(i):
            if nlp.wheels[i].contact[poly.phase]:
                continue
            k, d = poly.node, poly.duration
            for s in (0.0, d):
                total, count = total + ca.sumsqr(hermite(P[k], V[k], P[k + 1], V[k + 1], d, s)[2]), count + 1
    return total / max(count, 1)


CostTerm = Callable[["NlpFormulation"], ca.SX]

COSTS: dict[str, CostTerm] = {
    "base_acc": base_acc,
    "euler_acc": euler_acc,
    "force_rate": force_rate,
    "wheel_speed": wheel_speed,
    "wheel_offset": wheel_offset,
    "force_norm": force_norm,
    "swing_acc": swing_acc,
}
