"""Bodies joined by joints: assembly in joint coordinates by velocity projection.

Each body keeps its own sympy equations ``M_b wdot_b = f_b`` in its body frame
(w_b = (v_b, omega_b, etadot_b)); the system is composed in CasADi from small
functions per joint, per body structure and per loop joint, where expression
swell does not bite::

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
from .validate import SceneError
from .model import (BAUMGARTE, CasadiModel, Layout, _quat_matrix, _quat_rate, _rodrigues, bind_state, body_loads,
                    common_output, damping_matrix, damping_names, equation_functions, half_quadratic,
                    output_function, point_param_names, point_params, point_size, stiffening_order)

@dataclass(frozen=True)
class BodyModel:
    """One body of a jointed scene, ready for assembly."""

    spec: object          # scene BodySpec
    body: object          # ModalBody in its frame's basis
    equations: object     # BodyEquations


def _vee(S):
    return ca.vertcat(S[2, 1], S[0, 2], S[1, 0])


ROOT_POINT = "root"   # the material point by which a body in a non-attached frame hangs on its joint


def points_needed(scene) -> dict:
    """Material points each body must carry in the parameter vector: {body: sorted names}."""
    need = {b.name: set() for b in scene.bodies}
    for b in scene.bodies:
        j = b.joint
        if j is not None and j.parent != "ground":
            need[j.parent].add(j.at)
        if j is not None and j.type != "free" and b.frame != "attached":
            need[b.name].add(ROOT_POINT)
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


def _second(bm) -> int:
    """The order (0, 2 or 4) of the displacement series the body's points carry and its joints follow
    (geometric stiffening: second-order shapes, and with ``stiffening_order: 4`` fourth-order ones)."""
    if bm.body.second_order is None:
        return 0
    order = stiffening_order(bm.equations.structure)
    return 2 if order == 4 and bm.body.fourth_order is None else order


def _point_split(pt, n: int, second: int):
    """(r, U, Th, u2(eta)) of a point parameter vector laid out as ``point_param_names``; u2 is the
    higher-order displacement (``second``: its order, 0 for none)."""
    r = pt[:3]
    U = ca.reshape(pt[3:3 + 3 * n], 3, n)
    Th = ca.reshape(pt[3 + 3 * n:3 + 6 * n], 3, n)

    def u2(eta):
        return half_quadratic(pt[3 + 6 * n:], eta, n, second) if second else 0
    return r, U, Th, u2


def parameter_layout(scene, bodies: list[BodyModel]) -> tuple:
    names = []
    pts = points_needed(scene)
    for bm in bodies:
        pre = f"{bm.spec.name}."
        n = bm.equations.structure.n_modes
        names += [pre + nm for nm in _body_locals(bm)]
        for pt in pts[bm.spec.name]:
            names += point_param_names(pre, pt, n, _second(bm))
    names += [f"param.{k}" for k in scene.parameters]
    if any(scene.gravity):
        names += ["g_x", "g_y", "g_z"]
    if scene.loops:
        names.append("loop_stabilization")
    return tuple(names)


EXPAND_LIMIT = 1000  # dense flops of the assembly (sum over bodies of rows * n_u^2) up to which it is inlined to SX


def _coordinates(scene, bodies):
    """State names and, per body, the index lists of its joint coordinates/speeds and modal ones."""
    x_q, x_u, presc = [], [], []
    idx = {}
    for bm in bodies:
        b, j = bm.spec, bm.spec.joint
        n = bm.equations.structure.n_modes
        d = {}
        if j.type == "free":
            d["q"] = list(range(len(x_q), len(x_q) + 7))
            d["u"] = list(range(len(x_u), len(x_u) + 6))
            x_q += [f"{b.name}.R_{a}" for a in "xyz"] + [f"{b.name}.quat_{a}" for a in "wxyz"]
            x_u += [f"{b.name}.v_{a}" for a in "xyz"] + [f"{b.name}.omega_{a}" for a in "xyz"]
        elif j.type in ("revolute", "prismatic"):
            if j.drive == "prescribed":
                d["s"] = [len(presc)]
                presc.append(bm)
            else:
                d["q"], d["u"] = [len(x_q)], [len(x_u)]
                x_q.append(f"{b.name}.q")
                x_u.append(f"{b.name}.u")
        elif j.type == "spherical":
            d["q"] = list(range(len(x_q), len(x_q) + 4))
            d["u"] = list(range(len(x_u), len(x_u) + 3))
            x_q += [f"{b.name}.quat_rel_{a}" for a in "wxyz"]
            x_u += [f"{b.name}.omega_rel_{a}" for a in "xyz"]
        d["eta_q"] = list(range(len(x_q), len(x_q) + n))
        d["eta_u"] = list(range(len(x_u), len(x_u) + n))
        x_q += [f"{b.name}.eta_{i+1}" for i in range(n)]
        x_u += [f"{b.name}.etadot_{i+1}" for i in range(n)]
        idx[b.name] = d
    return x_q, x_u, presc, idx


def _kin_step(key, j, n_p: int, second: int = 0, n_c: int = 0, second_c: int = 0):
    """SX function of one joint's kinematic step, from the parent's pose and body-frame velocities
    w_p = (v_p, omega_p) and their bias derivative g_p (the part of dw_p/dt not due to udot) to the
    child's, with the partial derivatives the recursive Jacobian needs::

        (R_p, A_p, w_p, g_p, eta_p, etadot_p, s, sdot, point) -> (R, A, w, g, X = dw/dw_p, L = dw/d(etadot_p, sdot))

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
    r, U, Th, u2 = _point_split(pt, n_p, second)
    rho = r + U @ ep + u2(ep)
    if n_p:
        D = _rodrigues_vec(Th @ ep)
        omD = _vee(D.T @ ca.reshape(ca.jacobian(ca.vec(D), ep) @ edp, 3, 3))
    else:
        D, omD = ca.SX.eye(3), ca.SX.zeros(3)
    A0 = _quat_matrix(ca.DM(j.quaternion))
    k = ca.DM(j.axis)
    Q, omQ, sdot_q = ca.SX.eye(3), ca.SX.zeros(3), sd
    if j.type == "revolute":
        Q, omQ = _rodrigues(k, s[0]), k * sd[0]
    elif j.type == "spherical":
        Q, omQ, sdot_q = _quat_matrix(s), sd, _quat_rate(s, sd)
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
        rc, Uc, Thc, u2c = _point_split(ptc, n_c, second_c)
        rho_c = rc + Uc @ ec + u2c(ec)
        Dc = _rodrigues_vec(Thc @ ec)
        omDc = _vee(Dc.T @ ca.reshape(ca.jacobian(ca.vec(Dc), ec) @ edc, 3, 3))
        om_c = Dc @ (w[3:] - omDc)
        v_c = Dc @ w[:3] - ca.cross(om_c, rho_c) - ca.jacobian(rho_c, ec) @ edc
        w = ca.vertcat(v_c, om_c)
        A = A @ Dc.T
        R = R - A @ rho_c
    X = ca.jacobian(w, wp)
    g = X @ gp + ca.jacobian(w, ql) @ qld
    L = ca.jacobian(w, ca.vertcat(edp, sd, edc))
    return ca.Function(f"kin_{key}", [Rp, Ap, wp, gp, ep, edp, s, sd, pt, ec, edc, ptc], [R, A, w, g, X, L],
                       ["R_p", "A_p", "w_p", "g_p", "eta_p", "etadot_p", "s", "sdot", "point", "eta_c", "etadot_c",
                        "point_c"], ["R", "A", "w", "g", "X", "L"])


