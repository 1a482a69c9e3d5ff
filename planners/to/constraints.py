"""Constraint families of the TO (thesis §2.2.2), one function each, registered by name in
`CONSTRAINTS` (the one registry: `planners.to.formulation.ALL_CONSTRAINTS` is its keys).

Each function receives the `NlpFormulation` (the variables, their splines and the problem's
parameters) and adds its rows with ``nlp.add(family, expr, lb, ub, time)``: `time` [s] is when
the motion the rows constrain is (a number, or an expression of the phase durations), so that a
re-plan can release the rows of the past (`NlpFormulation.row_times`): the time of the point they
constrain, or for the rows at a contact polynomial's middle, which stand for its interior, the
polynomial's end. `TOConfig.constraints`
lists the active ones, so a family is added or switched off in one place, and a new family is
one function and one registry entry. Contact frame of a wheel (non-steerable): normal n of the terrain, lateral axis
l = n x d / |n x d| with d = (cos yaw, sin yaw, 0) the base's heading, rolling direction t = l x n.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from functools import partial
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from planners.to.joint_speed import LegGeometry, leg_geometry, leg_joint_rates
from planners.to.kernels import with_state
from planners.to.splines import euler_rates_matrix, hermite, rotation_matrix, select_spline
from wl_envs.constants import FRICTION_FACETS, GRAVITY_W, STANDARD_GRAVITY
from wl_envs.robot.params import LEGS

if TYPE_CHECKING:
    from planners.to.formulation import NlpFormulation


def contact_nodes(nlp: NlpFormulation, i: int) -> list[tuple]:
    """Nodes of wheel i's contact phases: (phase j, motion node, force node, time expression,
    fraction of the phase).

    In a contact phase the motion and force splines have the same polynomials, so their nodes
    coincide in time."""
    out, motion_node, force_node, ws = [], 0, 0, nlp.wheels[i]
    for j, (n, contact) in enumerate(zip(ws.n_polys, ws.contact, strict=True)):
        if contact:
            for m in range(n + 1):
                s, e = nlp.phase_starts[i][j], nlp.phase_ends[i][j]
                f = ws.fractions[j][m]
                time = s if m == 0 else e if m == n else s + f * (e - s)
                out.append((j, motion_node + m, force_node + m, time, f))
            force_node += n + 1
        motion_node += n
    return out


def _at_contact(nlp: NlpFormulation, name: str, point: Callable, i: int, j: int, frac: float, time, args: list):
    """``point(*args, pos, eul, vel, erate)``: rows of wheel i at `frac` of its phase j (at
    `time`) that read the base state there, computed by one batched kernel per family and
    base-state source (`planners.to.kernels`, `planners.to.assembly`). The state enters by its
    source (`NlpFormulation.base_state_source`), so the kernel's arguments stay affine in the
    decision vector, and the terrain, which the kernel closes over, is in its graph once instead of
    in every row's (the Rough's rows held 3.9 M instructions of Hessian inline)."""
    source, state, state_args = nlp.base_state_source(time, nlp.time_window(i, j, frac, frac))
    fn = with_state(partial(point, nlp), len(args), len(state_args), state)
    (rows,) = nlp.kernels(f"{name}_{source}", fn, [*args, *state_args], batch=True)
    return rows


def _contact_frame(nlp: NlpFormulation, p, eul) -> tuple:
    """(normal, lateral, rolling) unit vectors of a wheel in contact at `p`, base at Euler angles `eul`."""
    n, _ = nlp.normal_at(p[0], p[1])
    return _frame(n, eul[2])


def _frame(n, yaw) -> tuple:
    """(normal, lateral, rolling) unit vectors for the terrain normal `n` and the heading `yaw`."""
    d = ca.vertcat(ca.cos(yaw), ca.sin(yaw), 0)
    lateral = ca.cross(n, d)
    lateral = lateral / ca.norm_2(lateral)
    return n, lateral, ca.cross(lateral, n)


def _contact_midpoints(nlp: NlpFormulation, i: int) -> Iterator[tuple]:
    """(phase j, time, phase fraction, the polynomial's (x0, v0, x1, v1, duration), its end time)
    at the middle of each contact polynomial."""
    P, V = nlp.motion[i]
    for poly in nlp.motion_polys(i):
        if nlp.wheels[i].contact[poly.phase]:
            k, d = poly.node, poly.duration
            ends = [P[k], V[k], P[k + 1], V[k + 1], d]
            yield poly.phase, poly.start + 0.5 * d, 0.5 * (poly.f0 + poly.f1), ends, poly.end


def _midpoint(x0, v0, x1, v1, d) -> tuple:
    """(position, velocity) at the middle of the polynomial (x0, v0) -> (x1, v1) of duration `d`."""
    p, v, _ = hermite(x0, v0, x1, v1, d, 0.5 * d)
    return p, v


def dynamics(nlp: NlpFormulation) -> None:
    """Single-rigid-body dynamics (eqs. 2.6-2.7) at the collocation points, scaled by m g: the
    `ControlModel`'s body, as the MPC's (`controllers.mpc`): its composite inertia about the CoM
    c = r + R c_B, the moments of the contact forces about c; the base acceleration stands for the
    CoM's (the MPC's approximation: they differ by the rotation of c_B, 6.9 cm long)."""
    body = np.r_[nlp.mass, nlp.inertia.ravel(), nlp.com_B]
    points = []
    for t in nlp.grid(nlp.config.dynamics_dt):
        candidates = [
            (nlp._candidates(i, nlp.force_polys(i), t, t), nlp._candidates(i, nlp.motion_polys(i), t, t))
            for i in range(len(LEGS))
        ]
        points.append((t, candidates))
    pad = max(1, max(len(c) for _, wheels in points for pair in wheels for c in pair))
    for t, candidates in points:
        args = list(nlp.base_at(t))
        for i, (force_polys, motion_polys) in enumerate(candidates):
            args += nlp.selection_args(t, force_polys, *nlp.force[i], pad)
            args += nlp.selection_args(t, motion_polys, *nlp.motion[i], pad)
        (rows,) = nlp.kernels(f"dynamics_{pad}", lambda *a: _dynamics_point(nlp, *a), [*args, body], batch=True)
        nlp.add("dynamics", rows, 0.0, 0.0, t)


def _dynamics_point(nlp, pos, vel, acc, eul, erate, eacc, *wheels_and_body):
    """The dynamics rows at one point: the base state, per wheel the `select_spline` arguments of
    its force and of its contact point, and the body's (mass, inertia (row-major), CoM offset)."""
    *wheels, body = wheels_and_body
    m, inertia_B, com_B = body[0], ca.reshape(body[1:10], 3, 3).T, body[10:13]
    scale = m * STANDARD_GRAVITY
    R = rotation_matrix(eul)
    com = pos + R @ com_B
    total_f, total_tau = 0, 0
    n = len(wheels) // (2 * len(LEGS))
    for i in range(len(LEGS)):
        f = select_spline(*wheels[2 * i * n : (2 * i + 1) * n])[0]
        p = select_spline(*wheels[(2 * i + 1) * n : (2 * i + 2) * n])[0]
        total_f = total_f + f
        total_tau = total_tau + ca.cross(p - com, f)
    omega, domega = nlp.angular_velocity(eul, erate, eacc)
    inertia_W = R @ inertia_B @ R.T
    linear = m * acc - total_f - m * GRAVITY_W
    angular = inertia_W @ domega + ca.cross(omega, inertia_W @ omega) - total_tau
    return ca.vertcat(linear / scale, angular / (0.3 * scale))


