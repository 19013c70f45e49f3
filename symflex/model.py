"""The system model in CasADi: states, loads, kinematics, outputs.

The per-body sympy equations are lowered to SX with the invariant entries as
parameters; gravity, applied loads, prescribed frame motion, damping and the
Tisserand multipliers are added here. The result is a set of named
``casadi.Function`` objects with one fixed signature each:

===========  ====================================  ===========================
name         inputs                                 outputs
===========  ====================================  ===========================
mass         t, x, p                                M (nw x nw)
force        t, x, p                                f (nw)
dae          t, x, z, p, u                          ode, alg, quad, zero
ode          t, x, z, p, u                          ode, alg, quad, zero
accel        t, x, p                                z (consistent wdot, lambda)
constraint   t, x, p                                h, dh/detadot
outputs      t, x, p                                y
===========  ====================================  ===========================

``x = (q, w)``; ``z = (wdot, lambda)``; ``dae`` is the semi-explicit index-1
form for IDAS (``alg = M wdot + B^T lambda - f``); ``ode`` solves it for
CVODES and explicit Runge-Kutta.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from . import expr as ex
from .layout import multiplicity, sorted_indices
from .scene import Scene

if TYPE_CHECKING:   # sympy is imported only where equations are derived or lowered (not by a cached run)
    from .equations import BodyEquations
    from .lower import Lowering

QUAT_GAIN = 1.0        # 1/s, drift control of the quaternion norm
BAUMGARTE = 1.0        # 1/s, Tisserand constraint stabilisation
DIRECT_SOLVE_LIMIT = 12  # unconstrained SX systems up to this size solve M wdot = f by a written-out LDL^T


@dataclass(frozen=True)
class Layout:
    """Names of the entries of x, z, p and y, in order (also written to the manifest)."""

    kind: str          # free3d | planar | prescribed
    x: tuple
    z: tuple
    p: tuple
    y: tuple
    n_q: int
    n_w: int
    n_modes: int
    n_lambda: int

    def to_dict(self) -> dict:
        return {"kind": self.kind, "x": list(self.x), "z": list(self.z), "p": list(self.p), "y": list(self.y),
                "n_q": self.n_q, "n_w": self.n_w, "n_modes": self.n_modes, "n_lambda": self.n_lambda}

    @staticmethod
    def from_dict(d: dict) -> "Layout":
        return Layout(d["kind"], tuple(d["x"]), tuple(d["z"]), tuple(d["p"]), tuple(d["y"]),
                      d["n_q"], d["n_w"], d["n_modes"], d["n_lambda"])


@dataclass(frozen=True)
class CasadiModel:
    name: str
    layout: Layout
    functions: dict


def model_kind(scene: Scene) -> str:
    if scene.motion.kind == "prescribed":
        return "prescribed"
    return "planar" if scene.planar else "free3d"


def point_names(scene: Scene) -> list[str]:
    """Material points the model needs (loads and outputs), sorted."""
    names = {ld.point for ld in scene.loads if ld.point}
    for o in scene.outputs:
        if o.point:
            names.add(o.point)
        names.update(o.points)
    return sorted(names)


def point_param_names(prefix: str, pt: str, n: int, order: int = 0) -> list:
    """Parameter names of a material point: position r, mode displacements U and rotations Th, with
    ``order`` >= 2 its second-order displacements w_ij (u = r + U eta + 1/2 eta^T w eta) and with
    ``order`` 4 also its fourth-order ones q_ijkl (sorted indices; u += 1/24 sum psi4 eta^4)."""
    order = int(order)
    return ([f"{prefix}{pt}.r_{a}" for a in "xyz"] + [f"{prefix}{pt}.u{i+1}_{a}" for i in range(n) for a in "xyz"]
            + [f"{prefix}{pt}.th{i+1}_{a}" for i in range(n) for a in "xyz"]
            + ([f"{prefix}{pt}.w{i+1}_{j+1}_{a}" for i in range(n) for j in range(n) for a in "xyz"] if order >= 2 else [])
            + ([f"{prefix}{pt}.q{'_'.join(str(i + 1) for i in ix)}_{a}" for ix in sorted_indices(n, 4) for a in "xyz"]
               if order >= 4 else []))


def point_size(n: int, order: int = 0) -> int:
    """The length of a point's parameter block (``point_param_names``)."""
    return 3 + 6 * n + (3 * n * n if order >= 2 else 0) + (3 * len(sorted_indices(n, 4)) if order >= 4 else 0)


