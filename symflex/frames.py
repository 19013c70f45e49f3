"""Reference-frame choices as choices of shape functions (docs/theory.md section 4).

Each choice transforms a :class:`ModalBody` into the basis its conditions ask
for and says which invariants vanish by construction; the symbolic
derivation then drops those terms before it differentiates.

============  ==========================================================
attached      the source's own frame and modes (e.g. clamped at a joint)
centroidal    origin moved to the undeformed centre of mass: c0 = 0
buckens       centroidal, modes made mass-orthogonal to the rigid-body
              fields (mean axes, linear Tisserand): c0 = S = alpha = 0
free_modes    buckens, then a Ritz step that mass-normalises and
              diagonalises: Me = I, K = diag(omega^2)
tisserand     centroidal, S = 0, plus infinitesimal rotation fields as
              extra modes, and the exact condition h = Gamma(eta) etadot = 0
              imposed by multipliers (a DAE)
============  ==========================================================
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .bodies.base import MaterialPoint, ModalBody
from .invariants import compute_invariants

FRAMES = ("attached", "centroidal", "buckens", "tisserand", "free_modes")


@dataclass(frozen=True)
class FrameChoice:
    """What a frame choice guarantees about the invariants."""

    name: str
    c0_zero: bool
    S_zero: bool
    alpha_zero: bool
    unit_modal_mass: bool
    diagonal_stiffness: bool
    constraint: bool  # Tisserand multipliers


FRAME_CHOICES = {
    "attached": FrameChoice("attached", False, False, False, False, False, False),
    "centroidal": FrameChoice("centroidal", True, False, False, False, False, False),
    "buckens": FrameChoice("buckens", True, True, True, False, False, False),
    "free_modes": FrameChoice("free_modes", True, True, True, True, True, False),
    "tisserand": FrameChoice("tisserand", True, True, False, False, False, True),
}


def _inner(body: ModalBody, f: np.ndarray, g: np.ndarray) -> np.ndarray:
    """Mass inner products of field sets f (a, N, 3) and g (b, N, 3) -> (a, b)."""
    N = body.n_nodes
    F = f.transpose(1, 0, 2).reshape(N, -1)  # (N, 3a)
    Gm = body.mass_form @ g.transpose(1, 0, 2).reshape(N, -1)
    out = F.T @ Gm                          # (3a, 3b)
    a, b = f.shape[0], g.shape[0]
    return np.einsum("iaja->ij", out.reshape(a, 3, b, 3))


def rigid_fields(nodes: np.ndarray, translations: bool = True, rotations: bool = True):
    """Rigid displacement fields at ``nodes``: (k, N, 3) fields and (k, 6) generators.

    Generators are (a, b) with the field a + b x r.
    """
    gens = []
    if translations:
        gens += [np.r_[np.eye(3)[d], np.zeros(3)] for d in range(3)]
    if rotations:
        gens += [np.r_[np.zeros(3), np.eye(3)[d]] for d in range(3)]
    gens = np.array(gens)
    fields = np.array([np.broadcast_to(g[:3], nodes.shape) + np.cross(g[3:], nodes) for g in gens])
    return fields, gens


def _apply_modes(body: ModalBody, T: np.ndarray, sub_gens: np.ndarray | None = None) -> ModalBody:
    """New modes psi' = sum_i T[i, j] psi_i - (rigid part a_j + b_j x r) for modes, points."""
    modes = np.einsum("ij,ipa->jpa", T, body.modes)
    points = {}
    for name, pt in body.points.items():
        pm = T.T @ pt.modes
        pr = T.T @ pt.rotations
        points[name] = MaterialPoint(pt.position, pm, pr)
    if sub_gens is not None:  # sub_gens (n_new, 6) rigid parts to subtract (already in new basis)
        a, b = sub_gens[:, :3], sub_gens[:, 3:]
        modes = modes - (a[:, None, :] + np.cross(b[:, None, :], body.nodes[None, :, :]))
        points = {name: MaterialPoint(pt.position, pt.modes - (a + np.cross(b, pt.position)), pt.rotations - b)
                  for name, pt in points.items()}
    mm = None if body.modal_mass is None else T.T @ body.modal_mass @ T
    return body.with_(modes=modes, points=points, stiffness=T.T @ body.stiffness @ T, modal_mass=mm)


