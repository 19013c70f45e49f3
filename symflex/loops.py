"""Loop-closure joints: their constraint rows, and initial states that satisfy them.

A loop joint ties a point of body a to a point of body b (or of the ground): the points coincide
(2 rows in the plane, 3 in space) and, for a revolute loop joint in space, the axes align (2 more).
The rows enter the system as B udot + bias + 2 a phidot + a^2 phi = 0 (Baumgarte, rate a =
``loop_stabilization``) with B = dphidot/du.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from .kinematics import point_split, rodrigues_vec
from .params import point_size
from .validate import SceneError


def loop_function(key, lp, n_a: int, n_b: int, planar: bool, second=(0, 0)):
    """SX function of one loop joint: (R, A, w, g, eta, etadot, point) of each end -> (phi, phidot,
    G_a = dphidot/d(w_a, etadot_a), G_b, bias = d(phidot)/dt at udot = 0)."""
    ins, ends, rates, wvars, wrates = [], [], [], [], []
    for tag, n, axis, sec in (("a", n_a, lp.axis_a, second[0]), ("b", n_b, lp.axis_b, second[1])):
        R, A = ca.SX.sym(f"R_{tag}", 3), ca.SX.sym(f"A_{tag}", 3, 3)
        w, g = ca.SX.sym(f"w_{tag}", 6), ca.SX.sym(f"g_{tag}", 6)
        e, ed = ca.SX.sym(f"eta_{tag}", n), ca.SX.sym(f"etadot_{tag}", n)
        pt = ca.SX.sym(f"point_{tag}", point_size(n, sec))
        r, U, Th, u2 = point_split(pt, n, sec)
        D = rodrigues_vec(Th @ e) if n else ca.SX.eye(3)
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


def loop_rows(lp, planar: bool) -> int:
    """Constraint equations of a loop joint: point coincidence (2 in the plane, 3 in space), and for a
    revolute joint in space 2 more for the axis alignment."""
    if planar:
        return 2
    return 5 if lp.type == "revolute" else 3


def fit_loops(loops_fn, layout, scene, x0: np.ndarray, p: np.ndarray, t0: float = 0.0,
              tol: float = 1e-12, max_iter: int = 50, u=None) -> np.ndarray:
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
        return (np.array(v) for v in loops_fn(t0, x, p, np.zeros(0) if u is None else u))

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