def half_quadratic(W, eta, n: int, order: int = 2):
    """The higher-order displacement of a point, 1/2 eta^T w eta (+ 1/24 sum psi4 eta^4 with ``order`` 4),
    from its w (and q) entries stacked as in ``point_param_names``."""
    out = 0.5 * sum(eta[i] * eta[j] * W[3 * (n * i + j):3 * (n * i + j) + 3] for i in range(n) for j in range(n))
    if order >= 4:
        base = 3 * n * n
        for k, ix in enumerate(sorted_indices(n, 4)):
            mono = eta[ix[0]] * eta[ix[1]] * eta[ix[2]] * eta[ix[3]]
            out = out + (multiplicity(ix) / 24.0) * mono * W[base + 3 * k:base + 3 * k + 3]
    return out


def second_order_displacement(P: dict, prefix: str, pt: str, n: int, eta, order: int = 2):
    """The higher-order displacement at a material point (its foreshortening, for second- and fourth-order
    shapes; see ``half_quadratic``)."""
    names = point_param_names(prefix, pt, n, order)[3 + 6 * n:]
    return half_quadratic(ca.vertcat(*[P[nm] for nm in names]), eta, n, order)


def damping_names(n: int) -> list:
    """Parameter names of the modal damping matrix C (row by row)."""
    return [f"C_{i+1}_{j+1}" for i in range(n) for j in range(n)]


def damping_matrix(P: dict, prefix: str, n: int):
    """The modal damping matrix C from the parameters (``damping_names``, with ``prefix``)."""
    return ca.reshape(ca.vertcat(*[P[prefix + nm] for nm in damping_names(n)]), n, n).T


def stiffening_order(structure) -> int:
    """0, 2 or 4: the order of the displacement series a body's points carry (``point_param_names``)."""
    return 4 if getattr(structure, "fourth_order", False) else 2 if structure.second_order else 0


def parameter_layout(scene: Scene, free_entries: list[str], n: int, order: int = 0) -> tuple:
    names = list(free_entries)
    for pt in point_names(scene):
        names += point_param_names("", pt, n, order)
    names += [f"param.{k}" for k in scene.parameters]
    if any(scene.gravity):
        names += ["g_x", "g_y", "g_z"]
    if scene.body.damped:
        names += damping_names(n)
    return tuple(names)


def bind_state(env: dict, eqs: BodyEquations, w6, eta, etad) -> None:
    """Bind the equations' velocity (v, omega), modal coordinate and rate symbols to CasADi values."""
    for syms, vals in ((list(eqs.v) + list(eqs.omega), w6), (eqs.eta, eta), (eqs.etadot, etad)):
        for s, val in zip(syms, ca.vertsplit(vals)):
            env[s] = val


def point_params(P: dict, prefix: str, pt: str, n: int):
    """A material point's position r, mode displacements U (3 x n) and rotations Th (3 x n) from the parameters."""
    r = ca.vertcat(*[P[f"{prefix}{pt}.r_{a}"] for a in "xyz"])
    if not n:
        return r, ca.SX(3, 0), ca.SX(3, 0)
    U = ca.reshape(ca.vertcat(*[P[f"{prefix}{pt}.u{i+1}_{a}"] for i in range(n) for a in "xyz"]), 3, n)
    Th = ca.reshape(ca.vertcat(*[P[f"{prefix}{pt}.th{i+1}_{a}"] for i in range(n) for a in "xyz"]), 3, n)
    return r, U, Th


