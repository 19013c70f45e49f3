"""Modes of the analytic beam beyond its own analytic ones: Ritz combinations for a spin rate, the
second-order (foreshortening) shapes and the fourth-order shapes with the quartic stiffness.

Used by :func:`symflex.bodies.beam.beam_body`; ``cat`` is its mode catalogue, one
``(frequency Hz, family order, k, kind, wavenumber, stiffness EI or EA)`` per analytic mode, and
``ends`` the end conditions of its shapes (a tip-loaded key of :mod:`symflex.bodies.beam_shapes`
for a beam under tip loads, whose analytic modes are then already the exact ones).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from .base import MaterialPoint, ModalBody, symmetrize
from .beam_shapes import beam_shape

__all__ = ["foreshortening", "fourth_order", "ritz", "with_fourth_order"]


def foreshortening(cat, ends, xi, L, n_gauss=24):
    """Second-order shapes of the axial foreshortening at unit positions ``xi``.

    Parameters
    ----------
    cat : list of tuple
        The mode catalogue (module docstring); axial modes have no slope.
    ends : str
        End conditions.
    xi : (N,) ndarray
        Positions ``x / L``.
    L : float
        Length, m.
    n_gauss : int
        Gauss points of the integral from 0 to each position.

    Returns
    -------
    (n, n, N, 3) ndarray
        ``psi2[i, j, q] = -e_x int_0^{x_q} (slope_i . slope_j) dx``.
    """
    n, N = len(cat), xi.size
    g, gw = np.polynomial.legendre.leggauss(n_gauss)
    # Gauss points on [0, xi_q] for every node: (N, n_gauss)
    s = 0.5 * xi[:, None] * (g[None, :] + 1.0)
    sw = 0.5 * xi[:, None] * gw[None, :]
    slopes = np.zeros((n, N, n_gauss, 2))  # d/dx of y and z displacement
    for i, (_, _, k, kind, _, _) in enumerate(cat):
        if kind in ("y", "z"):
            _, dphi, _ = beam_shape(ends, k, s.ravel())
            slopes[i, :, :, 0 if kind == "y" else 1] = dphi.reshape(N, n_gauss) / L
    # int_0^{x_q} f dx = L * int_0^{xi_q} f dxi
    I = L * np.einsum("iqgc,jqgc,qg->ijq", slopes, slopes, sw)
    psi2 = np.zeros((n, n, N, 3))
    psi2[:, :, :, 0] = -I
    return psi2


def fourth_order(cat, ends, L, xi, w, xi_pts, T):
    """Fourth-order shapes at the nodes and points, and the quartic stiffness, of the modes ``T``
    (columns: combinations of the catalogue's analytic modes; one bending plane, no axial modes).

    Inextensible bending in one plane, v = sum phi_i eta_i: the foreshortening's next term is
    -1/8 int_0^x v'^4, so psi4_ijkl(x) = -3 e_x sym int_0^x v_i' v_j' v_k' v_l'; the curvature
    v''/sqrt(1 - v'^2) adds EI/2 int v''^2 v'^2 to the strain energy, so K4_ijkl = 12 EI sym int v_i'' v_j'' v_k' v_l'.

    Parameters
    ----------
    cat : list of tuple
        The mode catalogue (module docstring), one bending plane.
    ends : str
        End conditions.
    L : float
        Length, m.
    xi, w : (N,) ndarray
        Unit quadrature nodes and weights.
    xi_pts : sequence of float
        Unit positions of the material points.
    T : (n_cat, n) ndarray
        The kept modes as combinations of the catalogue's.

    Returns
    -------
    psi4 : (n, n, n, n, N, 3) ndarray
        Fourth-order shapes at the nodes.
    psi4_pts : (n, n, n, n, P, 3) ndarray
        At the material points.
    K4 : (n, n, n, n) ndarray
        Quartic stiffness.
    """
    EI = cat[0][5]
    g, gw = np.polynomial.legendre.leggauss(24)

    def slopes(x):                                 # (n, ...) d/dx of the kept modes at unit positions x
        raw = np.stack([beam_shape(ends, c[2], x.ravel())[1] / L for c in cat])
        return (T.T @ raw).reshape((T.shape[1],) + x.shape)

    def psi4(x_nodes):
        sgrid = 0.5 * x_nodes[:, None] * (g[None, :] + 1.0)
        sw = 0.5 * L * x_nodes[:, None] * gw[None, :]           # dx weights on [0, x_q]
        b = slopes(sgrid)                                        # (n, Nq, 24)
        I4 = np.einsum("iqg,jqg,kqg,lqg,qg->ijklq", b, b, b, b, sw, optimize=True)
        out = np.zeros(I4.shape + (3,))
        out[..., 0] = -3.0 * I4                                  # already symmetric
        return out

    b = slopes(xi)
    a = T.T @ np.stack([beam_shape(ends, c[2], xi)[2] / L**2 for c in cat])
    K4 = 12.0 * EI * symmetrize(np.einsum("iq,jq,kq,lq,q->ijkl", a, a, b, b, L * w, optimize=True), 4)
    return psi4(xi), psi4(np.asarray(xi_pts, dtype=float)), K4


def ritz(basis: ModalBody, n_keep: int, n_planes: int, tip_mass: float, tip_inertia: float,
         spin, m: float):
    """The lowest modes of the beam carrying a tip mass and inertia and spinning at ``spin`` (rad/s, body
    frame, about the frame origin), as Ritz combinations of ``basis``.

    With tip loads, ``basis`` holds the tip-loaded beam's exact modes (so that at zero spin the Ritz modes
    are exact); the tip body enters the Ritz mass only, not the centrifugal stiffness.

    Parameters
    ----------
    basis : ModalBody
        The beam with its analytic modes (a point ``tip``).
    n_keep : int
        Modes kept per bending plane.
    n_planes : int
        Number of bending planes.
    tip_mass, tip_inertia : float
        Carried at the tip while the modes are computed, kg and kg m^2.
    spin : (3,) ndarray or None
        Angular velocity the modes are computed at, rad/s.
    m : float
        The beam's mass; each kept mode gets that modal mass.

    Returns
    -------
    body : ModalBody
        The beam with the Ritz modes.
    T : (n_basis, n) ndarray
        The modes as combinations of the basis modes.
    """
    from scipy.linalg import eigh

    from ..invariants import compute_invariants
    tip = basis.points["tip"]
    Mb = np.einsum("pq,ipa,jqa->ij", basis.mass_form, basis.modes, basis.modes)
    Mr = Mb + tip_mass * tip.modes @ tip.modes.T + tip_inertia * tip.rotations @ tip.rotations.T
    Kr = basis.stiffness
    notes = []
    if tip_mass or tip_inertia:
        notes.append(f"tip mass {tip_mass:g} kg, tip inertia {tip_inertia:g} kg m^2")
    if spin is not None:
        # the centrifugal stiffness -Omega . J2_ij Omega (softening, plus the second-order shapes' stiffening)
        Kr = Kr - np.einsum("a,ijab,b->ij", spin, compute_invariants(basis).J2, spin)
        notes.append(f"spinning at [{', '.join(f'{x:g}' for x in spin)}] rad/s")
    w2, T = eigh(0.5 * (Kr + Kr.T), Mr)
    T = T[:, : n_keep * n_planes]
    T = T / np.sqrt(np.einsum("ia,ij,ja->a", T, Mb, T) / m)       # beam's own modal mass = m again
    sgn = np.sign(np.einsum("ia,ic->ac", T, tip.modes).sum(axis=1))
    T = T * np.where(sgn == 0, 1.0, sgn)
    modes = np.einsum("ia,ipc->apc", T, basis.modes)
    pts = {k: MaterialPoint(p.position, T.T @ p.modes, T.T @ p.rotations,
                            None if p.second_order is None else np.einsum("ia,jb,ijc->abc", T, T, p.second_order))
           for k, p in basis.points.items()}
    second = None if basis.second_order is None else np.einsum("ia,jb,ijpc->abpc", T, T, basis.second_order)
    f = np.sqrt(np.clip(w2[: T.shape[1]], 0, None)) / (2 * np.pi)
    body = basis.with_(modes=modes, stiffness=0.5 * (T.T @ basis.stiffness @ T + (T.T @ basis.stiffness @ T).T),
                       points=pts, frequencies_hz=f, second_order=second,
                       source=basis.source + "; modes with " + " and ".join(notes))
    body.check()
    return body, T


def with_fourth_order(body: ModalBody, cat, ends, L, xi, w, xi_pts, T) -> ModalBody:
    """``body`` with the fourth-order shapes and quartic stiffness of its modes ``T`` (see :func:`fourth_order`).

    Parameters
    ----------
    body : ModalBody
        The beam (analytic or Ritz modes).
    cat, ends, L, xi, w, xi_pts, T
        As for :func:`fourth_order`.

    Returns
    -------
    ModalBody
    """
    psi4, psi4_pts, K4 = fourth_order(cat, ends, L, xi, w, xi_pts, T)
    pts = {k: replace(p, fourth_order=psi4_pts[..., j, :].copy()) for j, (k, p) in enumerate(body.points.items())}
    body = body.with_(fourth_order=psi4, quartic_stiffness=K4, points=pts,
                      source=body.source + "; fourth-order stiffening")
    body.check()
    return body