def base_continuity(nlp: NlpFormulation) -> None:
    """Continuous base acceleration (linear and Euler) at every interior base node: the Hermite
    cubics are only C1, and an acceleration jump at a node breaks the dynamics just beside it
    however densely they are collocated (the force splines are continuous)."""
    P, V, E, R = nlp.base_nodes
    dt = nlp.base_dt
    for k in range(1, nlp.n_base):
        for X, D in ((P, V), (E, R)):
            _, _, left = hermite(X[k - 1], D[k - 1], X[k], D[k], dt, dt)
            _, _, right = hermite(X[k], D[k], X[k + 1], D[k + 1], dt, 0.0)
            nlp.add("base_continuity", (left - right) * dt * dt, 0.0, 0.0, k * dt)


def kinematic_range(nlp: NlpFormulation) -> None:
    """Each wheel's contact point within a box around its nominal position in the base frame,
    at quarters of every wheel polynomial (coarser checks let the cubics overshoot the box
    between them by centimetres on the fine grid), and at the first node."""
    low, high = np.asarray(nlp.config.box_low), np.asarray(nlp.config.box_high)
    for i in range(len(LEGS)):
        P, V = nlp.motion[i]
        polys = nlp.motion_polys(i)
        for poly in polys:
            k, d = poly.node, poly.duration
            fractions = (0.25, 0.5, 0.75, 1.0)
            if k == 0:
                fractions = (0.0, *fractions)
            for f in fractions:
                frac = poly.f0 + f * (poly.f1 - poly.f0)
                time = poly.start + f * d
                source, state, state_args = nlp.base_state_source(time, nlp.time_window(i, poly.phase, frac, frac))
                args = [P[k], V[k], P[k + 1], V[k + 1], d, f, *state_args, nlp.nominal_contact_B[i]]
                fn = with_state(_box_offset, 6, len(state_args), state)
                (rel,) = nlp.kernels(f"kinematic_range_{source}", fn, args, batch=True)
                nlp.add("kinematic_range", rel, low, high, time)