def body_loads(low: Lowering, eqs: BodyEquations, A, g, loads, point, eta, pvals: dict, planar: bool) -> None:
    """Generalized loads on one body in body components, bound to the equations' load symbols in ``low``.

    ``g`` is the inertial gravity vector (None: no gravity).

    Gravity g (inertial): F = m A^T g, tau = c(eta) x A^T g, Q = S_eff^T A^T g. A force f at a
    material point: F = f, tau = (r + U eta) x f, Q = U^T f; a torque: tau, Q = Th^T tau.
    """
    n = eqs.structure.n_modes
    F, tau, Q = ca.SX.zeros(3), ca.SX.zeros(3), ca.SX.zeros(n)
    if g is not None:
        gB = A.T @ g
        F += low(eqs.invariants.m) * gB
        tau += ca.cross(low(eqs.first_moment), gB)
        if n:
            Q += low(eqs.modal_first_moment).T @ gB
    for ld in loads:
        val = ca.vertcat(*[ex.to_casadi(e, pvals) for e in ld.value])
        if ld.frame == "inertial":
            val = A.T @ val
        r, U, Th = point(ld.point) if ld.point else (ca.SX.zeros(3), ca.SX(3, n), ca.SX(3, n))
        if ld.kind == "force":
            F += val
            tau += ca.cross(r + U @ eta, val)
            if n:
                Q += U.T @ val
        else:
            tau += val
            if n:
                Q += Th.T @ val
    kv = (0, 1) if planar else (0, 1, 2)
    kw = (2,) if planar else (0, 1, 2)
    for s_, val in zip(eqs.loads, [F[a] for a in kv] + [tau[a] for a in kw] + [Q[i] for i in range(n)]):
        low.memo[s_] = val


def common_output(o, totals: dict, PN, HN, body, point, second=None):
    """The output kinds single-body and jointed models share; None for the others.

    ``totals``: energy, kinetic_energy, strain_energy; PN, HN: inertial momenta; ``body``:
    (R, A, omega, eta, n) of the output's body; ``point(name) -> (r, U, Th)``; ``second(name)``, if
    given, the point's second-order displacement (bodies with geometric stiffening).
    """
    R, A, om3, eta, n = body
    kd = o.kind
    if kd in totals:
        return totals[kd]
    if kd == "angular_velocity":
        return om3[o.component]
    if kd == "linear_momentum":
        return PN[o.component]
    if kd == "angular_momentum":
        return HN[o.component]
    if kd in ("deflection", "position"):
        r, U, _ = point(o.point)
        u = U @ eta + (second(o.point) if second is not None else 0)
        return u[o.component] if kd == "deflection" else (R + A @ (r + u))[o.component]
    if kd == "chord_deflection":
        (r, U, _), (ra, Ua, _), (rb, Ub, _) = point(o.point), point(o.points[0]), point(o.points[1])
        s = _chord_fraction(r, ra, rb)
        return ((U - (1 - s) * Ua - s * Ub) @ eta)[o.component]
    if kd == "elongation":
        (ra, Ua, _), (rb, Ub, _) = point(o.points[0]), point(o.points[1])
        return ca.norm_2(rb + Ub @ eta - ra - Ua @ eta) - ca.norm_2(rb - ra)
    if kd == "modal":
        if o.mode > n:
            raise ValueError(f"outputs.{o.name}.mode: the body has {n} modes, got {o.mode}")
        return eta[o.mode - 1]
    return None


def _chord_fraction(r, ra, rb):
    """Where point r lies along the chord a-b (0 at a, 1 at b), as an expression of the point parameters."""
    ab = rb - ra
    return ca.dot(r - ra, ab) / ca.dot(ab, ab)


def _rodrigues(k, th):
    K = ca.SX(3, 3)
    K[0, 1], K[0, 2], K[1, 0], K[1, 2], K[2, 0], K[2, 1] = -k[2], k[1], k[2], -k[0], -k[1], k[0]
    return ca.SX.eye(3) + ca.sin(th) * K + (1 - ca.cos(th)) * (K @ K)


