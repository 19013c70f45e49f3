"""Flexible bodies made of point masses joined by linear springs.

Each spring acts along the undeformed line between its two nodes; with
``e = (r_j - r_i) / |r_j - r_i|`` its potential energy is
``U = 1/2 k (e . (u_j - u_i))^2``, so its stiffness block is ``k e e^T``.
The body's mass matrix is ``diag(m) (x) I3`` (DOF ``3p + d`` is direction d of
node p) and its modes come from :func:`symflex.bodies.modal.elastic_modes`.
"""

from __future__ import annotations

from numbers import Integral, Real
from pathlib import Path

import numpy as np

from ..validate import Reader, SceneError, check_number, check_seq
from .base import MaterialPoint, ModalBody
from .modal import elastic_modes

_DIRECTIONS = {"x": 0, "y": 1, "z": 2}

SCENE_KEYS = ("masses", "positions", "names", "springs", "clamps", "modes")
"""Keys of a scene's ``lumped`` block (docs/scenes.md)."""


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


# -- the scene's ``lumped`` block (the body-source registry of symflex.bodies) -----------------------------------


def _scene_positions(s: Reader, n: int) -> list:
    pos = s.seq("positions", length=n)
    positions = []
    for i, p in enumerate(pos):
        p = check_seq(p, f"{s.path}.positions[{i}]")
        if len(p) not in (2, 3):
            raise SceneError(f"{s.path}.positions[{i}]: must have 2 or 3 coordinates, got {len(p)}")
        positions.append([check_number(x, f"{s.path}.positions[{i}][{j}]") for j, x in enumerate(p)] + [0.0] * (3 - len(p)))
    return positions


def _scene_springs(s: Reader, node_names: list) -> list:
    springs = []
    for i, sp_ in enumerate(s.seq("springs", min_length=1)):
        sp_ = check_seq(sp_, f"{s.path}.springs[{i}]", length=3)
        ends = []
        for j in range(2):
            e = sp_[j]
            if isinstance(e, str) and e in node_names:
                e = node_names.index(e)
            e = check_number(e, f"{s.path}.springs[{i}][{j}]", min=0, max=len(node_names) - 1, integer=True)
            ends.append(e)
        springs.append((ends[0], ends[1], check_number(sp_[2], f"{s.path}.springs[{i}][2]", min_exclusive=0)))
    return springs


def _scene_clamps(s: Reader, node_names: list) -> dict:
    cl = s.sub("clamps", {})
    clamps = {}
    for k in list(cl.data):
        if k not in node_names:
            raise SceneError(f"{cl.path}.{k}: unknown node; expected one of {', '.join(node_names)}")
        d = cl.string(k)
        if not d or any(c not in "xyz" for c in d):
            raise SceneError(f"{cl.path}.{k}: must be a string of directions from 'xyz', got {d!r}")
        clamps[k] = list(d)
    return clamps


def parse_scene_source(s: Reader, directory: Path) -> dict:
    """Validate a scene's ``lumped`` block.

    Parameters
    ----------
    s : Reader
        The block (path ``bodies[i].lumped``).
    directory : Path
        The scene's directory (unused: a lumped body names no files).

    Returns
    -------
    dict
        Keyword arguments of :func:`lumped_body` (``names`` becomes ``node_names``, ``modes``
        ``n_modes``; positions get z = 0 if 2-D, springs end at node indices).

    Raises
    ------
    SceneError
        Naming the key, the value and what is expected.
    """
    masses = [check_number(m, f"{s.path}.masses[{i}]", min_exclusive=0)
              for i, m in enumerate(s.seq("masses", min_length=2))]
    positions = _scene_positions(s, len(masses))
    node_names = s.seq("names", [f"p{i}" for i in range(len(masses))], length=len(masses))
    for i, nm in enumerate(node_names):
        if not (isinstance(nm, str) and nm.isidentifier()):
            raise SceneError(f"{s.path}.names[{i}]: must be an identifier, got {nm!r}")
    springs = _scene_springs(s, node_names)
    clamps = _scene_clamps(s, node_names)
    return dict(masses=masses, positions=positions, springs=springs, node_names=list(node_names),
                clamps=clamps or None, n_modes=s.number("modes", None, min=1, integer=True))


def from_scene(name: str, source: dict) -> ModalBody:
    """The body a scene's validated ``lumped`` block describes (:func:`lumped_body` with its keyword arguments)."""
    return lumped_body(name, **source)


def constrained(source: dict) -> bool:
    """Clamped nodes: no free-free modes."""
    return bool(source["clamps"])
