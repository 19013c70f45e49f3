"""Uniform Euler-Bernoulli beam with analytic mode shapes.

The beam lies on the body x axis from x = 0 to x = L. Bending modes (in the
body y and/or z direction) and optional axial modes are evaluated in closed
form at Gauss-Legendre nodes on the axis, which carry the mass form
``diag(rho A w_q)``; the cross-section rotary inertia goes to
``central_inertia``.

Bending shapes are written in the basis ``exp(s - b), exp(-s), cos s, sin s``
(``s = b xi``, ``b = beta L``, ``xi = x / L``) so that nothing overflows or
cancels for large ``b``.
"""

from __future__ import annotations

import math
from dataclasses import replace
from functools import lru_cache

import numpy as np

from .base import MaterialPoint, ModalBody, symmetrize

__all__ = ["beam_body", "beam_roots", "beam_shape"]

ENDS = ("clamped-free", "free-free", "pinned-free")
_PLANES = ("y", "z")
_N_PER_SEG = 16  # Gauss points per quadrature segment


def _check_ends(ends) -> None:
    if ends not in ENDS:
        raise ValueError(f"ends: must be one of {ENDS}, got {ends!r}")


def _check_count(name: str, value, minimum: int = 0) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ValueError(f"{name}: must be an integer >= {minimum}, got {value!r}")
    return int(value)


def _check_positive(name: str, value) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        v = math.nan
    if isinstance(value, bool) or not math.isfinite(v) or v <= 0.0:
        raise ValueError(f"{name}: must be a finite number > 0, got {value!r}")
    return v


def _characteristic(ends: str, b: float) -> float:
    """Characteristic function, scaled by 1/cosh(b) so it stays O(1)."""
    if ends == "clamped-free":  # cos b cosh b = -1
        return math.cos(b) + 1.0 / math.cosh(b)
    if ends == "free-free":  # cos b cosh b = 1
        return math.cos(b) - 1.0 / math.cosh(b)
    return math.sin(b) - math.cos(b) * math.tanh(b)  # tan b = tanh b


@lru_cache(maxsize=None)
def _root(ends: str, k: int) -> float:
    """k-th (1-based) elastic root b = beta L, bracketed on one half/full period."""
    pi = math.pi
    if ends == "clamped-free":
        lo, hi = (0.5, pi) if k == 1 else ((k - 1) * pi, k * pi)
    elif ends == "free-free":
        lo, hi = k * pi, (k + 1) * pi
    else:
        lo, hi = k * pi, k * pi + 0.5 * pi
    return _bisect(lambda b: _characteristic(ends, b), lo, hi)


def _bisect(f, lo: float, hi: float) -> float:
    """The root of f in [lo, hi] (a sign change) to the last bit, by bisection (no scipy.optimize import,
    which costs a cached run a tenth of a second)."""
    flo, fhi = f(lo), f(hi)
    if flo == 0.0 or fhi == 0.0:
        return lo if flo == 0.0 else hi
    if (flo < 0) == (fhi < 0):
        raise ValueError(f"no sign change of the characteristic function in [{lo}, {hi}]")
    for _ in range(2000):
        mid = 0.5 * (lo + hi)
        if mid <= lo or mid >= hi:
            break
        fm = f(mid)
        if fm == 0.0:
            return mid
        if (fm < 0) == (flo < 0):
            lo, flo = mid, fm
        else:
            hi, fhi = mid, fm
    return lo if abs(flo) <= abs(fhi) else hi


def beam_roots(ends: str, n: int) -> np.ndarray:
    """First ``n`` elastic roots ``beta_k L`` of the bending characteristic equation.

    Parameters
    ----------
    ends : {"clamped-free", "free-free", "pinned-free"}
        End conditions at x = 0 and x = L. Rigid-body roots (b = 0) are excluded.
    n : int
        Number of roots.

    Returns
    -------
    numpy.ndarray
        ``(n,)`` roots in ascending order, accurate to about 1e-15 relative.
    """
    _check_ends(ends)
    n = _check_count("n", n)
    return np.array([_root(ends, k) for k in range(1, n + 1)], dtype=float)


