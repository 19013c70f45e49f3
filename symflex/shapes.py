"""The bodies as drawn: frame poses from the scene's own kinematics, material points deformed by the modes.

A drawn body is a set of points fixed in its body (beams: the quadrature nodes and named points
along the axis, a polyline; lumped and finite-element bodies: their nodes, lumped springs as
lines; rigid bodies: their named points, a small polygon and a marker), each carrying its mode
shapes, so that its inertial position is::

    P(t) = R(t) + A(t) (r + U eta + 1/2 eta^T psi2 eta + 1/24 psi4 eta^4)

with the second- and fourth-order terms where the model keeps them (geometric stiffening).

The frame poses (R, A) come from :class:`Kinematics`: the assembly's own kinematic pass
(:class:`symflex.assembly.Assembler`, root states and joint steps) without the body equations,
so no derivation is needed and the poses are those of the compiled model by construction. It is
a CasADi function of (t, x, p, u). A *magnified* configuration multiplies every body's modal
coordinates by ``m`` before this pass, so a child hangs on its parent's magnified deformation
and a jointed chain stays connected (loop-closure joints open by the magnified part of the
deformation; at ``m = 1`` they close).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from types import SimpleNamespace

import casadi as ca
import numpy as np

from .assembly import Assembler
from .params import parameter_values
from .system import system_bodies

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Drawing:
    """One body's drawn points in its frame basis.

    Attributes
    ----------
    name : body name.
    kind : ``line`` (a polyline through the points), ``nodes`` (markers, ``segments`` as lines)
        or ``rigid`` (a closed polygon through the points and a marker at the first).
    points : (P, 3) undeformed positions in the body frame, m.
    modes : (n, P, 3) displacement of each point per unit modal coordinate.
    second : optional (n, n, P, 3) second-order shapes (u gains 1/2 eta^T psi2 eta).
    fourth : optional (n, n, n, n, P, 3) fourth-order shapes (u gains 1/24 psi4 eta^4).
    segments : pairs of point indices drawn as lines (``nodes`` bodies).
    size : largest extent of the undeformed points (bounding-box diagonal), m.
    """

    name: str
    kind: str
    points: np.ndarray
    modes: np.ndarray
    second: np.ndarray | None
    fourth: np.ndarray | None
    segments: tuple
    size: float

    @property
    def n(self) -> int:
        return int(self.modes.shape[0])

    def displacement(self, eta: np.ndarray) -> np.ndarray:
        """(P, 3) displacement at modal coordinates ``eta`` (the full series the model keeps)."""
        u = np.einsum("i,ipa->pa", eta, self.modes)
        if self.second is not None:
            u = u + 0.5 * np.einsum("i,j,ijpa->pa", eta, eta, self.second)
        if self.fourth is not None:
            u = u + np.einsum("i,j,k,l,ijklpa->pa", eta, eta, eta, eta, self.fourth) / 24.0
        return u

    def linear_deflection(self, eta: np.ndarray) -> float:
        """Largest |U eta| over the points, m (the first-order deflection)."""
        if not self.n:
            return 0.0
        return float(np.linalg.norm(np.einsum("i,ipa->pa", eta, self.modes), axis=1).max())


def _point_arrays(body, names, order: int):
    """(positions, modes, second, fourth) of named material points; higher orders per ``order``."""
    n = body.n_modes
    pts = [body.points[k] for k in names]
    r = np.array([p.position for p in pts], dtype=float).reshape(-1, 3)
    U = np.stack([p.modes for p in pts], axis=1) if pts else np.zeros((n, 0, 3))
    sec = np.stack([p.second_order for p in pts], axis=2) if order >= 2 and pts else None
    four = np.stack([p.fourth_order for p in pts], axis=4) if order >= 4 and pts else None
    return r, U, sec, four


def _size(r: np.ndarray) -> float:
    return float(np.linalg.norm(r.max(axis=0) - r.min(axis=0))) if len(r) else 0.0


def body_drawing(part, order: int) -> Drawing:
    """The drawn points of one prepared body (``part``: a :class:`symflex.pipeline.BodyPart`;
    ``order``: 0, 2 or 4, the displacement series its points carry, :func:`symflex.system.point_order`)."""
    body, kind, name = part.body, part.spec.source_type, part.spec.name
    if kind == "rigid" or body.n_modes == 0 and kind not in ("lumped", "fe"):
        r, U, _, _ = _point_arrays(body, list(body.points), 0)
        keep = [i for i in range(len(r)) if all(np.linalg.norm(r[i] - r[j]) > 1e-9 for j in range(i))]
        r, U = r[keep], U[:, keep]
        return Drawing(name, "rigid", r, U, None, None, (), _size(r))
    sec = body.second_order if order >= 2 else None
    four = body.fourth_order if order >= 4 else None
    r, U = np.asarray(body.nodes, float), np.asarray(body.modes, float)
    if kind == "beam":    # the nodes and the named points (root, mid, tip, ...) along the axis, in order
        pr, pU, ps, pf = _point_arrays(body, list(body.points), order)
        r, U = np.vstack([r, pr]), np.concatenate([U, pU], axis=1)
        sec = None if sec is None else np.concatenate([sec, ps], axis=2)
        four = None if four is None else np.concatenate([four, pf], axis=4)
        c = r - r.mean(axis=0)
        axis = np.linalg.svd(c, full_matrices=False)[2][0] if len(r) > 1 else np.array([1.0, 0, 0])
        idx = np.argsort(c @ axis, kind="stable")
        r, U = r[idx], U[:, idx]
        sec = None if sec is None else sec[:, :, idx]
        four = None if four is None else four[..., idx, :]
        return Drawing(name, "line", r, U, sec, four, (), _size(r))
    springs = part.spec.source.get("springs", ()) if kind == "lumped" else ()
    segs = tuple((int(s[0]), int(s[1])) for s in springs
                 if isinstance(s[0], (int, np.integer)) and isinstance(s[1], (int, np.integer)))
    return Drawing(name, "nodes", r, U, sec, four, segs, _size(r))


class _PoseAssembler(Assembler):
    """The assembly's kinematic pass only: every body's (R, A, w) and nothing of its equations."""

    def _add_body(self, sb):
        self._pose(sb)


class Kinematics:
    """Frame poses of every body of a prepared scene, and its drawn bodies.

    Parameters
    ----------
    prep : Prepared
        The scene's numeric stage (:func:`symflex.pipeline.prepare`).

    Attributes
    ----------
    names : body names, in scene order.
    drawings : {body: Drawing}.
    x_names : the state names of the assembly (the compiled model's, :meth:`check_layout`).
    eta_index : {body: indices of its modal coordinates in x}.
    """

    def __init__(self, prep):
        from .system import point_order
        self.prep = prep
        scene = prep.scene
        stubs = {pt.structure: SimpleNamespace(structure=pt.structure, params=()) for pt in prep.parts}
        bodies = system_bodies(scene, prep.parts, stubs)
        asm = _PoseAssembler(prep.model_name, scene, bodies)
        asm._prescribed()
        for sb in asm.bodies:
            asm._add_body(sb)
        self.names = tuple(sb.name for sb in asm.bodies)
        self.x_names = tuple(asm.co.x_q + asm.co.x_u)
        self.eta_index = {sb.name: list(asm.co.idx[sb.name]["eta_q"]) for sb in asm.bodies}
        self._layout = asm.layout
        outs = []
        for name in self.names:
            R, A, w = asm.state[name][:3]
            outs += [R, ca.reshape(A, 9, 1), w[3:]]
        self._fn = ca.Function("poses", [asm.t, asm.x, asm.p, asm.ui], [ca.vertcat(*outs)])
        orders = {sb.name: point_order(pt.body, pt.structure) for sb, pt in zip(asm.bodies, prep.parts)}
        self.drawings = {pt.spec.name: body_drawing(pt, orders[pt.spec.name]) for pt in prep.parts}
        for name, dr in self.drawings.items():
            if dr.n != len(self.eta_index[name]):
                raise RuntimeError(f"body {name}: {dr.n} drawn modes against {len(self.eta_index[name])} "
                                   "modal coordinates")

    def check_layout(self, x_names) -> None:
        """Raise RuntimeError unless ``x_names`` (a compiled model's states) are this assembly's."""
        if tuple(x_names) != self.x_names:
            raise RuntimeError("the compiled model's states differ from the kinematic assembly's: "
                               f"{list(x_names)} against {list(self.x_names)}")

    def parameters(self, scene=None) -> np.ndarray:
        """The parameter vector of this assembly's layout (``scene``: e.g. with other parameter values)."""
        return parameter_values(self._layout, {pt.spec.name: pt for pt in self.prep.parts}, scene or self.prep.scene)

    def magnified(self, X: np.ndarray, m: float) -> np.ndarray:
        """States (rows) with every modal coordinate multiplied by ``m``."""
        X = np.array(X, dtype=float, copy=True)
        for idx in self.eta_index.values():
            X[..., idx] *= m
        return X

    def poses(self, t, X, p, U=None):
        """Frame poses along a trajectory.

        Parameters
        ----------
        t : (T,) times, s.
        X : (T, nx) states.
        p : parameter vector of this layout (:meth:`parameters`).
        U : optional (T, nu) inputs (default: none, the scene must have none).

        Returns
        -------
        R : (T, B, 3); A : (T, B, 3, 3); omega : (T, B, 3) body-frame angular velocities.
        """
        t = np.atleast_1d(np.asarray(t, dtype=float))
        X = np.atleast_2d(np.asarray(X, dtype=float))
        T, B = t.size, len(self.names)
        nu = self._fn.size1_in(3)
        U = np.zeros((T, nu)) if U is None else np.atleast_2d(np.asarray(U, dtype=float)).reshape(T, nu)
        out = np.array(self._fn.map(T)(t.reshape(1, T), X.T, np.tile(np.asarray(p, float).reshape(-1, 1), (1, T)),
                                       U.T)).T.reshape(T, B, 15)
        R = out[:, :, :3]
        A = out[:, :, 3:12].reshape(T, B, 3, 3).transpose(0, 1, 3, 2)   # column-major reshape of CasADi
        return R, A, out[:, :, 12:]

    def positions(self, t, X, p, U=None, magnify: float = 1.0) -> dict:
        """Inertial positions of every body's drawn points, {body: (T, P, 3)}, in the configuration with
        modal coordinates times ``magnify`` (the chain's poses included)."""
        Xm = self.magnified(X, magnify)
        R, A, _ = self.poses(t, Xm, p, U)
        out = {}
        for b, name in enumerate(self.names):
            dr = self.drawings[name]
            eta = Xm[:, self.eta_index[name]]
            P = np.empty((len(Xm), len(dr.points), 3))
            for k in range(len(Xm)):
                P[k] = R[k, b] + (dr.points + (dr.displacement(eta[k]) if dr.n else 0.0)) @ A[k, b].T
            out[name] = P
        return out

    def largest_deflection(self, X) -> tuple:
        """(ratio, body, deflection, size): the largest first-order deflection of a flexible body along
        the states ``X`` relative to that body's size, and which body and how much."""
        best = (0.0, None, 0.0, 0.0)
        for name, dr in self.drawings.items():
            if not dr.n or dr.size <= 0:
                continue
            d = max(dr.linear_deflection(x[self.eta_index[name]]) for x in np.atleast_2d(X))
            if d / dr.size > best[0]:
                best = (d / dr.size, name, d, dr.size)
        return best


def default_magnification(ratio: float, target: float = 0.1) -> float:
    """The magnification that shows a deflection of ``ratio`` times a body's size as ``target`` times
    it, rounded to two significant digits; 1 if the deflection is already that large or zero."""
    if not ratio > 0 or ratio >= target:
        return 1.0
    m = target / ratio
    e = np.floor(np.log10(m)) - 1
    return float(np.round(m / 10 ** e) * 10 ** e)


def projection(planar: bool) -> np.ndarray:
    """(2, 3) screen axes: the xy plane for planar scenes, else an orthographic oblique view
    (azimuth -60 deg, elevation 30 deg: x to the right and towards the viewer, y to the back, z up)."""
    if planar:
        return np.array([[1.0, 0, 0], [0, 1.0, 0]])
    az, el = np.radians(-60.0), np.radians(30.0)
    return np.array([[-np.sin(az), np.cos(az), 0.0],
                     [-np.sin(el) * np.cos(az), -np.sin(el) * np.sin(az), np.cos(el)]])
