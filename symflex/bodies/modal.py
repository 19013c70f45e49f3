"""Elastic modes of a discretized body from its mass and stiffness matrices.

:func:`elastic_modes` is shared by every matrix-based body source (lumped
spring networks, finite elements). It clamps DOFs, solves the generalized
symmetric eigenproblem ``K phi = omega^2 M phi``, removes the zero-frequency
modes (rigid-body motions and mechanisms) and returns the lowest elastic ones
normalised to the body's total mass.

Zero-frequency criterion
------------------------
The zero-frequency modes (rigid-body motions and mechanisms) are found as a
subspace of the stiffness alone, never by the size of an eigenvalue of
``K phi = omega^2 M phi``: a body's own masses do not enter. With
``D = diag(K_f)`` over the free DOFs, the Jacobi-scaled stiffness
``S = D^(-1/2) K_f D^(-1/2)`` has a unit diagonal, so its spectrum lies in
``[0, n]`` whatever the spread of the spring or element stiffnesses. Let
``v_i = max(|mu_i|, eps)`` for its eigenvalues ``mu_i``. Only modes with
``v_i <= rigid_tol`` can be zero modes (*candidates*). The zero modes are the
candidates below the widest relative gap ``v_j / v_(j-1)`` of the sorted
sequence ``eps, candidates..., first non-candidate``; if that widest gap is
smaller than 100 the candidates form one noise cluster and are all zero modes.
DOFs without stiffness (``K_ii = 0``) are zero directions outright. The
elastic modes are then the eigenpairs of ``K`` and ``M`` on the M-orthogonal
complement of that zero subspace, where every eigenvalue is elastic: a light
node between a soft and a stiff spring (``omega_1^2 / max K_ii/M_ii`` of
1e-17) keeps its lowest mode, and the first bending modes of finely meshed
slender beams (scaled eigenvalues of 1e-10 or less) are kept by the gap.
Elastic modes with scaled eigenvalues below about 1e-13 cannot be told from
rounding noise in double precision. The sparse shift-invert path (more than
``DENSE_LIMIT`` free DOFs and ``n_modes`` given) still classifies by
``omega^2 / max_i K_ii / M_ii`` with the same gap rule.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as la
import scipy.sparse as sp
import scipy.sparse.linalg as spla

DENSE_LIMIT = 2000  # free DOFs above which eigsh (shift-invert) is used
_FLOOR = np.finfo(float).eps
_MIN_GAP = 100.0


def _as_matrix(A, name):
    """Float square matrix (CSR if sparse) with finite entries."""
    if sp.issparse(A):
        A = sp.csr_matrix(A, dtype=float)
        values = A.data
    else:
        A = np.asarray(A, dtype=float)
        values = A
    if A.ndim != 2 or A.shape[0] != A.shape[1]:
        raise ValueError(f"{name}: must be a square matrix, got shape {A.shape}")
    if A.shape[0] == 0:
        raise ValueError(f"{name}: empty matrix")
    if not np.all(np.isfinite(values)):
        raise ValueError(f"{name}: contains non-finite entries")
    return A


def _symmetrized(A, name, tol):
    """0.5 (A + A^T) after checking the relative asymmetry against ``tol``."""
    amax = float(abs(A).max())
    if amax > 0.0:
        rel = float(abs(A - A.T).max()) / amax
        if rel > tol:
            raise ValueError(f"{name}: not symmetric (max |{name}-{name}ᵀ|/max|{name}| = {rel:.3g})")
    S = 0.5 * (A + A.T)
    return sp.csr_matrix(S) if sp.issparse(S) else S


def _check_mass(M, tol=1e-9):
    """Raise unless M looks positive semi-definite (exact test when small)."""
    d = M.diagonal()
    i = int(np.argmin(d))
    if d[i] < 0.0:
        raise ValueError(f"M: negative diagonal entry M[{i},{i}] = {d[i]:.6g} (negative mass)")
    if d.max() <= 0.0:
        raise ValueError("M: all diagonal entries are zero (massless body)")
    if M.shape[0] <= DENSE_LIMIT:
        ev = la.eigvalsh(M.toarray() if sp.issparse(M) else M)
        if ev[0] < -tol * ev[-1]:
            raise ValueError(f"M: not positive semi-definite (smallest eigenvalue {ev[0]:.3g}, largest {ev[-1]:.3g})")
        return
    C = sp.coo_matrix(M)  # large: necessary 2x2-minor test only
    bad = C.data**2 > (1.0 + tol) * d[C.row] * d[C.col]
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        raise ValueError(f"M: not positive semi-definite (|M[{C.row[k]},{C.col[k]}]| exceeds sqrt(M_ii M_jj))")


def _dense_solve(M, K):
    """All eigenpairs; massless directions of a singular M are condensed out."""
    try:
        return la.eigh(K, M)
    except la.LinAlgError:
        pass
    d, Q = la.eigh(M)
    null = d <= 1e-12 * d.max()
    Q1, Q0 = Q[:, ~null], Q[:, null]
    try:
        c = la.cho_factor(Q0.T @ K @ Q0)
    except la.LinAlgError:
        raise ValueError("M, K: some DOF combinations carry neither mass nor stiffness; clamp or remove them") from None
    T = -la.cho_solve(c, Q0.T @ K @ Q1)  # massless coordinates follow statically
    Kc = Q1.T @ K @ Q1 + (Q0.T @ K @ Q1).T @ T
    lam, Y = la.eigh(0.5 * (Kc + Kc.T), np.diag(d[~null]))
    return lam, Q1 @ Y + Q0 @ (T @ Y)


def _zero_mask(lam, lam_ref, rigid_tol):
    """Boolean mask of zero-frequency modes (criterion in the module doc)."""
    v = np.maximum(np.abs(lam) / lam_ref, _FLOOR)
    order = np.argsort(v)
    n_cand = int(np.count_nonzero(v <= rigid_tol))
    mask = np.zeros(lam.size, dtype=bool)
    if n_cand == 0:
        return mask
    seq = np.concatenate(([_FLOOR], v[order[: n_cand + 1]]))
    gaps = seq[1:] / seq[:-1]
    g = int(np.argmax(gaps))
    n_zero = g if gaps[g] >= _MIN_GAP else n_cand
    mask[order[:n_zero]] = True
    return mask


def _sparse_solve(M, K, n_modes, lam_ref, rigid_tol):
    """Lowest eigenpairs by shift-invert Lanczos, enough to hold n_modes elastic.

    The shift ``-1e-10 lam_ref`` keeps ``K - sigma M`` regular on rigid modes
    and lies below the lowest elastic eigenvalue even of slender structures.
    """
    n = M.shape[0]
    Ms, Ks = sp.csc_matrix(M), sp.csc_matrix(K)
    sigma = -1e-10 * lam_ref
    v0 = np.random.default_rng(0).standard_normal(n)
    k = min(n_modes + 6, n - 1)
    while True:
        lam, X = spla.eigsh(Ks, k=k, M=Ms, sigma=sigma, which="LM", v0=v0)
        try:  # Rayleigh-Ritz on the Lanczos subspace: removes the shift-invert rounding
            Kr, Mr = X.T @ (Ks @ X), X.T @ (Ms @ X)
            lam, Y = la.eigh(0.5 * (Kr + Kr.T), 0.5 * (Mr + Mr.T))
            X = X @ Y
        except la.LinAlgError:
            pass
        if np.count_nonzero(~_zero_mask(lam, lam_ref, rigid_tol)) >= n_modes or k >= n - 1:
            return lam, X
        if 2 * k > n // 2:
            return _dense_solve(Ms.toarray(), Ks.toarray())
        k = min(2 * k, n - 1)


def _check_arguments(M, K, fixed_dofs, n_modes, rigid_tol, total_mass, sym_tol):
    """Validated :func:`elastic_modes` arguments: symmetrized M and K, the sorted fixed DOFs and the total mass."""
    M, K = _as_matrix(M, "M"), _as_matrix(K, "K")
    n = M.shape[0]
    if K.shape != M.shape:
        raise ValueError(f"K: expected {n}x{n} to match M, got {K.shape[0]}x{K.shape[1]}")
    M, K = _symmetrized(M, "M", sym_tol), _symmetrized(K, "K", sym_tol)
    _check_mass(M)
    dk = K.diagonal()
    if dk.min() < 0.0:
        i = int(np.argmin(dk))
        raise ValueError(f"K: negative diagonal entry K[{i},{i}] = {dk[i]:.6g} (not positive semi-definite)")
    fixed = np.unique(np.asarray(fixed_dofs, dtype=int).ravel())
    if fixed.size and (fixed[0] < 0 or fixed[-1] >= n):
        raise ValueError(f"fixed_dofs: DOF out of range 0..{n - 1}: {fixed[(fixed < 0) | (fixed >= n)].tolist()}")
    if n_modes is not None and (int(n_modes) != n_modes or n_modes < 1):
        raise ValueError(f"n_modes: must be a positive integer or None, got {n_modes!r}")
    if not (np.isfinite(rigid_tol) and 0.0 < rigid_tol < 1.0):
        raise ValueError(f"rigid_tol: must be in (0, 1), got {rigid_tol!r}")
    total_mass = 1.0 if total_mass is None else float(total_mass)
    if not (np.isfinite(total_mass) and total_mass > 0.0):
        raise ValueError(f"total_mass: must be > 0, got {total_mass!r}")
    return M, K, fixed, total_mass


def _zero_space(Kf, rigid_tol):
    """A basis (columns) of the zero-frequency subspace of the free stiffness ``Kf`` (dense), by the
    Jacobi-scaled criterion of the module docstring; raises if ``Kf`` is not positive semi-definite."""
    d = Kf.diagonal().copy()
    n = d.size
    stiff = d > 0.0
    s = np.zeros(n)
    s[stiff] = 1.0 / np.sqrt(d[stiff])
    S = (Kf * s[:, None] * s[None, :])[np.ix_(stiff, stiff)]
    mu, W = la.eigh(0.5 * (S + S.T))
    zero = _zero_mask(mu, 1.0, rigid_tol)
    if np.any(mu[~zero] < 0.0):
        raise ValueError(f"K: not positive semi-definite on the free DOFs (Jacobi-scaled eigenvalue "
                         f"{mu[~zero].min():.6g})")
    Z = np.zeros((n, int(np.count_nonzero(zero)) + int(np.count_nonzero(~stiff))))
    Z[np.flatnonzero(stiff), :np.count_nonzero(zero)] = W[:, zero] * s[stiff, None]
    Z[np.flatnonzero(~stiff), np.count_nonzero(zero) + np.arange(np.count_nonzero(~stiff))] = 1.0
    return Z / np.maximum(np.linalg.norm(Z, axis=0), _FLOOR)


def _dense_elastic(Mf, Kf, rigid_tol):
    """All elastic eigenpairs of dense ``Mf``, ``Kf``: solved on the M-orthogonal complement of the zero
    subspace (:func:`_zero_space`), so none is classified by its size."""
    Z = _zero_space(Kf, rigid_tol)
    if Z.shape[1] == 0:
        return _dense_solve(Mf, Kf)
    MZ = Mf @ Z
    sv = la.svdvals(MZ)
    if sv.size and sv.min() <= 1e-12 * max(sv.max(), float(np.abs(Mf).max()) * 1e-300):
        raise ValueError("M, K: some DOF combinations carry neither mass nor stiffness; clamp or remove them")
    Q = la.null_space(MZ.T)
    if Q.shape[1] == 0:
        return np.zeros(0), np.zeros((Mf.shape[0], 0))
    Kr, Mr = Q.T @ Kf @ Q, Q.T @ Mf @ Q
    lam, Y = _dense_solve(0.5 * (Mr + Mr.T), 0.5 * (Kr + Kr.T))
    return lam, Q @ Y


def _lowest_elastic(Mf, Kf, n_modes, rigid_tol):
    """The lowest ``n_modes`` (None: all) elastic eigenpairs of the free DOFs, ascending; zero modes removed."""
    dm, dkf = Mf.diagonal(), Kf.diagonal()
    massive = dm > 1e-12 * max(dm.max(), 0.0)
    lam_ref = float(np.max(dkf[massive] / dm[massive])) if massive.any() else 0.0
    if lam_ref <= 0.0:
        raise ValueError("no elastic modes: K vanishes on every free DOF that carries mass")
    if n_modes is not None and Mf.shape[0] > DENSE_LIMIT:
        lam, X = _sparse_solve(Mf, Kf, int(n_modes), lam_ref, rigid_tol)
        zero = _zero_mask(lam, lam_ref, rigid_tol)
        if np.any(lam[~zero] < 0.0):
            raise ValueError(f"K: not positive semi-definite on the free DOFs (eigenvalue omega^2 = "
                             f"{lam[~zero].min():.6g})")
        n_zero = zero.size
        lam, X = lam[~zero], X[:, ~zero]
    else:
        dense = (lambda A: A.toarray()) if sp.issparse(Mf) else (lambda A: A)
        lam, X = _dense_elastic(dense(Mf), dense(Kf), rigid_tol)
        n_zero = Mf.shape[0]
        if np.any(lam < 0.0):
            raise ValueError(f"K: not positive semi-definite on the free DOFs (eigenvalue omega^2 = {lam.min():.6g})")
    if lam.size == 0:
        raise ValueError(
            f"no elastic modes: all {n_zero} computed modes have zero frequency (rigid-body motions or mechanisms)")
    order = np.argsort(lam)
    if n_modes is not None:
        if n_modes > lam.size:
            raise ValueError(f"n_modes={n_modes} requested but only {lam.size} elastic modes exist")
        order = order[: int(n_modes)]
    return lam[order], X[:, order]


def _normalised(Phi, M, total_mass):
    """``Phi`` scaled in place to modal mass ``total_mass``, each column's leading largest entry positive."""
    mm = np.einsum("ij,ij->j", Phi, M @ Phi)
    if np.any(mm <= 0.0):
        raise ValueError("M: not positive semi-definite (a mode has non-positive modal mass)")
    Phi *= np.sqrt(total_mass / mm)
    a = np.abs(Phi)
    lead = np.argmax(a >= (1.0 - 1e-8) * a.max(axis=0), axis=0)
    Phi *= np.sign(Phi[lead, np.arange(Phi.shape[1])])
    return Phi


