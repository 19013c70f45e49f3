"""The named CasADi functions of a system ``M wdot + B^T lambda = f`` with constraint rows.

===========  ====================================  ===========================
name         inputs                                 outputs
===========  ====================================  ===========================
mass         t, x, p, u                             M (nw x nw)
force        t, x, p, u                             f (nw)
dae          t, x, z, p, u                          ode, alg, quad, zero
ode          t, x, z, p, u                          ode, alg, quad, zero
accel        t, x, p, u                             z (consistent wdot, lambda)
rk4          x, t, h, p, u                          x_next
rk4_default  x, t, h, p                             x_next (u: the inputs' defaults)
outputs      t, x, p, u                             y
jac_outputs  t, x, p, u, out_y                      dy/dx, dy/du (SX output functions: output_jacobian)
===========  ====================================  ===========================

``x = (q, w)``; ``z = (wdot, lambda)``; ``u`` the scene's inputs (size 0 without inputs), held over
a step, last as in CasADi's integrators (the C wrappers ``<name>_eval_*`` take u before p); ``dae`` is the semi-explicit index-1 form for IDAS
(``alg = M wdot + B^T lambda - f``); ``ode`` solves it for CVODES and explicit Runge-Kutta.
"""

from __future__ import annotations

import casadi as ca

BAUMGARTE = 1.0        # 1/s, Tisserand constraint stabilisation
DIRECT_SOLVE_LIMIT = 12  # unconstrained SX systems up to this size solve M wdot = f by a written-out LDL^T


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
    """The x, z and u blocks of the Jacobian of an SX DAE function (IDAS needs the x and z blocks, a
    controller design the u block; no t or p blocks, whose code would grow with the length of the
    parameter vector)."""
    ins = f.sx_in()
    outs = f.call(ins)
    blocks = {(f.name_out(k), f.name_in(i)): ca.jacobian(outs[k], ins[i])
              for k in range(f.n_out()) for i in range(f.n_in())
              if f.name_in(i) in ("x", "z", "u") and f.numel_out(k) and f.numel_in(i)}
    return _jacobian_signature(f, blocks, ins, ca.SX)


def full_jacobian(f: ca.Function) -> ca.Function:
    """Every block of the Jacobian of a small SX function, with the signature ``casadi.external`` looks up."""
    ins = f.sx_in()
    outs = f.call(ins)
    blocks = {(f.name_out(k), f.name_in(i)): ca.jacobian(outs[k], ins[i])
              for k in range(f.n_out()) for i in range(f.n_in()) if f.numel_out(k) and f.numel_in(i)}
    return _jacobian_signature(f, blocks, ins, ca.SX)


JACOBIAN_LIMIT = 20000  # DAE residual instructions above which "auto" leaves the Jacobian to finite differences
JACOBIAN_SIZE_LIMIT = 50000  # instructions of a generated Jacobian above which "auto" drops it (code size, -O level)


def symbolic_jacobian(mode: str, dae: ca.Function) -> bool:
    """Whether to generate the integrators' Jacobians symbolically (``build.jacobian``)."""
    if mode == "auto":
        return dae.n_instructions() <= JACOBIAN_LIMIT
    return mode == "symbolic"


def sized_jacobian(mode: str, f: ca.Function):
    """``state_jacobian(f)`` if ``build.jacobian`` asks for it and, under ``auto``, if its code stays small
    (a recursive residual is cheap, but its Jacobian can be 30 times its size); None otherwise."""
    if not symbolic_jacobian(mode, f):
        return None
    jac = state_jacobian(f)
    return jac if mode == "symbolic" or jac.n_instructions() <= JACOBIAN_SIZE_LIMIT else None