def _coefficients(ends: str, b: float) -> tuple[float, float, float, float]:
    """Coefficients of ``exp(s-b), exp(-s), cos s, sin s`` in the raw shape."""
    e1, e2 = math.exp(-b), math.exp(-2.0 * b)
    sb, cb = math.sin(b), math.cos(b)
    if ends == "clamped-free":  # cosh - cos - sigma (sinh - sin)
        d = 1.0 - e2 + 2.0 * e1 * sb
        sigma = (1.0 + e2 + 2.0 * e1 * cb) / d
        return (sb - cb - e1) / d, 0.5 * (1.0 + sigma), -1.0, sigma
    if ends == "free-free":  # cosh + cos - sigma (sinh + sin)
        d = 1.0 - e2 - 2.0 * e1 * sb
        sigma = (1.0 + e2 - 2.0 * e1 * cb) / d
        return (cb - sb - e1) / d, 0.5 * (1.0 + sigma), 1.0, -sigma
    # pinned-free: sin + (sin b / sinh b) sinh
    return sb / (1.0 - e2), -sb * e1 / (1.0 - e2), 0.0, 1.0


def _raw_shape(ends: str, b: float, xi: np.ndarray):
    a1, a2, a3, a4 = _coefficients(ends, b)
    s = b * xi
    ep, em, c, sn = np.exp(s - b), np.exp(-s), np.cos(s), np.sin(s)
    phi = a1 * ep + a2 * em + a3 * c + a4 * sn
    dphi = b * (a1 * ep - a2 * em - a3 * sn + a4 * c)
    ddphi = b * b * (a1 * ep + a2 * em - a3 * c - a4 * sn)
    return phi, dphi, ddphi


def _unit_rule(sizes) -> tuple[np.ndarray, np.ndarray]:
    """Composite Gauss-Legendre rule on [0, 1], equal segments of given sizes."""
    n_seg = len(sizes)
    xs, ws = [], []
    for j, m in enumerate(sizes):
        t, w = np.polynomial.legendre.leggauss(m)
        xs.append((j + 0.5 * (t + 1.0)) / n_seg)
        ws.append(0.5 * w / n_seg)
    return np.concatenate(xs), np.concatenate(ws)


def _auto_sizes(b_max: float, k_max: int) -> list[int]:
    # 16-point segments with b_max / n_seg <= 4 integrate products of two modes
    # to ~1e-15; never fewer than 4 * k_max + 40 points in total.
    n_seg = max(math.ceil(b_max / 4.0) + 1, math.ceil((4 * k_max + 40) / _N_PER_SEG))
    return [_N_PER_SEG] * n_seg


@lru_cache(maxsize=None)
def _bending_scale(ends: str, k: int) -> float:
    b = _root(ends, k)
    xi, w = _unit_rule([_N_PER_SEG] * (math.ceil(b / 4.0) + 2))
    phi = _raw_shape(ends, b, xi)[0]
    tip = _raw_shape(ends, b, np.array([1.0]))[0][0]
    return math.copysign(1.0, tip) / math.sqrt(float(w @ phi**2))


def beam_shape(ends: str, k: int, xi):
    """k-th elastic bending mode of the unit beam and its xi derivatives.

    Parameters
    ----------
    ends : {"clamped-free", "free-free", "pinned-free"}
        End conditions (clamped / pinned end at xi = 0).
    k : int
        Elastic mode index, 1-based (rigid modes are not counted).
    xi : array_like
        Positions ``x / L`` in [0, 1].

    Returns
    -------
    phi, dphi, ddphi : numpy.ndarray
        Shape and its first and second derivatives with respect to ``xi``
        (divide by ``L`` resp. ``L**2`` for x derivatives). Normalised so that
        ``integral_0^1 phi**2 dxi = 1`` and ``phi(1) > 0``.
    """
    _check_ends(ends)
    k = _check_count("k", k, 1)
    xi = np.asarray(xi, dtype=float)
    s = _bending_scale(ends, k)
    return tuple(s * f for f in _raw_shape(ends, _root(ends, k), xi))


def _axial_wavenumber(ends: str, k: int) -> float:
    return k * math.pi if ends == "free-free" else (k - 0.5) * math.pi


def _axial_shape(ends: str, k: int, xi: np.ndarray):
    lam = _axial_wavenumber(ends, k)
    c = math.sqrt(2.0)
    if ends == "free-free":  # cos(k pi xi), tip value (-1)^k
        c *= (-1.0) ** k
        return c * np.cos(lam * xi), -c * lam * np.sin(lam * xi), -c * lam**2 * np.cos(lam * xi)
    c *= (-1.0) ** (k + 1)  # sin((k - 1/2) pi xi), tip value (-1)^(k+1)
    return c * np.sin(lam * xi), c * lam * np.cos(lam * xi), -c * lam**2 * np.sin(lam * xi)


