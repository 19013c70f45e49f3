"""Analytic mode shapes of a uniform Euler-Bernoulli beam on the unit interval, and quadrature rules.

Bending shapes are written in the basis ``exp(s - b), exp(-s), cos s, sin s``
(``s = b xi``, ``b = beta L``, ``xi = x / L``) so that nothing overflows or
cancels for large ``b``. Axial shapes are sines and cosines. The body built
from them is :func:`symflex.bodies.beam.beam_body`.

The end conditions ``ends`` are one of :data:`ENDS`, or, for a beam with its root
held (clamped or pinned) that carries a rigid tip body at x = L, the key
``tip_loaded(ends, mu, j)``: tip mass ratio ``mu = M / (rho A L)`` and rotary
inertia ratio ``j = J / (rho A L^3)``. Its shapes are the exact eigenfunctions
of that problem, with the tip conditions (primes are d/dxi)

    phi''(1) = j b^4 phi'(1)       (the tip body's inertia moment),
    phi'''(1) = -mu b^4 phi(1)     (its inertia force),

orthogonal in the mass form that includes the tip body (not in the beam's own).
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

__all__ = ["ENDS", "beam_roots", "beam_shape", "mode_shapes", "tip_loaded"]

ENDS = ("clamped-free", "free-free", "pinned-free")
_N_PER_SEG = 16  # Gauss points per quadrature segment


def tip_loaded(ends: str, mu: float, j: float):
    """The end-condition key of a beam carrying a tip body (module docstring); ``ends`` when both are 0.

    Parameters
    ----------
    ends : {"clamped-free", "pinned-free"}
        Root condition (the tip is free but for the tip body).
    mu, j : float
        Tip mass ratio ``M / (rho A L)`` and rotary inertia ratio ``J / (rho A L^3)``, >= 0.

    Returns
    -------
    str or tuple
        ``ends``, or ``(ends, mu, j)``.
    """
    if ends not in ENDS:
        raise ValueError(f"ends: must be one of {ENDS}, got {ends!r}")
    mu, j = float(mu), float(j)
    if not (math.isfinite(mu) and math.isfinite(j) and mu >= 0 and j >= 0):
        raise ValueError(f"tip mass and inertia ratios: must be finite and >= 0, got {mu!r}, {j!r}")
    if mu == 0 and j == 0:
        return ends
    if ends == "free-free":
        raise ValueError("tip_mass, tip_inertia: modes under tip loads need a held root (ends clamped-free "
                         "or pinned-free), got ends free-free")
    return (ends, mu, j)


def _check_ends(ends) -> None:
    if isinstance(ends, tuple) and len(ends) == 3 and tip_loaded(*ends) == ends:
        return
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


def _loaded_characteristic(key: tuple, b):
    """The frequency determinant of a held root and a tip body (module docstring), over cosh b; b may be an array.

    Clamped: 1 + cos cosh + mu b (cos sinh - sin cosh) - j b^3 (cos sinh + sin cosh) + mu j b^4 (1 - cos cosh);
    pinned: sin cosh - cos sinh + 2 mu b sin sinh + 2 j b^3 cos cosh + mu j b^4 (cos sinh - sin cosh).
    """
    ends, mu, j = key
    b = np.asarray(b, dtype=float)
    c, s, th, e2 = np.cos(b), np.sin(b), np.tanh(b), np.exp(-2.0 * b)
    sech = 2.0 * np.exp(-b) / (1.0 + e2)
    if ends == "clamped-free":
        return sech + c + mu * b * (c * th - s) - j * b**3 * (c * th + s) + mu * j * b**4 * (sech - c)
    return s - c * th + 2.0 * mu * b * s * th + 2.0 * j * b**3 * c + mu * j * b**4 * (c * th - s)


@lru_cache(maxsize=None)
def _loaded_roots(key: tuple, n: int) -> tuple:
    """The first ``n`` roots of :func:`_loaded_characteristic`.

    The loaded roots lie between two bounds: the k-th is below the unloaded beam's k-th (the tip body
    only adds mass) and above its (k-2)-th (it adds two degrees of freedom of mass); the first is above
    (1/12 + mu/3 + j)^(-1/4) (Dunkerley: the sum of 1/b_k^4 is the trace of the clamped beam's flexibility
    times the mass, 1/12 + mu/3 + j; a pinned root only lowers the constraint). A scan finer than the root
    spacing brackets them; the bounds check that none was missed.
    """
    ends = key[0]
    unloaded = [_root(ends, k) for k in range(1, n + 1)]
    lo = 0.5 * (1.0 / 12.0 + key[1] / 3.0 + key[2]) ** -0.25
    hi = unloaded[-1] * (1.0 + 1e-12)
    grid = np.geomspace(lo, 1.0, max(2, int(np.log(1.0 / lo) / 0.005) + 2)) if lo < 1.0 else np.array([lo])
    grid = np.concatenate([grid, np.arange(grid[-1] + 0.005, hi + 0.005, 0.005)])
    v = _loaded_characteristic(key, grid)
    idx = np.flatnonzero(np.sign(v[:-1]) * np.sign(v[1:]) <= 0)
    roots = []
    for i in idx:
        r = _bisect(lambda b: float(_loaded_characteristic(key, b)), float(grid[i]), float(grid[i + 1]))
        if not roots or r > roots[-1] * (1.0 + 1e-12):
            roots.append(r)
    roots = roots[:n]
    for k, r in enumerate(roots, start=1):
        below = unloaded[k - 3] if k > 2 else 0.0
        if not (below * (1.0 - 1e-9) <= r <= unloaded[k - 1] * (1.0 + 1e-9)):
            roots = []
            break
    if len(roots) < n:
        raise RuntimeError(f"tip-loaded beam {key}: found {len(roots)} of the first {n} roots in their bounds")
    return tuple(roots)


@lru_cache(maxsize=None)
def _root(ends, k: int) -> float:
    """k-th (1-based) elastic root b = beta L, bracketed on one half/full period (or for a tip-loaded
    key, by :func:`_loaded_roots`)."""
    if isinstance(ends, tuple):
        return _loaded_roots(ends, 16 * math.ceil(k / 16))[k - 1]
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
    ends : {"clamped-free", "free-free", "pinned-free"} or tip-loaded key
        End conditions at x = 0 and x = L, or :func:`tip_loaded`'s key. Rigid-body roots (b = 0) are excluded.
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


def _loaded_coefficients(key: tuple, b: float) -> tuple[float, float, float, float]:
    """:func:`_coefficients` of a tip-loaded key: the root's conditions fix two coefficients, the tip's two
    rows (moment, shear) are parallel at a root, and the larger one gives the other two."""
    ends, mu, j = key
    e1, sb, cb = math.exp(-b), math.sin(b), math.cos(b)
    if ends == "clamped-free":   # a3 = -(a1 e1 + a2), a4 = a2 - a1 e1; tip values as rows on (a1, a2)
        w = (1.0 - e1 * (cb + sb), e1 - cb + sb)
        w1 = (1.0 + e1 * (sb - cb), sb + cb - e1)
        w2 = (1.0 + e1 * (cb + sb), e1 + cb - sb)
        w3 = (1.0 + e1 * (cb - sb), -e1 - sb - cb)
    else:                        # pinned: a3 = 0, a2 = -a1 e1; rows on (a1, a4)
        w, w1 = (1.0 - e1 * e1, sb), (1.0 + e1 * e1, cb)
        w2, w3 = (1.0 - e1 * e1, -sb), (1.0 + e1 * e1, -cb)
    moment = [w2[i] - j * b**3 * w1[i] for i in range(2)]
    shear = [w3[i] + mu * b * w[i] for i in range(2)]
    row = moment if math.hypot(*moment) >= math.hypot(*shear) else shear
    p, q = row[1], -row[0]
    if ends == "clamped-free":
        return p, q, -(p * e1 + q), q - p * e1
    return p, -p * e1, 0.0, q


def _coefficients(ends, b: float) -> tuple[float, float, float, float]:
    """Coefficients of ``exp(s-b), exp(-s), cos s, sin s`` in the raw shape."""
    if isinstance(ends, tuple):
        return _loaded_coefficients(ends, b)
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


@lru_cache(maxsize=None)
def _leggauss(m: int):
    """Gauss-Legendre nodes and weights on [-1, 1] (read only)."""
    return np.polynomial.legendre.leggauss(m)


def _unit_rule(sizes) -> tuple[np.ndarray, np.ndarray]:
    """Composite Gauss-Legendre rule on [0, 1], equal segments of given sizes."""
    n_seg = len(sizes)
    xs, ws = [], []
    for j, m in enumerate(sizes):
        t, w = _leggauss(m)
        xs.append((j + 0.5 * (t + 1.0)) / n_seg)
        ws.append(0.5 * w / n_seg)
    return np.concatenate(xs), np.concatenate(ws)


def _auto_sizes(b_max: float, k_max: int) -> list[int]:
    # 16-point segments with b_max / n_seg <= 4 integrate products of two modes
    # to ~1e-15; never fewer than 4 * k_max + 40 points in total.
    n_seg = max(math.ceil(b_max / 4.0) + 1, math.ceil((4 * k_max + 40) / _N_PER_SEG))
    return [_N_PER_SEG] * n_seg


def _quadrature(cat: list, n_quad) -> tuple[np.ndarray, np.ndarray]:
    """Unit Gauss-Legendre nodes and weights: ``n_quad`` in total, or enough for the catalogue's modes."""
    if n_quad is None:
        sizes = _auto_sizes(max(c[4] for c in cat), max(c[2] for c in cat))
    else:
        n_quad = _check_count("n_quad", n_quad, 2)
        n_seg = math.ceil(n_quad / _N_PER_SEG)
        sizes = [n_quad // n_seg + (j < n_quad % n_seg) for j in range(n_seg)]
    return _unit_rule(sizes)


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
    ends : {"clamped-free", "free-free", "pinned-free"} or tip-loaded key
        End conditions (clamped / pinned end at xi = 0), or :func:`tip_loaded`'s key.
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


def mode_shapes(cat: list, ends: str, L: float, xi: np.ndarray, xi_pts: np.ndarray):
    """The catalogue's modes at the nodes and points, point rotations, and the strain at the nodes.

    Parameters
    ----------
    cat : list of tuple
        Mode catalogue of :func:`symflex.bodies.beam.beam_body`: (frequency, family order, k, kind
        ``"y"``, ``"z"`` or ``"x"`` (axial), wavenumber, EI or EA) per mode.
    ends : str
        End conditions.
    L : float
        Length, m.
    xi, xi_pts : ndarray
        Unit positions ``x / L`` of the nodes and of the material points.

    Returns
    -------
    modes : (n, N, 3) ndarray
        Displacements at the nodes.
    pmodes, protat : (n, P, 3) ndarray
        Displacements and small rotations at the points.
    strain : (n, N) ndarray
        d2/dxi2 (bending) or d/dxi (axial) of each shape at the nodes.
    """
    n, N = len(cat), xi.size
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
    return modes, pmodes, protat, strain