def equation_functions(name, t, x, p, u, qdot, M, f, B, bias, h, Bh, x_names, lambda_names, jacobian="auto",
                       stab=None, Mw=None, explicit=None):
    """The named functions of ``M wdot + B^T lambda = f`` (index-1 form), shared by all model builders.

    ``jacobian``: ``symbolic`` generates ``jac_<name>_dae`` and ``jac_<name>_ode`` (exact, fast to
    evaluate; their code grows much faster than the residual's), ``finite_difference`` leaves
    them out (the loaded functions then differentiate by finite differences), ``auto`` chooses by
    the size of the residual.

    The constraint rows read ``B wdot + bias + stab = 0``; ``stab`` defaults to ``BAUMGARTE h`` (a
    velocity-level condition h = 0, as Tisserand's); ``Bh`` (dh/detadot), if given, adds the
    ``constraint`` function. ``Mw = (wdot, expr)``, if given, is M wdot as an expression of its own
    symbol ``wdot`` (a composed model sums it body by body without forming M), used by the DAE.
    ``explicit``, if given, is a function (t, x, p, u) -> (z, qdot) that solves the system by other
    means (the O(N) recursion of :mod:`symflex.recursive`); the explicit forms then use it.

    Returns (functions, z names, (t, x, p, u, solution) as MX for output functions that need accelerations).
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
    empty = X(0, 1)
    dae_io = (["t", "x", "z", "p", "u"], ["ode", "alg", "quad", "zero"])
    txpu = ["t", "x", "p", "u"]
    fns = {
        "mass": ca.Function(f"{name}_mass", [t, x, p, u], [M], txpu, ["M"]),
        "force": ca.Function(f"{name}_force", [t, x, p, u], [f], txpu, ["f"]),
        "dae": ca.Function(f"{name}_dae", [t, x, z, p, u], [ca.vertcat(qdot, wdot), alg, empty, empty], *dae_io),
    }
    if nl and Bh is not None:
        fns["constraint"] = ca.Function(f"{name}_constraint", [t, x, p, u], [h, Bh], txpu, ["h", "B"])
    # The explicit forms solve M wdot = f numerically (sparse QR in the generated C), never symbolically:
    # a symbolic inverse grows like n^3 in code size.
    tm, xm, um, pm = ca.MX.sym("t"), ca.MX.sym("x", x.numel()), ca.MX.sym("u", u.numel()), ca.MX.sym("p", p.numel())
    if explicit is not None:
        solm, qdm = explicit(tm, xm, pm, um)
        Km = None
    elif X is ca.SX and nl == 0 and nw <= DIRECT_SOLVE_LIMIT:
        # a small symmetric positive definite M: LDL^T written out (n^3/6 operations) costs less than the
        # call of a sparse QR
        direct = ca.Function(f"{name}_solve", [t, x, p, u], [ldl_solve(M, f), qdot], txpu, ["z", "qdot"])
        solm, qdm = direct(tm, xm, pm, um)
        Km = fns["mass"](tm, xm, pm, um)       # (for the Jacobian below; KKT is M without constraints)
    else:
        kkt = ca.Function(f"{name}_kkt", [t, x, p, u], [KKT, rhs, qdot], txpu, ["K", "r", "qdot"])
        Km, rm, qdm = kkt(tm, xm, pm, um)
        solm = ca.solve(Km, rm, "qr")
    mx_empty = ca.MX(0, 1)
    fns["ode"] = ca.Function(f"{name}_ode", [tm, xm, ca.MX.sym("z", 0), pm, um],
                             [ca.vertcat(qdm, solm[:nw]), mx_empty, mx_empty, mx_empty], *dae_io)
    fns["accel"] = ca.Function(f"{name}_accel", [tm, xm, pm, um], [solm], txpu, ["z"])
    fns["rk4"] = rk4_step(name, fns["ode"], x.numel(), u.numel(), p.numel())
    mx = (tm, xm, pm, um, solm)
    if X is ca.MX or Km is None or not symbolic_jacobian(jacobian, fns["dae"]):
        return fns, z_names, mx
    fns["jac_dae"] = state_jacobian(fns["dae"])
    # d(ode)/dx without differentiating through the solve: with K z = r and alg = K z - r,
    # dz/dx = -K^-1 d(alg)/dx at z = K^-1 r. One SX Jacobian (that of the DAE) serves both.
    alg_x = ca.Function(f"{name}_alg_x", [t, x, z, p, u], [ca.jacobian(alg, x), ca.jacobian(qdot, x),
                                                           ca.jacobian(alg, u)])
    Jalg, Jq, Jalg_u = alg_x(tm, xm, solm, pm, um)
    Jsol = -ca.solve(Km, Jalg, "qr")
    blocks = {("ode", "x"): ca.vertcat(Jq, Jsol[:nw, :])}
    if u.numel():
        blocks[("ode", "u")] = ca.vertcat(ca.MX(x.numel() - nw, u.numel()), -ca.solve(Km, Jalg_u, "qr")[:nw, :])
    fns["jac_ode"] = _jacobian_signature(fns["ode"], blocks, [tm, xm, ca.MX.sym("z", 0), pm, um], ca.MX)
    return fns, z_names, mx


class LDL:
    """The LDL^T factors of a small symmetric positive definite SX matrix, written out (no
    pivoting: D_b is a mass matrix of the body's own speeds); solves reuse them."""

    def __init__(self, A):
        n = A.shape[0]
        self.n = n
        self.L = [[None] * n for _ in range(n)]
        self.d = [None] * n
        L, d = self.L, self.d
        for j in range(n):
            d[j] = A[j, j] - sum((L[j][k] * L[j][k] * d[k] for k in range(j)), ca.SX(0))
            for i in range(j + 1, n):
                L[i][j] = (A[i, j] - sum((L[i][k] * L[j][k] * d[k] for k in range(j)), ca.SX(0))) / d[j]

    def solve(self, b):
        n, L, d = self.n, self.L, self.d
        if b.shape[1] > 1:
            return ca.horzcat(*[self.solve(b[:, j]) for j in range(b.shape[1])])
        y = [None] * n
        for i in range(n):
            y[i] = b[i] - sum((L[i][k] * y[k] for k in range(i)), ca.SX(0))
        xs = [None] * n
        for i in reversed(range(n)):
            xs[i] = y[i] / d[i] - sum((L[k][i] * xs[k] for k in range(i + 1, n)), ca.SX(0))
        return ca.vertcat(*xs)


def ldl_solve(M, b):
    """M^-1 b for a small symmetric positive definite SX matrix, by an LDL^T factorization written out
    (no pivoting: M is a mass matrix). Structural zeros of M stay zeros of the factor where they can."""
    return LDL(M).solve(b)


def rk4_step(name, ode: ca.Function, nx: int, nu: int, np_: int, default: ca.Function | None = None) -> ca.Function:
    """``<name>_rk4(x, t, h, p, u) -> x_next``: one classical Runge-Kutta step of the ODE form with the
    inputs ``u`` held over the step, compiled with the model, so that a fixed-step integration is one
    loop over compiled steps. With ``default`` (``input_default(t, p) -> u``): ``<name>_rk4_default(x, t,
    h, p)``, the step with the inputs' defaults evaluated at each stage's time."""
    x, t, h, p = ca.MX.sym("x", nx), ca.MX.sym("t"), ca.MX.sym("h"), ca.MX.sym("p", np_)
    u = ca.MX.sym("u", nu)
    e = ca.MX(0, 1)

    def f(tt, xx):
        return ode(tt, xx, e, p, u if default is None else default(tt, p))[0]
    k1 = f(t, x)
    k2 = f(t + h / 2, x + h / 2 * k1)
    k3 = f(t + h / 2, x + h / 2 * k2)
    k4 = f(t + h, x + h * k3)
    xn = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    if default is not None:
        return ca.Function(f"{name}_rk4_default", [x, t, h, p], [xn], ["x", "t", "h", "p"], ["x_next"])
    return ca.Function(f"{name}_rk4", [x, t, h, p, u], [xn], ["x", "t", "h", "p", "u"], ["x_next"])


def output_jacobian(mode: str, f: ca.Function) -> dict:
    """``{"jac_outputs": ...}``: the x and u blocks of the Jacobian of an SX output function (C = dy/dx and
    D = dy/du of a linear model, :mod:`symflex.linear_model`), sized as :func:`sized_jacobian`; ``{}`` for
    an MX output function (a composed model, or outputs through the solve), under ``finite_difference``
    or without outputs (the linear model then differentiates the outputs by finite differences)."""
    if mode == "finite_difference" or not f.is_a("SXFunction") or not f.numel_out(0):
        return {}
    jac = state_jacobian(f)
    return {"jac_outputs": jac} if mode == "symbolic" or jac.n_instructions() <= JACOBIAN_SIZE_LIMIT else {}


def output_function(name, t, x, p, u, acc, ys, mx):
    """``<name>_outputs(t, x, p, u)``; if the outputs need the accelerations ``acc``, they come from the solve."""
    tm, xm, pm, um, solm = mx
    yv = ca.vertcat(*ys) if ys else ca.SX(0, 1)
    if ca.depends_on(yv, acc):
        core = ca.Function(f"{name}_outputs_core", [t, x, p, u, acc], [yv])
        return ca.Function(f"{name}_outputs", [tm, xm, pm, um], [core(tm, xm, pm, um, solm[:acc.numel()])],
                           ["t", "x", "p", "u"], ["y"])
    return ca.Function(f"{name}_outputs", [t, x, p, u], [yv], ["t", "x", "p", "u"], ["y"])