def _body_locals(bm) -> list:
    """The names of a body's own parameter entries (invariants, damping), without its prefix."""
    n = bm.equations.structure.n_modes
    names = [nm for nm, _ in bm.equations.params]
    if bm.spec.damped:
        names += damping_names(n)
    return names


def _body_function(key, bm, scene, p_names):
    """SX function of one body's equations in its frame, from its pose, velocities and modal state:
    (t, w, eta, etadot, R, A, pb, p) -> (M_b, f_b, T, U, energy, linear and angular momentum (inertial)).

    ``pb`` holds the body's own entries (``_body_locals``), so bodies of one structure share the
    function; ``p`` (the whole vector) serves scene parameters, gravity and load points."""
    b, eqs = bm.spec, bm.equations
    n = eqs.structure.n_modes
    planar = scene.planar
    pre = f"{b.name}."
    local = _body_locals(bm)
    t, p, pb = ca.SX.sym("t"), ca.SX.sym("p", len(p_names)), ca.SX.sym("pb", len(local))
    P = {nm: p[i] for i, nm in enumerate(p_names)}
    P.update({pre + nm: pb[i] for i, nm in enumerate(local)})
    pvals = {k: P[f"param.{k}"] for k in scene.parameters}
    pvals["t"] = t
    g = ca.vertcat(P["g_x"], P["g_y"], P["g_z"]) if any(scene.gravity) else ca.SX.zeros(3)
    w, e, ed = ca.SX.sym("w", 6), ca.SX.sym("eta", n), ca.SX.sym("etadot", n)
    R, A = ca.SX.sym("R", 3), ca.SX.sym("A", 3, 3)
    env = {s_: P[pre + nm] for nm, s_ in eqs.params}
    bind_state(env, eqs, w, e, ed)
    from .lower import Lowering   # sympy: imported only when a model is built
    low = Lowering(env)
    body_loads(low, eqs, A, g if any(scene.gravity) else None, [ld for ld in scene.loads if ld.body == b.name],
               lambda pt: point_params(P, pre, pt, n), e, pvals, planar)
    Mb, fb = low(eqs.mass_matrix), low(eqs.forcing)
    if b.damped:
        nr = Mb.shape[0] - n
        fb[nr:] = fb[nr:] - damping_matrix(P, pre, n) @ ed
    Tb, Ub = low(eqs.kinetic_energy), low(eqs.strain_energy)
    energy = Tb + Ub - low(eqs.invariants.m) * ca.dot(g, R) - ca.dot(g, A @ low(eqs.first_moment))
    Pb, Hb = A @ low(eqs.linear_momentum), A @ low(eqs.angular_momentum)
    # Tisserand frames: h = Gamma(eta) etadot on the constraint axes, dh/dt = Bh etaddot + bias (0 rows otherwise)
    h, Bh, hb = low(eqs.constraint), low(eqs.constraint_jacobian), low(eqs.constraint_bias)
    return ca.Function(f"body_{key}", [t, w, e, ed, R, A, pb, p],
                       [Mb, fb, Tb, Ub, energy, Pb, Hb + ca.cross(R, Pb), h, Bh, hb],
                       ["t", "w", "eta", "etadot", "R", "A", "pb", "p"],
                       ["M", "f", "T", "U", "energy", "P", "H", "h", "Bh", "hbias"])