def _quat_matrix(q):
    qn = q / ca.norm_2(q)
    w, x, y, z = qn[0], qn[1], qn[2], qn[3]
    return ca.vertcat(
        ca.horzcat(1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
        ca.horzcat(2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
        ca.horzcat(2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)))


def _quat_rate(q, om):
    w, x, y, z = q[0], q[1], q[2], q[3]
    Xi = ca.vertcat(ca.horzcat(-x, -y, -z), ca.horzcat(w, -z, y), ca.horzcat(z, w, -x), ca.horzcat(-y, x, w))
    return 0.5 * (Xi @ om) + QUAT_GAIN * (1 - ca.dot(q, q)) * q


def _jacobian_signature(f: ca.Function, blocks: dict, ins: list, sym) -> ca.Function:
    """``jac_<f>`` with the signature of ``f.jacobian()`` (what ``casadi.external`` looks up),
    holding the given (output, input) blocks; every other block is structurally zero."""
    dummies = [sym.sym("out_" + f.name_out(k), ca.Sparsity(f.size1_out(k), f.size2_out(k))) for k in range(f.n_out())]
    outs, names = [], []
    for k in range(f.n_out()):
        for i in range(f.n_in()):
            names.append(f"jac_{f.name_out(k)}_{f.name_in(i)}")
            outs.append(blocks.get((f.name_out(k), f.name_in(i)), sym(f.numel_out(k), f.numel_in(i))))
    return ca.Function("jac_" + f.name(), ins + dummies, outs,
                       [f.name_in(i) for i in range(f.n_in())] + ["out_" + f.name_out(k) for k in range(f.n_out())],
                       names)


def state_jacobian(f: ca.Function) -> ca.Function:
    """The x and z blocks of the Jacobian of an SX DAE function (IDAS needs no t, p or u blocks,
    whose code would grow with the length of the parameter vector)."""
    ins = f.sx_in()
    outs = f.call(ins)
    blocks = {(f.name_out(k), f.name_in(i)): ca.jacobian(outs[k], ins[i])
              for k in range(f.n_out()) for i in range(f.n_in())
              if f.name_in(i) in ("x", "z") and f.numel_out(k) and f.numel_in(i)}
    return _jacobian_signature(f, blocks, ins, ca.SX)


JACOBIAN_LIMIT = 20000  # DAE residual instructions above which "auto" leaves the Jacobian to finite differences


def symbolic_jacobian(mode: str, dae: ca.Function) -> bool:
    """Whether to generate the integrators' Jacobians symbolically (``build.jacobian``)."""
    if mode == "auto":
        return dae.n_instructions() <= JACOBIAN_LIMIT
    return mode == "symbolic"


def equation_functions(name, t, x, p, qdot, M, f, B, bias, h, Bh, x_names, lambda_names, jacobian="auto",
                       stab=None, Mw=None):
    """The named functions of ``M wdot + B^T lambda = f`` (index-1 form), shared by all model builders.

    ``jacobian``: ``symbolic`` generates ``jac_<name>_dae`` and ``jac_<name>_ode`` (exact, fast to
    evaluate; their code grows much faster than the residual's), ``finite_difference`` leaves
    them out (the loaded functions then differentiate by finite differences), ``auto`` chooses by
    the size of the residual.

    The constraint rows read ``B wdot + bias + stab = 0``; ``stab`` defaults to ``BAUMGARTE h`` (a
    velocity-level condition h = 0, as Tisserand's); ``Bh`` (dh/detadot), if given, adds the
    ``constraint`` function. ``Mw = (wdot, expr)``, if given, is M wdot as an expression of its own
    symbol ``wdot`` (a composed model sums it body by body without forming M), used by the DAE.

    Returns (functions, z names, (t, x, p, solution) as MX for output functions that need accelerations).
    """
    nw = M.shape[0]
    nl = B.shape[0]
    X = type(M)            # SX, or MX for composed models (then the Jacobians are left to finite differences)
    wdot, Mwdot = Mw if Mw is not None else (X.sym("wdot", nw), None)
    if Mwdot is None:
        Mwdot = M @ wdot
    lam = X.sym("lambda", nl)
    z = ca.vertcat(wdot, lam)
    if stab is None:
        stab = BAUMGARTE * h
    alg = ca.vertcat(Mwdot + B.T @ lam - f, B @ wdot + bias + stab)
    KKT = ca.blockcat([[M, B.T], [B, X(nl, nl)]])
    rhs = ca.vertcat(f, -bias - stab)
    z_names = [f"d_{nm}" for nm in x_names[len(x_names) - nw:]] + list(lambda_names)
    u = X.sym("u", 0)
    empty = X(0, 1)
    dae_io = (["t", "x", "z", "p", "u"], ["ode", "alg", "quad", "zero"])
    fns = {
        "mass": ca.Function(f"{name}_mass", [t, x, p], [M], ["t", "x", "p"], ["M"]),
        "force": ca.Function(f"{name}_force", [t, x, p], [f], ["t", "x", "p"], ["f"]),
        "dae": ca.Function(f"{name}_dae", [t, x, z, p, u], [ca.vertcat(qdot, wdot), alg, empty, empty], *dae_io),
    }
    if nl and Bh is not None:
        fns["constraint"] = ca.Function(f"{name}_constraint", [t, x, p], [h, Bh], ["t", "x", "p"], ["h", "B"])
    # The explicit forms solve M wdot = f numerically (sparse QR in the generated C), never symbolically:
    # a symbolic inverse grows like n^3 in code size.
    tm, xm, pm = ca.MX.sym("t"), ca.MX.sym("x", x.numel()), ca.MX.sym("p", p.numel())
    if X is ca.SX and nl == 0 and nw <= DIRECT_SOLVE_LIMIT:
        # a small symmetric positive definite M: LDL^T written out (n^3/6 operations) costs less than the
        # call of a sparse QR
        direct = ca.Function(f"{name}_solve", [t, x, p], [ldl_solve(M, f), qdot], ["t", "x", "p"], ["z", "qdot"])
        solm, qdm = direct(tm, xm, pm)
        Km = fns["mass"](tm, xm, pm)       # (for the Jacobian below; KKT is M without constraints)
    else:
        kkt = ca.Function(f"{name}_kkt", [t, x, p], [KKT, rhs, qdot], ["t", "x", "p"], ["K", "r", "qdot"])
        Km, rm, qdm = kkt(tm, xm, pm)
        solm = ca.solve(Km, rm, "qr")
    mx_empty = ca.MX(0, 1)
    fns["ode"] = ca.Function(f"{name}_ode", [tm, xm, ca.MX.sym("z", 0), pm, ca.MX.sym("u", 0)],
                             [ca.vertcat(qdm, solm[:nw]), mx_empty, mx_empty, mx_empty], *dae_io)
    fns["accel"] = ca.Function(f"{name}_accel", [tm, xm, pm], [solm], ["t", "x", "p"], ["z"])
    fns["rk4"] = rk4_step(name, fns["ode"], x.numel(), p.numel())
    if X is ca.MX or not symbolic_jacobian(jacobian, fns["dae"]):
        return fns, z_names, (tm, xm, pm, solm)
    fns["jac_dae"] = state_jacobian(fns["dae"])
    # d(ode)/dx without differentiating through the solve: with K z = r and alg = K z - r,
    # dz/dx = -K^-1 d(alg)/dx at z = K^-1 r. One SX Jacobian (that of the DAE) serves both.
    alg_x = ca.Function(f"{name}_alg_x", [t, x, z, p], [ca.jacobian(alg, x), ca.jacobian(qdot, x)])
    Jalg, Jq = alg_x(tm, xm, solm, pm)
    Jsol = -ca.solve(Km, Jalg, "qr")
    fns["jac_ode"] = _jacobian_signature(fns["ode"], {("ode", "x"): ca.vertcat(Jq, Jsol[:nw, :])},
                                         [tm, xm, ca.MX.sym("z", 0), pm, ca.MX.sym("u", 0)], ca.MX)
    return fns, z_names, (tm, xm, pm, solm)


def ldl_solve(M, b):
    """M^-1 b for a small symmetric positive definite SX matrix, by an LDL^T factorization written out
    (no pivoting: M is a mass matrix). Structural zeros of M stay zeros of the factor where they can."""
    n = M.shape[0]
    L = [[None] * n for _ in range(n)]
    d = [None] * n
    for j in range(n):
        d[j] = M[j, j] - sum((L[j][k] * L[j][k] * d[k] for k in range(j)), ca.SX(0))
        for i in range(j + 1, n):
            L[i][j] = (M[i, j] - sum((L[i][k] * L[j][k] * d[k] for k in range(j)), ca.SX(0))) / d[j]
    y = [None] * n
    for i in range(n):
        y[i] = b[i] - sum((L[i][k] * y[k] for k in range(i)), ca.SX(0))
    xs = [None] * n
    for i in reversed(range(n)):
        xs[i] = y[i] / d[i] - sum((L[k][i] * xs[k] for k in range(i + 1, n)), ca.SX(0))
    return ca.vertcat(*xs)


def rk4_step(name, ode: ca.Function, nx: int, np_: int) -> ca.Function:
    """``<name>_rk4(x, t, h, p) -> x_next``: one classical Runge-Kutta step of the ODE form, compiled
    with the model, so that a fixed-step integration is one loop over compiled steps."""
    x, t, h, p = ca.MX.sym("x", nx), ca.MX.sym("t"), ca.MX.sym("h"), ca.MX.sym("p", np_)
    e = ca.MX(0, 1)

    def f(tt, xx):
        return ode(tt, xx, e, p, e)[0]
    k1 = f(t, x)
    k2 = f(t + h / 2, x + h / 2 * k1)
    k3 = f(t + h / 2, x + h / 2 * k2)
    k4 = f(t + h, x + h * k3)
    return ca.Function(f"{name}_rk4", [x, t, h, p], [x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)],
                       ["x", "t", "h", "p"], ["x_next"])