def elastic_modes(M, K, *, n_modes=None, fixed_dofs=(), rigid_tol=1e-8, total_mass=None, sym_tol=1e-8):
    """Lowest elastic modes of a free or partly clamped body.

    Parameters
    ----------
    M, K : (ndof, ndof) array_like or scipy.sparse matrix
        Symmetric mass (positive semi-definite) and stiffness matrices.
    n_modes : int, optional
        Number of elastic modes to keep (the lowest); None keeps all.
    fixed_dofs : sequence of int
        Clamped DOFs; they are removed before solving and are zero in the modes.
    rigid_tol : float
        Largest Jacobi-scaled stiffness eigenvalue a zero-frequency mode may
        have; see the module docstring for the full criterion.
    total_mass : float, optional
        Modal mass each mode is scaled to (``phi^T M phi = total_mass``); the
        body's total mass for the floating-frame invariants. Default 1.
    sym_tol : float
        Relative asymmetry tolerated before raising (then symmetrized).

    Returns
    -------
    freqs_hz : (n,) ndarray
        Natural frequencies, ascending, Hz.
    Phi : (ndof, n) ndarray
        Mode shapes; each column's largest-magnitude entry is positive (the
        first one, in DOF order, of entries tied within 1e-8).

    Raises
    ------
    ValueError
        On malformed or inconsistent input, no elastic mode, or fewer elastic
        modes than ``n_modes``. Dense ``scipy.linalg.eigh`` is used up to
        2000 free DOFs (or when all modes are requested), shift-invert
        ``eigsh`` with a small negative shift beyond.
    """
    M, K, fixed, total_mass = _check_arguments(M, K, fixed_dofs, n_modes, rigid_tol, total_mass, sym_tol)
    n = M.shape[0]
    free = np.setdiff1d(np.arange(n), fixed)
    if free.size == 0:
        raise ValueError("fixed_dofs: every DOF is clamped")
    Mf, Kf = M[free][:, free], K[free][:, free]
    lam, X = _lowest_elastic(Mf, Kf, n_modes, rigid_tol)
    Phi = np.zeros((n, lam.size))
    Phi[free] = X
    return np.sqrt(lam) / (2.0 * np.pi), _normalised(Phi, M, total_mass)


def rigid_body_modes(nodes):
    """Rigid-body displacement fields of a set of nodes.

    Parameters
    ----------
    nodes : (N, 3) or (N, 2) array_like
        Node positions (2-D positions get z = 0).

    Returns
    -------
    (3N, 6) ndarray
        Columns: unit translations along x, y, z, then infinitesimal rotations
        ``e_k x r`` about the x, y, z axes through the origin; DOF ``3p + d`` is
        direction d of node p.
    """
    r = np.asarray(nodes, dtype=float)
    if r.ndim != 2 or r.shape[1] not in (2, 3):
        raise ValueError(f"nodes: expected an (N, 3) or (N, 2) array, got shape {r.shape}")
    if r.shape[1] == 2:
        r = np.column_stack([r, np.zeros(len(r))])
    R = np.zeros((3 * len(r), 6))
    for k in range(3):
        R[k::3, k] = 1.0
        R[:, 3 + k] = np.cross(np.eye(3)[k], r).ravel()
    return R
