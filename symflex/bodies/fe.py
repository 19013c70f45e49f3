"""Flexible bodies from finite-element mass and stiffness matrices.

Nodes are numbered 0..N-1 and carry the same DOF list, in order, from
``x, y, z, rx, ry, rz`` (``"xyz"`` for solids, ``"xyzrxryrz"`` for 3-D beams
and shells, ``"xyrz"`` for planar frames); DOF ``p * nd + d`` is DOF d of
node p. The body is reduced free-free (rigid-body modes and mechanisms
removed) or clamped at whole nodes.

The floating-frame inertia invariants need a scalar nodal mass form. It is
built from the translational blocks of M, averaged over the translational
directions D present::

    mass_form[p, q] = (1 / |D|) sum_{d in D} M[(p, d), (q, d)]

This is exact when M restricted to the translational DOFs is ``M_s (x) I``
(solid elements, lumped masses) and a standard approximation otherwise (e.g.
the different axial and transverse consistent mass of beams); the rotary
inertia carried by rotational DOFs is ignored in the rigid and coupling
invariants. The modal mass ``Phi^T M Phi`` (set as ``ModalBody.modal_mass``)
and modal stiffness ``Phi^T K Phi`` are exact. Modes are normalised to modal
mass equal to the total mass ``sum_pq mass_form[p, q]``.
"""

from __future__ import annotations

from numbers import Integral
from pathlib import Path

import numpy as np
import scipy.io as sio
import scipy.sparse as sp

from ..validate import Reader, SceneError, _show, check_number, check_point_names
from .base import MaterialPoint, ModalBody
from .modal import elastic_modes

DOF_NAMES = ("x", "y", "z", "rx", "ry", "rz")

SCENE_KEYS = ("modes", "clamped_nodes", "dofs", "file", "mass", "stiffness", "nodes", "points")
"""Keys of a scene's ``fe`` block (docs/scenes.md)."""


def parse_dof_layout(layout):
    """DOF names of one node from a string (``"xyrz"``) or a sequence of names.

    Parameters
    ----------
    layout : str or sequence of str

    Returns
    -------
    tuple of str
        Names among ``x, y, z, rx, ry, rz``, no duplicates, at least one
        translation.
    """
    if isinstance(layout, str):
        s, tokens, i = layout.strip().lower(), [], 0
        while i < len(s):
            if s[i] in " ,;":
                i += 1
            elif s[i] == "r" and s[i + 1:i + 2] in ("x", "y", "z"):
                tokens.append(s[i:i + 2])
                i += 2
            elif s[i] in "xyz":
                tokens.append(s[i])
                i += 1
            else:
                raise ValueError(f"dof_layout: unknown DOF letter {s[i]!r} in {layout!r}; allowed x, y, z, rx, ry, rz")
    else:
        tokens = [str(t).strip().lower() for t in layout]
        for t in tokens:
            if t not in DOF_NAMES:
                raise ValueError(f"dof_layout: unknown DOF {t!r} in {list(layout)!r}; allowed x, y, z, rx, ry, rz")
    if not tokens:
        raise ValueError(f"dof_layout: empty layout {layout!r}")
    dup = sorted({t for t in tokens if tokens.count(t) > 1})
    if dup:
        raise ValueError(f"dof_layout: repeated DOF {dup} in {layout!r}")
    if not any(t in ("x", "y", "z") for t in tokens):
        raise ValueError(f"dof_layout: {layout!r} has no translational DOF (x, y or z)")
    return tuple(tokens)


def _matrix(A, name, ndof, expect):
    if sp.issparse(A):
        A = sp.csr_matrix(A, dtype=float)
    else:
        A = np.asarray(A, dtype=float)
    if A.shape != (ndof, ndof):
        shape = "x".join(map(str, A.shape)) if A.ndim else "a scalar"
        raise ValueError(f"{name}: expected {ndof}x{ndof} {expect}, got {shape}")
    return A


def _node_arg(ref, n, what):
    if isinstance(ref, bool) or not isinstance(ref, Integral):
        raise ValueError(f"{what}: node must be an integer index, got {ref!r}")
    if not 0 <= int(ref) < n:
        raise ValueError(f"{what}: node {int(ref)} out of range 0..{n - 1}")
    return int(ref)


def _check_nodes(nodes) -> np.ndarray:
    """(N, 3) float node positions (z = 0 added to 2-D ones), finite, N > 0."""
    r = np.asarray(nodes, dtype=float)
    if r.ndim != 2 or r.shape[1] not in (2, 3) or r.shape[0] == 0:
        raise ValueError(f"nodes: expected an (N, 3) or (N, 2) array, got shape {r.shape}")
    if not np.all(np.isfinite(r)):
        raise ValueError("nodes: contains non-finite coordinates")
    return np.column_stack([r, np.zeros(len(r))]) if r.shape[1] == 2 else r.copy()


