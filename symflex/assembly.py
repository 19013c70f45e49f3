"""Bodies joined by joints: assembly in joint coordinates by velocity projection.

Each body keeps its own sympy equations ``M_b wdot_b = f_b`` in its body frame
(w_b = (v_b, omega_b, etadot_b)); the system is assembled in CasADi, where
expression swell does not bite::

    w_b = J_b(q) u + (prescribed-joint terms),   wdot_b = J_b udot + gamma_b
    M = sum_b J_b^T M_b J_b,                     f = sum_b J_b^T (f_b - M_b gamma_b) + Q_drive

This is Kane's method with the Boltzmann-Hamel body equations as the
generalized inertia and active forces (docs/multibody.md explains the choice).
Kinematics are recursive: a child's frame origin sits at a material point of
its parent, displaced by the parent's deformation there, and turned by the
small rotation of the parent's cross-section (the mode shapes' slopes).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from . import expr as ex
from .lower import Lowering
from .validate import SceneError
from .model import (CasadiModel, Layout, _quat_matrix, _quat_rate, _rodrigues, body_loads, common_output,
                    equation_functions, output_function, point_params)

@dataclass(frozen=True)
class BodyModel:
    """One body of a jointed scene, ready for assembly."""

    spec: object          # scene BodySpec
    body: object          # ModalBody in its frame's basis
    equations: object     # BodyEquations


def _vee(S):
    return ca.vertcat(S[2, 1], S[0, 2], S[1, 0])


def points_needed(scene) -> dict:
    """Material points each body must carry in the parameter vector: {body: sorted names}."""
    need = {b.name: set() for b in scene.bodies}
    for b in scene.bodies:
        j = b.joint
        if j is not None and j.parent != "ground":
            need[j.parent].add(j.at)
    for ld in scene.loads:
        if ld.point:
            need[ld.body].add(ld.point)
    for o in scene.outputs:
        if o.point:
            need[o.body].add(o.point)
        need[o.body].update(o.points)
    for lp in scene.loops:
        need[lp.body_a].add(lp.point_a)
        if lp.body_b != "ground":
            need[lp.body_b].add(lp.point_b)
    return {k: sorted(v) for k, v in need.items()}


def parameter_layout(scene, bodies: list[BodyModel]) -> tuple:
    names = []
    pts = points_needed(scene)
    for bm in bodies:
        pre = f"{bm.spec.name}."
        n = bm.equations.structure.n_modes
        names += [pre + nm for nm, _ in bm.equations.params]
        for pt in pts[bm.spec.name]:
            names += [f"{pre}{pt}.r_{a}" for a in "xyz"]
            names += [f"{pre}{pt}.u{i+1}_{a}" for i in range(n) for a in "xyz"]
            names += [f"{pre}{pt}.th{i+1}_{a}" for i in range(n) for a in "xyz"]
        if bm.spec.damping_ratio > 0:
            names += [f"{pre}C_{i+1}_{j+1}" for i in range(n) for j in range(n)]
    names += [f"param.{k}" for k in scene.parameters]
    if any(scene.gravity):
        names += ["g_x", "g_y", "g_z"]
    if scene.loops:
        names.append("loop_stabilization")
    return tuple(names)


def build_multibody(name: str, scene, bodies: list[BodyModel]) -> CasadiModel:
    """CasADi functions of a scene of bodies joined by joints."""
    planar = scene.planar
    p_names = parameter_layout(scene, bodies)
    t = ca.SX.sym("t")
    p = ca.SX.sym("p", len(p_names))
    P = {nm: p[i] for i, nm in enumerate(p_names)}
    pvals = {k: P[f"param.{k}"] for k in scene.parameters}
    pvals["t"] = t
    g = ca.vertcat(P["g_x"], P["g_y"], P["g_z"]) if any(scene.gravity) else ca.SX.zeros(3)

    # ---- coordinates: per body its joint coordinates, then its modal coordinates
    q_parts, u_parts, qdot_parts, x_q, x_u = [], [], [], [], []
    sig, sigd, sig_val = [], [], []          # prescribed joint coordinates: symbols and their values
    pose = {"ground": (ca.SX.zeros(3), ca.SX.eye(3))}  # body -> (R, A)
    eta, etad, jq = {}, {}, {}
    for bm in bodies:
        b, j = bm.spec, bm.spec.joint
        n = bm.equations.structure.n_modes
        if j.type == "free":
            R, quat = ca.SX.sym(f"{b.name}_R", 3), ca.SX.sym(f"{b.name}_quat", 4)
            v, om = ca.SX.sym(f"{b.name}_v", 3), ca.SX.sym(f"{b.name}_omega", 3)
            A = _quat_matrix(quat)
            q_parts += [R, quat]
            u_parts += [v, om]
            qdot_parts += [A @ v, _quat_rate(quat, om)]
            x_q += [f"{b.name}.R_{a}" for a in "xyz"] + [f"{b.name}.quat_{a}" for a in "wxyz"]
            x_u += [f"{b.name}.v_{a}" for a in "xyz"] + [f"{b.name}.omega_{a}" for a in "xyz"]
            jq[b.name] = None
        elif j.type in ("revolute", "prismatic"):
            if j.drive == "prescribed":
                s, sd = ca.SX.sym(f"{b.name}_s"), ca.SX.sym(f"{b.name}_sdot")
                val = ex.to_casadi(j.value, pvals)
                sig.append(s)
                sigd.append(sd)
                sig_val.append(val)
                jq[b.name] = (s, sd)
            else:
                s, sd = ca.SX.sym(f"{b.name}_q"), ca.SX.sym(f"{b.name}_u")
                q_parts.append(s)
                u_parts.append(sd)
                qdot_parts.append(sd)
                x_q.append(f"{b.name}.q")
                x_u.append(f"{b.name}.u")
                jq[b.name] = (s, sd)
        elif j.type == "spherical":
            quat, om = ca.SX.sym(f"{b.name}_quat_rel", 4), ca.SX.sym(f"{b.name}_omega_rel", 3)
            q_parts.append(quat)
            u_parts.append(om)
            qdot_parts.append(_quat_rate(quat, om))
            x_q += [f"{b.name}.quat_rel_{a}" for a in "wxyz"]
            x_u += [f"{b.name}.omega_rel_{a}" for a in "xyz"]
            jq[b.name] = (quat, om)
        else:
            jq[b.name] = None
        e, ed = ca.SX.sym(f"{b.name}_eta", n), ca.SX.sym(f"{b.name}_etadot", n)
        eta[b.name], etad[b.name] = e, ed
        q_parts.append(e)
        u_parts.append(ed)
        qdot_parts.append(ed)
        x_q += [f"{b.name}.eta_{i+1}" for i in range(n)]
        x_u += [f"{b.name}.etadot_{i+1}" for i in range(n)]

    q = ca.vertcat(*q_parts)
    u = ca.vertcat(*u_parts)
    qdot = ca.vertcat(*qdot_parts)
    s_sym, sd_sym = ca.vertcat(*sig) if sig else ca.SX(0, 1), ca.vertcat(*sigd) if sigd else ca.SX(0, 1)
    sdd_sym = ca.SX.sym("sddot", s_sym.numel())

    # ---- recursive kinematics: pose (R, A) and body-frame velocities (v, omega) from the parent's.
    # A child's frame is A_b = A_p A_rel with A_rel = D(theta_J) Q A0: D the small rotation of the
    # parent's section at the joint, Q the joint's own rotation (revolute: Rot(axis, q); spherical: the
    # relative quaternion; else I). Its origin is at rho = r_J + U eta_p (+ D axis q for a prismatic
    # joint) in the parent frame. Exactly, with omega_D = vee(D^T dD/dt) and omega_Q = vee(Q^T dQ/dt):
    #   v_b = A_rel^T (v_p + omega_p x rho + rho_dot),  omega_b = A_rel^T omega_p + A0^T (Q^T omega_D + omega_Q)
    # Only the small rotation D(eta_p) is differentiated symbolically.
    vel = {"ground": (ca.SX.zeros(3), ca.SX.zeros(3))}
    for bm in bodies:
        b, j = bm.spec, bm.spec.joint
        if j.type == "free":
            R = ca.vertcat(*[q[x_q.index(f"{b.name}.R_{a}")] for a in "xyz"])
            quat = ca.vertcat(*[q[x_q.index(f"{b.name}.quat_{a}")] for a in "wxyz"])
            pose[b.name] = (R, _quat_matrix(quat))
            vel[b.name] = (ca.vertcat(*[u[x_u.index(f"{b.name}.v_{a}")] for a in "xyz"]),
                           ca.vertcat(*[u[x_u.index(f"{b.name}.omega_{a}")] for a in "xyz"]))
            continue
        Rp, Ap = pose[j.parent]
        vp, omp = vel[j.parent]
        if j.parent == "ground":
            rho, DJ, omD, rel_q, rel_qd = ca.DM(j.at), ca.SX.eye(3), ca.SX.zeros(3), [], []
        else:
            pm = next(x for x in bodies if x.spec.name == j.parent)
            npar = pm.equations.structure.n_modes
            r, U, Th = point_params(P, f"{j.parent}.", j.at, npar)
            ep = eta[j.parent]
            rho = r + U @ ep
            rel_q, rel_qd = [ep], [etad[j.parent]]
            if npar:
                DJ = _rodrigues_vec(Th @ ep)
                omD = _vee(DJ.T @ ca.reshape(ca.jacobian(ca.vec(DJ), ep) @ etad[j.parent], 3, 3))
            else:
                DJ, omD = ca.SX.eye(3), ca.SX.zeros(3)
        A0 = _quat_matrix(ca.DM(j.quaternion))
        k = ca.DM(j.axis)
        Q, omQ = ca.SX.eye(3), ca.SX.zeros(3)
        if j.type == "revolute":
            Q, omQ = _rodrigues(k, jq[b.name][0]), k * jq[b.name][1]
        elif j.type == "spherical":
            Q, omQ = _quat_matrix(jq[b.name][0]), jq[b.name][1]
        elif j.type == "prismatic":
            rel_q.append(jq[b.name][0])
            rel_qd.append(jq[b.name][1])
            rho = rho + DJ @ (k * jq[b.name][0])
        Arel = DJ @ Q @ A0
        rho_dot = ca.jacobian(rho, ca.vertcat(*rel_q)) @ ca.vertcat(*rel_qd) if rel_q else ca.SX.zeros(3)
        pose[b.name] = (Rp + Ap @ rho, Ap @ Arel)
        vel[b.name] = (Arel.T @ (vp + ca.cross(omp, rho) + rho_dot), Arel.T @ omp + A0.T @ (Q.T @ omD + omQ))

    # ---- body velocities, partial velocities and acceleration terms
    qe = ca.vertcat(q, s_sym)
    qe_dot = ca.vertcat(qdot, sd_sym)
    M = ca.SX.zeros(u.numel(), u.numel())
    f = ca.SX.zeros(u.numel())
    reac = ca.SX.zeros(s_sym.numel())
    energy, Tsum, Usum = ca.SX(0), ca.SX(0), ca.SX(0)
    PN, HN = ca.SX.zeros(3), ca.SX.zeros(3)
    per_body = {}
    acc_u = ca.SX.sym("acc", u.numel())
    for bm in bodies:
        b, eqs = bm.spec, bm.equations
        n = eqs.structure.n_modes
        R, A = pose[b.name]
        v3, om3 = vel[b.name]
        kept = [0, 1, 5] if planar else [0, 1, 2, 3, 4, 5]
        w = ca.vertcat(ca.vertcat(v3, om3)[kept], etad[b.name])
        J = ca.jacobian(w, u)
        Js = ca.jacobian(w, sd_sym)
        gamma = ca.jacobian(w, qe) @ qe_dot + Js @ sdd_sym
        # the body's own equations, lowered with its parameters
        pre = f"{b.name}."
        env = {s_: P[pre + nm] for nm, s_ in eqs.params}
        for s_, val in zip(list(eqs.v) + list(eqs.omega), ca.vertsplit(ca.vertcat(v3, om3))):
            env[s_] = val
        for s_, val in zip(eqs.eta, ca.vertsplit(eta[b.name])):
            env[s_] = val
        for s_, val in zip(eqs.etadot, ca.vertsplit(etad[b.name])):
            env[s_] = val
        low = Lowering(env)
        c_eta = low(eqs.first_moment)
        m_b = low(eqs.invariants.m)
        body_loads(low, eqs, A, g if any(scene.gravity) else None, [ld for ld in scene.loads if ld.body == b.name],
                   lambda pt, pre=pre, n=n: point_params(P, pre, pt, n), eta[b.name], pvals, planar)
        Mb = low(eqs.mass_matrix)
        fb = low(eqs.forcing)
        if b.damping_ratio > 0:
            C = ca.reshape(ca.vertcat(*[P[f"{pre}C_{i+1}_{j+1}"] for i in range(n) for j in range(n)]), n, n).T
            nr = Mb.shape[0] - n
            fb[nr:] = fb[nr:] - C @ etad[b.name]
        M += J.T @ Mb @ J
        f += J.T @ (fb - Mb @ gamma)
        if s_sym.numel():
            reac += Js.T @ (Mb @ (J @ acc_u + gamma) - fb)
        Tb, Ub = low(eqs.kinetic_energy), low(eqs.strain_energy)
        Tsum += Tb
        Usum += Ub
        energy += Tb + Ub - m_b * ca.dot(g, R) - ca.dot(g, A @ c_eta)
        Pb, Hb = A @ low(eqs.linear_momentum), A @ low(eqs.angular_momentum)
        PN += Pb
        HN += Hb + ca.cross(R, Pb)
        per_body[b.name] = (R, A, v3, om3, n)

    # joint drives: generalized forces on the joint coordinates
    for bm in bodies:
        j = bm.spec.joint
        if j.drive == "force":
            f[x_u.index(f"{bm.spec.name}.u")] += ex.to_casadi(j.value, pvals)

    # ---- loop-closure joints: phi(q, s) = 0 at acceleration level with Baumgarte stabilisation,
    #   B wdot + bias + 2 a phidot + a^2 phi = 0,  B = d phidot / du
    nl = 0
    if scene.loops:
        phi = ca.vertcat(*[_loop_residual(lp, pose, eta, bodies, P, planar) for lp in scene.loops])
        nl = phi.numel()
        phid = ca.jacobian(phi, qe) @ qe_dot
        B = ca.jacobian(phid, u)
        Bs = ca.jacobian(phid, sd_sym)
        bias = ca.jacobian(phid, qe) @ qe_dot + Bs @ sdd_sym
        alpha = P["loop_stabilization"]
        stab = 2 * alpha * phid + alpha * alpha * phi
        lam_sym = ca.SX.sym("lam", nl)
        if s_sym.numel():
            reac += Bs.T @ lam_sym
    else:
        phi = phid = ca.SX(0, 1)
        B, bias, stab, lam_sym = ca.SX(0, u.numel()), ca.SX(0, 1), ca.SX(0, 1), ca.SX(0, 1)

    # prescribed coordinates are functions of t
    subs_from = [s_sym, sd_sym, sdd_sym]
    if sig:
        sv = ca.vertcat(*sig_val)
        svd = ca.jacobian(sv, t)
        subs_to = [ca.densify(sv), ca.densify(svd), ca.densify(ca.jacobian(svd, t))]
    else:
        subs_to = [ca.SX(0, 1)] * 3

    def tsub(e):
        return ca.substitute([e], subs_from, subs_to)[0] if sig else e

    M, f, reac, energy, Tsum, Usum, PN, HN = (tsub(e) for e in (M, f, reac, energy, Tsum, Usum, PN, HN))
    phi, phid, B, bias, stab = (tsub(e) for e in (phi, phid, B, bias, stab))
    x = ca.vertcat(q, u)
    x_names = x_q + x_u
    nw = u.numel()
    lam_names = [f"{lp.name}.lambda_{i + 1}" for lp in scene.loops for i in range(_loop_rows(lp, planar))]
    fns, z_names, mx = equation_functions(name, t, x, p, qdot, M, f, B, bias, phi, None, x_names, lam_names,
                                          scene.jacobian, stab=stab)
    if nl:
        fns["loops"] = ca.Function(f"{name}_loops", [t, x, p], [phi, phid, B], ["t", "x", "p"],
                                   ["phi", "phidot", "B"])

    ys, y_names = [], []
    sig_names = [bm.spec.name for bm in bodies if bm.spec.joint.drive == "prescribed"
                 and bm.spec.joint.type in ("revolute", "prismatic")]
    totals = {"energy": energy, "kinetic_energy": Tsum, "strain_energy": Usum}
    for o in scene.outputs:
        R, A, v3, om3, n = per_body[o.body]
        pre = f"{o.body}."
        kd = o.kind
        y = common_output(o, totals, PN, HN, (R, A, om3, eta[o.body], n),
                          lambda pt, pre=pre, n=n: point_params(P, pre, pt, n))
        if y is not None:
            y = tsub(y)
        elif kd == "joint_coordinate":
            y = tsub(jq[o.body][0])
        elif kd == "joint_rate":
            y = tsub(jq[o.body][1])
        elif kd == "joint_reaction":
            y = reac[sig_names.index(o.body)]
        elif kd == "constraint_drift":
            y = ca.norm_2(phi)
        else:
            raise ValueError(f"outputs.{o.name}.kind: {kd} is not available for jointed bodies")
        ys.append(y)
        y_names.append(o.name)
    fns["outputs"] = output_function(name, t, x, p, ca.vertcat(acc_u, lam_sym), ys, mx)
    layout = Layout("multibody", tuple(x_names), tuple(z_names), tuple(p_names), tuple(y_names),
                    q.numel(), nw, 0, nl)
    return CasadiModel(name, layout, fns)


def _loop_rows(lp, planar: bool) -> int:
    """Constraint equations of a loop joint: point coincidence (2 in the plane, 3 in space), and for a
    revolute joint in space 2 more for the axis alignment."""
    if planar:
        return 2
    return 5 if lp.type == "revolute" else 3


def _loop_residual(lp, pose, eta, bodies, P, planar: bool):
    """phi of one loop joint: the inertial gap between its two material points (and, for a revolute
    joint in space, the components of axis a normal to axis b, each turned with its section)."""
    ends = []
    for body, point, axis in ((lp.body_a, lp.point_a, lp.axis_a), (lp.body_b, lp.point_b, lp.axis_b)):
        if body == "ground":
            ends.append((ca.DM(point), ca.DM(axis), ca.SX.eye(3)))
            continue
        n = next(bm for bm in bodies if bm.spec.name == body).equations.structure.n_modes
        R, A = pose[body]
        r, U, Th = point_params(P, f"{body}.", point, n)
        D = _rodrigues_vec(Th @ eta[body]) if n else ca.SX.eye(3)
        ends.append((R + A @ (r + U @ eta[body]), A @ D @ ca.DM(axis), A @ D))
    (pa, za, _), (pb, zb, Ab) = ends
    gap = pa - pb
    if planar:
        return gap[:2]
    if lp.type == "spherical":
        return gap
    # two body-b directions normal to axis b, carried by b's section: their dot products with axis a vanish
    kb = np.array(lp.axis_b)
    e1 = np.cross(kb, [1.0, 0.0, 0.0] if abs(kb[0]) < 0.9 else [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(kb, e1)
    return ca.vertcat(gap, ca.dot(za, Ab @ ca.DM(e1)), ca.dot(za, Ab @ ca.DM(e2)))


def _rodrigues_vec(th):
    """Rotation matrix of the rotation vector ``th`` (exact; smooth at 0 via a series guard)."""
    a2 = ca.dot(th, th)
    K = ca.skew(th)
    # sin(a)/a and (1-cos a)/a^2 with their Taylor series near 0
    s1 = ca.if_else(a2 < 1e-8, 1 - a2 / 6, ca.sin(ca.sqrt(a2)) / ca.sqrt(a2 + 1e-300))
    s2 = ca.if_else(a2 < 1e-8, 0.5 - a2 / 24, (1 - ca.cos(ca.sqrt(a2))) / (a2 + 1e-300))
    return ca.SX.eye(3) + s1 * K + s2 * (K @ K)


def initial_state_multibody(layout: Layout, scene) -> np.ndarray:
    x = np.zeros(len(layout.x))
    idx = {nm: i for i, nm in enumerate(layout.x)}
    for b in scene.bodies:
        j = b.joint
        if j.type == "free":
            ini = scene.initial
            for a, v in zip("xyz", ini.position):
                x[idx[f"{b.name}.R_{a}"]] = v
            for a, v in zip("wxyz", ini.quaternion):
                x[idx[f"{b.name}.quat_{a}"]] = v
            qw, qx, qy, qz = ini.quaternion
            A = np.array(ca.DM(_quat_matrix(ca.DM(ini.quaternion))))
            for a, v in zip("xyz", A.T @ np.array(ini.velocity)):
                x[idx[f"{b.name}.v_{a}"]] = v
            for a, v in zip("xyz", ini.angular_velocity):
                x[idx[f"{b.name}.omega_{a}"]] = v
        elif j.type == "spherical":
            x[idx[f"{b.name}.quat_rel_w"]] = 1.0
            for a, v in zip("xyz", j.omega0):
                x[idx[f"{b.name}.omega_rel_{a}"]] = v
        elif f"{b.name}.q" in idx:
            x[idx[f"{b.name}.q"]] = j.q0
            x[idx[f"{b.name}.u"]] = j.u0
        for key, vals in (("eta", b.initial_modes), ("etadot", b.initial_mode_rates)):
            for i, v in enumerate(vals):
                nm = f"{b.name}.{key}_{i+1}"
                if nm not in idx:
                    raise ValueError(f"bodies: body {b.name} has fewer modes than its initial_{'modes' if key == 'eta' else 'mode_rates'}")
                x[idx[nm]] = v
    return x


def fit_loops(loops_fn, layout: Layout, scene, x0: np.ndarray, p: np.ndarray, t0: float = 0.0,
              tol: float = 1e-12, max_iter: int = 50) -> np.ndarray:
    """Make the initial state satisfy the loop-closure constraints phi = 0 and phidot = 0.

    Positions: Gauss-Newton with minimum-norm steps on the free joint coordinates (revolute and
    prismatic joints that are neither prescribed nor ``hold``); velocities: the minimum-norm change
    of the free joint rates (spherical ones included). Modal coordinates and the root are kept.
    """
    if not scene.loops:
        return x0
    idx = {nm: i for i, nm in enumerate(layout.x)}
    pos, rate = [], []
    for b in scene.bodies:
        j = b.joint
        if j.hold or j.drive == "prescribed":
            continue
        if j.type in ("revolute", "prismatic"):
            pos.append((idx[f"{b.name}.q"], idx[f"{b.name}.u"] - layout.n_q))
            rate.append(idx[f"{b.name}.u"])
        elif j.type == "spherical":
            rate += [idx[f"{b.name}.omega_rel_{a}"] for a in "xyz"]
    x = np.array(x0, dtype=float)
    cols = [c for _, c in pos]

    def ev():
        return (np.array(v) for v in loops_fn(t0, x, p))

    for _ in range(max_iter):
        phi, _, B = ev()
        phi = phi.ravel()
        if np.linalg.norm(phi) <= tol:
            break
        if not pos:
            break
        step = np.linalg.lstsq(B[:, cols], -phi, rcond=None)[0]
        x[[i for i, _ in pos]] += step
    phi, _, B = ev()
    if np.linalg.norm(phi) > 1e3 * tol:
        raise SceneError(f"loops: cannot close the loops from the initial joint coordinates (|phi| = "
                         f"{np.linalg.norm(phi):.3g} m after {max_iter} Newton steps on "
                         f"{len(pos)} free joint coordinates); give initial joint coordinates (q0) closer to an "
                         "assembled configuration, or release a joint (hold: false)")
    ucols = [i - layout.n_q for i in rate]
    for _ in range(2):
        _, phid, B = ev()
        if not rate:
            break
        x[rate] += np.linalg.lstsq(B[:, ucols], -phid.ravel(), rcond=None)[0]
    _, phid, _ = ev()
    if np.linalg.norm(phid) > 1e-9 * max(1.0, np.abs(x).max()):
        raise SceneError(f"loops: cannot make the initial velocities consistent (|dphi/dt| = {np.linalg.norm(phid):.3g}); "
                         "release a joint rate (hold: false)")
    return x
