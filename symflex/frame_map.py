"""The initial state of one model carried over to another through the body's material points.

Two models of one body (another frame, another mode count) describe the same motion with different
coordinates: the frame's pose and velocity and the modal coordinates. :func:`map_state` takes a state of
the source model, computes the inertial positions and velocities of the body's nodes (its material
points: the particles of a lumped body, the nodes or quadrature points of a beam or FE body), and fits
the destination model's coordinates to them by mass-weighted least squares (the mass form of the body's
nodes as the metric):

* positions x_k = R + A (r_k + Psi_k eta + 1/2 eta^T psi2_k eta): Gauss-Newton over (R, A, eta), A
  updated by a rotation vector, from the source's pose moved to the destination's origin;
* velocities v_k = A (v + omega x p_k + dp_k/deta etadot) (v, omega in body components): linear least
  squares over (v, omega, etadot).

With a complete basis (the rigid fields and the modes span every nodal displacement) the fit is exact;
with a truncated one it is the projection that keeps the representable motion, and the residuals (the
largest nodal position and velocity misfit) say what is lost. Directions the nodes do not see (the spin
of a beam whose nodes lie on its axis) keep the source's value (a minimum-norm correction). Tisserand
models: the rotation modes start at zero and their rates are chosen, with the rest, so that the
Tisserand condition holds (the model's ``tisserand_project``, affine in the rates, is built into the fit).

Only a free root body (one body, ``motion: free``) is mapped; fourth-order shapes are not included.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

AX = "xyz"


@dataclass(frozen=True)
class MappedState:
    """A destination state and how well it reproduces the source's material points."""

    x0: np.ndarray
    position_residual: float     # max over nodes of |x_k(fit) - x_k(source)|, m
    velocity_residual: float     # max over nodes of |v_k(fit) - v_k(source)|, m/s
    velocity_scale: float        # max over nodes of |v_k(source)|, m/s (to judge the residual)


def _skew(w):
    return np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])


def _rotvec(w) -> np.ndarray:
    th = float(np.linalg.norm(w))
    K = _skew(w / th) if th > 0 else np.zeros((3, 3))
    return np.eye(3) + math.sin(th) * K + (1 - math.cos(th)) * K @ K


def _quat(q) -> np.ndarray:
    from .initial import _quat_matrix
    return _quat_matrix(q)


def _to_quat(A) -> np.ndarray:
    from scipy.spatial.transform import Rotation
    x, y, z, w = Rotation.from_matrix(A).as_quat()
    return np.array([w, x, y, z])


def _values(layout, x) -> dict:
    return dict(zip(layout.x, np.asarray(x, dtype=float)))


def _points(body, eta):
    """p_k(eta) (N, 3) and dp_k/deta (N, 3, n)."""
    p = body.nodes + np.einsum("i,ika->ka", eta, body.modes)
    J = body.modes.transpose(1, 2, 0).copy()
    if body.second_order is not None and len(eta):
        p = p + 0.5 * np.einsum("i,j,ijka->ka", eta, eta, body.second_order)
        J = J + np.einsum("j,ijka->kai", eta, body.second_order)
    return p, J


class _Model:
    """A free root body's state in one model: read and write its pose, velocities and modal coordinates."""

    def __init__(self, prep, layout):
        self.body, self.layout, self.planar = prep.body, layout, prep.scene.planar
        self.n = self.body.n_modes
        self.n_rot = len(prep.structure.constraint_axes)     # Tisserand rotation modes: the last ones

    def kinematics(self, x):
        """Inertial node positions and velocities (N, 3) of state x."""
        v = _values(self.layout, x)
        eta = np.array([v[f"eta_{i+1}"] for i in range(self.n)])
        rate = np.array([v[f"etadot_{i+1}"] for i in range(self.n)])
        if self.planar:
            R = np.array([v["R_x"], v["R_y"], 0.0])
            A = _rotvec(np.array([0, 0, v["theta"]]))
            vel, om = np.array([v["v_x"], v["v_y"], 0.0]), np.array([0, 0, v["omega_z"]])
        else:
            R = np.array([v[f"R_{a}"] for a in AX])
            A = _quat([v[f"quat_{a}"] for a in "wxyz"])
            vel, om = np.array([v[f"v_{a}"] for a in AX]), np.array([v[f"omega_{a}"] for a in AX])
        p, J = _points(self.body, eta)
        X = R + p @ A.T
        V = (vel + np.cross(om, p) + J @ rate) @ A.T
        return X, V, A, R, om

    def state(self, R, A, eta, vel, om, rate):
        x = np.zeros(len(self.layout.x))
        idx = {nm: i for i, nm in enumerate(self.layout.x)}
        vals = {f"eta_{i+1}": eta[i] for i in range(self.n)} | {f"etadot_{i+1}": rate[i] for i in range(self.n)}
        if self.planar:
            vals |= {"R_x": R[0], "R_y": R[1], "theta": math.atan2(A[1, 0], A[0, 0]), "v_x": vel[0], "v_y": vel[1],
                     "omega_z": om[2]}
        else:
            vals |= {f"R_{a}": R[k] for k, a in enumerate(AX)} | {f"v_{a}": vel[k] for k, a in enumerate(AX)}
            vals |= {f"omega_{a}": om[k] for k, a in enumerate(AX)}
            vals |= {f"quat_{a}": q for a, q in zip("wxyz", _to_quat(A))}
        for k, val in vals.items():
            x[idx[k]] = val
        return x