def _box_offset(x0, v0, x1, v1, d, f, pos, eul, vel, erate, nominal):
    """The contact point at `f` of the polynomial (x0, v0) -> (x1, v1) of duration `d`, in the base
    frame (base at `pos`, `eul`), minus its `nominal` position."""
    p, _, _ = hermite(x0, v0, x1, v1, d, f * d)
    return rotation_matrix(eul).T @ (p - pos) - nominal


def terrain(nlp: NlpFormulation) -> None:
    """In contact: the contact point on the terrain (2.8) and its velocity tangent to it at every
    node, and on the terrain at every polynomial's midpoint."""
    for i in range(len(LEGS)):
        P, V = nlp.motion[i]
        for _, node, _, time, _ in contact_nodes(nlp, i):
            (rows,) = nlp.kernels("terrain", partial(_on_terrain, nlp), [P[node], V[node]], batch=True)
            nlp.add("terrain", rows, 0.0, 0.0, time)
        for _, _, _, poly, end in _contact_midpoints(nlp, i):  # they hold the polynomial's interior
            (row,) = nlp.kernels("terrain_mid", partial(_on_terrain_mid, nlp), poly, batch=True)
            nlp.add("terrain", row, 0.0, 0.0, end)


def _on_terrain(nlp, p, v):
    _, (gx, gy) = nlp.normal_at(p[0], p[1])
    return ca.vertcat(p[2] - nlp.terrain.height_smooth(p[0], p[1]), v[2] - gx * v[0] - gy * v[1])


def _on_terrain_mid(nlp, *poly):
    p, _ = _midpoint(*poly)
    return p[2] - nlp.terrain.height_smooth(p[0], p[1])


def rolling(nlp: NlpFormulation) -> None:
    """In contact: no lateral velocity of the contact point in the contact frame (2.12)."""
    for i in range(len(LEGS)):
        P, V = nlp.motion[i]
        for j, node, _, time, frac in contact_nodes(nlp, i):
            row = _at_contact(nlp, "rolling", _lateral_speed, i, j, frac, time, [P[node], V[node]])
            nlp.add("rolling", row, 0.0, 0.0, time)
        for j, time, frac, poly, end in _contact_midpoints(nlp, i):
            row = _at_contact(nlp, "rolling_mid", _lateral_speed_mid, i, j, frac, time, poly)
            nlp.add("rolling", row, 0.0, 0.0, end)


