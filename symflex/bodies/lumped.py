"""Flexible bodies made of point masses joined by linear springs.

Each spring acts along the undeformed line between its two nodes; with
``e = (r_j - r_i) / |r_j - r_i|`` its potential energy is
``U = 1/2 k (e . (u_j - u_i))^2``, so its stiffness block is ``k e e^T``.
The body's mass matrix is ``diag(m) (x) I3`` (DOF ``3p + d`` is direction d of
node p) and its modes come from :func:`symflex.bodies.modal.elastic_modes`.
"""

from __future__ import annotations

from numbers import Integral, Real

import numpy as np

from .base import MaterialPoint, ModalBody
from .modal import elastic_modes

_DIRECTIONS = {"x": 0, "y": 1, "z": 2}


def _node_index(ref, names, what):
    """Index of node ``ref`` given as an integer index or a node name."""
    if isinstance(ref, str):
        if ref not in names:
            raise ValueError(f"{what}: unknown node {ref!r}")
        return names.index(ref)
    if isinstance(ref, bool) or not isinstance(ref, Integral):
        raise ValueError(f"{what}: node must be an index or a name, got {ref!r}")
    if not 0 <= int(ref) < len(names):
        raise ValueError(f"{what}: node {int(ref)} out of range 0..{len(names) - 1}")
    return int(ref)


def _check_masses(masses):
    m = np.asarray(masses, dtype=float)
    if m.ndim != 1 or m.size == 0:
        raise ValueError(f"masses: expected a non-empty 1-D sequence, got shape {m.shape}")
    for i, mi in enumerate(m):
        if not (np.isfinite(mi) and mi > 0.0):
            raise ValueError(f"masses[{i}]: must be > 0, got {mi:g}")
    return m


def _check_positions(positions, n):
    r = np.asarray(positions, dtype=float)
    if r.ndim != 2 or r.shape[1] not in (2, 3) or r.shape[0] != n:
        raise ValueError(f"positions: expected shape ({n}, 3) or ({n}, 2) to match masses, got {r.shape}")
    if not np.all(np.isfinite(r)):
        raise ValueError("positions: contains non-finite values")
    return np.column_stack([r, np.zeros(n)]) if r.shape[1] == 2 else r.copy()


def _check_names(node_names, n):
    if node_names is None:
        return [f"p{i}" for i in range(n)]
    names = list(node_names)
    if len(names) != n:
        raise ValueError(f"node_names: expected {n} names to match masses, got {len(names)}")
    for i, s in enumerate(names):
        if not isinstance(s, str) or not s:
            raise ValueError(f"node_names[{i}]: must be a non-empty string, got {s!r}")
    dup = sorted({s for s in names if names.count(s) > 1})
    if dup:
        raise ValueError(f"node_names: duplicate names {dup}")
    return names


def _stiffness(springs, r, names):
    """Assemble the 3N x 3N stiffness of the spring network."""
    n = len(r)
    K = np.zeros((3 * n, 3 * n))
    size = float(np.ptp(r, axis=0).max()) if n > 1 else 0.0
    for s, spring in enumerate(springs):
        what = f"springs[{s}]"
        if isinstance(spring, (str, bytes)) or len(spring) != 3:
            raise ValueError(f"{what}: expected (i, j, k), got {spring!r}")
        i, j = (_node_index(ref, names, what) for ref in spring[:2])
        k = spring[2]
        if i == j:
            raise ValueError(f"{what}: connects node {names[i]!r} to itself")
        if isinstance(k, bool) or not isinstance(k, Real) or not (np.isfinite(k) and k > 0.0):
            raise ValueError(f"{what}: stiffness must be > 0, got {k!r}")
        d = r[j] - r[i]
        length = float(np.linalg.norm(d))
        if length <= 1e-12 * size or length == 0.0:
            raise ValueError(f"{what}: zero length (nodes {names[i]!r} and {names[j]!r} coincide)")
        e = d / length
        blk = float(k) * np.outer(e, e)
        a, b = slice(3 * i, 3 * i + 3), slice(3 * j, 3 * j + 3)
        K[a, a] += blk
        K[b, b] += blk
        K[a, b] -= blk
        K[b, a] -= blk
    return K