def _weights(body, planar):
    """sqrt of the mass metric over nodes x components: (rows, N*d) with d = 2 (planar) or 3."""
    lam, Q = np.linalg.eigh(0.5 * (body.mass_form + body.mass_form.T))
    Ws = np.sqrt(np.clip(lam, 0, None))[:, None] * Q.T
    d = 2 if planar else 3
    return np.kron(Ws, np.eye(d)), d


def _lstsq(Wk, J, r):
    return np.linalg.lstsq(Wk @ J, Wk @ r, rcond=1e-10)[0]


def map_state(src_prep, src_layout, x_src, dst_prep, dst_layout, project=None, iterations: int = 30) -> MappedState:
    """The destination model's state that moves the body's material points as ``x_src`` does.

    Parameters
    ----------
    src_prep, dst_prep : Prepared
        The two models of one body (:func:`symflex.pipeline.prepare`; one free root body each).
    src_layout, dst_layout : Layout
        Their state layouts (``LoadedModel.layout``).
    x_src : array
        The source state.
    project : callable, optional
        x -> x, the destination model's ``tisserand_project`` (needed for a Tisserand destination).
    iterations : int
        Gauss-Newton iterations at most for the positions.

    Returns
    -------
    MappedState
    """
    for prep in (src_prep, dst_prep):
        if len(prep.scene.bodies) != 1 or prep.scene.motion.kind != "free":
            raise ValueError("map_state: needs one free root body (motion: free)")
    src, dst = _Model(src_prep, src_layout), _Model(dst_prep, dst_layout)
    X, V, A_src, R_src, om_src = src.kinematics(x_src)
    body, n = dst.body, dst.n
    Wk, d = _weights(body, dst.planar)
    cols = list(range(n - dst.n_rot))             # the fitted modal coordinates (rotation modes stay 0)
    # start: the source's orientation, the origin placed so that the nodes' centres of mass agree
    A, mk = A_src, body.mass_form.sum(axis=1)
    R = mk @ X / mk.sum() - A @ (mk @ body.nodes / mk.sum())
    eta = np.zeros(n)
    sl = slice(0, d)
    for _ in range(iterations):
        p, Jp = _points(body, eta)
        e = ((X - R) @ A)[:, sl] - p[:, sl]              # residual in destination body components
        # columns: dR (body comps), dtheta (rotation vector, body comps), d eta
        rows = []
        for k in range(len(p)):
            blk = np.zeros((3, 3 + 3 + len(cols)))
            blk[:, 0:3] = np.eye(3)
            blk[:, 3:6] = -_skew(p[k])
            blk[:, 6:] = Jp[k][:, cols]
            rows.append(blk[sl])
        J = np.vstack(rows)
        if dst.planar:
            J = J[:, [0, 1, 5] + list(range(6, J.shape[1]))]
        dz = _lstsq(Wk, J, e.ravel())
        if dst.planar:
            dz = np.r_[dz[0], dz[1], 0.0, 0.0, 0.0, dz[2], dz[3:]]
        R = R + A @ dz[0:3]
        A = A @ _rotvec(dz[3:6])
        eta[cols] += dz[6:]
        if np.abs(dz).max() < 1e-15 * max(1.0, np.abs(X).max()):
            break
    p, Jp = _points(body, eta)
    pos_res = float(np.linalg.norm((X - R) @ A - p, axis=1).max())
    # velocities: linear in z = (v, omega, etadot); rotation-mode rates from the projection, if any
    Vb = V @ A
    om0 = A.T @ (A_src @ om_src)

    def velocities(z):
        return (z[0:3] + np.cross(z[3:6], p) + Jp @ z[6:])[:, sl].ravel()

    def full(zf):       # the free unknowns -> (v, omega, etadot) of a state that meets the constraint
        z = np.r_[zf[0:6], np.zeros(n)]
        z[6:][cols] = zf[6:]
        if project is None:
            return z
        xs = np.asarray(project(dst.state(R, A, eta, z[0:3], z[3:6], z[6:]))).ravel()
        vv = _values(dst_layout, xs)
        z[6:] = [vv[f"etadot_{i+1}"] for i in range(n)]
        return z

    m = 6 + len(cols)
    base = full(np.zeros(m))
    L = np.column_stack([velocities(full(np.eye(m)[j]) - base) for j in range(m)])   # affine: exact columns
    free = [0, 1, 5] + list(range(6, m)) if dst.planar else list(range(m))
    z0 = np.zeros(m)
    z0[3:6] = om0
    rhs = Vb[:, sl].ravel() - velocities(base) - L @ z0
    dz = np.zeros(m)
    dz[free] = _lstsq(Wk, L[:, free], rhs)
    z = full(z0 + dz)
    vel_res = float(np.linalg.norm((Vb - (z[0:3] + np.cross(z[3:6], p) + Jp @ z[6:])), axis=1).max())
    x0 = dst.state(R, A, eta, z[0:3], z[3:6], z[6:])
    return MappedState(x0, pos_res, vel_res, float(np.linalg.norm(V, axis=1).max()))