def _check_points(points, n_nodes: int) -> dict:
    """Material point name -> node index."""
    pts = {}
    for pname, p in (points or {}).items():
        if not isinstance(pname, str) or not pname:
            raise ValueError(f"points: names must be non-empty strings, got {pname!r}")
        pts[pname] = _node_arg(p, n_nodes, f"points[{pname!r}]")
    return pts


def _mass_form(M, n_nodes: int, nd: int, trans) -> tuple[np.ndarray, float]:
    """The translational mass form averaged over the directions ``trans`` (module docstring), and its total."""
    base = np.arange(n_nodes) * nd
    mass_form = np.zeros((n_nodes, n_nodes))
    for _, d in trans:
        blk = M[base + d][:, base + d]
        mass_form += blk.toarray() if sp.issparse(blk) else blk
    mass_form /= len(trans)
    mass_form = 0.5 * (mass_form + mass_form.T)
    total = float(mass_form.sum())
    if not total > 0.0:
        raise ValueError(f"M: the translational DOFs carry no positive total mass (got {total:.6g})")
    return mass_form, total


def _mode_fields(Phi: np.ndarray, n_nodes: int, nd: int, trans, rots) -> tuple[np.ndarray, np.ndarray]:
    """Translations and rotations (n, N, 3) at the nodes from the DOF mode shapes ``Phi`` (ndof, n)."""
    n = Phi.shape[1]
    P = Phi.T.reshape(n, n_nodes, nd)
    modes, rot = np.zeros((n, n_nodes, 3)), np.zeros((n, n_nodes, 3))
    for a, d in trans:
        modes[:, :, a] = P[:, :, d]
    for a, d in rots:
        rot[:, :, a] = P[:, :, d]
    return modes, rot


def fe_body(name, *, mass, stiffness, nodes, dof_layout, n_modes, clamped_nodes=(), points=None,
            rigid_tol=1e-8, source="finite elements"):
    """A flexible body from assembled finite-element matrices.

    Parameters
    ----------
    name : str
        Body name.
    mass, stiffness : (ndof, ndof) array_like or scipy.sparse matrix
        Symmetric mass (positive semi-definite) and stiffness, ``ndof = N nd``.
    nodes : (N, 3) or (N, 2) array_like
        Node positions in the body frame, m.
    dof_layout : str or sequence of str
        DOFs of every node in order, e.g. ``"xyz"``, ``"xyzrxryrz"``, ``"xyrz"``.
    n_modes : int or None
        Number of elastic modes kept (the lowest); None keeps all.
    clamped_nodes : sequence of int
        Nodes whose DOFs are all fixed; empty for a free-free body.
    points : dict, optional
        Material point name -> node index; only these points are created.
    rigid_tol : float
        Zero-frequency tolerance passed to :func:`elastic_modes`.
    source : str
        Description stored in ``ModalBody.source``.

    Returns
    -------
    ModalBody
        With the averaged translational mass form (module docstring), exact
        ``modal_mass`` and ``stiffness``, translational mode components at the
        nodes and point rotations from the rx, ry, rz DOFs (zeros if absent).
    """
    layout = parse_dof_layout(dof_layout)
    r = _check_nodes(nodes)
    N, nd = len(r), len(layout)
    ndof = N * nd
    M = _matrix(mass, "M", ndof, f"({N} nodes x {nd} DOFs {''.join(layout)!r})")
    K = _matrix(stiffness, "K", ndof, "to match M")
    clamped = sorted({_node_arg(p, N, "clamped_nodes") for p in clamped_nodes})
    pts = _check_points(points, N)
    trans = [(a, layout.index(c)) for a, c in enumerate("xyz") if c in layout]
    rots = [(a, layout.index(c)) for a, c in enumerate(("rx", "ry", "rz")) if c in layout]
    mass_form, total = _mass_form(M, N, nd, trans)
    fixed = [p * nd + d for p in clamped for d in range(nd)]
    try:
        freqs, Phi = elastic_modes(M, K, n_modes=n_modes, fixed_dofs=fixed, rigid_tol=rigid_tol, total_mass=total)
    except ValueError as exc:
        raise ValueError(f"body {name!r}: {exc}") from exc
    modes, rot = _mode_fields(Phi, N, nd, trans, rots)
    Mq, Kq = Phi.T @ (M @ Phi), Phi.T @ (K @ Phi)
    material = {pname: MaterialPoint(position=r[p].copy(), modes=modes[:, p, :].copy(), rotations=rot[:, p, :].copy())
                for pname, p in pts.items()}
    body = ModalBody(name=name, nodes=r, mass_form=mass_form, modes=modes, stiffness=0.5 * (Kq + Kq.T),
                     modal_mass=0.5 * (Mq + Mq.T), points=material, frequencies_hz=freqs,
                     source=f"{source}: {N} nodes x {''.join(layout)}, "
                            + (f"clamped at nodes {clamped}" if clamped else "free-free"))
    body.check()
    return body