def _lateral_speed(nlp, p, v, pos, eul, vel, erate):
    _, lateral, _ = _contact_frame(nlp, p, eul)
    return ca.dot(v, lateral)


def _lateral_speed_mid(nlp, x0, v0, x1, v1, d, pos, eul, vel, erate):
    return _lateral_speed(nlp, *_midpoint(x0, v0, x1, v1, d), pos, eul, vel, erate)


def _force_nodes(nlp: NlpFormulation) -> Iterator[tuple]:
    """Per force node: (wheel i, phase j, phase fraction, time, contact point, force [N])."""
    for i in range(len(LEGS)):
        P, F = nlp.motion[i][0], nlp.force[i][0]
        for j, node, fnode, time, frac in contact_nodes(nlp, i):
            yield i, j, frac, time, P[node], F[fnode]


def unilateral(nlp: NlpFormulation) -> None:
    """In contact: the normal force pushes (2.9)."""
    for _, _, _, time, p, f in _force_nodes(nlp):
        (row,) = nlp.kernels("unilateral", partial(_normal_force, nlp), [p, f], batch=True)
        nlp.add("unilateral", row, 0.0, np.inf, time)


def _normal_force(nlp, p, f):
    n, _ = nlp.normal_at(p[0], p[1])
    return ca.dot(f, n) / nlp.f_scale


def friction(nlp: NlpFormulation) -> None:
    """In contact: the friction pyramid about the terrain normal (2.10-2.11), with
    `wl_envs.constants.FRICTION_FACETS` facets inscribed in the cone |f_t| <= mu f_n.

    The thesis's (and TOWR's) pyramid bounds the rolling and lateral components by mu f_n each,
    which lets the tangential force reach sqrt(2) mu f_n: the shipped PaceForward and
    OverlapWalkCurve plans reached 1.13 and 1.06 mu f_n (up to 1.41 between the knots), outside
    the cone MuJoCo simulates. The facets come in opposite pairs, so each direction d_k gives
    -a f_n <= d_k . f_t <= a f_n with a = mu cos(pi / facets)."""
    for i, j, frac, time, p, f in _force_nodes(nlp):
        nlp.add("friction", _at_contact(nlp, "friction", _friction_rows, i, j, frac, time, [p, f]), 0.0, np.inf, time)


def _friction_rows(nlp, p, f, pos, eul, vel, erate):
    half = FRICTION_FACETS // 2
    apothem = nlp.mu * np.cos(np.pi / FRICTION_FACETS)
    angles = np.pi * np.arange(half) / half
    directions = np.round(np.stack([np.cos(angles), np.sin(angles)], -1), 15)  # exact zeros on the axes
    n, lateral, roll = _contact_frame(nlp, p, eul)
    fn, ft, fl = ca.dot(f, n), ca.dot(f, roll), ca.dot(f, lateral)
    rows = [apothem * fn + sign * (c * ft + s * fl) for c, s in directions for sign in (-1.0, 1.0)]
    return ca.vertcat(*rows) / nlp.f_scale


def traction(nlp: NlpFormulation) -> None:
    """In contact: the rolling-direction force within what the wheel torque can give (tau / r)."""
    for i, j, frac, time, p, f in _force_nodes(nlp):
        nlp.add("traction", _at_contact(nlp, "traction", _rolling_force, i, j, frac, time, [p, f]), -1.0, 1.0, time)


def _rolling_force(nlp, p, f, pos, eul, vel, erate):
    _, _, roll = _contact_frame(nlp, p, eul)
    return ca.dot(f, roll) / nlp.f_max


