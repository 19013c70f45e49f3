"""Rotations, material points and joint kinematics in CasADi SX.

A joint's kinematic step maps the parent's pose and body-frame velocities to the child's, with the
partial derivatives the recursive Jacobian needs. Root joints (on the ground) are a free joint
(3-D: position and quaternion; planar: position and angle) or a prescribed motion of the frame.
"""

from __future__ import annotations

import casadi as ca

from . import expr as ex
from .layout import multiplicity, sorted_indices
from .params import point_size

QUAT_GAIN = 1.0        # 1/s, drift control of the quaternion norm


def vee(S):
    return ca.vertcat(S[2, 1], S[0, 2], S[1, 0])


def rodrigues(k, th):
    """Rotation by the angle ``th`` about the unit axis ``k``."""
    K = ca.SX(3, 3)
    K[0, 1], K[0, 2], K[1, 0], K[1, 2], K[2, 0], K[2, 1] = -k[2], k[1], k[2], -k[0], -k[1], k[0]
    return ca.SX.eye(3) + ca.sin(th) * K + (1 - ca.cos(th)) * (K @ K)


def rodrigues_vec(th):
    """Rotation matrix of the rotation vector ``th`` (exact; smooth at 0 via a series guard)."""
    a2 = ca.dot(th, th)
    K = ca.skew(th)
    # sin(a)/a and (1-cos a)/a^2 with their Taylor series near 0
    s1 = ca.if_else(a2 < 1e-8, 1 - a2 / 6, ca.sin(ca.sqrt(a2)) / ca.sqrt(a2 + 1e-300))
    s2 = ca.if_else(a2 < 1e-8, 0.5 - a2 / 24, (1 - ca.cos(ca.sqrt(a2))) / (a2 + 1e-300))
    return ca.SX.eye(3) + s1 * K + s2 * (K @ K)