def _loop_function(key, lp, n_a: int, n_b: int, planar: bool, second=(0, 0)):
    """SX function of one loop joint: (R, A, w, g, eta, etadot, point) of each end -> (phi, phidot,
    G_a = dphidot/d(w_a, etadot_a), G_b, bias = d(phidot)/dt at udot = 0)."""
    ins, ends, rates, wvars, wrates = [], [], [], [], []
    for tag, n, axis, sec in (("a", n_a, lp.axis_a, second[0]), ("b", n_b, lp.axis_b, second[1])):
        R, A = ca.SX.sym(f"R_{tag}", 3), ca.SX.sym(f"A_{tag}", 3, 3)
        w, g = ca.SX.sym(f"w_{tag}", 6), ca.SX.sym(f"g_{tag}", 6)
        e, ed = ca.SX.sym(f"eta_{tag}", n), ca.SX.sym(f"etadot_{tag}", n)
        pt = ca.SX.sym(f"point_{tag}", point_size(n, sec))
        r, U, Th, u2 = _point_split(pt, n, sec)
        D = _rodrigues_vec(Th @ e) if n else ca.SX.eye(3)
        ends.append((R + A @ (r + U @ e + u2(e)), A @ D @ ca.DM(axis), A @ D))
        ins += [R, A, w, g, e, ed, pt]
        rates.append((ca.vertcat(R, ca.vec(A), e), ca.vertcat(A @ w[:3], ca.vec(A @ ca.skew(w[3:])), ed)))
        wvars.append(ca.vertcat(w, ed))
        wrates.append(ca.vertcat(g, ca.SX.zeros(n)))
    (pa, za, _), (pb, _, Ab) = ends
    gap = pa - pb
    if planar:
        phi = gap[:2]
    elif lp.type == "spherical":
        phi = gap
    else:
        kb = np.array(lp.axis_b)
        e1 = np.cross(kb, [1.0, 0.0, 0.0] if abs(kb[0]) < 0.9 else [0.0, 1.0, 0.0])
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(kb, e1)
        phi = ca.vertcat(gap, ca.dot(za, Ab @ ca.DM(e1)), ca.dot(za, Ab @ ca.DM(e2)))
    phid = sum((ca.jacobian(phi, c) @ cd for c, cd in rates), ca.SX.zeros(phi.numel()))
    G = [ca.jacobian(phid, wv) for wv in wvars]
    bias = sum((ca.jacobian(phid, c) @ cd for c, cd in rates), ca.SX.zeros(phi.numel()))
    bias += G[0] @ wrates[0] + G[1] @ wrates[1]
    names = [f"{nm}_{tag}" for tag in "ab" for nm in ("R", "A", "w", "g", "eta", "etadot", "point")]
    return ca.Function(f"loop_{key}", ins, [phi, phid, G[0], G[1], bias], names, ["phi", "phidot", "G_a", "G_b", "bias"])