def output_function(name, t, x, p, acc, ys, mx):
    """``<name>_outputs(t, x, p)``; if the outputs need the accelerations ``acc``, they come from the solve."""
    tm, xm, pm, solm = mx
    yv = ca.vertcat(*ys) if ys else ca.SX(0, 1)
    if ca.depends_on(yv, acc):
        core = ca.Function(f"{name}_outputs_core", [t, x, p, acc], [yv])
        return ca.Function(f"{name}_outputs", [tm, xm, pm], [core(tm, xm, pm, solm[:acc.numel()])],
                           ["t", "x", "p"], ["y"])
    return ca.Function(f"{name}_outputs", [t, x, p], [yv], ["t", "x", "p"], ["y"])


def build_model(name: str, eqs: BodyEquations, scene: Scene, probe=None) -> CasadiModel:
    """Assemble the CasADi functions of a one-body scene from its sympy equations.

    ``probe(low, t, x, p, acc, wdot)``, if given, is called with the lowering (every symbol of the
    equations bound), the inputs, the accelerations ``acc`` of the states' velocities and the full
    ``wdot`` (prescribed frame accelerations first); the function it returns becomes ``functions["terms"]``
    (:mod:`symflex.prune` measures single terms with it).
    """
    st = eqs.structure
    n = st.n_modes
    kind = model_kind(scene)
    free_names = [nm for nm, _ in eqs.params]
    order = stiffening_order(st)
    p_names = parameter_layout(scene, free_names, n, order)
    t = ca.SX.sym("t")
    p = ca.SX.sym("p", len(p_names))
    P = {nm: p[i] for i, nm in enumerate(p_names)}
    env = {s: P[nm] for nm, s in eqs.params}
    pvals = {k: P[f"param.{k}"] for k in scene.parameters}
    pvals["t"] = t

    eta = ca.SX.sym("eta", n)
    etad = ca.SX.sym("etadot", n)
    nr = len(eqs.velocities) - n          # rigid rows kept
    if kind == "free3d":
        R, quat = ca.SX.sym("R", 3), ca.SX.sym("quat", 4)
        v, om = ca.SX.sym("v", 3), ca.SX.sym("omega", 3)
        A = _quat_matrix(quat)
        q = ca.vertcat(R, quat, eta)
        w = ca.vertcat(v, om, etad)
        qdot = ca.vertcat(A @ v, _quat_rate(quat, om), etad)
        x_names = [f"R_{a}" for a in "xyz"] + [f"quat_{a}" for a in "wxyz"] + [f"eta_{i+1}" for i in range(n)]
        x_names += [f"v_{a}" for a in "xyz"] + [f"omega_{a}" for a in "xyz"] + [f"etadot_{i+1}" for i in range(n)]
        v3, om3 = v, om
    elif kind == "planar":
        R2, th = ca.SX.sym("R", 2), ca.SX.sym("theta")
        v2, omz = ca.SX.sym("v", 2), ca.SX.sym("omega_z")
        A = _rodrigues(ca.DM([0, 0, 1]), th)
        R = ca.vertcat(R2, 0)
        v3, om3 = ca.vertcat(v2, 0), ca.vertcat(0, 0, omz)
        q = ca.vertcat(R2, th, eta)
        w = ca.vertcat(v2, omz, etad)
        qdot = ca.vertcat((A @ v3)[:2], omz, etad)
        x_names = ["R_x", "R_y", "theta"] + [f"eta_{i+1}" for i in range(n)]
        x_names += ["v_x", "v_y", "omega_z"] + [f"etadot_{i+1}" for i in range(n)]
    else:
        mo = scene.motion
        R = ca.vertcat(*[ex.to_casadi(e, pvals) for e in mo.position])
        th = ex.to_casadi(mo.angle, pvals)
        k = ca.DM(mo.axis)
        A = _rodrigues(k, th)
        thd = ca.jacobian(th, t)
        om3 = k * thd
        v3 = A.T @ ca.jacobian(R, t)
        acc_r3 = ca.vertcat(ca.jacobian(v3, t), k * ca.jacobian(thd, t))
        q, w = eta, etad
        qdot = etad
        x_names = [f"eta_{i+1}" for i in range(n)] + [f"etadot_{i+1}" for i in range(n)]
        if scene.planar:
            if abs(mo.axis[2]) != 1.0:
                raise ValueError("motion.axis: a planar scene rotates about z, got " + str(list(mo.axis)))
            acc_r = acc_r3[[0, 1, 5]]
        else:
            acc_r = acc_r3
    x = ca.vertcat(q, w)

    bind_state(env, eqs, ca.vertcat(v3, om3), eta, etad)

    # loads in body components
    from .lower import Lowering
    low = Lowering(env)
    inv = eqs.invariants
    c_eta = low(eqs.first_moment)
    g = ca.vertcat(P["g_x"], P["g_y"], P["g_z"]) if any(scene.gravity) else ca.SX.zeros(3)

    def point(pt):
        return point_params(P, "", pt, n)

    body_loads(low, eqs, A, g if any(scene.gravity) else None, scene.loads, point, eta, pvals, scene.planar)
    kept_v = (0, 1) if scene.planar else (0, 1, 2)
    kept_w = (2,) if scene.planar else (0, 1, 2)

    M_full = low(eqs.mass_matrix)
    f_full = low(eqs.forcing)
    if scene.body.damped:
        f_full[nr:] = f_full[nr:] - damping_matrix(P, "", n) @ etad

    if kind == "prescribed":
        M = M_full[nr:, nr:]
        f = f_full[nr:] - M_full[nr:, :nr] @ acc_r
    else:
        M, f = M_full, f_full
    nw = w.numel()

    # Tisserand: h = Gamma(eta) etadot on the constraint axes
    nl = len(st.constraint_axes)
    if nl:
        h = low(eqs.constraint)
        Bh = low(eqs.constraint_jacobian)
        bias = low(eqs.constraint_bias)
        B = ca.horzcat(ca.SX(nl, nw - n), Bh)
    else:
        h, Bh, B, bias = ca.SX(0, 1), ca.SX(0, n), ca.SX(0, nw), ca.SX(0, 1)
    fns, z_names, (tm, xm, pm, solm) = equation_functions(name, t, x, p, qdot, M, f, B, bias, h, Bh, x_names,
                                                         [f"lambda_{a}" for a in st.constraint_axes],
                                                         scene.jacobian)
    acc = ca.SX.sym("acc", nw)   # wdot, an input of the output function where reactions need it
    if probe is not None:
        fns["terms"] = probe(low, t, x, p, acc, ca.vertcat(acc_r, acc) if kind == "prescribed" else acc)

    # outputs
    T = low(eqs.kinetic_energy)
    Uel = low(eqs.strain_energy)
    Pb = low(eqs.linear_momentum)
    Hb = low(eqs.angular_momentum)
    Vg = -low(inv.m) * ca.dot(g, R) - ca.dot(g, A @ c_eta)
    PN = A @ Pb
    HN = A @ Hb + ca.cross(R, PN)
    if kind == "prescribed":
        reac = M_full[:nr, :nr] @ acc_r + M_full[:nr, nr:] @ acc - f_full[:nr]
        reac3 = ca.SX.zeros(6)
        for i, row in enumerate(list(kept_v) + [3 + a for a in kept_w]):
            reac3[row] = reac[i]
    ys, y_names = [], []
    totals = {"energy": T + Uel + Vg, "kinetic_energy": T, "strain_energy": Uel}
    for o in scene.outputs:
        kd = o.kind
        y = common_output(o, totals, PN, HN, (R, A, om3, eta, n), point,
                          (lambda pt: second_order_displacement(P, "", pt, n, eta, order)) if order else None)
        if y is not None:  # a kind shared with jointed models
            pass
        elif kd == "reaction_force":
            y = reac3[o.component]
        elif kd == "reaction_torque":
            y = reac3[3 + o.component]
        elif kd == "constraint_residual":
            y = ca.norm_2(h) if nl else ca.SX(0)
        elif kd == "quaternion_drift":
            y = ca.norm_2(quat) - 1 if kind == "free3d" else ca.SX(0)
        else:  # pragma: no cover - validated in scene.py
            raise ValueError(kd)
        ys.append(y)
        y_names.append(o.name)
    fns["outputs"] = output_function(name, t, x, p, acc, ys, (tm, xm, pm, solm))
    layout = Layout(kind, tuple(x_names), tuple(z_names), tuple(p_names), tuple(y_names),
                    q.numel(), nw, n, nl)
    return CasadiModel(name, layout, fns)