def _layout_from_array(a, n_nodes, ndof):
    """DOF layout from an npz ``dofs`` entry (string, token list or per-node strings)."""
    a = np.asarray(a)
    if a.dtype.kind not in "US":
        raise ValueError(f"dofs: expected strings, got an array of dtype {a.dtype}")
    a = a.astype(str)
    if a.ndim == 0:
        return parse_dof_layout(str(a))
    a = a.ravel()
    if a.size == n_nodes and n_nodes * len(parse_dof_layout(str(a[0]))) == ndof:
        if np.any(a != a[0]):
            raise ValueError("dofs: every node must have the same DOF layout")
        return parse_dof_layout(str(a[0]))
    return parse_dof_layout(list(a))


def _default_layout(ndof, n_nodes):
    per = ndof // n_nodes if n_nodes else 0
    if ndof % max(n_nodes, 1) == 0 and per in (3, 6):
        return ("x", "y", "z") if per == 3 else DOF_NAMES
    raise ValueError(f"dofs: not given and cannot be inferred from {ndof} DOFs on {n_nodes} nodes "
                     "(3 per node is read as 'xyz', 6 as 'xyzrxryrz'); pass dof_layout")


def _read_nodes(path):
    suffix = path.suffix.lower()
    try:
        if suffix == ".npy":
            r = np.load(path, allow_pickle=False)
        elif suffix in (".txt", ".csv", ".dat"):
            delim = "," if suffix == ".csv" else None
            try:
                r = np.loadtxt(path, delimiter=delim, ndmin=2)
            except ValueError:  # one header line
                r = np.loadtxt(path, delimiter=delim, ndmin=2, skiprows=1)
        else:
            raise ValueError(f"{path}: node file must be .npy, .txt, .csv or .dat")
    except OSError as exc:
        raise ValueError(f"{path}: cannot read node coordinates ({exc})") from exc
    return np.asarray(r, dtype=float)


def _read_mtx(path, name):
    try:
        A = sio.mmread(str(path))
    except (OSError, ValueError) as exc:
        raise ValueError(f"{name} ({path}): cannot read Matrix Market file ({exc})") from exc
    return sp.csr_matrix(A) if sp.issparse(A) else np.asarray(A, dtype=float)


def load_fe(*paths, dof_layout=None):
    """Read finite-element matrices and node coordinates from files.

    Parameters
    ----------
    *paths : str or Path
        Either one ``.npz`` holding arrays ``M``, ``K``, ``nodes`` (N x 3 or
        N x 2) and optionally ``dofs`` (a layout string such as ``"xyrz"``, an
        array of DOF names, or one layout string per node), or three paths:
        Matrix Market files of M and K and a node file (``.npy``, or text
        ``.txt``/``.dat``/``.csv`` with one node per row and an optional header).
    dof_layout : str or sequence of str, optional
        Overrides or supplies the layout. Without one, 3 DOFs per node are read
        as ``"xyz"`` and 6 as ``"xyzrxryrz"`` (a planar ``"xyrz"`` frame must
        say so).

    Returns
    -------
    dict
        Keys ``mass``, ``stiffness``, ``nodes``, ``dof_layout``, ``source``,
        ready for ``fe_body(name, **load_fe(...), n_modes=...)``.
    """
    if len(paths) == 1 and isinstance(paths[0], (list, tuple)):
        paths = tuple(paths[0])
    paths = [Path(p) for p in paths]
    layout = None
    if len(paths) == 1:
        path = paths[0]
        if path.suffix.lower() != ".npz":
            raise ValueError(f"{path}: a single FE file must be .npz")
        try:
            with np.load(path, allow_pickle=False) as z:
                data = {k: z[k] for k in z.files}
        except (OSError, ValueError) as exc:
            raise ValueError(f"{path}: cannot read .npz ({exc})") from exc
        for key in ("M", "K", "nodes"):
            if key not in data:
                raise ValueError(f"{path}: missing array {key!r} (found {sorted(data)})")
        M, K, r = data["M"], data["K"], np.asarray(data["nodes"], dtype=float)
        if "dofs" in data and dof_layout is None:
            layout = _layout_from_array(data["dofs"], len(r), np.shape(M)[0] if len(np.shape(M)) == 2 else -1)
        source = f"finite elements from {path.name}"
    elif len(paths) == 3:
        M, K = _read_mtx(paths[0], "M"), _read_mtx(paths[1], "K")
        r = _read_nodes(paths[2])
        source = f"finite elements from {paths[0].name}, {paths[1].name}, {paths[2].name}"
    else:
        raise ValueError(f"load_fe: expected one .npz path or (M.mtx, K.mtx, nodes) paths, got {len(paths)} paths")
    if r.ndim != 2:
        raise ValueError(f"nodes: expected an (N, 3) or (N, 2) array, got shape {r.shape}")
    if dof_layout is not None:
        layout = parse_dof_layout(dof_layout)
    elif layout is None:
        layout = _default_layout(np.shape(M)[0] if len(np.shape(M)) == 2 else -1, len(r))
    return {"mass": M, "stiffness": K, "nodes": r, "dof_layout": "".join(layout), "source": source}


