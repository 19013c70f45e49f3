"""Analytic mode shapes of a uniform Euler-Bernoulli beam on the unit interval, and quadrature rules.

Bending shapes are written in the basis ``exp(s - b), exp(-s), cos s, sin s``
(``s = b xi``, ``b = beta L``, ``xi = x / L``) so that nothing overflows or
cancels for large ``b``. Axial shapes are sines and cosines. The body built
from them is :func:`symflex.bodies.beam.beam_body`.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

__all__ = ["ENDS", "beam_roots", "beam_shape", "mode_shapes"]

ENDS = ("clamped-free", "free-free", "pinned-free")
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