def parameter_value(nm: str, entries: dict, body, scene: Scene, damping: np.ndarray | None) -> float:
    """One entry of the parameter vector by name (invariant entry, scene parameter, gravity,
    damping matrix entry, or a material point's position / mode displacement / rotation)."""
    if nm in entries:
        return float(entries[nm])
    if nm.startswith("param."):
        return float(scene.parameters[nm[6:]])
    if nm == "loop_stabilization":
        return float(scene.loop_stabilization)
    if nm in ("g_x", "g_y", "g_z"):
        return float(scene.gravity["xyz".index(nm[2])])
    if nm.startswith("C_"):
        i, j = (int(s) - 1 for s in nm[2:].split("_"))
        return float(damping[i, j])
    pt, what = nm.split(".")
    mp = body.points[pt]
    a = "xyz".index(what[-1])
    if what.startswith("r_"):
        return float(mp.position[a])
    if what.startswith("q"):   # fourth-order displacement q<i>_<j>_<k>_<l>_<axis>
        i, j, k, l_ = (int(x) - 1 for x in what[1:-2].split("_"))
        return float(mp.fourth_order[i, j, k, l_, a])
    if what.startswith("w"):   # second-order displacement w<i>_<j>_<axis>
        i, j = (int(k) - 1 for k in what[1:-2].split("_"))
        return float(mp.second_order[i, j, a])
    i = int(what.lstrip("uth")[:-2]) - 1
    return float((mp.modes if what.startswith("u") else mp.rotations)[i, a])