def _select(cols, n_cols):
    """A constant 0/1 matrix (as MX) with a one at (i, cols[i]): picks entries of a length-n_cols vector."""
    S = ca.DM(len(cols), n_cols)
    for i, c in enumerate(cols):
        S[i, c] = 1.0
    return ca.MX(S)


def build_multibody(name: str, scene, bodies: list[BodyModel]) -> CasadiModel:
    """CasADi functions of a scene of bodies joined by joints.

    The system is composed in MX from small SX functions, one per joint (the kinematic step), per
    body (its equations) and per loop joint: the recursive Jacobians J_b = X_b J_p + L_b S_b, the
    sums M = sum J_b^T M_b J_b and f = sum J_b^T (f_b - M_b (gamma_b + J_s,b sddot)) are dense
    matrix operations in the graph, so the code grows with the number of bodies, not with the
    product of the chain's expressions. Small systems are then inlined to one SX expression
    graph (fast to evaluate, with exact Jacobians); large ones stay composed (finite-difference
    Jacobians).
    """
    planar = scene.planar
    p_names = parameter_layout(scene, bodies)
    pidx = {nm: i for i, nm in enumerate(p_names)}
    x_q, x_u, presc, cidx = _coordinates(scene, bodies)
    nq, nu, ns = len(x_q), len(x_u), len(presc)
    ncol = nu + ns
    t, x, p = ca.MX.sym("t"), ca.MX.sym("x", nq + nu), ca.MX.sym("p", len(p_names))
    nl_loops = sum(_loop_rows(lp, planar) for lp in scene.loops)
    tis_axes = {bm.spec.name: tuple(bm.equations.structure.constraint_axes) for bm in bodies}
    nl = nl_loops + sum(len(a) for a in tis_axes.values())
    tis_rows = []      # per Tisserand body: (h, dh/detadot on u, bias)
    acc_all = ca.MX.sym("acc", nu + nl)      # (udot, lambda): outputs that need them get them from the solve
    wdot = ca.MX.sym("wdot", nu)             # the DAE's udot: M udot is summed body by body, M never formed
    Mw = ca.MX(nu, 1)
    acc, lam = acc_all[:nu], acc_all[nu:]
    q, u = x[:nq], x[nq:]

    # prescribed joint coordinates s(t), their rates and accelerations
    ts, ps = ca.SX.sym("t"), ca.SX.sym("p", len(p_names))
    pv = {k: ps[pidx[f"param.{k}"]] for k in scene.parameters}
    pv["t"] = ts
    sv = ca.vertcat(*[ex.to_casadi(bm.spec.joint.value, pv) for bm in presc]) if ns else ca.SX(0, 1)
    svd = ca.jacobian(sv, ts)
    presc_fn = ca.Function("presc", [ts, ps], [ca.densify(sv), ca.densify(svd), ca.densify(ca.jacobian(svd, ts))])
    s_all, sd_all, sdd_all = presc_fn(t, p)

    def pslice(names):
        return p[[pidx[nm] for nm in names]] if names else ca.MX(0, 1)

    second = {bm.spec.name: _second(bm) for bm in bodies}

    def point_vec(body, pt, n):
        return pslice(point_param_names(f"{body}.", pt, n, second[body]))

    nmodes = {bm.spec.name: bm.equations.structure.n_modes for bm in bodies}
    state = {"ground": (ca.MX.zeros(3), ca.MX.eye(3), ca.MX.zeros(6), ca.MX.zeros(6), ca.MX(0, 1), ca.MX(0, 1),
                        ca.MX(6, ncol), ca.MX(0, ncol))}
    kin_cache, body_cache = {}, {}
    M, f = ca.MX(nu, nu), ca.MX(nu, 1)
    reac = ca.MX(ns, 1)
    energy, Tsum, Usum, PN, HN = 0, 0, 0, ca.MX.zeros(3), ca.MX.zeros(3)
    kept = [0, 1, 5] if planar else [0, 1, 2, 3, 4, 5]
    for bm in bodies:
        b, j = bm.spec, bm.spec.joint
        d = cidx[b.name]
        n = nmodes[b.name]
        eta, etad = (q[d["eta_q"]], u[d["eta_u"]]) if n else (ca.MX(0, 1), ca.MX(0, 1))
        if j.type == "free":
            R, quat = q[d["q"][:3]], q[d["q"][3:]]
            A = _quat_matrix(quat)
            w = u[d["u"]]
            g = ca.MX.zeros(6)
            J6 = _select(d["u"], ncol)
        else:
            Rp, Ap, wp, gp, ep, edp, J6p, Jep = state[j.parent]
            n_p = 0 if j.parent == "ground" else nmodes[j.parent]
            sec = j.parent != "ground" and second[j.parent]
            rooted = b.frame != "attached"          # the joint holds the child's root point, not its frame origin
            n_c, sec_c = (n, second[b.name]) if rooted else (0, 0)
            key = (j.type, n_p, j.axis, j.quaternion, sec, n_c, sec_c)
            if key not in kin_cache:
                kin_cache[key] = _kin_step(len(kin_cache), j, n_p, sec, n_c, sec_c)
            if "s" in d:
                s, sd, scols = s_all[d["s"]], sd_all[d["s"]], [nu + c for c in d["s"]]
            elif "q" in d:
                s, sd, scols = q[d["q"]], u[d["u"]], d["u"]
            else:
                s, sd, scols = ca.MX(0, 1), ca.MX(0, 1), []
            ptv = ca.MX(ca.DM(j.at)) if j.parent == "ground" else point_vec(j.parent, j.at, n_p)
            child = (eta, etad, point_vec(b.name, ROOT_POINT, n)) if rooted else (ca.MX(0, 1), ca.MX(0, 1), ca.MX(0, 1))
            R, A, w, g, X, L = kin_cache[key](Rp, Ap, wp, gp, ep, edp, s, sd, ptv, *child)
            # columns of (etadot_p, sdot, etadot_c): the parent's modal speeds, the joint speeds, and (rooted
            # children) the child's own modal speeds
            Jl = ca.vertcat(Jep, _select(scols, ncol), _select(d["eta_u"], ncol) if rooted else ca.MX(0, ncol))
            J6 = X @ J6p + L @ Jl
        Je = _select(d["eta_u"], ncol)
        state[b.name] = (R, A, w, g, eta, etad, J6, Je)
        bkey = (id(bm.equations), b.damped, b.name if any(ld.body == b.name for ld in scene.loads) else "")
        if bkey not in body_cache:
            body_cache[bkey] = _body_function(len(body_cache), bm, scene, p_names)
        pb = pslice([f"{b.name}.{nm}" for nm in _body_locals(bm)])
        Mb, fb, Tb, Ub, Eb, Pb, Hb, hT, BhT, hbT = body_cache[bkey](t, w, eta, etad, R, A, pb, p)
        if tis_axes[b.name]:
            BT = BhT @ Je
            tis_rows.append((hT, BT[:, :nu], hbT + (BT[:, nu:] @ sdd_all if ns else 0)))
        Jb = ca.vertcat(J6[kept, :], Je)
        gb = ca.vertcat(g[kept], ca.MX.zeros(n))
        Ju, Js = Jb[:, :nu], Jb[:, nu:]
        rhs_b = fb - Mb @ (gb + (Js @ sdd_all if ns else 0))
        M += Ju.T @ Mb @ Ju
        Mw += Ju.T @ (Mb @ (Ju @ wdot))
        f += Ju.T @ rhs_b
        if ns:
            reac += Js.T @ (Mb @ (Ju @ acc) - rhs_b)
        energy, Tsum, Usum = energy + Eb, Tsum + Tb, Usum + Ub
        PN, HN = PN + Pb, HN + Hb

    # joint drives: generalized forces on the joint coordinates
    env = {**{kk: p[pidx[f"param.{kk}"]] for kk in scene.parameters}, "t": t}
    for bm in bodies:
        j = bm.spec.joint
        if j.drive == "force":
            if j.type == "spherical":   # torque on the child, reacted by the parent: its power is tau . omega_rel
                for k, e in zip(cidx[bm.spec.name]["u"], j.value):
                    f[k] += ex.to_casadi(e, env)
            else:
                k = cidx[bm.spec.name]["u"][0]
                f[k] += ex.to_casadi(j.value, env)

    # loop-closure joints: B udot + bias + 2 a phidot + a^2 phi = 0 with B = dphidot/du
    if nl_loops:
        rows = []          # per loop joint: (phi, phidot, dphidot/d(u, sdot), bias)
        for i, lp in enumerate(scene.loops):
            ends = []
            for body, point in ((lp.body_a, lp.point_a), (lp.body_b, lp.point_b)):
                if body == "ground":
                    st = state["ground"]
                    ends.append((st[:6] + (ca.MX(ca.DM(point)),), 0, ca.MX(6, ncol)))
                else:
                    R, A, w, g, eta, etad, J6, Je = state[body]
                    nb = nmodes[body]
                    ends.append(((R, A, w, g, eta, etad, point_vec(body, point, nb)), nb, ca.vertcat(J6, Je)))
            fn = _loop_function(i, lp, ends[0][1], ends[1][1], planar,
                                tuple(b != "ground" and second[b] for b in (lp.body_a, lp.body_b)))
            ph, phd, Ga, Gb, bi = fn(*ends[0][0], *ends[1][0])
            rows.append((ph, phd, Ga @ ends[0][2] + Gb @ ends[1][2], bi))
        phi, phid, Bfull, bias = (ca.vertcat(*c) for c in zip(*rows))
        B, Bs = Bfull[:, :nu], Bfull[:, nu:]
        if ns:
            bias += Bs @ sdd_all
        alpha = p[pidx["loop_stabilization"]]
        stab = 2 * alpha * phid + alpha * alpha * phi
        if ns:
            reac += Bs.T @ lam[:nl_loops]
    else:
        phi = phid = bias = stab = ca.MX(0, 1)
        B = ca.MX(0, nu)
    # Tisserand frames (velocity-level conditions, stabilised like the one-body models): after the loops' rows
    B_loops = B
    if tis_rows:
        h_t, B_t, b_t = (ca.vertcat(*c) for c in zip(*tis_rows))
        B, bias, stab = ca.vertcat(B, B_t), ca.vertcat(bias, b_t), ca.vertcat(stab, BAUMGARTE * h_t)
    else:
        h_t, B_t = ca.MX(0, 1), ca.MX(0, nu)

    # qdot from u
    qdot = ca.MX.zeros(nq)
    for bm in bodies:
        j, d = bm.spec.joint, cidx[bm.spec.name]
        if j.type == "free":
            R, A = state[bm.spec.name][:2]
            qdot[d["q"][:3]] = A @ u[d["u"][:3]]
            qdot[d["q"][3:]] = _quat_rate(q[d["q"][3:]], u[d["u"][3:]])
        elif j.type == "spherical":
            qdot[d["q"]] = _quat_rate(q[d["q"]], u[d["u"]])
        elif "q" in d:
            qdot[d["q"]] = u[d["u"]]
        if d["eta_q"]:
            qdot[d["eta_q"]] = u[d["eta_u"]]

    # outputs
    ys, y_names = [], []
    totals = {"energy": energy, "kinetic_energy": Tsum, "strain_energy": Usum}
    sig_names = [bm.spec.name for bm in presc]
    for o in scene.outputs:
        R, A, w, g, eta, etad, J6, Je = state[o.body]
        n = nmodes[o.body]
        split = (lambda pt, body=o.body, n=n: _point_split(point_vec(body, pt, n), n, second[body]))
        y = common_output(o, totals, PN, HN, (R, A, w[3:], eta, n), lambda pt: split(pt)[:3],
                          (lambda pt, eta=eta: split(pt)[3](eta)) if second[o.body] else None)
        if y is not None:
            pass
        elif o.kind == "joint_coordinate":
            d = cidx[o.body]
            y = s_all[d["s"][0]] if "s" in d else q[d["q"][0]]
        elif o.kind == "joint_rate":
            d = cidx[o.body]
            y = sd_all[d["s"][0]] if "s" in d else u[d["u"][0]]
        elif o.kind == "joint_reaction":
            y = reac[sig_names.index(o.body)]
        elif o.kind == "constraint_drift":
            y = ca.norm_2(phi)
        else:
            raise ValueError(f"outputs.{o.name}.kind: {o.kind} is not available for jointed bodies")
        ys.append(y)
        y_names.append(o.name)
    yv = ca.vertcat(*ys) if ys else ca.MX(0, 1)

    # small systems: inline everything into SX (exact Jacobians, fastest evaluation)
    flops = sum((len(kept) + nmodes[bm.spec.name]) * nu * nu for bm in bodies)
    parts = [M, f, qdot, B, bias, stab, phi, phid, yv, B_loops, h_t, B_t]
    if scene.assembly == "inline" or scene.assembly == "auto" and flops <= EXPAND_LIMIT:
        core = ca.Function("core", [t, x, p, acc_all], parts)
        t, x, p = ca.SX.sym("t"), ca.SX.sym("x", nq + nu), ca.SX.sym("p", len(p_names))
        acc_all = ca.SX.sym("acc", nu + nl)
        M, f, qdot, B, bias, stab, phi, phid, yv, B_loops, h_t, B_t = core(t, x, p, acc_all)
        wdot = Mw = None
    x_names = x_q + x_u
    lam_names = [f"{lp.name}.lambda_{i + 1}" for lp in scene.loops for i in range(_loop_rows(lp, planar))]
    lam_names += [f"{b}.lambda_{'xyz'[a]}" for b, axes in tis_axes.items() for a in axes]
    jac = scene.jacobian if isinstance(M, ca.SX) else "finite_difference"
    fns, z_names, mx = equation_functions(name, t, x, p, qdot, M, f, B, bias, ca.vertcat(phi, h_t), None, x_names,
                                          lam_names, jac, stab=stab, Mw=(wdot, Mw) if Mw is not None else None)
    if nl_loops:
        fns["loops"] = ca.Function(f"{name}_loops", [t, x, p], [phi, phid, B_loops], ["t", "x", "p"],
                                   ["phi", "phidot", "B"])
    if h_t.numel():
        # consistent initial rates: h is linear in the modal rates; the rotation modes (the last modes of each
        # Tisserand body, frames.add_rotation_modes) take what makes it zero
        rot = [cidx[b]["eta_u"][len(cidx[b]["eta_u"]) - len(axes):] for b, axes in tis_axes.items() if axes]
        rot = [c for cols in rot for c in cols]
        delta = -ca.solve(B_t[:, rot], h_t)
        xn = x + ca.vertcat(type(x)(nq, 1), _scatter(rot, nu, delta))
        fns["tisserand_project"] = ca.Function(f"{name}_tisserand_project", [t, x, p], [xn], ["t", "x", "p"], ["x_projected"])
    fns["outputs"] = output_function(name, t, x, p, acc_all, [yv] if ys else [], mx)
    layout = Layout("multibody", tuple(x_names), tuple(z_names), tuple(p_names), tuple(y_names), nq, nu, 0, nl)
    return CasadiModel(name, layout, fns)


def _scatter(cols, n: int, v):
    """The length-n vector with v at the positions ``cols`` (zeros elsewhere)."""
    out = type(v).zeros(n, 1)
    for k, c in enumerate(cols):
        out[c] = v[k]
    return out


def _loop_rows(lp, planar: bool) -> int:
    """Constraint equations of a loop joint: point coincidence (2 in the plane, 3 in space), and for a
    revolute joint in space 2 more for the axis alignment."""
    if planar:
        return 2
    return 5 if lp.type == "revolute" else 3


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