def quat_matrix(q):
    qn = q / ca.norm_2(q)
    w, x, y, z = qn[0], qn[1], qn[2], qn[3]
    return ca.vertcat(
        ca.horzcat(1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
        ca.horzcat(2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
        ca.horzcat(2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)))


def quat_rate(q, om):
    """dq/dt for body-frame angular velocity ``om``, with a drift control of |q|."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    Xi = ca.vertcat(ca.horzcat(-x, -y, -z), ca.horzcat(w, -z, y), ca.horzcat(z, w, -x), ca.horzcat(-y, x, w))
    return 0.5 * (Xi @ om) + QUAT_GAIN * (1 - ca.dot(q, q)) * q


def half_quadratic(W, eta, n: int, order: int = 2):
    """The higher-order displacement of a point, 1/2 eta^T w eta (+ 1/24 sum psi4 eta^4 with ``order`` 4),
    from its w (and q) entries stacked as in :func:`symflex.params.point_entries`."""
    out = 0.5 * sum(eta[i] * eta[j] * W[3 * (n * i + j):3 * (n * i + j) + 3] for i in range(n) for j in range(n))
    if order >= 4:
        base = 3 * n * n
        for k, ix in enumerate(sorted_indices(n, 4)):
            mono = eta[ix[0]] * eta[ix[1]] * eta[ix[2]] * eta[ix[3]]
            out = out + (multiplicity(ix) / 24.0) * mono * W[base + 3 * k:base + 3 * k + 3]
    return out


def point_split(pt, n: int, order: int):
    """(r, U, Th, u2(eta)) of a point's parameter block; u2 is the higher-order displacement
    (``order``: 0, 2 or 4)."""
    r = pt[:3]
    if not n:
        return r, type(pt)(3, 0), type(pt)(3, 0), lambda eta: 0
    U = ca.reshape(pt[3:3 + 3 * n], 3, n)
    Th = ca.reshape(pt[3 + 3 * n:3 + 6 * n], 3, n)

    def u2(eta):
        return half_quadratic(pt[3 + 6 * n:], eta, n, order) if order else 0
    return r, U, Th, u2


def section_rotation(Th, eta, etad, n: int, planar: bool = False):
    """D(Th eta), the small rotation of the material at a point, and its angular velocity in the
    turned frame. In a planar scene the rotation is about z (the modes' rotations have no x, y
    components), which is exact and much cheaper than the general rotation vector."""
    if not n:
        return ca.SX.eye(3), ca.SX.zeros(3)
    if planar:
        z = ca.DM([0.0, 0.0, 1.0])
        return rodrigues(z, Th[2, :] @ eta), z * (Th[2, :] @ etad)
    D = rodrigues_vec(Th @ eta)
    return D, vee(D.T @ ca.reshape(ca.jacobian(ca.vec(D), eta) @ etad, 3, 3))


def kin_step(key, j, n_p: int, second: int = 0, n_c: int = 0, second_c: int = 0, planar: bool = False):
    """SX function of one joint's kinematic step, from the parent's pose and body-frame velocities
    w_p = (v_p, omega_p) and their bias derivative g_p (the part of dw_p/dt not due to udot) to the
    child's, with the partial derivatives the recursive Jacobian needs::

        (R_p, A_p, w_p, g_p, eta_p, etadot_p, s, sdot, point) -> (R, A, w, g, X = dw/dw_p, L = dw/d(etadot_p, sdot),
                                                                  g_local = g - X g_p)

    A_rel = D(Th eta_p) Q(s) A0, rho = r + U eta_p (+ 1/2 eta_p^T w eta_p with second-order shapes)
    (+ D axis s, prismatic);
    v = A_rel^T (v_p + omega_p x rho + rho_dot), omega = A_rel^T omega_p + A0^T (Q^T omega_D + omega_Q).

    With ``n_c`` > 0 the child's frame is not attached at the joint (centroidal, Buckens, free-mode
    frames): the joint holds the child's root material point rho_c = r_c + U_c eta_c (+ higher orders),
    turned by D_c = D(Th_c eta_c), so the child's frame is A = A_J D_c^T, R = R_J - A rho_c, and the
    child's own modal coordinates and rates (extra inputs eta_c, etadot_c, point_c) enter w, g and L.
    """
    ns, nsd = {"revolute": (1, 1), "prismatic": (1, 1), "spherical": (4, 3)}.get(j.type, (0, 0))
    Rp, Ap = ca.SX.sym("R_p", 3), ca.SX.sym("A_p", 3, 3)
    wp, gp = ca.SX.sym("w_p", 6), ca.SX.sym("g_p", 6)
    ep, edp = ca.SX.sym("eta_p", n_p), ca.SX.sym("etadot_p", n_p)
    s, sd = ca.SX.sym("s", ns), ca.SX.sym("sdot", nsd)
    pt = ca.SX.sym("point", point_size(n_p, second))
    r, U, Th, u2 = point_split(pt, n_p, second)
    rho = r + U @ ep + u2(ep)
    D, omD = section_rotation(Th, ep, edp, n_p, planar)
    A0 = quat_matrix(ca.DM(j.quaternion))
    k = ca.DM(j.axis)
    Q, omQ, sdot_q = ca.SX.eye(3), ca.SX.zeros(3), sd
    if j.type == "revolute":
        Q, omQ = rodrigues(k, s[0]), k * sd[0]
    elif j.type == "spherical":
        Q, omQ, sdot_q = quat_matrix(s), sd, quat_rate(s, sd)
    elif j.type == "prismatic":
        rho = rho + D @ (k * s[0])
    Arel = D @ Q @ A0
    ec, edc = ca.SX.sym("eta_c", n_c), ca.SX.sym("etadot_c", n_c)
    ptc = ca.SX.sym("point_c", point_size(n_c, second_c) if n_c else 0)
    ql, qld = ca.vertcat(ep, s, ec), ca.vertcat(edp, sdot_q, edc)
    rho_dot = ca.jacobian(rho, ql) @ qld
    vp, omp = wp[:3], wp[3:]
    w = ca.vertcat(Arel.T @ (vp + ca.cross(omp, rho) + rho_dot), Arel.T @ omp + A0.T @ (Q.T @ omD + omQ))
    R, A = Rp + Ap @ rho, Ap @ Arel
    if n_c:   # the child's frame from the joint frame J through the child's root point
        rc, Uc, Thc, u2c = point_split(ptc, n_c, second_c)
        rho_c = rc + Uc @ ec + u2c(ec)
        Dc, omDc = section_rotation(Thc, ec, edc, n_c, planar)
        om_c = Dc @ (w[3:] - omDc)
        v_c = Dc @ w[:3] - ca.cross(om_c, rho_c) - ca.jacobian(rho_c, ec) @ edc
        w = ca.vertcat(v_c, om_c)
        A = A @ Dc.T
        R = R - A @ rho_c
    X = ca.jacobian(w, wp)
    g_local = ca.jacobian(w, ql) @ qld
    g = X @ gp + g_local
    L = ca.jacobian(w, ca.vertcat(edp, sd, edc))
    return ca.Function(f"kin_{key}", [Rp, Ap, wp, gp, ep, edp, s, sd, pt, ec, edc, ptc], [R, A, w, g, X, L, g_local],
                       ["R_p", "A_p", "w_p", "g_p", "eta_p", "etadot_p", "s", "sdot", "point", "eta_c", "etadot_c",
                        "point_c"], ["R", "A", "w", "g", "X", "L", "g_local"])


def motion_function(motion, planar: bool, params: dict, t, p, u) -> ca.Function:
    """The prescribed frame motion as an SX function (t, p, u) -> (R, A, w, g): position, orientation,
    body-frame velocities (v, omega) and their time derivative (the frame's quasi-accelerations).

    ``params`` maps scene parameter and input names to their SX entries of ``p`` and ``u``; inputs
    are held over a step, so the rates are the partial derivatives in t."""
    pv = dict(params, t=t)
    R = ca.vertcat(*[ex.to_casadi(e, pv) for e in motion.position])
    th = ex.to_casadi(motion.angle, pv)
    k = ca.DM(motion.axis)
    A = rodrigues(k, th)
    thd = ca.jacobian(th, t)
    om = k * thd
    v = A.T @ ca.jacobian(R, t)
    acc = ca.vertcat(ca.jacobian(v, t), k * ca.jacobian(thd, t))
    if planar and abs(motion.axis[2]) != 1.0:
        raise ValueError("motion.axis: a planar scene rotates about z, got " + str(list(motion.axis)))
    return ca.Function("motion", [t, p, u], [ca.densify(R), ca.densify(A), ca.densify(ca.vertcat(v, om)),
                                             ca.densify(acc)], ["t", "p", "u"], ["R", "A", "w", "g"])
