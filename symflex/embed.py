"""The render context of the C embedding files: the IDAS driver (``templates/idas.{h,c}.j2``), the
CMake project (``CMakeLists.txt.j2``) and the pkg-config file (``pc.j2``), see docs/embedding.md.

The driver calls the CasADi functions of the model directly (``<name>_dae``, ``<name>_accel``,
``jac_<name>_dae``, ``<name>_input_default``, ``<name>_mass``) with work arrays of its own, so it is
re-entrant and does not depend on the wrappers of ``<name>_model.c``. Everything it needs to know
about them (work sizes, which outputs of ``jac_<name>_dae`` hold which block, their nonzero counts)
is fixed when the code is generated and written into the C as constants; the sparsity patterns
themselves are read at run time from CasADi's ``*_sparsity_out`` arrays.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from .functions import JACOBIAN_LIMIT
from .model import CasadiModel

# files of the driver: written only for a model with states (a model with none has nothing to integrate)
IDAS_TEMPLATES = frozenset({"idas.h.j2", "idas.c.j2"})
Z_ATOL = 1e-10   # as symflex.simulate.Z_ATOL: the algebraic variables' absolute tolerance (Newton test only)

# the blocks of d(ode, alg)/d(x, z) in the dense matrix: (output, input, first row, first column)
_BLOCKS = (("ode", "x", 0, 0), ("ode", "z", 0, 1), ("alg", "x", 1, 0), ("alg", "z", 1, 1))


def _c(v: float) -> str:
    return "%.17g" % float(v)


def _blocks(jac: ca.Function, pairs, nx: int) -> list[dict]:
    """Index, place and nonzero count of each (output, input) block of ``jac``, with its offset in one
    shared buffer of nonzeros."""
    names = [jac.name_out(i) for i in range(jac.n_out())]
    rows, offset = [], 0
    for out, inp, r, c in pairs:
        k = names.index(f"jac_{out}_{inp}")
        nnz = int(jac.nnz_out(k))
        rows.append({"name": f"jac_{out}_{inp}", "index": k, "row0": r * nx, "col0": c * nx,
                     "rows": int(jac.size1_out(k)), "cols": int(jac.size2_out(k)), "nnz": nnz, "offset": offset})
        offset += nnz
    return rows


def kinematics_are_rates(dae: ca.Function, nx: int, nw: int) -> bool:
    """True when the DAE's rows read q' = w and w' = wdot exactly (d(ode)/d(x, z) is the constant
    [0 I 0 ; 0 0 I 0]): joint and modal coordinates. The driver then eliminates q and w and solves
    Newton systems of the size of z; otherwise (rotation parameters of a floating body, q' = N(q) w) it
    solves the full system in (x, z). Decided symbolically."""
    nq = nx - nw
    if nq != nw or nq == 0:
        return False
    args = [ca.MX.sym(dae.name_in(i), dae.sparsity_in(i)) for i in range(dae.n_in())]
    xz = ca.vertcat(args[1], args[2])
    J = ca.jacobian(dae(*args)[0], xz)
    if ca.depends_on(J, ca.vertcat(*[ca.vec(a) for a in args])):
        return False
    # no dependence: the value at any point is the value (a point of ones: finite for the kinematics)
    value = np.array(ca.Function("kin", args, [ca.densify(J)])(*[np.ones(a.shape) for a in args]))
    want = np.zeros((nx, xz.numel()))
    want[:nq, nq:nx] = np.eye(nq)
    want[nq:, nx:nx + nw] = np.eye(nw)
    return bool(np.array_equal(value.reshape(want.shape), want))


def embedding_context(model: CasadiModel) -> dict:
    """What the embedding templates need beyond the function table: sizes, the Jacobian's blocks, the
    inputs' bounds, the work sizes of the functions the driver calls.

    Parameters
    ----------
    model : CasadiModel
        The model being generated.

    Returns
    -------
    dict
        ``idas`` (bool: the driver files are written), ``jac`` (the blocks of ``jac_<name>_dae``, or
        None when the library has none), ``jac_u`` (its u blocks), work sizes and buffer lengths.
    """
    fns, lay = model.functions, model.layout
    nx, nz, nu, nw = len(lay.x), len(lay.z), len(lay.u), lay.n_w
    idas = nx > 0 and "dae" in fns and "accel" in fns
    used = [fns[k] for k in ("dae", "accel", "mass", "input_default", "jac_dae") if k in fns]
    jac = jac_u = None
    if idas and "jac_dae" in fns:
        jac = _blocks(fns["jac_dae"], _BLOCKS, nx)
        if nu:
            jac_u = _blocks(fns["jac_dae"], (("ode", "u", 0, 0), ("alg", "u", 1, 0)), nx)
    # the Newton systems' size (templates/idas.c.j2, "The Newton systems"): z where q' = w (q and w
    # eliminated), the full (x, z) otherwise
    rates = bool(jac) and kinematics_are_rates(fns["dae"], nx, nw)
    ns = nz if rates else nx + nz
    nnz = [nx + nz, nu, nw * nw]
    nnz += [sum(b["nnz"] for b in blk) for blk in (jac, jac_u) if blk]
    mass = fns.get("mass")
    bounds = []
    for i, e in enumerate(lay.u_entries):
        lo, hi = e.get("min"), e.get("max")
        if lo is not None or hi is not None:
            bounds.append({"index": i, "name": lay.u[i], "min": None if lo is None else _c(lo),
                           "max": None if hi is None else _c(hi), "unit": e.get("unit", "")})
    return {
        "idas": idas, "jac": jac, "jac_u": jac_u, "rates": rates, "ns": ns, "nx": nx, "nz": nz, "nu": nu, "nw": nw, "np": len(lay.p),
        "n_lambda": lay.n_lambda, "z_atol": _c(Z_ATOL), "jacobian_limit": JACOBIAN_LIMIT,
        "has_default": "input_default" in fns, "u_bounds": bounds,
        "mass_nnz": int(mass.nnz_out(0)) if mass is not None else 0,
        "sz_arg": max([1] + [int(f.sz_arg()) for f in used]), "sz_res": max([1] + [int(f.sz_res()) for f in used]),
        "sz_iw": max([1] + [int(f.sz_iw()) for f in used]), "sz_w": max([1] + [int(f.sz_w()) for f in used]),
        "nzbuf": max([1] + nnz),
    }