def _foreshortening(cat, ends, xi, L, n_gauss=24):
    """psi2[i, j, q] = -e_x int_0^{x_q} (slope_i . slope_j) dx at the nodes xi_q (unit interval)."""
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


def _fourth_order(cat, ends, L, xi, w, xi_pts, T):
    """Fourth-order shapes at the nodes and points, and the quartic stiffness, of the modes ``T``
    (columns: combinations of the catalogue's analytic modes; one bending plane, no axial modes).

    Inextensible bending in one plane, v = sum phi_i eta_i: the foreshortening's next term is
    -1/8 int_0^x v'^4, so psi4_ijkl(x) = -3 e_x sym int_0^x v_i' v_j' v_k' v_l'; the curvature
    v''/sqrt(1 - v'^2) adds EI/2 int v''^2 v'^2 to the strain energy, so K4_ijkl = 12 EI sym int v_i'' v_j'' v_k' v_l'.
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


def _ritz(basis: ModalBody, n_keep: int, n_planes: int, tip_mass: float, tip_inertia: float,
          spin, m: float):
    """The lowest modes of the beam carrying a tip mass and inertia and spinning at ``spin`` (rad/s, body
    frame, about the frame origin), as Ritz combinations of ``basis``; returns (body, T)."""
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


def beam_body(name, *, length, E, rho, A, Iy, Iz=None, ends="free-free", planes=("y",),
              n_modes=4, axial_modes=0, points=None, n_quad=None, geometric_stiffening=False,
              tip_mass=0.0, tip_inertia=0.0, stiffening_order=2, spin=None) -> ModalBody:
    """A uniform Euler-Bernoulli beam on the body x axis, with analytic modes.

    Parameters
    ----------
    name : str
        Body name.
    length, E, rho, A : float
        Length L (m), Young's modulus (Pa), density (kg/m^3), section area (m^2).
    Iy, Iz : float
        Second moments of area ``Iy = int z^2 dA`` and ``Iz = int y^2 dA``
        (m^4); ``Iz`` defaults to ``Iy``. Bending in y uses ``E Iz``, in z ``E Iy``.
    ends : {"clamped-free", "free-free", "pinned-free"}
        End conditions (clamped / pinned at x = 0). Rigid modes are excluded.
        Axially, "pinned-free" is treated like "clamped-free".
    planes : sequence of {"y", "z"}
        Bending displacement directions.
    n_modes : int
        Bending modes per plane.
    axial_modes : int
        Number of axial (x displacement) modes.
    points : dict of str to float, optional
        Extra material points ``name -> x`` with x in [0, L]; "root", "mid"
        and "tip" (x = 0, L/2, L) are always present.
    n_quad : int, optional
        Total number of Gauss-Legendre nodes (segments of at most 16 points).
        The default resolves all modal integrals to about 1e-13.
    tip_mass, tip_inertia : float
        Mass (kg) and rotary inertia (kg m^2, about the bending axes) carried
        at x = L while the modes are computed (the bodies beyond a joint, as
        in assumed-mode models of manipulators). The body itself does not
        carry them: they shape the modes only. The modes are then Ritz
        combinations of ``max(4 n, n + 16)`` analytic modes per plane.
    geometric_stiffening : bool
        Also return the second-order shape functions of the axial
        foreshortening, psi2_ij(x) = -e_x int_0^x (v_i' v_j' + w_i' w_j') dxi
        (clamped-free and pinned-free ends: the root does not move axially).
    stiffening_order : {2, 4}
        4 adds the next order of an inextensible beam's geometric nonlinearity: the fourth-order
        foreshortening shapes -1/8 int_0^x v'^4 and the quartic strain energy EI/2 int v''^2 v'^2
        (one bending plane, no axial modes; needs ``geometric_stiffening``).
    spin : (3,) float, optional
        Angular velocity (rad/s, body frame, about x = 0) at which the modes are computed: the
        lowest modes of the spinning beam (centrifugal softening, and with ``geometric_stiffening``
        the stiffening), as Ritz combinations of ``max(4 n, n + 16)`` analytic modes per plane, for
        a beam that spends its time near that speed. The stiffness stays that of the beam at rest.

    Returns
    -------
    ModalBody
        Modes sorted by frequency (ties: y, z, axial), each scaled to modal
        mass ``rho A L`` with positive tip displacement.
    """
    if not isinstance(name, str) or not name:
        raise ValueError(f"name: must be a non-empty string, got {name!r}")
    L = _check_positive("length", length)
    E = _check_positive("E", E)
    rho = _check_positive("rho", rho)
    A = _check_positive("A", A)
    Iy = _check_positive("Iy", Iy)
    Iz = Iy if Iz is None else _check_positive("Iz", Iz)
    _check_ends(ends)
    if isinstance(planes, str):
        planes = (planes,)
    try:
        planes = tuple(planes)
    except TypeError:
        raise ValueError(f"planes: must be a sequence of 'y' and/or 'z', got {planes!r}") from None
    for p in planes:
        if p not in _PLANES:
            raise ValueError(f"planes: entries must be 'y' or 'z', got {p!r} in {planes!r}")
    if len(set(planes)) != len(planes):
        raise ValueError(f"planes: entries must not repeat, got {planes!r}")
    n_modes = _check_count("n_modes", n_modes)
    tip_mass = float(tip_mass)
    tip_inertia = float(tip_inertia)
    if tip_mass < 0 or tip_inertia < 0 or not (math.isfinite(tip_mass) and math.isfinite(tip_inertia)):
        raise ValueError(f"tip_mass, tip_inertia: must be >= 0, got {tip_mass}, {tip_inertia}")
    if stiffening_order not in (2, 4) or isinstance(stiffening_order, bool):
        raise ValueError(f"stiffening_order: must be 2 or 4, got {stiffening_order!r}")
    fourth = stiffening_order == 4
    if fourth and not geometric_stiffening:
        raise ValueError("stiffening_order: 4 needs geometric_stiffening: true")
    if fourth and (len(planes) != 1 or axial_modes):
        raise ValueError(f"stiffening_order: 4 is derived for inextensible bending in one plane: needs one entry "
                         f"in planes and axial_modes 0, got planes {list(planes)} and axial_modes {axial_modes}")
    if spin is not None:
        try:
            spin = np.array([float(x) for x in spin])
        except (TypeError, ValueError):
            spin = np.array([math.nan])
        if spin.shape != (3,) or not np.isfinite(spin).all():
            raise ValueError(f"spin: must be 3 finite numbers (rad/s), got {spin!r}")
        if not spin.any():
            spin = None
    ritz = bool((tip_mass or tip_inertia or spin is not None) and n_modes)
    if ritz and axial_modes:
        raise ValueError("tip_mass, tip_inertia, spin: not available together with axial_modes")
    axial_modes = _check_count("axial_modes", axial_modes)
    n_basis = max(4 * n_modes, n_modes + 16) if ritz else n_modes
    planes = tuple(p for p in _PLANES if p in planes)
    if n_modes * len(planes) + axial_modes < 1:
        raise ValueError(f"n_modes, axial_modes: need at least one mode in total, got "
                         f"n_modes={n_modes} with planes={planes!r} and axial_modes={axial_modes}")
    extra = {} if points is None else points
    if not isinstance(extra, dict):
        raise ValueError(f"points: must be a dict name -> x, got {points!r}")
    pts = {"root": 0.0, "mid": 0.5 * L, "tip": L}
    for pname, x in extra.items():
        if pname in pts:
            raise ValueError(f"points: name {pname!r} is reserved (root, mid, tip are always defined)")
        try:
            xf = float(x)
        except (TypeError, ValueError):
            xf = math.nan
        if not (0.0 <= xf <= L):
            raise ValueError(f"points: {pname!r} must have x in [0, {L:g}], got {x!r}")
        pts[pname] = xf

    # mode catalogue: (frequency Hz, family order, k, kind, wavenumber, stiffness EI or EA)
    cat = []
    for fam, plane in enumerate(planes):
        EI = E * (Iz if plane == "y" else Iy)
        for k in range(1, n_basis + 1):
            b = _root(ends, k)
            f = b * b / (2.0 * math.pi * L * L) * math.sqrt(EI / (rho * A))
            cat.append((f, _PLANES.index(plane), k, plane, b, EI))
    for k in range(1, axial_modes + 1):
        lam = _axial_wavenumber(ends, k)
        cat.append((lam / (2.0 * math.pi * L) * math.sqrt(E / rho), 2, k, "x", lam, E * A))
    cat.sort(key=lambda c: (c[0], c[1], c[2]))
    n = len(cat)

    if n_quad is None:
        sizes = _auto_sizes(max(c[4] for c in cat), max(c[2] for c in cat))
    else:
        n_quad = _check_count("n_quad", n_quad, 2)
        n_seg = math.ceil(n_quad / _N_PER_SEG)
        sizes = [n_quad // n_seg + (j < n_quad % n_seg) for j in range(n_seg)]
    xi, w = _unit_rule(sizes)
    N = xi.size
    nodes = np.zeros((N, 3))
    nodes[:, 0] = L * xi
    mass_form = np.diag(rho * A * L * w)

    xi_pts = np.array([x / L for x in pts.values()])
    modes = np.zeros((n, N, 3))
    pmodes = np.zeros((n, xi_pts.size, 3))
    protat = np.zeros((n, xi_pts.size, 3))
    strain = np.zeros((n, N))  # d2/dxi2 (bending) or d/dxi (axial) at the nodes
    for i, (_, _, k, kind, _, _) in enumerate(cat):
        if kind == "x":
            phi, dphi, _ = _axial_shape(ends, k, xi)
            strain[i] = dphi
            modes[i, :, 0] = phi
            pmodes[i, :, 0] = _axial_shape(ends, k, xi_pts)[0]
            continue
        phi, _, ddphi = beam_shape(ends, k, xi)
        strain[i] = ddphi
        pphi, pdphi, _ = beam_shape(ends, k, xi_pts)
        if kind == "y":
            modes[i, :, 1] = phi
            pmodes[i, :, 1] = pphi
            protat[i, :, 2] = pdphi / L
        else:
            modes[i, :, 2] = phi
            pmodes[i, :, 2] = pphi
            protat[i, :, 1] = -pdphi / L

    stiffness = np.zeros((n, n))
    for kind in ("y", "z", "x"):
        idx = [i for i, c in enumerate(cat) if c[3] == kind]
        if not idx:
            continue
        coef = cat[idx[0]][5] / (L**3 if kind != "x" else L)
        G = strain[idx]
        stiffness[np.ix_(idx, idx)] = coef * (G * w) @ G.T
    stiffness = 0.5 * (stiffness + stiffness.T)

    material_points = {
        pname: MaterialPoint(position=np.array([L * xi_pts[j], 0.0, 0.0]),
                             modes=pmodes[:, j, :].copy(), rotations=protat[:, j, :].copy())
        for j, pname in enumerate(pts)
    }
    n_b = n_basis * len(planes)
    second = None
    if geometric_stiffening:
        if ends == "free-free":
            raise ValueError("geometric_stiffening: needs a root that does not move axially "
                             "(ends clamped-free or pinned-free), got free-free")
        second = _foreshortening(cat, ends, xi, L)
        psi2_pts = _foreshortening(cat, ends, xi_pts, L)
        material_points = {k: MaterialPoint(p.position, p.modes, p.rotations, psi2_pts[:, :, j, :].copy())
                           for j, (k, p) in enumerate(material_points.items())}
    body = ModalBody(
        name=name,
        nodes=nodes,
        mass_form=mass_form,
        modes=modes,
        stiffness=stiffness,
        central_inertia=rho * L * np.diag([Iy + Iz, Iy, Iz]),
        points=material_points,
        frequencies_hz=np.array([c[0] for c in cat]),
        second_order=second,
        source=(f"analytic Euler-Bernoulli beam, {ends}, L={L:g} m, "
                f"{n_b} bending ({'+'.join(planes) or 'none'}) + {axial_modes} axial modes, {N} Gauss nodes"),
    )
    body.check()
    T = np.eye(n)
    if ritz:
        body, T = _ritz(body, n_modes, len(planes), tip_mass, tip_inertia, spin, rho * A * length)
    if fourth:
        psi4, psi4_pts, K4 = _fourth_order(cat, ends, L, xi, w, xi_pts, T)
        pts = {k: replace(p, fourth_order=psi4_pts[..., j, :].copy()) for j, (k, p) in enumerate(body.points.items())}
        body = body.with_(fourth_order=psi4, quartic_stiffness=K4, points=pts,
                          source=body.source + "; fourth-order stiffening")
        body.check()
    return body