def hip_torque(nlp: NlpFormulation) -> None:
    """In contact: the HAA and HFE torques a massless leg needs to transmit its contact force --
    the force's moment about each joint axis (base x through the HAA origin, base y through the
    HFE origin) -- within `TOConfig.hip_torque_fraction` of the torque limit. Not in the thesis's
    TO: without it the Gap's plan loads the hind hips to their limit while the front pair is over
    the gap, and the base sinks there in MuJoCo."""
    limit = nlp.config.hip_torque_fraction * nlp.robot.leg_torque_limit
    for i, leg in enumerate(LEGS):
        P, F = nlp.motion[i][0], nlp.force[i][0]
        haa_B, hfe_B = nlp.robot.hip_joints_B(leg)
        for j, node, fnode, time, frac in contact_nodes(nlp, i):
            source, state, state_args = nlp.base_state_source(time, nlp.time_window(i, j, frac, frac))
            args = [P[node], F[fnode], *state_args, haa_B, hfe_B]
            fn = with_state(_hip_torques, 2, len(state_args), state)
            (rows,) = nlp.kernels(f"hip_torque_{source}", fn, args, batch=True)
            nlp.add("hip_torque", rows / limit, -1.0, 1.0, time)


def _hip_torques(p, f, pos, eul, vel, erate, haa_B, hfe_B):
    """(HAA, HFE) torques [N m] of the force `f` at `p` about the joint axes (base x through
    `haa_B`, base y through `hfe_B`; base at `pos`, `eul`)."""
    R = rotation_matrix(eul)
    tau_haa = ca.dot(R[:, 0], ca.cross(p - (pos + R @ haa_B), f))
    tau_hfe = ca.dot(R[:, 1], ca.cross(p - (pos + R @ hfe_B), f))
    return ca.vertcat(tau_haa, tau_hfe)