def shift_to_centroid(body: ModalBody) -> ModalBody:
    """Move the origin to the undeformed centre of mass (c0 = 0)."""
    inv = compute_invariants(body)
    rc = inv.c0 / inv.mass
    points = {k: replace(p, position=p.position - rc) for k, p in body.points.items()}   # higher orders kept
    return body.with_(nodes=body.nodes - rc, points=points)


def remove_rigid(body: ModalBody, translations: bool = True, rotations: bool = True) -> ModalBody:
    """Project the rigid-body part out of every mode, in the mass inner product."""
    fields, gens = rigid_fields(body.nodes, translations, rotations)
    Gr = _inner(body, fields, fields)
    B = _inner(body, fields, body.modes)       # (k, n)
    coef = np.linalg.pinv(Gr, rcond=1e-10, hermitian=True) @ B   # (k, n)
    sub = coef.T @ gens                        # (n, 6)
    if body.modal_mass is not None:
        # the exact modal mass changes by the rigid parts' mass inner products
        mm = body.modal_mass - B.T @ coef - coef.T @ B + coef.T @ Gr @ coef
        body = body.with_(modal_mass=0.5 * (mm + mm.T))
    return _apply_modes(body, np.eye(body.n_modes), sub)


def free_mode_basis(body: ModalBody) -> ModalBody:
    """Mass-normalise and diagonalise the (rigid-free) modes by a Ritz step."""
    inv = compute_invariants(body)
    import scipy.linalg as sla   # (imported here: a cached run of another frame does not need it)
    w2, T = sla.eigh(inv.K, inv.Me)
    T = T * np.sign(T[np.argmax(np.abs(T), axis=0), range(T.shape[1])])
    out = _apply_modes(body, T)
    if out.modal_mass is not None:
        out = out.with_(modal_mass=np.eye(body.n_modes))
    f = np.sqrt(np.clip(w2, 0, None)) / (2 * np.pi)
    return out.with_(stiffness=np.diag(w2), frequencies_hz=f)


def add_rotation_modes(body: ModalBody, axes: tuple[int, ...]) -> tuple[ModalBody, tuple[int, ...]]:
    """Append infinitesimal rotation fields e_d x r (d in axes) as zero-stiffness modes.

    Axes whose field carries no mass (e.g. spin about a line body's axis) are
    skipped; returns the body and the axes actually added.
    """
    fields, gens = rigid_fields(body.nodes, translations=False, rotations=True)
    Gr = _inner(body, fields, fields)
    scale = max(np.trace(Gr), 1e-300)
    added = tuple(d for d in axes if Gr[d, d] > 1e-10 * scale)
    if not added:
        return body, ()
    n = body.n_modes
    k = len(added)
    modes = np.concatenate([body.modes, fields[list(added)]], axis=0)
    points = {}
    for name, pt in body.points.items():
        extra_u = np.array([np.cross(np.eye(3)[d], pt.position) for d in added])
        extra_r = np.array([np.eye(3)[d] for d in added])
        points[name] = MaterialPoint(pt.position, np.vstack([pt.modes, extra_u]), np.vstack([pt.rotations, extra_r]))
    K = np.zeros((n + k, n + k))
    K[:n, :n] = body.stiffness
    mm = None
    if body.modal_mass is not None:
        mm = np.zeros((n + k, n + k))
        mm[:n, :n] = body.modal_mass
        cross = _inner(body, body.modes, fields[list(added)])
        mm[:n, n:] = cross
        mm[n:, :n] = cross.T
        mm[n:, n:] = Gr[np.ix_(added, added)]
    freqs = None if body.frequencies_hz is None else np.r_[body.frequencies_hz, np.zeros(k)]
    return body.with_(modes=modes, points=points, stiffness=K, modal_mass=mm, frequencies_hz=freqs), added


def transform_body(body: ModalBody, frame: str, rotation_axes: tuple[int, ...] = (0, 1, 2)):
    """The body in the basis of ``frame``; returns (body, tisserand_axes)."""
    if frame not in FRAME_CHOICES:
        raise ValueError(f"frame: must be one of {', '.join(FRAMES)}, got {frame!r}")
    if frame == "attached":
        return body, ()
    body = shift_to_centroid(body)
    if frame == "centroidal":
        return body, ()
    if body.second_order is not None:
        raise ValueError(f"geometric stiffening (second-order shapes) needs frame attached or centroidal, got {frame}")
    if frame == "tisserand":
        body = remove_rigid(body, translations=True, rotations=False)
        return add_rotation_modes(body, rotation_axes)
    body = remove_rigid(body)
    if frame == "free_modes":
        body = free_mode_basis(body)
    return body, ()