def _fixed_dofs(clamps, names):
    if clamps is None:
        return []
    if not isinstance(clamps, dict):
        raise ValueError(f"clamps: expected a dict node -> directions, got {type(clamps).__name__}")
    fixed = []
    for ref, dirs in clamps.items():
        what = f"clamps[{ref!r}]"
        p = _node_index(ref, names, what)
        if not isinstance(dirs, (str, list, tuple, set)):
            raise ValueError(f"{what}: expected directions among 'x', 'y', 'z', got {dirs!r}")
        for d in dirs:
            if d not in _DIRECTIONS:
                raise ValueError(f"{what}: unknown direction {d!r} (allowed 'x', 'y', 'z')")
            fixed.append(3 * p + _DIRECTIONS[d])
    return sorted(set(fixed))


def lumped_body(name, *, masses, positions, springs, n_modes=None, clamps=None, node_names=None, rigid_tol=1e-8):
    """A flexible body of point masses connected by linear springs.

    Parameters
    ----------
    name : str
        Body name.
    masses : (N,) array_like
        Point masses, kg, all > 0.
    positions : (N, 3) or (N, 2) array_like
        Undeformed positions in the body frame, m (2-D positions get z = 0).
    springs : sequence of (i, j, k)
        Springs between nodes i and j (indices or names) of stiffness k > 0,
        N/m, acting along the undeformed line i -> j.
    n_modes : int, optional
        Number of elastic modes kept (the lowest); None keeps all.
    clamps : dict, optional
        Node (index or name) -> directions among ``'x', 'y', 'z'`` (a list, or
        a string such as ``"xyz"``) that are fixed.
    node_names : sequence of str, optional
        Names of the nodes and their material points; default ``"p0", "p1", ...``.
    rigid_tol : float
        Zero-frequency tolerance passed to :func:`elastic_modes`.

    Returns
    -------
    ModalBody
        Nodes at ``positions``, diagonal mass form, modes normalised to the
        total mass (``sum_p m_p phi_p . phi_q = m delta``), modal stiffness
        ``Phi^T K Phi`` and one material point per node (zero rotations).

    Raises
    ------
    ValueError
        On invalid input or when the network has no elastic mode (modes of a
        planar network that leave its plane, or of a chain, have zero
        frequency and are dropped like rigid-body modes).
    """
    m = _check_masses(masses)
    n = m.size
    r = _check_positions(positions, n)
    names = _check_names(node_names, n)
    K = _stiffness(springs, r, names)
    fixed = _fixed_dofs(clamps, names)
    M = np.kron(np.diag(m), np.eye(3))
    try:
        freqs, Phi = elastic_modes(M, K, n_modes=n_modes, fixed_dofs=fixed, rigid_tol=rigid_tol, total_mass=m.sum())
    except ValueError as exc:
        raise ValueError(f"body {name!r}: {exc}") from exc
    nm = Phi.shape[1]
    modes = Phi.T.reshape(nm, n, 3)
    Kq = Phi.T @ K @ Phi
    zeros = np.zeros((nm, 3))
    points = {names[p]: MaterialPoint(position=r[p].copy(), modes=modes[:, p, :].copy(), rotations=zeros.copy())
              for p in range(n)}
    body = ModalBody(name=name, nodes=r, mass_form=np.diag(m), modes=modes, stiffness=0.5 * (Kq + Kq.T),
                     points=points, frequencies_hz=freqs,
                     source=f"lumped: {n} masses, {len(springs)} springs, {len(fixed)} clamped DOFs")
    body.check()
    return body