# -- the scene's ``fe`` block (the body-source registry of symflex.bodies) -----------------------------------


def _scene_file(s: Reader, key: str, directory: Path) -> Path:
    """The file ``key`` names: relative, without '..', existing, and (links resolved) under ``directory``."""
    rel = s.string(key)
    shown = repr(rel) if len(rel) <= 300 else _show(rel)
    if not rel or "\0" in rel or len(rel) > 1024:
        raise s.error(key, f"must be a file name (1 to 1024 characters, no NUL), got {shown}")
    p = Path(rel)
    if p.is_absolute() or ".." in p.parts:
        raise s.error(key, f"must be a path relative to the scene's directory without '..', got {shown}")
    full = directory / p
    try:
        found = full.is_file()
        inside = found and full.resolve().is_relative_to(directory.resolve())
    except (OSError, ValueError) as e:      # a name too long for the file system, a loop of links
        raise s.error(key, f"cannot open {shown} ({getattr(e, 'strerror', None) or e})") from None
    if not found:
        raise s.error(key, f"file not found: {shown} (relative to {directory})")
    if not inside:
        raise s.error(key, f"must lie under the scene's directory (a symbolic link leads outside), got {shown}")
    return full


def parse_scene_source(s: Reader, directory: Path) -> dict:
    """Validate a scene's ``fe`` block.

    Parameters
    ----------
    s : Reader
        The block (path ``bodies[i].fe``).
    directory : Path
        The scene's directory; the matrix and node files must lie under it.

    Returns
    -------
    dict
        ``n_modes``, ``clamped_nodes``, ``dofs``, ``points`` and either ``file`` or ``mass``,
        ``stiffness`` and ``nodes`` (full paths); see :func:`from_scene`.

    Raises
    ------
    SceneError
        Naming the key, the value and what is expected.
    """
    src = dict(n_modes=s.number("modes", min=1, max=200, integer=True),
               clamped_nodes=tuple(check_number(v, f"{s.path}.clamped_nodes[{i}]", min=0, integer=True)
                                   for i, v in enumerate(s.seq("clamped_nodes", []))),
               dofs=s.string("dofs", None) if s.has("dofs") else None)
    for key in ("file", "mass", "stiffness", "nodes"):
        if s.has(key):
            src[key] = _scene_file(s, key, directory)
    given = [k for k in ("mass", "stiffness", "nodes") if k in src]
    if "file" in src and given:
        raise SceneError(f"{s.path}: give file (an .npz), or mass, stiffness and nodes files, not both, "
                         f"got file and {', '.join(given)}")
    if "file" not in src and len(given) != 3:
        raise SceneError(f"{s.path}: give file (an .npz), or mass, stiffness and nodes files, got "
                         f"{', '.join(given) or 'none of them'}")
    pts = s.sub("points", {})
    src["points"] = {k: pts.number(k, min=0, integer=True) for k in list(pts.data)}
    check_point_names(pts, src["points"])
    return src


def from_scene(name: str, source: dict) -> ModalBody:
    """The body a scene's validated ``fe`` block describes: :func:`load_fe` its files, then :func:`fe_body`."""
    src = dict(source)
    files = (src.pop("file"),) if "file" in src else (src.pop("mass"), src.pop("stiffness"), src.pop("nodes"))
    dofs = src.pop("dofs", None)
    return fe_body(name, **load_fe(*files, dof_layout=dofs), **src)


def constrained(source: dict) -> bool:
    """Clamped nodes: no free-free modes."""
    return bool(source["clamped_nodes"])