def parameter_values(layout: Layout, entries: dict, body, scene: Scene, damping: np.ndarray | None) -> np.ndarray:
    """The numeric parameter vector in ``layout.p`` order."""
    return np.array([parameter_value(nm, entries, body, scene, damping) for nm in layout.p], dtype=float)


def modal_damping(Me: np.ndarray, K: np.ndarray, ratio: float) -> np.ndarray:
    """C = Me Phi diag(2 zeta omega) Phi^T Me for mass-normalised eigenvectors Phi of (K, Me)."""
    import scipy.linalg as sla
    w2, Phi = sla.eigh(K, Me)
    om = np.sqrt(np.clip(w2, 0, None))
    return Me @ Phi @ np.diag(2 * ratio * om) @ Phi.T @ Me


def initial_state(layout: Layout, scene: Scene, n: int, t0: float = 0.0) -> np.ndarray:
    """x0 from the scene's initial block (before any constraint projection)."""
    ini = scene.initial
    eta0 = np.zeros(n)
    etad0 = np.zeros(n)
    m_user = len(ini.modes)
    if m_user > n or len(ini.mode_rates) > n:
        raise ValueError(f"initial.modes: the body has {n} modes, got {max(m_user, len(ini.mode_rates))} values")
    eta0[:m_user] = ini.modes
    etad0[:len(ini.mode_rates)] = ini.mode_rates
    qw, qx, qy, qz = ini.quaternion
    A = np.array([[1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qw * qz), 2 * (qx * qz + qw * qy)],
                  [2 * (qx * qy + qw * qz), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qw * qx)],
                  [2 * (qx * qz - qw * qy), 2 * (qy * qz + qw * qx), 1 - 2 * (qx * qx + qy * qy)]])
    vB = A.T @ np.array(ini.velocity)
    om = np.array(ini.angular_velocity)
    if layout.kind == "free3d":
        return np.r_[ini.position, ini.quaternion, eta0, vB, om, etad0]
    if layout.kind == "planar":
        th = 2 * math.atan2(qz, qw)
        return np.r_[ini.position[:2], th, eta0, vB[:2], om[2], etad0]
    return np.r_[eta0, etad0]