def swing_clearance(nlp: NlpFormulation) -> None:
    """Each swing's middle node above its lift-off and touch-down heights and the terrain."""
    for i in range(len(LEGS)):
        P, node = nlp.motion[i][0], 0
        for j, (n, contact) in enumerate(zip(nlp.wheels[i].n_polys, nlp.wheels[i].contact, strict=True)):
            if not contact:
                args = [P[node], P[node + n // 2], P[node + n]]
                (rows,) = nlp.kernels("swing_clearance", partial(_swing_heights, nlp), args, batch=True)
                nlp.add("swing_clearance", rows, nlp.config.swing_clearance, np.inf, nlp.phase_starts[i][j])
            node += n


def _swing_heights(nlp, lift, mid, land):
    """The swing's middle node's height above its lift-off, its touch-down and the terrain."""
    return ca.vertcat(mid[2] - lift[2], mid[2] - land[2], mid[2] - nlp.terrain.height_smooth(mid[0], mid[1]))


def wheel_clearance(nlp: NlpFormulation) -> None:
    """The whole wheel, not only its lowest point, above the terrain in swing.

    The other families treat a wheel as its contact point; a swinging wheel is a disc of radius r
    in the plane of the base's heading d. Its lower rim at angle a from the bottom point p is
    (p + r sin(a) d, p_z + r (1 - cos a)), and the rim clears the terrain where
    ``p_z + r (1 - cos a) - h(p + (r sin a + sign(a) dx) d) >= dz`` at the angles
    `TOConfig.wheel_clearance_angles` (a = 0: the bottom point itself, no margin), at the points
    `joint_speed_points_swing` of every swing polynomial short of the touch-down. The margins
    (dx, dz) = `TOConfig.wheel_clearance_margin` cover the smoothed surface's rounding of a sharp
    edge and the controllers' lag behind the swing; on a level rim (h constant) the rows with
    a != 0 ask p_z >= dz - r (1 - cos a), at most 6.4 mm (a = 35 deg), which a swing passes
    within a few hundredths of a second of its lift-off: they bind near a rise in the terrain.
    Measured on Stairs: dx = 0.06 m is three edge widths of the smoothed step (95 % of its height):
    with 0.04 m the plan passed the step's edge within 1 mm and the expert's tracked front wheel
    struck it (1.5 kN, knee at 8 rad/s); with dz = 0.01 m the plan cleared it by 12 mm and the
    tracked wheel, 13 mm below its plan at 3 m/s, still touched it (1.2 kN, 8.5 rad/s).

    Without it the shipped Stairs plan drove the front wheels 4.7 cm into the step's riser
    (the fine grid's ``wheel_clearance``), and the expert's leg joints passed their speed limit
    in the impact. No rows on flat terrain: nothing rises there.
    """
    if nlp.terrain.kind == "flat":
        return
    for i in range(len(LEGS)):
        P, V = nlp.motion[i]
        for poly in nlp.motion_polys(i):
            if nlp.wheels[i].contact[poly.phase]:
                continue
            last = poly.index == poly.count - 1
            for f in nlp.config.joint_speed_points_swing:
                if last and f >= 1.0:
                    continue  # the touch-down: the wheel is on the surface there
                k, d = poly.node, poly.duration
                frac = poly.f0 + f * (poly.f1 - poly.f0)
                time, args = poly.start + f * d, [P[k], V[k], P[k + 1], V[k + 1], d, f]
                rows = _at_contact(nlp, "wheel_clearance", _rim_clearance, i, poly.phase, frac, time, args)
                nlp.add("wheel_clearance", rows, 0.0, np.inf, time)


def _rim_clearance(nlp, x0, v0, x1, v1, d, f, pos, eul, vel, erate):
    """`wheel_clearance`'s rows at `f` of the swing polynomial (x0, v0) -> (x1, v1) of duration `d`."""
    cfg, r, h = nlp.config, nlp.robot.wheel_radius, nlp.terrain.height_smooth
    dx, dz = cfg.wheel_clearance_margin
    p, _, _ = hermite(x0, v0, x1, v1, d, f * d)
    heading = ca.vertcat(ca.cos(eul[2]), ca.sin(eul[2]))
    rows = []
    for a in np.radians(cfg.wheel_clearance_angles):
        reach = r * np.sin(a) + np.sign(a) * dx
        at = p[:2] + reach * heading
        margin = dz if a != 0 else 0.0
        rows.append(p[2] + r * (1 - np.cos(a)) - h(at[0], at[1]) - margin)
    return ca.vertcat(*rows)


def joint_speed_terms(nlp: NlpFormulation) -> list:
    """Per point of the `joint_speed` family (see there): (leg rates (HAA, HFE, KFE) [rad/s], the
    wheel's rolling speed [m/s], the point's time [s]) as casadi expressions, built once per NLP
    (one kernel for the contact points, one for the swing points: `planners.to.kernels`)."""
    if "joint_speed_terms" in nlp.cache:
        return nlp.cache["joint_speed_terms"]
    out = []
    for i, leg in enumerate(LEGS):
        geom = leg_geometry(nlp.robot, leg)
        geometry = np.r_[geom.haa_B, geom.signs, geom.x0, geom.z0, geom.d, geom.l1, geom.l2]
        P, V = nlp.motion[i]
        for poly in nlp.motion_polys(i):
            k, d = poly.node, poly.duration
            contact = nlp.wheels[i].contact[poly.phase]
            points = nlp.config.joint_speed_points_contact if contact else nlp.config.joint_speed_points_swing
            first = poly.node - poly.index  # the phase's first node
            ends = ca.horzcat(P[first], P[first + poly.count])  # lift-off and touch-down (a swing's normals)
            for f in points if k else (0.0, *points):
                # the phase fraction written as the other families write it (their frames are cached by it)
                frac = {0.0: poly.f0, 0.5: 0.5 * (poly.f0 + poly.f1), 1.0: poly.f1}.get(
                    f, poly.f0 + f * (poly.f1 - poly.f0)
                )
                time = poly.start + f * d
                source, state, state_args = nlp.base_state_source(time, nlp.time_window(i, poly.phase, frac, frac))
                point = partial(_joint_speed_point, nlp, contact)
                rates, rolling = nlp.kernels(
                    f"joint_speed_{'contact' if contact else 'swing'}_{source}",
                    with_state(point, 6, len(state_args), state),
                    [P[k], V[k], P[k + 1], V[k + 1], d, f, *state_args, ends, frac, geometry],
                    batch=True,
                )
                out.append((rates, rolling, time))
    nlp.cache["joint_speed_terms"] = out
    return out


def _joint_speed_point(nlp, contact, x0, v0, x1, v1, d, f, pos, eul, vel, erate, ends, frac, geometry):
    """One `joint_speed` point's (leg rates, rolling speed): the contact point at `f` of the
    polynomial (x0, v0) -> (x1, v1) of duration `d`, the base state there, the phase's end points
    `ends` and the point's phase fraction `frac` (a swing's normal), the leg's `geometry`."""
    geom = LegGeometry(geometry[0:3], (geometry[3], geometry[4]), *(geometry[k] for k in range(5, 10)))
    p, v, _ = hermite(x0, v0, x1, v1, d, f * d)
    R = rotation_matrix(eul)
    if contact:
        n, _ = nlp.normal_at(p[0], p[1])
    else:  # as the IK: the lift-off normal turning into the touch-down normal
        lift, _ = nlp.normal_at(ends[0, 0], ends[1, 0])
        touch, _ = nlp.normal_at(ends[0, 1], ends[1, 1])
        n = (1 - frac) * lift + frac * touch
        n = n / ca.norm_2(n)
    rel = R.T @ (p + nlp.robot.wheel_radius * n - pos)
    omega_B = R.T @ (euler_rates_matrix(eul) @ erate)
    v_rel = R.T @ (v - vel) - ca.cross(omega_B, rel)
    rates = ca.vertcat(*leg_joint_rates(rel - geom.haa_B, v_rel, geom, ca.sqrt, ca.fmax))
    if contact:
        _, _, roll = _frame(n, eul[2])
        rolling = ca.dot(v, roll)
    else:
        rolling = ca.dot(vel, ca.vertcat(ca.cos(eul[2]), ca.sin(eul[2]), 0))
    return rates, rolling


def joint_speed(nlp: NlpFormulation) -> None:
    """The joint speeds the motion asks of the robot (`planners.ik`'s convention) within
    `TOConfig.joint_speed_fraction` of their limits, at `TOConfig.joint_speed_points_swing` of
    every swing polynomial (quarters by default), at `joint_speed_points_contact` of every contact
    polynomial (its middle and end) and at the first node:

    - leg joints: the HAA, HFE and KFE rates that move the wheel centre (the contact point plus
      r n: the terrain normal in contact, in a swing the lift-off normal turning into the
      touch-down normal, `planners.ik.wheel_normals`; its rate neglected as in the IK) relative
      to its hip, in closed form through the leg's kinematics
      (`planners.to.joint_speed.leg_joint_rates`: J_leg^-1 v);
    - wheels: in contact the rolling speed over the radius, v . t / r (t the rolling direction);
      in swing the IK spins the wheel at the base's speed along its heading, bounded alike.

    Not in the thesis's TO, which bounds no joint speed: without it the shipped references asked
    up to 24 rad/s of the legs and 142 rad/s of the wheels (limits 7.5 and 40)."""
    robot = nlp.robot
    fraction = nlp.config.joint_speed_fraction
    leg_limit = fraction * robot.joint_velocity_limit
    roll_limit = fraction * robot.wheel_velocity_limit * robot.wheel_radius
    for rates, rolling, time in joint_speed_terms(nlp):
        nlp.add("joint_speed", rates / leg_limit, -1.0, 1.0, time)
        nlp.add("joint_speed", rolling / roll_limit, -1.0, 1.0, time)


ConstraintFamily = Callable[["NlpFormulation"], None]

CONSTRAINTS: dict[str, ConstraintFamily] = {
    "dynamics": dynamics,
    "base_continuity": base_continuity,
    "kinematic_range": kinematic_range,
    "terrain": terrain,
    "rolling": rolling,
    "unilateral": unilateral,
    "friction": friction,
    "traction": traction,
    "swing_clearance": swing_clearance,
    "wheel_clearance": wheel_clearance,
    "hip_torque": hip_torque,
    "joint_speed": joint_speed,
}
"""The constraint families by name, in the order their rows enter the NLP. Structural, hence
always met and not listed: the initial and goal state (variable bounds), zero force in swing
(the force spline has no swing polynomials) and the total duration per wheel (durations are
differences of switch times between 0 and T)."""
