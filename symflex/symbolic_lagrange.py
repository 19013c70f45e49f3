"""Lagrange's equations of a tree's kinetic and potential energy in a polynomial ring
(:mod:`symflex.symbolic_system`)."""

from __future__ import annotations

import sympy as sp


class Lagrange:
    """Lagrange's equations of T, V (and the loop rows phi) in a polynomial ring: the coordinates, rates,
    parameter symbols and the joint rotations' cosines and sines are its generators, so expansion and
    differentiation are sparse polynomial arithmetic; d/dx of a cosine goes through its angle."""

    def __init__(self, fm, phi):
        """``fm``: the former of :mod:`symflex.symbolic_system` (T, V, coordinates, joint angles); ``phi``:
        the loop rows."""
        from sympy.polys.domains import QQ
        from sympy.polys.rings import ring
        self.fm = fm
        syms = set().union(fm.T.free_symbols, fm.V.free_symbols, *(e.free_symbols for e in phi))
        for c in fm.coords:
            syms |= {c.q, c.u}
        for pr in fm.presc:
            syms |= {pr.s, pr.sd}
        for C, S, psi, psid in fm.angles:
            syms |= {C, S} | psi.free_symbols | psid.free_symbols
        self.gens = sorted(syms, key=lambda s: s.name)
        self.R, *g = ring(self.gens, QQ)
        self.g = dict(zip(self.gens, g))
        self.conv = self.R.from_expr
        # d psi_k / dx of every joint rotation and coordinate x
        self.dpsi = [{x: self.conv(sp.diff(psi, x)) for x, _ in fm.pairs()} for _, _, psi, _ in fm.angles]
        self.phi = [self.conv(sp.expand(e)) for e in phi]

    def d(self, P, x):
        """The partial derivative of P in the coordinate x, through the rotations' cosines and sines."""
        out = P.diff(self.g[x])
        for k, (C, S, _, _) in enumerate(self.fm.angles):
            dk = self.dpsi[k][x]
            if dk:
                out += dk * (self.g[C] * P.diff(self.g[S]) - self.g[S] * P.diff(self.g[C]))
        return out

    def back(self, P):
        """A ring element as a sympy expression with cos/sin of the joint angles put back."""
        sub = {}
        for C, S, psi, _ in self.fm.angles:
            sub[C], sub[S] = sp.cos(psi), sp.sin(psi)
        return P.as_expr().xreplace(sub)

    def equations(self):
        fm = self.fm
        q, qd = [c.q for c in fm.coords], [c.u for c in fm.coords]
        sd = [pr.sd for pr in fm.presc]
        T, V = self.conv(fm.T), self.conv(fm.V)
        p = [T.diff(self.g[u]) for u in qd]
        M = sp.Matrix(len(q), len(q), lambda i, j: self.back(p[i].diff(self.g[qd[j]])))
        Ms = sp.Matrix(len(q), len(sd), lambda i, j: self.back(p[i].diff(self.g[sd[j]])))
        h = []
        for i, x in enumerate(q):
            hi = -self.d(T, x)
            for y, yd in fm.pairs():
                hi += self.d(p[i], y) * self.g[yd]
            h.append(self.back(hi))
        grav = sp.Matrix([self.back(self.d(V, x)) for x in q])
        Phi = sp.Matrix(len(self.phi), len(q), lambda r, j: self.back(self.d(self.phi[r], q[j])))
        return M, Ms, sp.Matrix(h), grav, Phi
